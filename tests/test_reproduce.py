"""./reproduce.sh --profile smoke end to end: the three tables, the summary, the figures, and reruns."""
import json
import os
import shutil
import subprocess
import sys

import pandas as pd
import pytest
from omegaconf import OmegaConf
from PIL import Image

from conftest import ROOT, run_cli
from roep import CPU_KERNELS

STAGE_COLUMNS = ["model", "test set", "seeds", "accuracy %", "accuracy sd", "moves", "moves sd", "table agreement",
                 "moves where none needed", "best side share", "paper accuracy %", "paper moves"]
TEST_SETS = ["L1-1-vis", "L2-2-vis", "L3-2-occ", "L4-overall"]


def test_tables_have_their_rows_and_columns(reproduced):
    out = reproduced[1] / "smoke"
    stages = pd.read_csv(out / "table_stages.csv")
    assert list(stages.columns) == STAGE_COLUMNS
    assert list(stages["model"].unique()) == ["Model_L1", "Model_L2", "Model_L3", "Final"]
    assert list(stages["test set"][:4]) == TEST_SETS
    assert stages.loc[(stages.model == "Final") & (stages["test set"] == "L4-overall"), "paper accuracy %"].item() == 97.2
    assert (stages["seeds"] == 3).all() and stages["accuracy sd"].notna().all()  # Table III over seeds 0, 1, 2
    baselines = pd.read_csv(out / "table_baselines.csv")
    assert list(baselines["model"].unique()) == ["passive", "random", "exhaustive", "ours", "oracle"]
    assert (baselines.loc[baselines.model == "exhaustive", "moves"] == 6.0).all()
    assert (baselines.loc[baselines.model == "passive", "moves"] == 0.0).all()
    ours = baselines.loc[baselines.model == "ours"].reset_index(drop=True)
    final_seed0 = json.loads((reproduced[0] / "smoke" / "learned-holdout_none-seed0" / "L4" / "eval.json").read_text())
    assert list(ours["accuracy %"]) == pytest.approx(  # seed 0's final model, from the baselines' Model_L1
        [100 * final_seed0["test_sets"][s]["accuracy"] for s in ("L1", "L2", "L3", "L4")])
    general = pd.read_csv(out / "table_generalization.csv")
    assert list(general.columns[:5]) == ["holdout", "test set", "seeds", "accuracy %", "accuracy sd"]
    assert sorted(general["holdout"].unique()) == [21, 42] and (general["seeds"] == 3).all()
    assert "L3-2-occ (holdout)" in set(general["test set"])
    breakdown = pd.read_csv(out / "table_breakdown.csv")
    assert list(breakdown.columns[:8]) == ["model", "test set", "large/yes", "large/no", "medium/yes", "medium/no",
                                           "small/yes", "small/no"]
    assert "seen 100+ px" in breakdown.columns
    assert list(breakdown["model"].unique()) == ["Model_L1", "Model_L2", "Model_L3", "Final",
                                                 "passive", "random", "exhaustive", "oracle"]
    cells = breakdown.drop(columns=["model", "test set"]).stack().dropna()  # empty cells (no episode) are NaN
    assert len(cells) > 0 and cells.between(0, 100).all()
    for name in ("table_stages", "table_baselines", "table_generalization", "table_breakdown"):
        markdown = (out / f"{name}.md").read_text()
        assert "profile `smoke`" in markdown and "backbone_mixed_table160_long_cls.pt" in markdown
        assert "learned move policies act by `move_or_stop` (acting.greedy_moves)" in markdown  # smoke acts by acting=ours
        assert "\\begin{tabular}" in (out / f"{name}.tex").read_text()


