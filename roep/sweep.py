"""Sweep the evaluation-time stopping rules (conf/acting/) over test or validation sets, without
retraining and without replaying each setting.

    python -m roep.sweep CHECKPOINT [CHECKPOINT ...] [--sets L2-validation L3-validation L4-validation]
                         [--episodes 2000] [--sure 1.0 0.99 0.95] [--sure-from 0 1] [--named 20 1.9]
                         [--out outputs/sweep/NAME.csv]

A stopping rule only ever turns a move into a stop, and the greedy move policy's action depends on
the views so far alone, so an episode played with a rule is the episode played without one, cut at
its first step where the rule fires. Each checkpoint therefore plays each set once, with no rule (as
evaluate.py plays it, on the same episodes), keeping the predictor's answer at every step; every
combination of acting.stop_when_sure (--sure), acting.stop_when_sure_from (--sure-from) and
acting.stop_when_named (--named) is read off that one play. Printed: each setting's mean over the
checkpoints and each checkpoint's own figures; written: the same as a CSV (pandas), and for a
checkpoint with an eval file of those sets the check that its own setting gives that file's figures.
Choose a setting on the validation sets (the default), then evaluate it once on the test sets.
"""
from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path

import torch

from roep.choices import ACTING_DEFAULTS, NEVER_NAMED, NEVER_SURE

METRICS = ("accuracy", "moves", "table_agreement", "moves_no_move_needed", "best_side_share")
DEFAULT_SETS = ("L2-validation", "L3-validation", "L4-validation")
RULES = ("stop_when_sure", "stop_when_sure_from", "stop_when_named")  # the acting settings a sweep varies, in figures' order


def reduce_play(played, seen) -> dict:
    """Episodes played with keep=("answer_logits", "memory"), as a stopping rule reads them: per step
    the predictor's confidence and answer, the policy's move and the memory's last entry (detect_tally:
    the highest count so far of other objects named); per episode its end, the truth and the reasoning
    table's verdict (whether the start view needs a look, and the best first moves)."""
    from roep.metrics import best_first_moves, query_and_scene

    # best_first_moves is None exactly where the table says the start view needs no look
    scenes = [query_and_scene(played, i) for i in range(len(played))]
    sides = [best_first_moves(query, scene, seen, most) for query, scene, most in scenes]
    probs = played["steps", "answer_logits"].softmax(-1)
    return {"sure": probs.amax(-1), "answer": probs.argmax(-1), "move": played["steps", "move"],
            "mask": played["steps", "mask"], "moves": played["moves"], "final_answer": played["answer"],
            "label": played["label"].long(), "needed": torch.tensor([found is not None for found in sides]),
            "best": [sorted(found or ()) for found in sides],
            "count": played["steps", "memory"][..., -1] if "memory" in played["steps"].keys() else None}


def cut(play: dict, sure: float = NEVER_SURE, sure_from: int = 0, named: float = NEVER_NAMED) -> tuple:
    """Where the rules fire per episode (a bool per step), each episode's moves once cut at the first
    firing, and its answer there: stop where the predictor is surer than `sure` from the view after
    `sure_from` moves on, or where more than `named` other objects are named and the answer is no
    (roep.modules.agent's rules)."""
    from roep.modules.agent import NO

    n, steps = play["sure"].shape
    fires = (play["sure"] > sure) & (torch.arange(steps) >= sure_from)
    if named < NEVER_NAMED:
        if play.get("count") is None:
            raise ValueError("acting.stop_when_named reads the memory's count of other objects named: "
                             "a perception.fusion=detect_tally model's play")
        fires |= (play["count"] > named) & (play["answer"] == NO)
    fires &= play["mask"]
    ends = torch.where(fires.any(1), fires.float().argmax(1), play["moves"])
    answer = torch.where(fires.any(1), play["answer"][torch.arange(n), ends], play["final_answer"])
    return fires, ends, answer


