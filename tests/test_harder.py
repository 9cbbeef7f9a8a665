"""Table VI (roep.harder) and the levels beyond the paper: its runs are valid train.py commands that
continue our final models on L5 then L6, its evaluations write apart, and +stage=L5 trains and tests
on the new sets."""
import json
import subprocess
import sys

import pytest
from hydra import compose, initialize_config_dir

from conftest import ROOT
from roep import harder
from roep.config import register, validate
from roep.layout import Layout

register()


@pytest.fixture()
def layout(tmp_path):
    return Layout("smoke", tmp_path / "outputs", tmp_path / "results")


def test_runs_continue_our_final_models_and_train_a_curriculum_in_random_looks(layout):
    for s in (0, 1, 2):  # validate() asks that init_from is a file, not what is in it
        final = layout.run_dir(seed=s) / "L4" / "final.pt"
        final.parent.mkdir(parents=True)
        final.touch()
    runs = harder.trained_runs(layout)
    assert [(d.name, stage, before) for d, stage, _, before in runs] == (
        [(f"harder_ours-seed{s}", stage, before) for s in (0, 1, 2) for stage, before in (("L5", None), ("L6", "L5"))]
        + [(f"harder_ours_random-seed{s}", stage, before) for s in (0, 1, 2)
           for stage, before in (("L4", None), ("L5", "L4"), ("L6", "L5"))])
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        for directory, stage, overrides, _ in runs:
            cfg = compose("config", overrides=["profile=smoke", *overrides])
            validate(cfg)
            assert cfg.run_dir == str(directory)
            seed, random = int(directory.name[-1]), "random" in directory.name
            assert cfg.env.appearance == ("random" if random else "fixed")
            assert cfg.profile.backbone == (cfg.profile.backbone_random_looks if random else
                                            "weights/backbone_mixed_table160_long_cls.pt")
            if stage == "L4":  # ours_random's own curriculum, from scratch
                assert cfg.stage is None and cfg.init_from is None and random
                continue
            assert cfg.stage.level == stage
            # ours' L5 starts from our curriculum's final model of its seed; every other stage from the run's own
            assert cfg.init_from == (str(layout.run_dir(seed=seed) / "L4" / "final.pt")
                                     if stage == "L5" and not random else None)


def test_every_row_plays_the_five_sets_into_its_own_file(layout):
    jobs = harder.evaluations(layout)
    assert all(job.test_sets == list(harder.SETS) for job in jobs)
    outs = [job.out for job in jobs]
    assert len(set(outs)) == len(outs) == 3 * 3 + 3  # three learned rows over three seeds, three single rows
    assert {o.name for o in outs} == {"eval.json", "eval_harder_zero_shot.json", "eval_harder_passive.json",
                                      "eval_harder_exhaustive.json", "eval_harder_oracle.json"}
    zero_shot = [job for job in jobs if job.tag == "harder_zero_shot"]
    assert [job.checkpoint for job in zero_shot] == [layout.run_dir(seed=s) / "L4" / "final.pt" for s in (0, 1, 2)]
    assert all(job.acting == layout.acting for job in jobs if job.policy is None)  # learned rows act as the profile


def test_the_reproduction_queues_each_stage_after_the_one_it_starts_from(layout):
    from roep.reproduce import plan

    step = next(s for s in plan(layout, with_harder=True) if s.title.startswith("Table VI"))
    names = {run.name: run for run in step.runs}
    for run in step.runs:
        stage = run.name[-2:]  # its log goes beside its stage (outputs/<profile>/<name>/reproduce.log)
        assert layout.outputs / "smoke" / run.name == run.done.parent and run.done.parent.name == stage
        before = {"L6": "L5", "L5": "L4" if "random" in run.name else None, "L4": None}[stage]
        if before is None:
            assert run.after is None
        else:
            waited = names[run.name[:-2] + before]
            assert run.after == (waited.name, waited.done)
    assert not any(s.title.startswith("Table VI") for s in plan(layout))  # only with --harder


def test_a_stage_of_three_objects_trains_and_tests_on_the_new_sets(smoke_run, tmp_path):
    run_dir = tmp_path / "run"
    proc = subprocess.run([sys.executable, "train.py", "profile=smoke", "+stage=L5", f"run_dir={run_dir}",
                           f"init_from={smoke_run / 'L4' / 'final.pt'}", "env.appearance=random"],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    results = json.loads((run_dir / "L5" / "results.json").read_text())
    assert results["level"] == "L5" and results["episodes"] == 32
    report = json.loads((run_dir / "L5" / "eval.json").read_text())
    assert list(report["test_sets"]) == ["L1", "L2", "L3", "L4", "L5", "L6", "L4-random", "L5-random"]
    assert report["test_sets"]["L4-random"]["seed"] == report["test_sets"]["L4"]["seed"]  # the same episodes
