"""Checkpoint files: written atomically, read only as tensors and plain values (never code).

A checkpoint holds the model, the optimiser, the RNG states, counters, the run's settings and meta,
all as tensors, numbers, strings, lists, tuples and dicts, so that `torch.load(weights_only=True)`
reads it: a file that needs anything else (a pickled callable, a numpy array, a foreign class) is
refused with one line naming it, before any of it is run. Researchers exchange checkpoints, and
`init_from=`, `evaluate.py` and `resume=true` all read them through `read_checkpoint`.

    python -m roep.checkpoint upgrade FILE [FILE ...]   convert a version-2 checkpoint you trust
"""
from __future__ import annotations

import argparse
import random
import sys
import zipfile
from pathlib import Path

import numpy as np
import torch

from roep.choices import ACTING_DEFAULTS, FUSIONS, profile_acting
from roep.errors import CheckpointError, ConfigError, first_line
from roep.io import atomic_path
from roep.scenes import LEVELS
from roep.scenes.testsets import holdout_pairs

# 3: RNG states as tensors and plain values (weights_only); 2 held numpy's state as an ndarray
CHECKPOINT_VERSION = 3
REQUIRED = ("version", "model", "config", "meta", "episodes")

# Settings a checkpoint must share with the run that loads it: the model's shapes and the holdout draw
# (a model that saw held-out pairs must not be tested on them); resuming also needs the rest of the run.
MODEL_KEYS = ("perception.input_size", "perception.fusion", "perception.move_input", "holdout_draw")
# of those, the move policy's and its baseline's input: a stage whose move policy starts afresh
# (learner.fresh_actor_stages) may start from a model with another one
MOVE_POLICY_KEYS = ("perception.move_input",)
MOVE_POLICY_PARTS = ("actor.", "baseline.")  # their parameters in the agent's state_dict
RESUME_KEYS = MODEL_KEYS + ("seed", "holdout", "policy.name", "profile.name", "profile.resolution", "profile.framing")
# what checkpoints written before the setting used
SETTING_DEFAULTS = {"profile.framing": "square", "perception.move_input": "memory"}
# the settings that the perception, learner and acting groups now hold, which older runs kept under profile
GROUPED = {"learner": {"learner": "name", "actor_lr": "actor_lr", "entropy": "entropy", "reward": "reward",
                       "prediction_loss": "prediction_loss", "replay_updates": "replay_updates",
                       "replay_capacity": "replay_capacity", "fresh_actor_stages": "fresh_actor_stages",
                       "explore": "explore", "imitation": "imitation"},
           "acting": {key: key for key in ACTING_DEFAULTS}}


def grouped_config(config: dict) -> dict:
    """A run's settings in the layout of conf/ now: a run from before the perception, learner and acting
    groups kept their keys under profile (and the backbone as profile.perception_weights). Its acting
    is what it was evaluated by (checkpoint_acting); its learner keeps the keys it had (its episode
    counts, teacher and warm-up, stay in its stages' meta)."""
    if "acting" in config:
        return config
    profile = dict(config.get("profile", {}))
    grouped = {group: {new: profile[old] for old, new in keys.items() if old in profile} for group, keys in GROUPED.items()}
    predates = {**ACTING_DEFAULTS, "greedy_moves": profile_acting(profile.get("name", ""))["greedy_moves"]}
    grouped["acting"] = {key: grouped["acting"].get(key, predates[key]) for key in ACTING_DEFAULTS}
    if "perception_weights" in profile:
        profile["backbone"] = profile.pop("perception_weights")
    profile = {k: v for k, v in profile.items() if k not in GROUPED["learner"] and k not in ACTING_DEFAULTS}
    return {**config, "profile": profile, **grouped}


def plain_numpy_state(state: tuple) -> dict:
    """numpy's legacy RNG state (a tuple holding an ndarray) as a tensor and plain values."""
    name, keys, pos, has_gauss, gauss = state
    return {"name": name, "keys": torch.from_numpy(np.asarray(keys).astype(np.int64)), "pos": int(pos),
            "has_gauss": int(has_gauss), "cached_gaussian": float(gauss)}


def rng_state(scene_rng: np.random.Generator, looks_rng: np.random.Generator | None = None) -> dict:
    """Every random stream a stage draws from, as tensors and plain values (CUDA's where it is used;
    the scenes' looks where they are drawn, env.appearance=random)."""
    cuda = torch.cuda.get_rng_state_all() if torch.cuda.is_initialized() else []
    looks = {"looks": looks_rng.bit_generator.state} if looks_rng is not None else {}
    return {"torch": torch.get_rng_state(), "cuda": cuda, "numpy": plain_numpy_state(np.random.get_state()),
            "python": random.getstate(), "scenes": scene_rng.bit_generator.state, **looks}


