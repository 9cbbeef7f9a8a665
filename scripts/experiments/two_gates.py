"""Two gates: stop where the predictor is surer than C_START at the start view, or than C_AFTER after
a look (profile.stop_when_sure is one C for both). Evaluation only.

    python scripts/experiments/two_gates.py CHECKPOINT [CHECKPOINT ...] [--validation] [--episodes 2000]
                                            [--start C ...] [--after C ...] [--replot] [--figure PNG]
                                            [--unsure C]

Each checkpoint plays the first EPISODES episodes of L2, L3 and L4 (--validation: L2-validation ..
L4-validation) once without a gate, as evaluate.py plays them, keeping the predictor's answer logits at
every step. A gate only ever turns a move into a stop, and the greedy move policy's action depends on
the views so far alone, so a gated episode is the ungated one cut at its first step where the gate fires: every
(C_START, C_AFTER) is read off that one play. The pair (C, C) is the single gate C, so the ungated
play reproduces eval.json's figures at the checkpoint's own gate (printed as a check). Printed: the
mean over the checkpoints of each pair, the pair with the fewest L2 moves at L3 >= 95% and the one
that beats the single gates most, then each checkpoint's pairs; each checkpoint's plays are kept in
outputs/two_gates/ for another look (--replot: another grid, other checkpoints together); --figure draws the mean
(docs/two_gates.png; BENCHMARKS.md, session 36); --unsure C counts where the single gate C's wrong
answers lie: at start views it is sure of, or unsure ones where the policy stopped anyway or looked
(session 38); --named N ... adds profile.stop_when_named's gate: stop once the memory's count of other
objects named exceeds N and the predictor answers no (detect_tally; session 39); --fires N says where such a gate on any answer fires, and
its wrong answers there.
"""
from __future__ import annotations

import argparse
import hashlib
import itertools
import json
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from roep.checkpoint import load_agent
from roep.choices import NEVER_NAMED, NEVER_SURE
from roep.env import ROEPEnv, camera_settings
from roep.env.roep_env import STOP
from roep.env.workers import make_renderer
from roep.evaluation import Player, SharedViews, best_first_moves, eval_path, query_and_scene, run_together
from roep.io import atomic_path
from roep.modules.agent import NO
from roep.modules.policies import SEEN
from roep.scenes.testsets import TEST_SETS, VALIDATION_SETS, seed_of_test_set

OUT = Path("outputs/two_gates")


def play_ungated(checkpoints: list[str], name: str, episodes: int) -> list[dict]:
    """Each checkpoint's ungated play of test set `name` (as evaluate.py plays it), reduced (reduce_play)."""
    loaded = [load_agent(c, stop_when_sure=NEVER_SURE, stop_when_named=NEVER_NAMED) for c in checkpoints]
    profile = loaded[0][1]["config"]["profile"]
    camera = camera_settings(profile)
    if any(camera_settings(s["config"]["profile"]) != camera for _, s in loaded):
        raise SystemExit("error: the checkpoints see different frames; play them apart")
    level, pairs = TEST_SETS[name]
    shared = SharedViews(make_renderer(**camera))
    players = [Player(agent, agent.policy(), ROEPEnv(level, batch_size=50, seed=seed_of_test_set(name), pairs=pairs or "train",
                                                   renderer=shared, query_pixels=True, **camera))
               for agent, _ in loaded]
    together = run_together(players, episodes, f"{name} ({len(players)} models, no gate)",
                            keep=("answer_logits", "memory"), shared=shared, seed=seed_of_test_set(name))
    seen = SEEN.at(profile["resolution"])
    return [reduce_play(played, seen) for played, _ in together]


def reduce_play(played, seen) -> dict:
    """Episodes played with keep=("answer_logits", "memory"), as a gate reads them: per step the
    predictor's confidence and answer, the policy's move and the memory's last entry (detect_tally: the
    highest count so far of other objects named); per episode its end, the truth and the table's
    verdict (whether the start view needs a look, and the best first moves)."""
    # best_first_moves is None exactly where table_says_move is False: one oracle target per episode
    sides = [best_first_moves(*query_and_scene(played, i), seen) for i in range(len(played))]
    needed = [found is not None for found in sides]
    best = [sorted(found or ()) for found in sides]
    probs = played["steps", "answer_logits"].softmax(-1)
    return {"sure": probs.amax(-1), "answer": probs.argmax(-1), "move": played["steps", "move"],
            "mask": played["steps", "mask"], "moves": played["moves"], "final_answer": played["answer"],
            "label": played["label"].long(), "needed": torch.tensor(needed), "best": best,
            "count": played["steps", "memory"][..., -1] if "memory" in played["steps"].keys() else None}