def figures(play: dict, sure: float = NEVER_SURE, sure_from: int = 0, named: float = NEVER_NAMED) -> dict:
    """Accuracy (%), moves and the reasoning metrics (roep.metrics.reasoning_metrics) of the play cut
    by the rules."""
    from roep.env.roep_env import STOP

    n = len(play["label"])
    fires, ends, answer = cut(play, sure, sure_from, named)
    first = torch.where(fires[:, 0], torch.full((n,), STOP), play["move"][:, 0])
    needed, moved = play["needed"], first != STOP
    aiming = [i for i in range(n) if moved[i] and play["best"][i]]
    return {"accuracy": 100 * (answer == play["label"]).double().mean().item(), "moves": ends.double().mean().item(),
            "table_agreement": (needed == moved).double().mean().item(),
            "moves_no_move_needed": ends[~needed].double().mean().item() if (~needed).any() else 0.0,
            "best_side_share": sum(int(first[i]) in play["best"][i] for i in aiming) / max(len(aiming), 1)}


def play_without_rules(checkpoints: list[str], name: str, episodes: int, batch: int = 50) -> list[dict]:
    """Each checkpoint's play of test set `name` with no stopping rule, as evaluate.py plays it
    (reduce_play); the checkpoints render each scene once between them (roep.evaluation.SharedViews)."""
    from roep.checkpoint import load_agent
    from roep.env import ROEPEnv, camera_settings
    from roep.env.workers import make_renderer
    from roep.evaluation import Player, SharedViews, run_together
    from roep.modules.policies import SEEN
    from roep.scenes.testsets import TEST_SETS, seed_of_test_set

    loaded = [load_agent(c, stop_when_sure=NEVER_SURE, stop_when_named=NEVER_NAMED) for c in checkpoints]
    profile = loaded[0][1]["config"]["profile"]
    camera = camera_settings(profile)
    if any(camera_settings(state["config"]["profile"]) != camera for _, state in loaded):
        raise ValueError("the checkpoints see different frames (profile.resolution, framing); sweep them apart")
    level, pairs = TEST_SETS[name]
    shared = SharedViews(make_renderer(**camera))
    players = [Player(agent, agent.policy(), ROEPEnv(level, batch_size=batch, seed=seed_of_test_set(name),
                                                   pairs=pairs or "train", renderer=shared, query_pixels=True, **camera))
               for agent, _ in loaded]
    together = run_together(players, episodes, f"{name} ({len(players)} models, no stopping rule)",
                            keep=("answer_logits", "memory"), shared=shared, seed=seed_of_test_set(name))
    seen = SEEN.at(profile["resolution"])
    # each play keeps the greedy rule it acted by (the checkpoint's own): the stopping rules read off it are its
    return [{**reduce_play(played, seen), "greedy_moves": agent.greedy_moves}
            for (played, _), (agent, _) in zip(together, loaded)]


def sweep(plays: dict[str, list[dict]], checkpoints: list[str], sure, sure_from, named):
    """One row per (setting, checkpoint): each set's figures under those rules (a pandas DataFrame)."""
    import pandas as pd

    rows = []
    for rules in itertools.product(sure, sure_from, named):
        for i, checkpoint in enumerate(checkpoints):
            row = {**dict(zip(RULES, rules)), "checkpoint": checkpoint}
            for name, played in plays.items():
                row.update({f"{name} {key}": value for key, value in figures(played[i], *rules).items()})
            rows.append(row)
    return pd.DataFrame(rows)


