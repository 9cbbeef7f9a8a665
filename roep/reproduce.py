"""Rebuild the paper's tables and figures for one profile: train what is missing, evaluate, report.

    python -m roep.reproduce --profile quick          (what ./reproduce.sh runs after its set-up)

The training steps are the documented train.py commands, one subprocess per run, with resume=true
and evaluate=false, so an interrupted reproduction continues where it stopped and a finished run is
skipped. With --jobs N, N runs train at once, each with its share of the cores' torch threads (a
run's tensors do not depend on the run beside it, but do on its thread count, so a rerun repeats
it with the same --jobs and --curriculum-jobs: tests/test_reproduce.py); a run that
starts from another's L1 model waits for it. With --curriculum-jobs K, our curriculum's runs train
first, on their own, K at a time: each as fast as it trains without another beside it. The last
step evaluates every model here, as the evaluate.py commands it prints would, but together: models
that meet the same test set share its frames and backbone features (same numbers, less time). An
eval.json newer than its checkpoint is kept. Results land in results/<profile>/.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from roep import ablation, harder
from roep.jobs import Run, WallClock, hms, train
from roep.layout import BASELINES, HOLDOUTS, SEEDS, STAGE_ROWS, Layout
from roep.report import GENERALIZATION_SETS, STAGE_SETS, episode_gif, episode_strips, pick_episodes, training_curves
from roep.summary import report

ROOT = Path(__file__).resolve().parents[1]
PROFILES = ("smoke", "quick", "paper")


@dataclass
class Step:
    title: str
    done: list[Path]  # the files that prove it finished
    runs: list[Run] = field(default_factory=list)  # a training step's runs, in the order they start
    evaluations: list = field(default_factory=list)  # roep.evaluation.EvalJob, one per done file
    acting: dict | None = None  # how the profile's learned policies act greedily, as the evaluations do
    alone: bool = False  # with --curriculum-jobs: its runs train first, on their own (our curriculum)

    def finished(self) -> bool:
        if self.evaluations:  # an evaluation older than its model, or that acted otherwise, is redone
            from roep.evaluation import is_fresh

            return all(is_fresh(out, job.checkpoint, job.acts_by(self.acting))
                       for job, out in zip(self.evaluations, self.done))
        return all(path.is_file() for path in self.done)


def plan(layout: Layout, with_ablation: bool = False, with_harder: bool = False) -> list[Step]:
    """The reproduction's steps; `with_ablation`: Table V's curricula and evaluations too (roep.ablation);
    `with_harder`: Table VI's (roep.harder)."""
    from roep.evaluation import EvalJob  # torch and the renderer: not before arguments are checked

    mains = [layout.run_dir(seed=s) for s in SEEDS]
    main = mains[0]  # seed 0: the baselines start from its Model_L1; the oracle, figures and GIF are its
    # prune_checkpoints: a finished stage's checkpoints (0.5 GB each in quick) are never needed again here
    common = [f"profile={layout.profile}", f"outputs={layout.outputs}", "resume=true", "prune_checkpoints=true",
              "evaluate=false", f"device={layout.device}", f"env.workers={layout.workers}"]
    baselines = [layout.run_dir(b) for b in BASELINES]
    holdouts = [layout.run_dir("learned", h, s) for h in HOLDOUTS for s in SEEDS]
    evaluations = [EvalJob(run / stage / "final.pt", list(STAGE_SETS)) for run in mains for stage in STAGE_ROWS.values()]
    evaluations.append(EvalJob(main / "L4" / "final.pt", list(STAGE_SETS), "oracle"))
    evaluations += [EvalJob(run / "L4" / "final.pt", list(STAGE_SETS)) for run in baselines]
    evaluations += [EvalJob(run / "L4" / "final.pt", list(GENERALIZATION_SETS)) for run in holdouts]
    if with_ablation:
        evaluations += ablation.evaluations(layout, SEEDS, STAGE_SETS)
    if with_harder:
        evaluations += harder.evaluations(layout)

    def run(directory: Path, *overrides: str, from_l1_of: int | None = None) -> Run:
        """`from_l1_of`: the seed whose main curriculum's L1 this run starts from (its results.json is
        written last, once L1 has finished)."""
        after = None
        if from_l1_of is not None:
            source = layout.run_dir(seed=from_l1_of)
            after = (source.name, source / "L1" / "results.json")
        return Run(directory.name, ["train.py", *common, *overrides], directory / "L4" / "results.json", after)

    def step(title: str, runs: list[Run], alone: bool = False) -> Step:
        return Step(title, [r.done for r in runs], runs, alone=alone)

    steps = [
        step(f"curriculum L1 -> L4 (ours), seed={','.join(map(str, SEEDS))}",
             [run(d, f"seed={s}") for d, s in zip(mains, SEEDS)], alone=True),
        step(f"baselines {', '.join(BASELINES)} (the L4 stage from our Model_L1)",
             [run(d, f"policy={b}", "+stage=L4", f"init_from={main / 'L1' / 'final.pt'}", from_l1_of=SEEDS[0])
              for d, b in zip(baselines, BASELINES)]),
        # each holdout run takes over its seed's L1 (holdout_free_from)
        step(f"holdout sweep: holdout={','.join(HOLDOUTS)} x seed={','.join(map(str, SEEDS))}",
             [run(layout.run_dir("learned", h, s), f"holdout={h}", f"seed={s}", from_l1_of=s)
              for h in HOLDOUTS for s in SEEDS]),
    ]
    if with_ablation:
        steps.append(step(f"Table V (the ablation): its rows' own curricula, seed={','.join(map(str, SEEDS))}",
                          [run(d, *overrides) for d, overrides in ablation.trained_runs(layout, SEEDS)]))
    if with_harder:  # each run's stage starts from its own stage before, and waits for it
        runs = [Run(f"{d.name}/{stage}", ["train.py", *common, *overrides], d / stage / "results.json",
                    None if before is None else (f"{d.name}/{before}", d / before / "results.json"))
                for d, stage, overrides, before in harder.trained_runs(layout)]
        steps.append(step(f"Table VI (the harder world): our final models trained on {' then '.join(harder.STAGES)}, "
                          f"and our curriculum in random looks, seed={','.join(map(str, SEEDS))}", runs))
    steps.append(Step("evaluate every model (stage models, oracle, baselines, holdout models"
                      + (", the ablation's rows" if with_ablation else "")
                      + (", the harder world's rows" if with_harder else "") + "), sharing frames",
                      [job.out for job in evaluations], evaluations=evaluations, acting=layout.acting))
    return steps