def cut_by_gate(play: dict, start: float, after: float, named: float = NEVER_NAMED) -> tuple:
    """Where the gate (start, after), and the count gate `named` (profile.stop_when_named; NEVER_NAMED:
    none), fires per episode (a bool per step), the episode's moves once cut there, and its answer."""
    n, steps = play["sure"].shape
    bar = torch.full((steps,), after)
    bar[0] = start
    fires = play["sure"] > bar
    if named < NEVER_NAMED:
        if play.get("count") is None:
            raise SystemExit("error: a count gate needs the memory's count: a detect_tally model's play, kept by this "
                             "script since session 39 (run without --replot)")
        fires |= (play["count"] > named) & (play["answer"] == NO)
    fires &= play["mask"]
    # the first step where the gate fires, else where the episode itself ended
    cut = torch.where(fires.any(1), fires.float().argmax(1), play["moves"])
    answer = torch.where(fires.any(1), play["answer"][torch.arange(n), cut], play["final_answer"])
    return fires, cut, answer


def gated(play: dict, start: float, after: float, named: float = NEVER_NAMED) -> dict:
    """Accuracy, moves and the reasoning metrics of the play cut by the gates (start, after, named)."""
    n = len(play["label"])
    fires, cut, answer = cut_by_gate(play, start, after, named)
    first = torch.where(fires[:, 0], torch.full((n,), STOP), play["move"][:, 0])
    needed = play["needed"]
    moved = first != STOP
    aiming = [i for i in range(n) if moved[i] and play["best"][i]]
    return {"accuracy": 100 * (answer == play["label"]).double().mean().item(), "moves": cut.double().mean().item(),
            "table_agreement": (needed == moved).double().mean().item(),
            "moves_no_move_needed": cut[~needed].double().mean().item(),
            "best_side_share": sum(int(first[i]) in play["best"][i] for i in aiming) / max(len(aiming), 1)}


def unsure_starts(play: dict, gate: float) -> dict:
    """Where the single gate C's wrong answers lie: episodes the gate stops at the start view (sure
    there), and those unsure there, split by the policy's own first action (it stopped anyway, or
    looked); with the looked ones' moves, as the gate cuts them."""
    fires, cut, answer = cut_by_gate(play, gate, gate)
    wrong = answer != play["label"]
    sure = fires[:, 0]
    stopped = ~sure & (play["move"][:, 0] == STOP)
    looked = ~sure & ~stopped
    return {"sure": int(sure.sum()), "sure wrong": int((wrong & sure).sum()),
            "unsure, stopped": int(stopped.sum()), "unsure, stopped, wrong": int((wrong & stopped).sum()),
            "unsure, looked": int(looked.sum()), "unsure, looked, wrong": int((wrong & looked).sum()),
            "moves per look": cut[looked].double().mean().item() if looked.any() else 0.0}


def count_fires(play: dict, named: float) -> dict:
    """Where a count gate on any answer would first fire (the count above `named`): how often, with the
    query there, and its wrong answers there, by the answer given and whether the ungated play ended
    right; the gate on the answer no alone keeps the episodes answered yes (session 39)."""
    fires = (play["count"] > named) & play["mask"]
    n = len(play["label"])
    at = fires.float().argmax(1)
    fired = fires.any(1)
    answer = play["answer"][torch.arange(n), at]
    wrong = fired & (answer != play["label"])
    return {"fires": int(fired.sum()), "query there": int((fired & (play["label"] == 1)).sum()),
            "wrong": int(wrong.sum()), "wrong, answered no": int((wrong & (answer == NO)).sum()),
            "wrong, answered yes": int((wrong & (answer != NO)).sum()),
            "wrong, ungated right": int((wrong & (play["final_answer"] == play["label"])).sum())}


def kept_play(checkpoint: str, name: str, episodes: int) -> Path:
    """Where a checkpoint's ungated play of a set is kept, so that --replot can join any checkpoints."""
    return OUT / f"{name}-e{episodes}" / f"{hashlib.sha256(str(Path(checkpoint).resolve()).encode()).hexdigest()[:12]}.pt"