def test_summary_nests_table_row_test_set(reproduced):
    summary = json.loads((reproduced[1] / "smoke" / "summary.json").read_text())
    assert set(summary) == {"stages", "baselines", "generalization", "ablation", "meta"}  # --ablation: Table V
    assert set(summary["stages"]) == {"Model_L1", "Model_L2", "Model_L3", "Final"}
    assert set(summary["baselines"]) == {"passive", "random", "exhaustive", "ours", "oracle"}
    assert set(summary["generalization"]) == {"21", "42"}
    acting = OmegaConf.load(ROOT / "conf" / "acting" / "ours.yaml")  # smoke's acting group
    assert {key: summary["meta"][key] for key in acting} == dict(acting)
    assert set(summary["generalization"]["42"]) == {"L1", "L2-training", "L3-training", "L2-holdout", "L3-holdout"}
    cell = summary["stages"]["Final"]["L4"]
    assert 0.0 <= cell["accuracy"] <= 1.0 and cell["moves"] >= 0.0
    assert set(cell["seeds"]) == {"0", "1", "2"} and cell["accuracy_sd"] is not None and cell["moves_sd"] is not None
    assert cell["accuracy"] == pytest.approx(sum(s["accuracy"] for s in cell["seeds"].values()) / 3)
    for seed, figures in cell["seeds"].items():  # each seed's own model, as its eval.json says
        own = json.loads((reproduced[0] / "smoke" / f"learned-holdout_none-seed{seed}" / "L4" / "eval.json").read_text())
        assert figures == {k: own["test_sets"]["L4"][k] for k in ("accuracy", "moves")}
    for row in (*summary["stages"].values(), *summary["baselines"].values()):
        assert {"table_agreement", "moves_no_move_needed", "best_side_share"} <= set(row["L4"])
    assert set(cell["breakdown"]) == {"by_category_label", "by_seen_pixels", "small_by_seen_pixels"}  # where it fails, for every row
    assert all("breakdown" in cells["L3"] for cells in summary["baselines"].values())
    meta = summary["meta"]
    assert meta["profile"] == "smoke" and "backbone_mixed_table160_long_cls.pt" in meta["backbone_weights"] and meta["test_episodes"] == 16
    assert len(meta["versions"]) == 1 and meta["versions"][0]["torchrl"]  # every run and evaluation in one set-up
    assert len(meta["cpu_kernels"]) == 1 and set(meta["cpu_kernels"][0]) == set(CPU_KERNELS)  # with one kernel pinning
    for seed in (0, 1, 2):
        assert meta["runs"][f"learned-holdout_none-seed{seed}"]["training_episodes"] == 4 * 32
    for baseline in ("passive", "random", "exhaustive"):  # the profile's baseline_episodes, not its episodes.L4
        assert meta["runs"][f"{baseline}-holdout_none-seed0"]["training_episodes"] == 16
    for run in meta["runs"].values():
        assert run["training_seconds"] > 0 and run["evaluation_seconds"] > 0
        assert run["seconds"] == pytest.approx(run["training_seconds"] + run["evaluation_seconds"], abs=0.11)
    assert meta["total_run_seconds"] == pytest.approx(
        meta["total_training_seconds"] + meta["total_evaluation_seconds"], abs=0.11)
    # the clock stops when training and evaluation end, before the report; whether the two jobs' runs
    # overlapped enough to beat their sum depends on the machine's load, so that is not asserted here
    [invocation] = meta["invocations"]
    assert invocation["jobs"] == 2 and meta["wall_clock_seconds"] == invocation["seconds"]
    assert 0 < meta["wall_clock_seconds"] <= meta["this_invocation_seconds"]


def test_figures_and_world_evidence(reproduced):
    out = reproduced[1] / "smoke"
    for name in ("training_curves.png", "episodes.png"):
        with Image.open(out / name) as image:
            assert image.size[0] > 400
    with Image.open(out / "episode.gif") as gif:
        assert gif.n_frames >= 2
    run = reproduced[0] / "smoke" / "learned-holdout_none-seed1"
    agreement = pd.read_csv(run / "L4" / "logs" / "scalars" / "table_agreement.csv", header=None)[1]
    assert len(agreement) >= 1 and agreement.between(0, 1).all()  # the move policy's first actions vs the table
    assert not (run / "L2" / "logs" / "scalars" / "table_agreement.csv").exists()  # no move is ever needed there
    world = json.loads((out / "world" / "verification.json").read_text())
    assert set(world) == {"L1", "L2", "L3", "L4", "L5", "L6"} and world["L5"]["scenes"] == 50  # checked against the renderer
    assert world["L5"]["occluded_rate"] >= 0.9 and world["L6"]["visible_rate"] == 1.0


