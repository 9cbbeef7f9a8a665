"""The names of every option a setting chooses from, importable without torch.

The code that implements each option imports its names from here, and `roep.config.validate`
checks a config against them before torch, torchrl and SAPIEN are imported (about 3 s), so a bad
value is answered at once.
"""
from __future__ import annotations

import collections
import io
import pickle
import zipfile
from pathlib import Path

POLICIES = ("learned", "passive", "random", "exhaustive", "oracle")  # roep.modules.policies
# roep.modules.perception: the paper's head; ours without the count of other objects named; ours
FUSIONS = ("concat", "detect_inventory", "detect_tally")
CLASSIFIER_FUSIONS = ("detect_inventory", "detect_tally")  # the heads that read the backbone file's pretraining classifier
# roep.modules.agent: what the move policy and its baseline read: the memory m_t (the paper's), or m_t and v_t
MOVE_INPUTS = ("memory", "memory_visual")
# how the learned move policy acts greedily (roep.modules.agent.GREEDY): the likeliest of its three
# actions (the paper's), or stop unless moving (either side) is likelier than stopping, then the likelier side
GREEDY_MOVES = ("argmax", "move_or_stop")
# acting.stop_when_sure: stop wherever the predictor's probability of its own answer exceeds this; 1.0 never does
NEVER_SURE = 1.0
# acting.stop_when_named (detect_tally): stop wherever the memory's count of other objects named exceeds
# this and the predictor answers no; the catalogue's 21 objects leave at most 20 others, so 20 never does
NEVER_NAMED = 20.0
WEIGHT_CHOICES = ("auto", "imagenet", "random")  # roep.modules.perception.Backbone, or a file
REWARDS = ("paper", "probability", "clipped_linear")  # roep.losses.internal_reward
PREDICTION_LOSSES = ("final", "every_step")  # roep.losses: after the last view (the paper's), or after each
FRAMINGS = ("square", "table")  # roep.scenes.geometry: the whole view, or the band that holds the table
BUILTIN_LEARNERS = ("reinforce",)  # roep.learner.LEARNERS, which a user may extend
CONF = Path(__file__).resolve().parents[1] / "conf"

# how the learned move policy acts greedily (conf/acting/paper.yaml), and what runs before each setting used
ACTING_DEFAULTS = {"greedy_moves": GREEDY_MOVES[0], "stop_when_sure": NEVER_SURE, "stop_when_sure_from": 0,
                   "stop_when_named": NEVER_NAMED}


def profile_group(profile: str, group: str) -> str | None:
    """The option of `group` (perception, learner, acting) that conf/profile/`profile`.yaml picks, or None."""
    from omegaconf import OmegaConf

    path = CONF / "profile" / f"{profile}.yaml"
    for entry in (OmegaConf.load(path).get("defaults", []) if path.is_file() else []):
        for key, option in (entry.items() if hasattr(entry, "items") else ()):
            if key.lstrip("/").split("@")[0] == group:
                return str(option)
    return None


def profile_acting(name: str, acting: str | None = None) -> dict:
    """How the profile `name`'s learned policies act greedily (ACTING_DEFAULTS' keys): conf/acting/ as
    its defaults pick it, or the option `acting` (ACTING_DEFAULTS for an unknown profile)."""
    from omegaconf import OmegaConf

    option = acting or profile_group(name, "acting")
    found = OmegaConf.load(CONF / "acting" / f"{option}.yaml") if option else {}
    return {key: found.get(key, default) for key, default in ACTING_DEFAULTS.items()}


class _Anything:
    """Stands for whatever torch object a checkpoint's pickle names (tensors, storages): never built."""

    def __init__(self, *args, **kwargs):
        pass

    def __setstate__(self, state):
        pass


class _TopLevel(pickle.Unpickler):
    """Unpickles a torch checkpoint's structure without torch: plain containers, stand-ins for the rest."""

    def find_class(self, module, name):
        return getattr(collections, name) if module == "collections" else _Anything

    def persistent_load(self, pid):
        return None


def keeps_classifier(weights: str) -> bool:
    """Whether a backbone weights file also keeps its pretraining classifier (roep.pretrain). Reads only
    the file's pickled structure, so validating a config needs no torch."""
    path = Path(str(weights))
    if not path.is_file() or not zipfile.is_zipfile(path):
        return False
    with zipfile.ZipFile(path) as archive:
        found = [n for n in archive.namelist() if n.endswith("/data.pkl") and n.count("/") == 1]
        if not found:
            return False
        saved = _TopLevel(io.BytesIO(archive.read(found[0]))).load()
    return isinstance(saved, dict) and "classifier" in saved


def check_weights(weights: str) -> str:
    if weights in WEIGHT_CHOICES or Path(str(weights)).is_file():
        return weights
    raise ValueError(f"perception.weights={weights!r} is not valid; valid choices: "
                     f"{', '.join(WEIGHT_CHOICES)} or an existing weights file")