def command(job, layout: Layout) -> str:
    sets = f" test_sets=[{','.join(job.test_sets)}]" if job.test_sets else ""
    return (f"python evaluate.py checkpoint={job.checkpoint}{sets}" + (f" mover={job.policy}" if job.policy else "")
            + f" device={layout.device} workers={layout.workers}"
            + "".join(f" {key}={value}" for key, value in job.acts_by(layout.acting).items())
            + (f" tag={job.tag}" if job.tag else ""))


def evaluate_together(step: Step, prefix: str, layout: Layout) -> int:
    """The step's evaluations not yet done (their eval file is missing or older than the checkpoint)."""
    from roep.errors import UsageError
    from roep.evaluation import evaluate_checkpoints, is_fresh

    todo = [job for job, out in zip(step.evaluations, step.done)
            if not is_fresh(out, job.checkpoint, job.acts_by(step.acting))]
    for job in todo:
        print(f"{prefix}   = {command(job, layout)}", flush=True)
    try:
        evaluate_checkpoints(todo, device=layout.device, workers=layout.workers, **layout.acting)
    except UsageError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


def execute(steps: list[Step], start: float, layout: Layout, jobs: int = 1, curriculum_jobs: int | None = None) -> list[str]:
    """Run the steps not yet done; returns the titles of those that failed. The training steps' runs
    go through one queue, `jobs` at a time; with `curriculum_jobs`, the runs of a step marked `alone`
    train first, on their own, that many at a time. The evaluation waits for them all."""
    failed, queue = [], []
    for k, step in enumerate(steps, 1):
        prefix = f"[reproduce {k}/{len(steps)} {hms(time.time() - start)}]"
        if step.finished():
            print(f"{prefix} {step.title}: done earlier, kept", flush=True)
            continue
        if step.evaluations:
            failed += train(queue, start, layout, jobs)
            queue = []
            prefix = f"[reproduce {k}/{len(steps)} {hms(time.time() - start)}]"
            print(f"{prefix} {step.title}:", flush=True)
            if evaluate_together(step, prefix, layout) != 0:
                print(f"{prefix} {step.title}: FAILED (its rows stay out of the tables)", flush=True)
                failed.append(step.title)
            continue
        todo = [run for run in step.runs if not run.done.is_file()]
        print(f"{prefix} {step.title}: {len(todo)} run(s) to train", flush=True)
        if step.alone and curriculum_jobs is not None:
            failed += train(queue, start, layout, jobs)
            failed += train([(step.title, run) for run in todo], start, layout, curriculum_jobs)
            queue = []
            continue
        queue += [(step.title, run) for run in todo]
    return failed + train(queue, start, layout, jobs)