def test_figures_act_as_the_evaluation_does(reproduced, tmp_path, monkeypatch):
    """The episodes drawn act by the profile's rule as it is now (Layout.acting), as every evaluation of
    the reproduction does, not by the rule the run was trained under."""
    import roep.checkpoint as checkpoint
    from roep.reproduce import Layout, figures

    layout = Layout("smoke", reproduced[0], tmp_path)
    layout.acting = {"greedy_moves": "argmax", "stop_when_sure": 0.9}
    layout.results.mkdir(parents=True)
    asked, load = {}, checkpoint.load_agent
    monkeypatch.setattr(checkpoint, "load_agent", lambda path, **kw: asked.update(kw) or load(path, **kw))
    figures(layout, episodes=4)
    assert asked == layout.acting
    assert (layout.results / "episodes.png").is_file() and (layout.results / "episode.gif").is_file()


def test_progress_is_printed(reproduced):
    stdout = reproduced[2].stdout
    assert "[reproduce 1/5" in stdout and "curriculum L1 -> L4" in stdout and "holdout sweep" in stdout
    assert "Table V (the ablation)" in stdout  # --ablation


def _reproduce(outputs, results, *args):
    env = {**os.environ, "ROEP_OUTPUTS": str(outputs), "ROEP_RESULTS": str(results)}
    return subprocess.run([sys.executable, "-m", "roep.reproduce", "--profile", "smoke", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=600)


def test_finished_runs_keep_final_models_but_no_checkpoints(reproduced):
    """reproduce passes prune_checkpoints=true: a finished stage keeps final.pt, not its checkpoints."""
    outputs, _, _ = reproduced
    finals = sorted((outputs / "smoke").glob("*/L*/final.pt"))
    # our curriculum's three seeds, the baselines' L4, six holdout curricula, the ablation's six
    assert len(finals) == 3 * 4 + 3 + 6 * 4 + 6 * 4
    assert not list((outputs / "smoke").glob("*/L*/checkpoints/*.pt"))


def test_holdout_runs_take_over_their_seeds_l1(reproduced):
    """L1 has one object per scene, so the held-out pairs cannot change it: each holdout run takes over
    its seed's L1 (the same tensors, its own holdout in config and meta, no training seconds counted)."""
    import torch

    outputs = reproduced[0] / "smoke"
    for holdout in ("21", "42"):
        for seed in (0, 1, 2):
            source, run = outputs / f"learned-holdout_none-seed{seed}", outputs / f"learned-holdout_{holdout}-seed{seed}"
            result = json.loads((run / "L1" / "results.json").read_text())
            assert result["taken_over_from"] == str(source / "L1") and result["holdout"] == holdout
            assert result["wall_clock_seconds"] == 0.0 and result["source_wall_clock_seconds"] > 0
            mine, theirs = (torch.load(r / "L1" / "final.pt", weights_only=True) for r in (run, source))
            assert mine["config"]["holdout"] == mine["meta"]["holdout"] == holdout
            assert mine["model"].keys() == theirs["model"].keys()
            assert all(torch.equal(mine["model"][k], theirs["model"][k]) for k in theirs["model"])
            later = json.loads((run / "L2" / "results.json").read_text())
            assert later["init_from"] == str(run / "L1" / "final.pt") and "taken_over_from" not in later


def test_a_holdout_run_with_other_l1_settings_trains_its_own(smoke_run, tmp_path):
    proc = run_cli("train.py", "profile=smoke", "evaluate=false", "+stage=L1", "stage.episodes=16", "holdout=21",
                   f"run_dir={tmp_path}", f"holdout_free_from={smoke_run}", timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert f"not taken over from {smoke_run / 'L1'} (it differs in stage.episodes)" in proc.stdout + proc.stderr
    result = json.loads((tmp_path / "L1" / "results.json").read_text())
    assert result["episodes"] == 16 and "taken_over_from" not in result


def test_rerun_keeps_finished_runs(reproduced, tmp_path):
    outputs, shared, _ = reproduced
    results = tmp_path / "results"  # a copy: the other tests read the reproduction's own summary
    shutil.copytree(shared, results)
    before = (results / "smoke" / "table_stages.csv").read_text()
    proc = _reproduce(outputs, results)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.count("done earlier, kept") == 4
    assert (results / "smoke" / "table_stages.csv").read_text() == before


def test_unfinished_run_is_named_and_left_out(reproduced, tmp_path):
    outputs, _, _ = reproduced
    results = tmp_path / "results"
    missing = outputs / "smoke" / "learned-holdout_42-seed2" / "L4" / "eval.json"
    hidden = missing.with_name("eval.json.hidden")
    missing.rename(hidden)
    try:
        proc = _reproduce(outputs, results, "--report-only")
    finally:
        hidden.rename(missing)
    assert proc.returncode == 1 and "NOT COMPLETE; missing: evaluate every model" in proc.stderr
    general = pd.read_csv(results / "smoke" / "table_generalization.csv")
    assert list(general.loc[general.holdout == 42, "seeds"].unique()) == [2]


@pytest.mark.parametrize("args, message", [
    (["--profile", "fast"], "--profile 'fast' is not valid; valid choices: smoke, quick, paper"),
    (["--frobnicate"], "unknown argument '--frobnicate'"),
    (["--curriculum-jobs"], "--curriculum-jobs needs a value: N or auto"),
])
def test_reproduce_refuses_bad_arguments(args, message):
    proc = subprocess.run(["./reproduce.sh", *args], cwd=ROOT, capture_output=True, text=True, timeout=30)
    assert proc.returncode == 2 and message in proc.stderr


@pytest.mark.parametrize("moves, chosen", [
    ([0, 2, 0, 1, 3, 4, 0], [1, 3, 4, 0]),  # three that moved, then one that did not
    ([0, 0, 0, 0, 0], [0, 1, 2, 3]),  # a model that never moves still shows four episodes
    ([0, 5, 0], [1, 0, 2]),
])
def test_episode_figure_shows_moving_episodes_first_and_fills_up(moves, chosen):
    import torch
    from tensordict import TensorDict

    from roep.report import pick_episodes

    played = TensorDict({"moves": torch.tensor(moves)}, batch_size=[len(moves)])
    assert pick_episodes(played) == chosen


def test_reproduce_checks_arguments_before_importing_torch():
    # A bad --profile must be answered at once, not after seconds of torch, torchrl and SAPIEN imports.
    code = "import sys, roep.reproduce; sys.exit('torch' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], cwd=ROOT, timeout=60).returncode == 0


def test_report_only_keeps_the_reproductions_seconds(reproduced, tmp_path):
    outputs, results, _ = reproduced
    copy = tmp_path / "results"
    shutil.copytree(results, copy)
    before = json.loads((copy / "smoke" / "summary.json").read_text())["meta"]["this_invocation_seconds"]
    proc = _reproduce(outputs, copy, "--report-only")
    assert proc.returncode == 0, proc.stderr[-2000:]
    after = json.loads((copy / "smoke" / "summary.json").read_text())["meta"]
    assert after["this_invocation_seconds"] == before > 0  # the reproduction's, not the report's few seconds
    assert (copy / "smoke" / "table_stages.csv").read_text() == (results / "smoke" / "table_stages.csv").read_text()


def test_tables_at_a_glance(reproduced, tmp_path):
    from roep.report import glance

    summary = json.loads((reproduced[1] / "smoke" / "summary.json").read_text())
    text = glance(summary)
    final = summary["stages"]["Final"]["L4"]
    mean, sd = 100 * final["accuracy"], 100 * final["accuracy_sd"]  # over the seeds, then the paper's
    assert f"{mean:.1f} ± {sd:.1f} / {final['moves']:.2f} (97.2 / 0.71)" in text
    assert "| oracle |" in text and "| holdout 42 |" in text and "L3-2-occ (holdout)" in text
    proc = subprocess.run([sys.executable, "-m", "roep.report", str(tmp_path)], cwd=ROOT, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2 and proc.stderr.strip() == f"error: {tmp_path / 'summary.json'} does not exist; " \
                                                          "./reproduce.sh writes it"


def test_a_run_trained_beside_others_equals_it_trained_alone(reproduced, tmp_path):
    """--jobs 2 trained seed 1's curriculum beside another run, with one torch thread; the same command
    alone, at the same thread count, gives the very same tensors, so the run beside it changes no number.
    The thread count itself does: torch's CPU reductions over large tensors sum in per-thread parts,
    and smoke's L2 differs at two threads from its third update on (BENCHMARKS.md, entry 40); a rerun
    repeats a run at the torch_threads its results.json records."""
    import torch

    beside = reproduced[0] / "smoke" / "learned-holdout_none-seed1"
    threads = json.loads((beside / "L4" / "results.json").read_text())["torch_threads"]
    proc = run_cli("train.py", "profile=smoke", "seed=1", "evaluate=false", f"run_dir={tmp_path}",
                   env={"OMP_NUM_THREADS": str(threads)}, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads((tmp_path / "L4" / "results.json").read_text())["torch_threads"] == threads
    assert "> " + str(beside / "reproduce.log") in reproduced[2].stdout  # it trained as one of two
    for stage in ("L1", "L4"):
        alone, theirs = (torch.load(run / stage / "final.pt", weights_only=True)["model"] for run in (tmp_path, beside))
        assert alone.keys() == theirs.keys() and all(torch.equal(alone[k], theirs[k]) for k in alone)


@pytest.mark.parametrize("jobs, order", [(3, ["first", "third", "second"]), (1, ["first", "second", "third"])])
def test_runs_wait_for_the_model_they_start_from_and_failures_are_named(tmp_path, capsys, jobs, order):
    from roep.jobs import Run, train
    from roep.reproduce import Layout

    first_l1 = tmp_path / "first" / "L1" / "results.json"
    writes = (f"import pathlib, time; time.sleep(1); p = pathlib.Path({str(first_l1)!r}); "
              "p.parent.mkdir(parents=True); p.write_text('{}'); time.sleep(1)")
    reads = f"import pathlib, sys; sys.exit(0 if pathlib.Path({str(first_l1)!r}).is_file() else 3)"
    queue = [("step one", Run("first", ["-c", writes], tmp_path / "first.done")),
             ("step two", Run("second", ["-c", reads], tmp_path / "second.done", ("first", first_l1))),
             ("step three", Run("third", ["-c", "raise SystemExit(1)"], tmp_path / "third.done"))]
    failed = train(queue, 0.0, Layout("smoke", tmp_path, tmp_path / "results"), jobs=jobs)
    assert failed == ["step three"]  # the second started only once the first had written its L1
    out = capsys.readouterr().out
    log = " (its output: " + str(tmp_path / "smoke" / "third" / "reproduce.log") + ")"
    assert "third: FAILED" + (log if jobs > 1 else "") in out  # one at a time, the output stays here
    starts = [out.index(f"{name}: python") for name in order]
    assert starts == sorted(starts)


@pytest.mark.parametrize("curriculum_jobs", [None, 1])
def test_the_curriculum_trains_first_on_its_own_with_curriculum_jobs(tmp_path, capsys, curriculum_jobs):
    """--curriculum-jobs 1: the curriculum step's two runs train one after the other, and a later
    step's run starts only after both, although --jobs 3 leaves room; without it all three start at once."""
    from roep.jobs import Run, WallClock
    from roep.reproduce import Layout, Step, execute

    done = [tmp_path / f"seed{s}.done" for s in (0, 1)]
    curriculum = [Run(f"seed{s}", ["-c", f"import pathlib, time; time.sleep(1); pathlib.Path({str(d)!r}).touch()"], d)
                  for s, d in zip((0, 1), done)]
    both = " and ".join(f"pathlib.Path({str(d)!r}).is_file()" for d in done)
    later = Run("baseline", ["-c", f"import pathlib, sys; sys.exit(0 if {both} else 3)"], tmp_path / "baseline.done")
    steps = [Step("curriculum", done, curriculum, alone=True), Step("baselines", [later.done], [later])]
    failed = execute(steps, 0.0, Layout("smoke", tmp_path, tmp_path / "results"), 3, curriculum_jobs)
    out = capsys.readouterr().out
    if curriculum_jobs is None:  # one queue: the baseline started beside the curriculum, before its models
        assert failed == ["baselines"]
        return
    assert failed == []
    assert out.index("seed0: finished") < out.index("seed1: python") < out.index("seed1: finished") < out.index("baseline: python")
    WallClock(tmp_path / "clock.json", 3, curriculum_jobs).stop()  # the invocation says how it trained
    assert json.loads((tmp_path / "clock.json").read_text())["invocations"][-1]["curriculum_jobs"] == 1


@pytest.mark.parametrize("value, cores, expected", [(1, 2, 1), ("3", 2, 3), ("auto", 1, 1), ("auto", 2, 2),
                                                    ("auto", 16, 4)])
def test_job_counts(value, cores, expected):
    from roep.devices import resolve_jobs

    assert resolve_jobs(value, cores) == expected


@pytest.mark.parametrize("option", ["--jobs", "--curriculum-jobs"])
@pytest.mark.parametrize("value", ["0", "two"])
def test_bad_job_counts_are_refused(value, option):
    proc = _reproduce(ROOT, ROOT, option, value, "--check")
    assert proc.returncode == 2 and f"{option}={value!r} is not valid; it must be an integer >= 1 or auto" in proc.stderr
