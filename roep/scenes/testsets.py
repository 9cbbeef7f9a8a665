"""The fixed test sets and the holdout draw of a run: which scenes a model is tested on.

Every test set is drawn from its own fixed seed, far from the training seeds, so every model (and
every baseline) meets the very same episodes: comparisons between models are paired. The validation
sets ("L4-validation") are drawn like the plain ones from seeds of their own: a setting that only
changes evaluation (acting.stop_when_sure) is chosen on them, and the test sets then report it.
"""
from __future__ import annotations

from roep.errors import ConfigError

from .holdout import draw_holdout

# name -> (level, pairs); "training"/"holdout" sets exist only for a model trained with a holdout.
TEST_SETS = {
    "L1": ("L1", None), "L2": ("L2", None), "L3": ("L3", None), "L4": ("L4", None),
    "L2-training": ("L2", "train"), "L3-training": ("L3", "train"),
    "L2-holdout": ("L2", "holdout"), "L3-holdout": ("L3", "holdout"),
    # appended, so that every earlier set keeps its seed (seed_of_test_set)
    "L1-validation": ("L1", None), "L2-validation": ("L2", None), "L3-validation": ("L3", None),
    "L4-validation": ("L4", None),
    "L5": ("L5", None), "L6": ("L6", None), "L5-validation": ("L5", None), "L6-validation": ("L6", None),
    "L4-random": ("L4", None), "L5-random": ("L5", None),
}
PLAIN_SETS = ("L1", "L2", "L3", "L4")
# the episodes of L4 and L5 in randomised looks (env.appearance=random): the very scenes, from their seeds
RANDOM_SETS = {"L4-random": "L4", "L5-random": "L5"}
HARDER_SETS = ("L5", "L6", *RANDOM_SETS)  # beyond the paper: a model trained on L5 or L6 is tested on them too
HOLDOUT_SETS = ("L2-training", "L3-training", "L2-holdout", "L3-holdout")
VALIDATION_SETS = ("L1-validation", "L2-validation", "L3-validation", "L4-validation", "L5-validation", "L6-validation")
# Training scenes use seeds 1000 * seed + stage (seed < 10**6, roep.config); test sets live above 10**9.
TEST_SEED_BASE = 10**9


def holdout_pairs(holdout: str, seed: int) -> frozenset:
    """The object pairs a run with this holdout setting ("none", "21", "42") and seed never trains on."""
    return frozenset() if str(holdout) == "none" else draw_holdout(int(holdout), seed)


def seed_of_test_set(name: str) -> int:
    return TEST_SEED_BASE + list(TEST_SETS).index(RANDOM_SETS.get(name, name))


def appearance_of_test_set(name: str) -> str:
    """How a test set's episodes look (roep.scenes.appearance)."""
    return "random" if name in RANDOM_SETS else "fixed"


def default_test_sets(holdout: str, stage: str | None = None) -> tuple[str, ...]:
    """The test sets of a model trained with `holdout` up to `stage`: the paper's, the holdout sets
    with a holdout, and L5, L6 and the random-looking sets once it has trained on L5 or L6."""
    sets = PLAIN_SETS if str(holdout) == "none" else PLAIN_SETS + HOLDOUT_SETS
    return sets + HARDER_SETS if stage in ("L5", "L6") else sets


def check_test_sets(names, holdout: str) -> tuple[str, ...]:
    """Validate test set names for a model trained with `holdout`; one line naming the bad value."""
    valid = default_test_sets(holdout, "L5") + VALIDATION_SETS
    for name in names:
        if name not in valid:
            extra = "" if name not in HOLDOUT_SETS else " (the training/holdout sets need a model trained with a holdout)"
            raise ConfigError(f"unknown test set {name!r}{extra}; valid test sets: {', '.join(valid)}")
    return tuple(names)


def split_validation(names) -> bool:
    """Whether `names` are validation sets (True) or test sets (False); one line if they are mixed,
    since the two are written apart (eval_validation.json beside eval.json)."""
    validation = [name in VALIDATION_SETS for name in names]
    if any(validation) and not all(validation):
        raise ConfigError(f"test_sets={list(names)} mixes validation and test sets; evaluate "
                          f"{', '.join(n for n in names if n in VALIDATION_SETS)} apart (they go to eval_validation.json)")
    return bool(names) and all(validation)
