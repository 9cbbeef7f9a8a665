"""Greedy evaluation on fixed test sets: accuracy (with a 95% interval), moves, return, and how the
moves compare with the reasoning table (REFERENCE.md section 5).

The test sets themselves (fixed seeds, the same episodes for every model) are defined with the
scenes, in roep.scenes.testsets.

    python evaluate.py checkpoint=outputs/quick/learned-holdout_none-seed0      (evaluate.py, Hydra)
    python -m roep.evaluation CHECKPOINT --level L4 --episodes 500               (one level, quick look)
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import torch
from tensordict import TensorDict
from tensordict.nn import InteractionType, set_interaction_type
from tqdm import tqdm

from roep.checkpoint import load_agent, resolve_checkpoint
from roep.choices import ACTING_DEFAULTS
from roep.env import ROEPEnv, camera_settings
from roep.io import atomic_write_text
from roep.modules.perception import FeatureMemo
from roep.metrics import SEEN_PIXELS, episode_metrics, summarize
from roep.modules.policies import SEEN, Seen
from roep.rollout import collect_episodes
from roep.errors import UsageError
from roep.scenes import LEVELS, check_level
from roep.scenes.testsets import (TEST_SETS, appearance_of_test_set, check_test_sets, default_test_sets, holdout_pairs,
                                  seed_of_test_set, split_validation)

class SharedViews:
    """The renderer of models evaluated together on one test set: within a batch of episodes each
    (scene, view) is rendered once, and each frame goes once through each distinct backbone."""

    def __init__(self, renderer):
        self.renderer, self.resolution, self.framing = renderer, renderer.resolution, renderer.framing
        self.frames: dict[tuple, tuple] = {}
        self.memo = FeatureMemo()

    def render(self, scene, view: int, visible: bool = True):
        return self.render_many([(scene, view)], visible)[0]

    def render_many(self, jobs, visible: bool = True) -> list:
        keys = [(scene, view, visible) for scene, view in jobs]
        missing = list(dict.fromkeys(key for key in keys if key not in self.frames))
        for key, frame in zip(missing, self.renderer.render_many([k[:2] for k in missing], visible)):
            self.frames[key] = frame
        return [self.frames[key] for key in keys]

    def clear(self) -> None:
        self.frames.clear()
        self.memo.clear()


@dataclass
class Player:
    """One model on a test set: its agent, its acting policy and its own env."""

    agent: object
    policy: object
    env: ROEPEnv


def run_together(players: list[Player], episodes: int, desc: str | None = None, keep=(),
                 shared: SharedViews | None = None, seed: int = 0) -> list[tuple[TensorDict, float]]:
    """`episodes` greedy episodes (argmax moves and answers) for each player, agents in eval mode.

    The players' envs draw the same scenes (same level and seed); they play batch by batch, so that
    with `shared` as their renderer they share the batch's frames and backbone features. Each player
    draws random numbers (the random mover's) from its own stream started at `seed`, so its episodes
    do not depend on who plays beside it. Returns each player's episodes and the seconds they took.
    """
    b = players[0].env.batch_size[0]
    modes = [p.agent.training for p in players]
    batches, seconds = [[] for _ in players], [0.0] * len(players)
    for p in players:
        p.agent.eval()
        if shared is not None:
            shared.memo.attach(p.agent.backbone.module)
    try:
        with set_interaction_type(InteractionType.DETERMINISTIC), torch.inference_mode(), \
                torch.random.fork_rng(devices=[]), \
                tqdm(total=episodes * len(players), desc=desc, unit="ep", disable=desc is None, dynamic_ncols=True,
                     leave=False) as bar:
            torch.manual_seed(seed)
            streams = [torch.get_rng_state() for _ in players]
            for _ in range(math.ceil(episodes / b)):
                for k, p in enumerate(players):
                    start = time.perf_counter()
                    torch.set_rng_state(streams[k])
                    batch = collect_episodes(p.env, p.policy, p.agent.initial_memory(b), keep)
                    streams[k] = torch.get_rng_state()
                    seconds[k] += time.perf_counter() - start
                    batches[k].append(batch.exclude(("steps", "features")).cpu())  # the metrics count on the CPU
                    bar.update(len(batch))
                if shared is not None:
                    shared.clear()  # the next batch has other scenes: memory stays bounded
    finally:
        for p, mode in zip(players, modes):
            p.agent.train(mode)
            p.agent.backbone.module.memo = None
    return [(torch.cat(found)[:episodes], s) for found, s in zip(batches, seconds)]


def run_episodes(agent, policy, env: ROEPEnv, episodes: int, desc: str | None = None, keep=()) -> TensorDict:
    """`episodes` greedy episodes (argmax moves and answers) with the agent in eval mode."""
    return run_together([Player(agent, policy, env)], episodes, desc, keep)[0][0]


def evaluate_policy(agent, policy, env: ROEPEnv, episodes: int) -> dict[str, float]:
    return episode_metrics(run_episodes(agent, policy, env, episodes))


def eval_path(checkpoint: str | Path, policy: str | None, trained_policy: str | None = None,
              validation: bool = False, tag: str | None = None) -> Path:
    """eval.json beside the checkpoint for its own policy (None: the one it was trained with),
    eval_<policy>.json for another move rule; eval_validation.json (eval_<policy>_validation.json)
    for the validation sets, so that choosing a setting on them never replaces the test figures.
    A `tag` names the file instead (eval_<tag>.json): an evaluation that acts otherwise than the
    profile, such as the ablation's rows, beside the model's own figures."""
    own = policy is None or policy == trained_policy
    name = f"eval_{tag}" if tag else "eval" if own else f"eval_{policy}"
    return Path(checkpoint).parent / f"{name}{'_validation' if validation else ''}.json"


def is_fresh(evaluation: Path, checkpoint: str | Path, acting: dict | None = None) -> bool:
    """An evaluation file written after its checkpoint (an older one belongs to an earlier model) and,
    where `acting` is given (roep.choices.ACTING_DEFAULTS' keys: greedy_moves, stop_when_sure, ...), acting so
    (a setting the file predates as that setting's default)."""
    checkpoint = Path(checkpoint)
    if not (evaluation.is_file() and checkpoint.is_file() and evaluation.stat().st_mtime >= checkpoint.stat().st_mtime):
        return False
    found = json.loads(evaluation.read_text()) if acting else {}
    return all(found.get(key, ACTING_DEFAULTS[key]) == value for key, value in (acting or {}).items())


def partial_path(evaluation: Path) -> Path:
    """Where an evaluation not yet finished keeps the test sets it has played (eval.json ->
    eval.partial.json), so that an interrupted one goes on from the next test set."""
    return evaluation.with_name(f"{evaluation.stem}.partial.json")


def _same_evaluation(p: dict) -> dict:
    """What a kept test set must share with this evaluation to count as part of it."""
    return {"checkpoint": str(p["checkpoint"]), "policy": p["policy"], "test_episodes": p["episodes"],
            "seen": [p["seen"].share, p["seen"].pixels, p["seen"].of_largest], "device": p["device"],
            "autocast": p["agent"].backbone.module.autocast, **acting(p["agent"])}


def acting(agent) -> dict:
    """How `agent` acts greedily (ACTING_DEFAULTS' keys), as eval.json records it."""
    return {key: getattr(agent, key) for key in ACTING_DEFAULTS}


def _kept_test_sets(p: dict) -> dict:
    """{test set: (its results, its seconds)} of an interrupted evaluation of the same checkpoint with
    the same settings (written after the checkpoint); empty where there is none."""
    partial = partial_path(p["out"])
    if not is_fresh(partial, p["checkpoint"]):
        return {}
    kept = json.loads(partial.read_text())
    if kept.get("evaluation") != _same_evaluation(p):
        return {}
    return {name: (r, kept["seconds"][name]) for name, r in kept["test_sets"].items() if name in p["names"]}


@dataclass
class EvalJob:
    """One evaluation: a checkpoint, its test sets (None: all that apply), a move rule (None: its own),
    how a learned move policy acts (ACTING_DEFAULTS' keys; None: as evaluate_checkpoints is told) and
    a tag that names its file (eval_path)."""

    checkpoint: str | Path
    test_sets: list[str] | None = None
    policy: str | None = None
    acting: dict | None = None
    tag: str | None = None

    @property
    def out(self) -> Path:
        return eval_path(self.checkpoint, self.policy, tag=self.tag)

    def acts_by(self, default: dict | None) -> dict | None:
        """How it acts: its own acting, or `default` where it has none."""
        return default if self.acting is None else self.acting


def evaluate_checkpoint(checkpoint: str | Path, test_sets=None, episodes: int | None = None,
                        policy: str | None = None, batch: int = 50, progress: bool = True,
                        seen: Seen = SEEN, tag: str | None = None, **where) -> tuple[dict, Path]:
    """Evaluate a checkpoint on its test sets; writes and returns eval.json (eval_<tag>.json,
    atomically). `where`: evaluate_checkpoints' device, workers, autocast and acting settings."""
    return evaluate_checkpoints([EvalJob(checkpoint, test_sets, policy, tag=tag)], episodes, batch, progress, seen,
                                **where)[0]


def evaluate_checkpoints(jobs: list[EvalJob], episodes: int | None = None, batch: int = 50,
                         progress: bool = True, seen: Seen = SEEN, device="auto", workers=1,
                         autocast: bool | None = None, **acting) -> list[tuple[dict, Path]]:
    """Evaluate several checkpoints, each as evaluate_checkpoint would; those that meet the same test
    set play it together and share its frames and features (the numbers are those of separate runs,
    the time is not). Each eval.json records the seconds its own episodes took. `seen` (its share and
    pixel floor; the pixels are counted at each checkpoint's own resolution) is what counts as seen,
    for the oracle and the reasoning metrics alike; eval.json records it. The models run on
    `device` (roep.devices), `workers` processes render (roep.env.workers), and autocast (None: as
    each checkpoint was trained) sets the backbone's precision; eval.json records all three, and
    `acting` (ACTING_DEFAULTS' keys: greedy_moves, stop_when_sure, ...; None or left out: each
    checkpoint's profile's), how a learned move policy acts, unless a job says otherwise. Each
    finished test set is kept in eval.partial.json until eval.json is written, so an interrupted
    evaluation plays only the test sets it had not finished (the same numbers: each model's episodes
    do not depend on who plays beside it)."""
    from roep.devices import resolve_device, resolve_workers, where_it_runs
    from roep.env.workers import make_renderer
    from roep.modules import mover

    device, workers = resolve_device(device), resolve_workers(workers)
    where = where_it_runs(device, workers)

    prepared = []
    for job in jobs:  # every check before the first frame
        checkpoint = resolve_checkpoint(job.checkpoint)
        agent, state = load_agent(checkpoint, device, autocast, **job.acts_by(acting))
        state = {key: state[key] for key in ("config", "meta", "episodes")}  # not an old file's replay
        cfg = state["config"]
        trained = cfg["policy"]["name"]
        policy = job.policy or trained
        names = check_test_sets(job.test_sets or default_test_sets(cfg["holdout"], state["meta"].get("stage")),
                                cfg["holdout"])
        validation = split_validation(names)
        seen_here = seen.at(cfg["profile"]["resolution"])
        prepared.append(dict(checkpoint=checkpoint, agent=agent, state=state, cfg=cfg, trained=trained, policy=policy,
                             names=names, episodes=episodes or cfg["profile"]["test_episodes"],
                             held=holdout_pairs(cfg["holdout"], cfg["seed"]),
                             camera=tuple(camera_settings(cfg["profile"]).items()), seen=seen_here,
                             acting=agent.policy(mover(policy, agent, seen_here)), device=str(device),
                             out=eval_path(checkpoint, policy, trained, validation, job.tag)))
    groups: dict[tuple, list[int]] = {}  # one test set's very episodes -> the jobs that play them
    for j, p in enumerate(prepared):
        for name in p["names"]:
            held = frozenset(p["held"]) if TEST_SETS[name][1] else frozenset()
            groups.setdefault((name, p["camera"], p["episodes"], held), []).append(j)
    renderers = {c: make_renderer(workers=workers, **dict(c)) for c in sorted({p["camera"] for p in prepared})}
    kept = [_kept_test_sets(p) for p in prepared]
    results = [{name: r for name, (r, _) in k.items()} for k in kept]
    seconds = [{name: spent for name, (_, spent) in k.items()} for k in kept]
    written: list[tuple[dict, Path] | None] = [None] * len(prepared)
    for (name, camera, n, held), members in groups.items():
        level, pairs = TEST_SETS[name]
        done = [j for j in members if name in results[j]]
        if done and progress:
            print(f"{name}: kept from an interrupted evaluation for {len(done)} of {len(members)} models")
        members = [j for j in members if name not in results[j]]
        if not members:
            continue
        shared = SharedViews(renderers[camera]) if len(members) > 1 else None
        players = [Player(prepared[j]["agent"], prepared[j]["acting"],
                          ROEPEnv(level, batch_size=min(batch, n), seed=seed_of_test_set(name), holdout_pairs=held,
                                  pairs=pairs or "train", renderer=shared or renderers[camera], query_pixels=True,
                                  appearance=appearance_of_test_set(name), **dict(camera))) for j in members]
        desc = (name if len(members) == 1 else f"{name} ({len(members)} models)") if progress else None
        together = run_together(players, n, desc, keep=(SEEN_PIXELS[1:],), shared=shared, seed=seed_of_test_set(name))
        for j, (played, spent) in zip(members, together):
            results[j][name] = {"level": level, "pairs": pairs or "all", "seed": seed_of_test_set(name),
                                **summarize(played, prepared[j]["seen"])}
            seconds[j][name] = spent
            if len(results[j]) == len(prepared[j]["names"]):  # written as soon as it is complete
                written[j] = write_eval(prepared[j], results[j], sum(seconds[j].values()), where)
            else:
                atomic_write_text(partial_path(prepared[j]["out"]), json.dumps(
                    {"evaluation": _same_evaluation(prepared[j]), "test_sets": results[j], "seconds": seconds[j]}) + "\n")
    # those whose test sets were all kept from an interrupted evaluation
    return [found or write_eval(p, results[j], sum(seconds[j].values()), where)
            for j, (p, found) in enumerate(zip(prepared, written))]


def write_eval(p: dict, results: dict, seconds: float, where: dict) -> tuple[dict, Path]:
    state, cfg = p["state"], p["cfg"]
    report = {"checkpoint": str(p["checkpoint"]), "policy": p["policy"], "trained_policy": p["trained"],
              "stage": state["meta"]["stage"], "holdout": str(cfg["holdout"]), "seed": int(cfg["seed"]),
              "profile": cfg["profile"]["name"], "backbone_weights": state["meta"]["backbone_weights"],
              "stage_episodes": int(state["episodes"]), "test_episodes": p["episodes"],
              "seen_share": p["seen"].share, "seen_pixels": p["seen"].pixels,
              "seen_of_largest": p["seen"].of_largest,
              **where, "autocast": p["agent"].backbone.module.autocast, **acting(p["agent"]),
              "seconds": round(seconds, 1),
              "test_sets": {name: results[name] for name in p["names"]}}
    out = p["out"]
    atomic_write_text(out, json.dumps(report, indent=2) + "\n")
    partial_path(out).unlink(missing_ok=True)  # its test sets are in eval.json now
    return report, out


def main(argv=None) -> int:
    """Greedy evaluation of a checkpoint on fresh episodes of one level (evaluate.py does the test sets)."""
    parser = argparse.ArgumentParser(description="python -m roep.evaluation CHECKPOINT --level L1 --episodes 500")
    parser.add_argument("checkpoint")
    parser.add_argument("--level", default="L4", help=f"one of {', '.join(LEVELS)}")
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--seed", type=int, default=987_654, help="scene seed, far from the training seeds")
    parser.add_argument("--batch", type=int, default=50)
    args = parser.parse_args(argv)
    try:
        check_level(args.level)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if not Path(args.checkpoint).is_file():
        print(f"error: checkpoint {args.checkpoint!r} does not exist", file=sys.stderr)
        return 2
    if args.episodes < 1 or args.batch < 1:
        print(f"error: --episodes and --batch must be >= 1, got {args.episodes} and {args.batch}", file=sys.stderr)
        return 2
    try:
        agent, state = load_agent(args.checkpoint)
    except UsageError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    env = ROEPEnv(args.level, batch_size=args.batch, seed=args.seed, **camera_settings(state["config"]["profile"]))
    metrics = evaluate_policy(agent, agent.policy(), env, args.episodes)
    print(json.dumps({"checkpoint": args.checkpoint, "level": args.level, "seed": args.seed,
                      "backbone_weights": state["meta"]["backbone_weights"], **metrics}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