def set_rng_state(scene_rng: np.random.Generator, state: dict, looks_rng: np.random.Generator | None = None) -> None:
    torch.set_rng_state(state["torch"])
    if state.get("cuda") and torch.cuda.is_available() and len(state["cuda"]) == torch.cuda.device_count():
        torch.cuda.set_rng_state_all(state["cuda"])  # resumed on the machine that saved it
    n = state["numpy"]
    np.random.set_state((n["name"], n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"],
                         n["cached_gaussian"]))
    random.setstate(state["python"])
    scene_rng.bit_generator.state = state["scenes"]
    if looks_rng is not None and "looks" in state:
        looks_rng.bit_generator.state = state["looks"]


def save_checkpoint(path: str | Path, **content) -> None:
    with atomic_path(path) as tmp:
        torch.save({"version": CHECKPOINT_VERSION, **content}, tmp)


ADVICE = ("Weights only load failed", "Please file an issue", "Check the documentation", "(1)", "(2)")


def _unpickler_detail(exc: Exception) -> str:
    """The sentence of torch's weights_only error that says what was found (the rest is advice)."""
    lines = [line.strip().removeprefix("WeightsUnpickler error:").strip() for line in str(exc).splitlines()]
    found = [line for line in lines if line and not line.startswith(ADVICE)]
    return (found or ["no detail"])[0].split(". ")[0].rstrip(".")