def single_gate_margin(mean: pd.DataFrame, sets: list[str], floor: float = 95.0) -> list[str]:
    """Two lines: the pair with the fewest L2 moves at L3 accuracy >= floor, and the pair that makes the
    most fewer L2 moves than the single gates (C, C), C < 1, interpolated at its L3 accuracy (pairs
    outside those gates' accuracies are left out)."""
    l2, l3 = f"{sets[0]} moves", f"{sets[1]} accuracy"
    lines = []
    above = mean[mean[l3] >= floor]
    if len(above):
        pair = above[l2].idxmin()
        lines.append(f"fewest {l2} at {l3} >= {floor}: ({pair[0]}, {pair[1]}), {above.loc[pair, l2]:.3f} moves "
                     f"at {above.loc[pair, l3]:.2f}")
    single = mean[[a == b < 1.0 for a, b in mean.index]].sort_values(l3)
    if len(single) > 1:
        inside = mean[(mean[l3] >= single[l3].min()) & (mean[l3] <= single[l3].max())]
        saved = np.interp(inside[l3], single[l3], single[l2]) - inside[l2]
        pair = saved.idxmax()
        lines.append(f"most {l2} saved against the single gates at equal {l3}: ({pair[0]}, {pair[1]}), {saved[pair]:.3f}")
    return lines


def check_against_eval(checkpoint: str, name: str, play: dict) -> str:
    """The pair (C, C) at the checkpoint's own C against its eval.json, or '' where that has no such set."""
    path = eval_path(checkpoint, None, validation=name in VALIDATION_SETS)
    if not path.is_file():
        return ""
    report = json.loads(path.read_text())
    if name not in report["test_sets"] or report["test_episodes"] != len(play["label"]):
        return ""
    c, named = report["stop_when_sure"], report.get("stop_when_named", NEVER_NAMED)
    if report.get("stop_when_sure_from", 0) > 1 or (named < NEVER_NAMED and play.get("count") is None):
        return ""
    start = NEVER_SURE if report.get("stop_when_sure_from", 0) else c
    mine, theirs = gated(play, start, c, named), report["test_sets"][name]
    same = all(abs(mine[key] / (100 if key == "accuracy" else 1) - theirs[key]) < 1e-6  # eval.json's are float32 means
               for key in ("accuracy", "moves", "table_agreement", "moves_no_move_needed", "best_side_share"))
    return (f"{checkpoint} {name} at its own gates ({start}, {c}, named {named:g}): {'same as' if same else 'DIFFERS FROM'} "
            "eval.json")