def figures(layout: Layout, episodes: int = 48) -> None:
    """training_curves.png, episodes.png and episode.gif from the main curriculum's final model."""
    import torch

    from roep.checkpoint import load_agent
    from roep.env import ROEPEnv, camera_settings
    from roep.evaluation import run_episodes
    from roep.scenes.testsets import TEST_SETS, seed_of_test_set

    main, out = layout.run_dir(), layout.results
    training_curves({f"seed {s}": layout.run_dir(seed=s) for s in SEEDS}, out / "training_curves.png")
    # acting as the evaluation does (the profile's rule as it is now), not as the run was trained to
    agent, state = load_agent(main / "L4" / "final.pt", **layout.acting)
    env = ROEPEnv(TEST_SETS["L4"][0], batch_size=episodes, seed=seed_of_test_set("L4"),
                  **camera_settings(state["config"]["profile"]))
    with torch.inference_mode():
        played = run_episodes(agent, agent.policy(), env, episodes, keep=("pixels",))
    chosen = pick_episodes(played)
    episode_strips(played, chosen, out / "episodes.png")
    episode_gif(played, chosen[0], out / "episode.gif")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="python -m roep.reproduce --profile quick")
    parser.add_argument("--profile", default="quick")
    parser.add_argument("--report-only", action="store_true", help="rebuild tables and figures from finished runs")
    parser.add_argument("--device", default="auto", help="auto | cpu | cuda | cuda:N (roep.devices)")
    parser.add_argument("--workers", default="1", help="renderer processes: N | auto (roep.env.workers)")
    parser.add_argument("--jobs", default="1", help="training runs at once: N | auto (roep.devices.resolve_jobs); "
                        "1: each run with every core, so that a run's time is its own")
    parser.add_argument("--curriculum-jobs", default="auto",
                        help="our curriculum's runs at once, trained first on their own: N | auto (beside the "
                             "other runs, --jobs at a time)")
    parser.add_argument("--ablation", action="store_true",
                        help="Table V too: what each departure from the paper buys (roep.ablation; its own runs)")
    parser.add_argument("--harder", action="store_true",
                        help="Table VI too: three and four objects, randomised looks (roep.harder; its own runs)")
    parser.add_argument("--check", action="store_true", help="only check the arguments (reproduce.sh, first)")
    args = parser.parse_args(argv)
    if args.profile not in PROFILES:
        print(f"error: --profile {args.profile!r} is not valid; valid choices: {', '.join(PROFILES)}", file=sys.stderr)
        return 2
    from roep.devices import check_device, check_workers, resolve_jobs
    from roep.errors import UsageError

    try:
        check_device(args.device)
        check_workers(args.workers, "--workers")
        jobs = resolve_jobs(args.jobs)
        curriculum_jobs = check_workers(args.curriculum_jobs, "--curriculum-jobs")
        curriculum_jobs = None if curriculum_jobs == "auto" else curriculum_jobs  # auto: the one queue
    except UsageError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.check:
        return 0
    start = time.time()
    layout = Layout(args.profile, Path(os.environ.get("ROEP_OUTPUTS", ROOT / "outputs")).resolve(),
                    Path(os.environ.get("ROEP_RESULTS", ROOT / "results")).resolve(), args.device, args.workers)
    steps = plan(layout, args.ablation, args.harder)
    failed = []
    if not args.report_only:
        clock = WallClock(layout.clock, jobs, curriculum_jobs)
        try:
            failed = execute(steps, start, layout, jobs, curriculum_jobs)
        finally:
            clock.stop()
    missing = [s.title for s in steps if not s.finished()]
    out = layout.results
    out.mkdir(parents=True, exist_ok=True)
    print(f"[reproduce {hms(time.time() - start)}] tables -> {out}", flush=True)
    summary = report(layout, start, args.report_only)
    if (layout.run_dir() / "L4" / "final.pt").is_file():  # seed 0's
        figures(layout)
    flagged = {"table_ablation": "ablation", "table_harder": "harder"}  # a table of its own flag, if made
    for name in ("table_stages", "table_baselines", "table_generalization", *flagged):
        if name not in flagged or flagged[name] in summary:
            print((out / f"{name}.md").read_text())
    if missing or failed:
        print("[reproduce] NOT COMPLETE; missing: " + "; ".join(missing) +
              ". Run it again to continue (finished runs are kept).", file=sys.stderr)
        return 1
    meta = summary["meta"]
    print(f"[reproduce] done in {hms(time.time() - start)} (this invocation; {len(meta['invocations'])} in all: "
          f"{hms(meta['wall_clock_seconds'])}); {meta['total_run_seconds'] / 60:.1f} min of runs: {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
