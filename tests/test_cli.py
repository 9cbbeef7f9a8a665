import json
import time

import pytest
from PIL import Image

from conftest import ROOT, run_cli


def test_show_writes_a_grid_of_twelve_views(tmp_path):
    out = tmp_path / "scene.png"
    proc = run_cli("-m", "roep.show", "--level", "L3", "--seed", "0", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "L3-2-occ seed 0" in proc.stdout
    image = Image.open(out)
    assert image.size[0] > 900 and image.size[1] > 700
    assert not list(tmp_path.glob("*.tmp*"))  # written atomically


def test_show_catalog(tmp_path):
    out = tmp_path / "objects.png"
    proc = run_cli("-m", "roep.show", "--catalog", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert Image.open(out).size[0] > 1000


def test_show_framings_side_by_side(tmp_path):
    out = tmp_path / "framing.png"
    proc = run_cli("-m", "roep.show", "--framings", "--level", "L2", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert Image.open(out).size[1] > Image.open(out).size[0]  # four rows of two frames


@pytest.mark.parametrize("args,message", [
    (["-m", "roep.show", "--level", "L7"], "error: unknown level 'L7'; valid levels: L1, L2, L3, L4, L5, L6"),
    (["-m", "roep.show", "--framing", "wide"], "error: unknown framing 'wide'; valid framings: square, table"),
    (["-m", "roep.env.verify", "--framing", "wide"], "error: unknown framing 'wide'; valid framings: square, table"),
    (["-m", "roep.env.verify", "--level", "X"], "error: unknown level 'X'; valid levels: L1, L2, L3, L4, L5, L6"),
    (["-m", "roep.env.verify", "--scenes", "0"], "error: --scenes must be >= 1, got 0"),
    (["-m", "roep.env.verify", "--profile", "fast"], "error: unknown profile 'fast'; valid profiles: paper, quick, smoke"),
])
def test_cli_bad_input_is_one_line(args, message):
    t = time.time()
    proc = run_cli(*args)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1] == message
    assert "Traceback" not in proc.stderr
    assert time.time() - t < 30


def test_verify_cli_writes_json(tmp_path):
    out = tmp_path / "verification.json"
    proc = run_cli("-m", "roep.env.verify", "--level", "L3", "--scenes", "20", "--resolution", "64", "--out", str(out),
                   "--profile", "quick")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text())
    assert data["L3"]["occluded_objects"] == 20 and 0.0 <= data["L3"]["occluded_rate"] <= 1.0
    assert data["L3"]["framing"] == "table"  # the quick profile's frames


def test_setup_script_is_idempotent():
    t = time.time()
    proc = run_cli("-c", "import subprocess,sys; sys.exit(subprocess.call(['./scripts/setup.sh']))", timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert ".venv up to date" in proc.stderr
    assert time.time() - t < 60  # a second run does nothing slow
    assert (ROOT / ".venv" / "bin" / "python").exists()
