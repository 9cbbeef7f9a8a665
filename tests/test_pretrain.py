"""The backbone's pretraining frames (roep.pretrain): the scene mixes, props, and the command."""
import json

import numpy as np
import pytest
import torch

from roep.objects import CATALOG
from roep.pretrain import MIXED_KINDS, PROP_RADIUS, PROPS, PretrainScenes, render_frames
from roep.scenes import SceneSampler
from roep.scenes.geometry import NUM_VIEWS, TABLE_RADIUS
from tests.conftest import run_cli


def test_single_objects_draw_the_frames_they_drew_before_the_mix():
    # the shipped backbone's provenance command must still reproduce its frames
    draws, sampler, views = PretrainScenes("one", 7), SceneSampler("L1", seed=7), np.random.default_rng(7)
    for _ in range(30):
        kind, scene, view, prop = draws.draw()
        assert (kind, scene, view, prop) == ("one", sampler.sample(), int(views.integers(NUM_VIEWS)), None)


def test_mixed_scenes_never_hold_a_cross_category_pair():
    draws, kinds = PretrainScenes("mixed", 3), []
    for _ in range(300):
        kind, scene, view, prop = draws.draw()
        kinds.append(kind)
        assert len({CATALOG[n].category for n in scene.names}) == 1, scene  # so no holdout pair, ever
        assert len(scene.names) == (2 if kind == "same_category_pair" else 1)
        assert (prop is not None) == (kind == "behind_prop")
        if prop is not None:
            name, x, y, _ = prop
            assert np.hypot(x, y) <= TABLE_RADIUS - PROP_RADIUS[name]
            obj = scene.objects[0]
            assert np.hypot(x - obj[1], y - obj[2]) > PROP_RADIUS[name] + CATALOG[obj[0]].footprint_radius
    assert set(kinds) == set(MIXED_KINDS) and kinds.count("behind_prop") > 60


