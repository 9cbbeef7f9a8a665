"""Ship a trained model: one self-contained checkpoint under weights/ with a provenance file beside it.

    python -m roep.ship outputs/ship/quick/learned-holdout_none-seed0 --out weights/roep_quick_seed0.pt

The checkpoint is the run's final.pt as it is (model with its backbone, settings and meta; never a
replay), so loading it needs no other file. The provenance JSON records how it was made (the training
command, commit, profile, seed), its figures on the fixed test sets from the run's eval.json, and a
short check: the exact figures of its first `--check-episodes` greedy episodes on L3 and L4, which
`tests/test_shipped.py` reproduces on every test run.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import subprocess
import sys
from pathlib import Path

from roep.io import atomic_path, atomic_write_text

CHECK_SETS = ("L3", "L4")
CHECK_KEYS = ("accuracy", "moves", "return", "table_agreement")


def check_figures(checkpoint: str | Path, test_sets=CHECK_SETS, episodes: int = 100, batch: int = 50) -> dict:
    """The model's figures on the first `episodes` episodes of each test set, played as evaluate.py
    plays them (same seeds, batch size and greedy policy), without writing anything."""
    from roep.checkpoint import load_agent
    from roep.env import ROEPEnv, camera_settings
    from roep.evaluation import run_episodes
    from roep.metrics import summarize
    from roep.scenes.testsets import TEST_SETS, seed_of_test_set

    agent, state = load_agent(checkpoint)
    camera = camera_settings(state["config"]["profile"])
    figures = {}
    for name in test_sets:
        level, _ = TEST_SETS[name]
        env = ROEPEnv(level, batch_size=min(batch, episodes), seed=seed_of_test_set(name), query_pixels=False,
                      **camera)
        played = run_episodes(agent, agent.policy(), env, episodes)
        summary = summarize(played)
        figures[name] = {key: summary[key] for key in CHECK_KEYS}
    return figures


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def ship(run_dir: Path, out: Path, check_episodes: int) -> Path:
    from roep.checkpoint import read_checkpoint, resolve_checkpoint

    final = resolve_checkpoint(run_dir)
    state = read_checkpoint(final)
    if state.get("replay") is not None:
        raise ValueError(f"{final} holds a replay buffer; ship a stage's final.pt, which does not")
    evaluation = final.parent / "eval.json"
    if not evaluation.is_file() or evaluation.stat().st_mtime < final.stat().st_mtime:
        raise ValueError(f"{evaluation} is missing or older than {final}: run python evaluate.py checkpoint={final}")
    report = json.loads(evaluation.read_text())
    with atomic_path(out) as tmp:
        shutil.copyfile(final, tmp)
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=Path(__file__).parent)
    config = state["config"]
    # from the run's own settings: Hydra's .hydra/overrides.yaml in its folder is rewritten by any later
    # command given that folder (an evaluation, a refused resume), so it need not be the training's
    trained_by = (f"python train.py profile={config['profile']['name']} seed={config['seed']} "
                  f"holdout={config['holdout']} policy={config['policy']['name']}")
    provenance = {
        "checkpoint": out.name, "sha256": sha256(out), "bytes": out.stat().st_size,
        "trained_by": trained_by,
        "shipped_by": "python -m roep.ship " + " ".join(sys.argv[1:]),
        "git_commit": commit.stdout.strip(), "profile": config["profile"]["name"], "seed": config["seed"],
        "holdout": config["holdout"], "stage": state["meta"]["stage"], "training_episodes_of_stage": state["episodes"],
        "backbone_weights": state["meta"]["backbone_weights"],
        "test_figures": {"episodes": report["test_episodes"],
                         "test_sets": {name: {k: r[k] for k in ("accuracy", "accuracy_ci95", "moves", "return")}
                                       for name, r in report["test_sets"].items()}},
        "check": {"episodes": check_episodes, "test_sets": check_figures(out, CHECK_SETS, check_episodes)},
    }
    provenance_path = out.with_suffix(".json")
    atomic_write_text(provenance_path, json.dumps(provenance, indent=2) + "\n")
    return provenance_path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="python -m roep.ship RUN_DIR --out weights/NAME.pt")
    parser.add_argument("run", type=Path, help="a run directory, stage directory or final.pt")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--check-episodes", type=int, default=100)
    args = parser.parse_args(argv)
    from roep.errors import UsageError

    try:
        if args.check_episodes < 1:
            raise ValueError(f"--check-episodes must be >= 1, got {args.check_episodes}")
        if args.out.suffix != ".pt":
            raise ValueError(f"--out {args.out} must end in .pt (the provenance goes beside it as .json)")
        print(f"wrote {ship(args.run, args.out, args.check_episodes)}")
    except (ValueError, UsageError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