def draw(mean: pd.DataFrame, sets: list[str], path: Path) -> None:
    """L3 accuracy and L4 table agreement against L2 moves, one line per C_START along C_AFTER, the
    single gates (C, C) marked, and issue 14's targets dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    l2, l3, l4 = sets
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for start, rows in mean.groupby(level="start", sort=False):
        for ax, key in zip(axes, (f"{l3} accuracy", f"{l4} table_agreement")):
            ax.plot(rows[f"{l2} moves"], rows[key], marker="o", ms=3, label=f"C_start {start}")
    single = mean[[a == b for a, b in mean.index]]
    for ax, key, target, name in zip(axes, (f"{l3} accuracy", f"{l4} table_agreement"), (95.0, 0.90),
                                     (f"{l3} accuracy %", f"{l4} table_agreement")):
        ax.plot(single[f"{l2} moves"], single[key], "kx", ms=8, label="one gate (C, C)")
        ax.axhline(target, color="grey", ls="--", lw=1)
        ax.axvline(0.2, color="grey", ls="--", lw=1)
        ax.set_xlabel(f"{l2} moves per episode (issue 14: <= 0.2)")
        ax.set_ylabel(f"{name} (issue 14: >= {target})")
    axes[0].set_title("along each line C_after falls to the left")
    axes[1].set_title("the first action depends on C_start alone")
    axes[1].legend(fontsize=7, loc="lower right")
    fig.suptitle(f"two gates, mean of {mean.attrs['checkpoints']} models on {', '.join(sets)}")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    print(f"wrote {path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+")
    parser.add_argument("--validation", action="store_true")
    parser.add_argument("--episodes", type=int, default=2000)
    parser.add_argument("--start", type=float, nargs="+", default=[1.0, 0.999, 0.995, 0.99, 0.98, 0.97, 0.95])
    parser.add_argument("--after", type=float, nargs="+", default=[1.0, 0.99, 0.98, 0.97, 0.95, 0.9, 0.8])
    parser.add_argument("--replot", action="store_true", help="read the kept plays instead of playing")
    parser.add_argument("--figure", type=Path, help="also draw the pairs' mean (e.g. docs/two_gates.png)")
    parser.add_argument("--named", type=float, nargs="*", default=[], metavar="N",
                        help="also each count gate N: stop once the memory's count of other objects named exceeds N")
    parser.add_argument("--fires", type=float, metavar="N",
                        help="also say where a count gate N on any answer would fire, and its wrong answers there")
    parser.add_argument("--unsure", type=float, metavar="C",
                        help="also say where the single gate C's wrong answers lie (unsure_starts)")
    args = parser.parse_args()
    for c in args.checkpoints:
        if not Path(c).is_file():
            parser.error(f"no checkpoint {c}")
    for c in [*args.start, *args.after, *([] if args.unsure is None else [args.unsure])]:
        if not 0.5 <= c <= 1.0:
            parser.error(f"gate {c} is not valid; it must be in [0.5, 1.0] (1.0: never)")
    sets = [f"{level}{'-validation' if args.validation else ''}" for level in ("L2", "L3", "L4")]
    plays = {}
    for name in sets:
        kept = [kept_play(c, name, args.episodes) for c in args.checkpoints]
        if args.replot:
            missing = [str(k) for k in kept if not k.is_file()]
            if missing:
                raise SystemExit(f"error: no kept play {missing[0]}; run without --replot first")
            plays[name] = [torch.load(k, weights_only=False) for k in kept]
        else:
            plays[name] = play_ungated(args.checkpoints, name, args.episodes)
            for k, play in zip(kept, plays[name]):
                with atomic_path(k) as tmp:
                    torch.save(play, tmp)
        for checkpoint, play in zip(args.checkpoints, plays[name]):
            line = check_against_eval(checkpoint, name, play)
            if line:
                print(line, flush=True)
    rows = []
    for named, start, after in itertools.product([NEVER_NAMED, *args.named], sorted(set(args.start), reverse=True),
                                                 sorted(set(args.after), reverse=True)):
        for k, checkpoint in enumerate(args.checkpoints):
            row = {"named": named, "start": start, "after": after, "checkpoint": checkpoint}
            for name in sets:
                for key, value in gated(plays[name][k], start, after, named).items():
                    row[f"{name} {key}"] = value
            rows.append(row)
    every = pd.DataFrame(rows)
    frame = every[every["named"] == NEVER_NAMED].drop(columns="named")
    keys = [f"{s} {k}" for s in sets for k in ("accuracy", "moves")]
    keys += [f"{sets[0]} moves_no_move_needed", f"{sets[2]} table_agreement", f"{sets[2]} best_side_share"]
    pd.set_option("display.width", 250)
    mean = frame.groupby(["start", "after"], sort=False)[keys].mean()
    mean.attrs["checkpoints"] = len(args.checkpoints)
    print("\nmean over the checkpoints")
    print(mean.round(3).to_string())
    print("\n".join(single_gate_margin(mean, sets)))
    print("\nper checkpoint")
    print(frame.set_index(["start", "after", "checkpoint"])[keys].round(3).to_string())
    for named in args.named:
        print(f"\nwith the count gate {named} (stop once more than {named} other objects are named and the answer is no), "
              "mean over the checkpoints")
        rows = every[every["named"] == named]
        print(rows.groupby(["start", "after"], sort=False)[keys].mean().round(3).to_string())
        print("per checkpoint")
        print(rows.set_index(["start", "after", "checkpoint"])[keys].round(3).to_string())
    if args.figure:
        draw(mean, sets, args.figure)
    if args.fires is not None:
        fired = pd.DataFrame([{"set": name, "checkpoint": c, **count_fires(play, args.fires)}
                              for name in sets for c, play in zip(args.checkpoints, plays[name])])
        print(f"\nwhere a count gate {args.fires} on any answer fires first, per checkpoint")
        print(fired.set_index(["set", "checkpoint"]).to_string())
    if args.unsure is not None:
        where = pd.DataFrame([{"set": name, "checkpoint": c, **unsure_starts(play, args.unsure)}
                              for name in sets for c, play in zip(args.checkpoints, plays[name])])
        print(f"\nwhere the gate {args.unsure}'s wrong answers lie, mean over the checkpoints")
        print(where.groupby("set", sort=False).mean(numeric_only=True).round(2).to_string())
        print("\nper checkpoint")
        print(where.set_index(["set", "checkpoint"]).round(2).to_string())


if __name__ == "__main__":
    main()
