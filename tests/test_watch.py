"""python -m roep.watch: one episode of a model, drawn step by step; a scene of the user's own; bad
scene input in one line."""
import pytest
from PIL import Image

from conftest import ROOT, run_cli

SHIPPED = str(ROOT / "weights" / "roep_quick_seed0.pt")


def _steps(stdout: str) -> int:
    return sum(line.startswith("step ") for line in stdout.splitlines())


def test_watch_a_drawn_scene(tmp_path):
    png, gif = tmp_path / "watch.png", tmp_path / "watch.gif"
    proc = run_cli("-m", "roep.watch", SHIPPED, "--level", "L3", "--seed", "1", "--out", str(png), "--gif", str(gif))
    assert proc.returncode == 0, proc.stderr[-2000:]
    steps = _steps(proc.stdout)
    assert 1 <= steps <= 7 and "p(there)" in proc.stdout and ": answer " in proc.stdout
    with Image.open(gif) as frames:
        assert frames.n_frames == steps  # one frame per step the model took
    with Image.open(png) as strip:
        assert strip.size[0] >= 400


def test_watch_a_scene_of_ones_own(tmp_path):
    # the marble right behind the cracker box, seen from the start view (the camera is on the +x axis)
    proc = run_cli("-m", "roep.watch", SHIPPED, "--query", "marble", "--scene", "cracker_box:0.05,0.0,1.57",
                   "marble:-0.1,0.0", "--out", str(tmp_path / "mine.png"))
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert '"marble?" on cracker_box + marble: answer ' in proc.stdout and "truth yes" in proc.stdout
    assert (tmp_path / "mine.png").is_file()


@pytest.mark.parametrize("args, message", [
    (["--query", "marble", "--scene", "marbel:0,0"], "unknown object 'marbel' in --scene; valid objects: cracker_box,"),
    (["--query", "marble", "--scene", "mug:0,0", "apple:0.02,0"], "objects 'mug' and 'apple' overlap"),
    (["--query", "marble", "--scene", "mug:0.6,0"], "object 'mug' at (0.600, 0.000) is outside the placement disk"),
    (["--query", "marble", "--scene", "mug:0.1"], "--scene 'mug:0.1': give NAME:X,Y or NAME:X,Y,YAW"),
    (["--scene", "mug:0.1,0"], "--scene needs --query NAME"),
    (["--query", "marbel"], "unknown object 'marbel' for --query; valid objects:"),
    (["--level", "L7"], "unknown level 'L7'; valid levels: L1, L2, L3, L4, L5, L6"),
    (["--greedy-moves", "max"], "--greedy-moves 'max' is not valid; valid choices: argmax, move_or_stop"),
])
def test_bad_scene_input_is_one_line(args, message, tmp_path):
    proc = run_cli("-m", "roep.watch", SHIPPED, *args, "--out", str(tmp_path / "x.png"), timeout=60)
    assert proc.returncode == 2 and message in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert not (tmp_path / "x.png").exists()


def test_watch_refuses_a_missing_checkpoint(tmp_path):
    proc = run_cli("-m", "roep.watch", str(tmp_path / "none.pt"), "--out", str(tmp_path / "x.png"))
    assert proc.returncode == 2 and "no such checkpoint file" in proc.stderr