def test_props_change_the_frame_but_never_its_labels():
    from roep.env import TabletopRenderer
    from roep.pretrain import STRIDE

    renderer = TabletopRenderer(32)  # its own: the props stay out of the shared renderers

    draws = PretrainScenes("mixed", 11)
    while True:
        kind, scene, view, prop = draws.draw()
        if kind == "behind_prop":
            break
    renderer.add_prop("prop_column", dict(PROPS)["prop_column"])
    with pytest.raises(ValueError, match="exists already"):
        renderer.add_prop("prop_column", dict(PROPS)["prop_column"])
    with pytest.raises(ValueError, match="unknown prop 'chair'; props: prop_column"):
        renderer.place_prop("chair", None)
    bare, _ = renderer.render(scene, view, visible=False)
    bare_ids = set(np.unique(renderer.segmentation()))
    renderer.place_prop("prop_column", prop[1:])
    with_prop, _ = renderer.render(scene, view, visible=False)
    prop_ids = set(np.unique(renderer.segmentation())) - bare_ids
    renderer.place_prop("prop_column", None)
    again, _ = renderer.render(scene, view, visible=False)
    assert not np.array_equal(bare, with_prop) and np.array_equal(bare, again)
    catalogue = {renderer.actor_id(n) for n in CATALOG}
    assert prop_ids and not prop_ids & catalogue  # the prop is no catalogue object: labelled "none"
    frames, labels, kinds = render_frames(40, 32, 5, "mixed", progress=False)
    assert frames.shape == (40, 3, 32, 32) and labels.shape == (40, 32 // STRIDE, 32 // STRIDE)
    assert int(labels.max()) <= len(CATALOG) and set(kinds) <= set(MIXED_KINDS)


def test_the_command_records_its_scenes_and_recall(tmp_path):
    out = tmp_path / "backbone.pt"
    proc = run_cli("-m", "roep.pretrain", "--frames", "24", "--val-frames", "12", "--epochs", "1", "--batch", "8",
                   "--resolution", "32", "--scenes", "mixed", "--schedule", "cosine", "--out", str(out), timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    provenance = json.loads(out.with_suffix(".json").read_text())
    assert "same category" in provenance["scenes"] and "--scenes mixed" in provenance["command"]
    assert provenance["schedule"] == "cosine"
    assert provenance["torch_threads"] >= 1 and "cores" in provenance["device_name"]  # what a rerun must match
    last = provenance["validation"][-1]
    assert set(last["object_recall_by_category"]) == {"large", "medium", "small"}
    assert all(0.0 <= v <= 1.0 for v in [last["object_recall"], last["phantom_frames"], *last["object_recall_by_category"].values()])
    saved = torch.load(out, weights_only=True)
    assert saved["classifier"]["weight"].shape == (len(CATALOG) + 1, 128, 1, 1)  # kept for fusion=detect_tally
    # --classifier-for: only a classifier is fitted, on other frames, and the backbone is saved as it was
    refit = tmp_path / "refit.pt"
    proc = run_cli("-m", "roep.pretrain", "--classifier-for", str(out), "--frames", "16", "--val-frames", "8",
                   "--epochs", "1", "--batch", "8", "--resolution", "32", "--scenes", "mixed", "--out", str(refit),
                   timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    again = torch.load(refit, weights_only=True)
    assert again["backbone"].keys() == saved["backbone"].keys()
    assert all(torch.equal(again["backbone"][k], saved["backbone"][k]) for k in saved["backbone"])
    assert not torch.equal(again["classifier"]["weight"], saved["classifier"]["weight"])
    refit_provenance = json.loads(refit.with_suffix(".json").read_text())
    assert refit_provenance["classifier_for"] == str(out) and refit_provenance["seed"] != provenance["seed"]
    proc = run_cli("-m", "roep.pretrain", "--classifier-for", str(tmp_path / "none.pt"), "--out", str(tmp_path / "y.pt"))
    assert proc.returncode == 2 and proc.stderr.strip() == f"error: --classifier-for {tmp_path / 'none.pt'}: no such file"


def test_a_pretraining_depends_on_its_seed_alone(tmp_path):
    """The caller's random state must not leak into the network's initialisation or the batches' order,
    or the provenance command would not reproduce the weights it describes."""
    from roep.pretrain import main

    saved = []
    for caller_seed in (1, 2):
        torch.manual_seed(caller_seed)
        out = tmp_path / f"caller{caller_seed}.pt"
        assert main(["--frames", "16", "--val-frames", "8", "--epochs", "1", "--batch", "8", "--resolution", "32",
                     "--out", str(out)]) == 0
        saved.append(torch.load(out, weights_only=True))
    for part in ("backbone", "classifier"):
        assert all(torch.equal(saved[0][part][k], saved[1][part][k]) for k in saved[0][part])


@pytest.mark.parametrize("option, value, choices", [("--scenes", "kitchen", "one, mixed"),
                                                     ("--schedule", "step", "constant, cosine")])
def test_an_unknown_choice_is_refused_in_one_line(tmp_path, option, value, choices):
    proc = run_cli("-m", "roep.pretrain", option, value, "--out", str(tmp_path / "x.pt"))
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"error: {option} {value!r} is not valid; valid choices: {choices}"
    assert not (tmp_path / "x.pt").exists()


def test_whether_a_file_keeps_its_classifier_is_read_without_torch(tmp_path):
    """roep.choices.keeps_classifier (what validating fusion=detect_tally asks before torch is imported)
    agrees with torch.load on every shipped weights file, and says no to anything that is not one."""
    from conftest import ROOT
    from roep.choices import keeps_classifier

    files = sorted((ROOT / "weights").glob("*.pt"))
    answers = {f.name: keeps_classifier(str(f)) for f in files}
    assert answers == {f.name: "classifier" in torch.load(f, map_location="cpu", weights_only=True) for f in files}
    assert True in answers.values() and False in answers.values()
    torch.save({"backbone": {"w": torch.zeros(2)}, "classifier": {"weight": torch.ones(3)}}, tmp_path / "with.pt")
    torch.save({"backbone": {"w": torch.zeros(2)}}, tmp_path / "without.pt")
    (tmp_path / "text.pt").write_text("not a checkpoint")
    assert [keeps_classifier(str(tmp_path / n)) for n in ("with.pt", "without.pt", "text.pt", "absent.pt")] == \
        [True, False, False, False]