def check_against_eval(checkpoint: str, name: str, play: dict) -> str:
    """Whether the checkpoint's own stopping rules, read off the play, give its eval file's figures of
    that set ('' where no eval file holds the set at these episodes, or it acted by another greedy rule)."""
    from roep.evaluation import eval_path
    from roep.scenes.testsets import VALIDATION_SETS

    path = eval_path(checkpoint, None, validation=name in VALIDATION_SETS)
    report = json.loads(path.read_text()) if path.is_file() else {}
    if name not in report.get("test_sets", {}) or report["test_episodes"] != len(play["label"]):
        return ""
    if report.get("greedy_moves", ACTING_DEFAULTS["greedy_moves"]) != play.get("greedy_moves", ACTING_DEFAULTS["greedy_moves"]):
        return ""
    own = figures(play, *(report.get(key, ACTING_DEFAULTS[key]) for key in RULES))
    theirs = report["test_sets"][name]
    same = all(abs(own[key] / (100 if key == "accuracy" else 1) - theirs[key]) < 1e-6 for key in METRICS)
    return f"{checkpoint} {name} at its own acting: {'the same figures as' if same else 'DIFFERENT FIGURES FROM'} {path}"


def main(argv=None) -> int:
    import pandas as pd

    from roep.io import atomic_path
    from roep.scenes.testsets import TEST_SETS

    parser = argparse.ArgumentParser(prog="python -m roep.sweep", description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+")
    parser.add_argument("--sets", nargs="+", default=list(DEFAULT_SETS), help="test or validation sets to play")
    parser.add_argument("--episodes", type=int, default=2000, help="the first episodes of each set")
    parser.add_argument("--batch", type=int, default=50)
    parser.add_argument("--sure", type=float, nargs="+", default=[1.0, 0.999, 0.995, 0.99, 0.98, 0.95],
                        help="values of acting.stop_when_sure (1.0: never)")
    parser.add_argument("--sure-from", type=int, nargs="+", default=[0, 1], help="values of acting.stop_when_sure_from")
    parser.add_argument("--named", type=float, nargs="+", default=[NEVER_NAMED],
                        help=f"values of acting.stop_when_named ({NEVER_NAMED:g}: never; detect_tally models)")
    parser.add_argument("--out", type=Path, help="the CSV (default: outputs/sweep/<first checkpoint's run>.csv)")
    args = parser.parse_args(argv)
    bad = [f"no checkpoint file {c!r}" for c in args.checkpoints if not Path(c).is_file()]
    bad += [f"unknown set {s!r}; valid sets: {', '.join(TEST_SETS)}" for s in args.sets if s not in TEST_SETS]
    bad += [f"--sure {c} is not valid; it must be a probability in [0.5, 1.0] (1.0: never)"
            for c in args.sure if not 0.5 <= c <= 1.0]
    bad += [f"--sure-from {k} is not valid; it must be an integer >= 0" for k in args.sure_from if k < 0]
    bad += [f"--named {n} is not valid; it must be a count in [0, {NEVER_NAMED:g}]" for n in args.named
            if not 0 <= n <= NEVER_NAMED]
    bad += [f"--episodes {args.episodes} is not valid; it must be an integer >= 1"] if args.episodes < 1 else []
    if bad:
        print(f"error: {bad[0]}", file=sys.stderr)
        return 2
    out = args.out or Path("outputs/sweep") / f"{Path(args.checkpoints[0]).resolve().parent.parent.name}.csv"
    try:
        plays = {name: play_without_rules(args.checkpoints, name, args.episodes, args.batch) for name in args.sets}
        for name, played in plays.items():
            for checkpoint, play in zip(args.checkpoints, played):
                line = check_against_eval(checkpoint, name, play)
                if line:
                    print(line)
        table = sweep(plays, args.checkpoints, args.sure, args.sure_from, args.named)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    settings = list(RULES)
    pd.set_option("display.width", 250)
    print(f"\nmean over {len(args.checkpoints)} checkpoint(s); accuracy in %")
    print(table.groupby(settings, sort=False).mean(numeric_only=True).round(3).to_string())
    if len(args.checkpoints) > 1:
        print("\nper checkpoint")
        print(table.set_index([*settings, "checkpoint"]).round(3).to_string())
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        table.to_csv(tmp, index=False)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