def read_checkpoint(path: str | Path) -> dict:
    """The checkpoint's contents, loaded with weights_only=True; CheckpointError (one line) for a
    missing, damaged or unsafe file, or one that is not a ROEP checkpoint."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    if not zipfile.is_zipfile(path):  # torch.save writes a zip archive; a cut one loses its directory
        raise CheckpointError(f"checkpoint {path} is truncated or corrupted (not a complete torch.save file)")
    try:
        # onto the CPU whatever device saved it: a model trained on a GPU loads anywhere
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # UnpicklingError (unsafe content), RuntimeError / EOFError (damaged file)
        detail = _unpickler_detail(exc)
        if "global" in detail.lower():  # a class or function to import: could run code
            raise CheckpointError(
                f"checkpoint {path} is refused: it holds more than tensors and plain values ({detail}), which "
                "could run code; if you trust its source and it is a ROEP checkpoint of version 2, "
                f"convert it with: python -m roep.checkpoint upgrade {path}") from None
        raise CheckpointError(f"checkpoint {path} is truncated or corrupted ({type(exc).__name__}: {detail})") from None
    if not isinstance(state, dict):
        raise CheckpointError(f"checkpoint {path} is not a ROEP checkpoint (it holds a {type(state).__name__})")
    missing = [k for k in REQUIRED if k not in state]
    if missing:
        raise CheckpointError(f"checkpoint {path} is not a ROEP checkpoint (missing {', '.join(missing)})")
    if state["version"] != CHECKPOINT_VERSION:
        raise CheckpointError(f"checkpoint {path} has version {state['version']!r}; this code reads version "
                              f"{CHECKPOINT_VERSION}")
    state["config"] = grouped_config(state["config"])
    return state


def resolve_checkpoint(path: str | Path) -> Path:
    """A checkpoint file, a stage directory (its final.pt) or a run directory (its last stage's final.pt)."""
    path = Path(path)
    if path.is_file():
        return path
    if (path / "final.pt").is_file():
        return path / "final.pt"
    finals = [path / stage / "final.pt" for stage in LEVELS if (path / stage / "final.pt").is_file()]
    if finals:
        return finals[-1]
    raise ConfigError(f"checkpoint={str(path)!r}: no such checkpoint file, nor a stage or run directory "
                      "with a final.pt")


def _setting(config: dict, key: str):
    if key == "holdout_draw":
        return sorted(map(sorted, holdout_pairs(config["holdout"], config["seed"])))
    value = config
    try:
        for part in key.split("."):
            value = value[part]
    except KeyError:
        if key in SETTING_DEFAULTS:
            return SETTING_DEFAULTS[key]
        raise
    return value


def check_compatible(saved: dict, current: dict, keys, what: str) -> None:
    """CheckpointError naming the first of `keys` in which the saved settings differ from the current."""
    for key in keys:
        a, b = _setting(saved, key), _setting(current, key)
        if a != b:
            if key == "holdout_draw":
                a, b = (f"holdout={c['holdout']} seed={c['seed']}" for c in (saved, current))
                key = "the holdout draw"
            raise CheckpointError(f"{what} differs from this run in {key}: it has {a}, this run {b}")


def _is_off(value) -> bool:
    return value in (0, False, None) or (isinstance(value, dict) and all(map(_is_off, value.values())))


def first_difference(saved, current, prefix: str = "") -> str | None:
    """The first setting (a dotted key) in which two configs differ, else None. A setting the saved
    config lacks counts as the same where the current one is off (0, false, null, all of a dict) or
    what runs before the setting did (SETTING_DEFAULTS): the saved run predates the setting."""
    if not (isinstance(saved, dict) and isinstance(current, dict)):
        return None if saved == current else prefix.rstrip(".") or "(the whole config)"
    for key in sorted(set(saved) | set(current), key=str):
        if key not in current or (key not in saved and not _is_off(current[key])
                                  and SETTING_DEFAULTS.get(f"{prefix}{key}", object()) != current[key]):
            return f"{prefix}{key}"
        if key in saved and (found := first_difference(saved[key], current[key], f"{prefix}{key}.")):
            return found
    return None


def load_agent(checkpoint: str | Path, device="cpu", autocast: bool | None = None, **acting):
    """The agent saved in `checkpoint` (built with the perception settings of its run) on `device`,
    and the file's contents; autocast None: the backbone's precision as trained; `acting`: any of
    ACTING_DEFAULTS' keys (greedy_moves, stop_when_sure, ...), each None or left out: its run's way of
    acting greedily (checkpoint_acting)."""
    unknown = sorted(set(acting) - set(ACTING_DEFAULTS))
    if unknown:
        raise TypeError(f"load_agent: no acting setting {unknown[0]!r}; valid: {', '.join(ACTING_DEFAULTS)}")
    from roep.modules import Agent

    state = read_checkpoint(checkpoint)
    p = state["config"]["perception"]
    autocast = p.get("autocast", False) if autocast is None else autocast
    own = checkpoint_acting(state)
    acting = {key: own[key] if acting.get(key) is None else acting[key] for key in ACTING_DEFAULTS}
    model = state["model"]
    named = ({"weight": model["head.module.named_weight"], "bias": model["head.module.named_bias"]}
             if "head.module.named_weight" in model else None)  # our heads' classifier
    if p["fusion"] not in FUSIONS:
        raise CheckpointError(f"checkpoint {checkpoint} has perception.fusion={p['fusion']}, which this code no longer "
                              f"builds (valid: {', '.join(FUSIONS)}; BENCHMARKS.md, \"Pruned\", names its last commit)")
    agent = Agent(weights="random", input_size=p["input_size"], dropout=p["dropout"], fusion=p["fusion"],
                  autocast=autocast, move_input=p.get("move_input", SETTING_DEFAULTS["perception.move_input"]),
                  classifier=named, **acting)
    agent.load_state_dict(state["model"])  # the backbone's weights come with the checkpoint
    agent.backbone.module.weights_used = state["meta"]["backbone_weights"]
    return agent.to(device), state


def checkpoint_acting(state: dict) -> dict:
    """How a checkpoint's run acts greedily (ACTING_DEFAULTS' keys; grouped_config says it for runs
    from before the acting group). None of it changes training; evaluate.py stop_when_sure=C tries another."""
    return {key: state["config"]["acting"][key] for key in ACTING_DEFAULTS}


def checkpoints_newest_first(stage_dir: Path) -> list[Path]:
    found = sorted((stage_dir / "checkpoints").glob("episodes_*.pt"), key=lambda p: int(p.stem.split("_")[1]))
    return found[::-1]


def upgrade(path: Path) -> str:
    """Rewrite a version-2 checkpoint (numpy's RNG state as an ndarray) as version 3. It is unpickled
    without weights_only: only for files whose source the user trusts, which the command says."""
    try:
        state = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:
        raise CheckpointError(f"checkpoint {path} is truncated or corrupted ({type(exc).__name__}: "
                              f"{first_line(exc)})") from None
    if not isinstance(state, dict) or state.get("version") != 2:
        found = state.get("version") if isinstance(state, dict) else type(state).__name__
        raise CheckpointError(f"checkpoint {path} is not a version-2 ROEP checkpoint (version {found!r})")
    state["rng"]["numpy"] = plain_numpy_state(state["rng"]["numpy"])
    if state.get("progress"):  # version 2 kept the logging window as TensorDicts
        state["progress"]["window"] = [w.to_dict() if hasattr(w, "to_dict") else w
                                       for w in state["progress"].get("window", [])]
    state.pop("version")
    save_checkpoint(path, **state)
    read_checkpoint(path)  # it now loads safely
    return f"upgraded {path} to version {CHECKPOINT_VERSION}"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="python -m roep.checkpoint upgrade FILE [FILE ...]: convert "
                                                 "version-2 checkpoints of a source you trust")
    parser.add_argument("command", choices=["upgrade"])
    parser.add_argument("files", nargs="+", type=Path)
    args = parser.parse_args(argv)
    try:
        for path in args.files:
            if not path.is_file():
                raise CheckpointError(f"checkpoint {path} does not exist")
        for path in args.files:
            print(upgrade(path))
    except CheckpointError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
