import numpy as np
import pytest

from conftest import run_cli
from roep.env import TabletopRenderer
from roep.env.verify import verify
from roep.objects import BY_CATEGORY
from roep.scenes import Scene, SceneSampler
from roep.scenes.geometry import NUM_VIEWS, PLACEMENT_RADIUS, TABLE_BAND, TABLE_RADIUS, frame_shape, project


def one(name, x=0.0, y=0.0, yaw=0.0):
    return Scene(((name, x, y, yaw),), name, True, "one")


def test_frame_and_visible_pixels(renderer):
    scene = Scene((("wine", 0.1, 0.1, 0.0), ("marble", -0.2, -0.2, 0.0)), "marble", True, "two_visible")
    rgb, visible = renderer.render(scene, 0)
    assert rgb.shape == (256, 256, 3) and rgb.dtype == np.uint8
    assert set(visible) == {"wine", "marble"}
    assert visible["wine"] > 20 * visible["marble"] > 0
    assert rgb.std() > 10  # not a blank frame


def test_camera_matches_geometry(renderer):
    # The numpy projection used by the scene generator and SAPIEN's camera agree to a few pixels.
    for view in (0, 3, 7):
        for x, y in ((0.0, 0.0), (0.3, -0.2), (-0.25, 0.3)):
            scene = one("rubiks_cube", x, y)
            renderer.render(scene, view)
            seg = renderer.segmentation() == renderer.actor_id("rubiks_cube")
            v, u = np.nonzero(seg)
            centre = np.array([[x, y, 0.0285]])
            pu, pv = project(centre, view, 256)[0][0]
            assert abs(u.mean() - pu) < 3 and abs(v.mean() - pv) < 3


def test_views_go_anticlockwise(renderer):
    # View 3 (90 degrees) stands on the +y side: an object there is near and big; from view 9 it is far.
    near = renderer.render(one("coffee_can", 0.0, 0.4), 3)[1]["coffee_can"]
    far = renderer.render(one("coffee_can", 0.0, 0.4), 9)[1]["coffee_can"]
    assert near > 2.5 * far
    frames = [renderer.render(one("laptop", 0.1, 0.0, 0.5), v)[0] for v in range(NUM_VIEWS)]
    assert all(np.abs(frames[i].astype(int) - frames[i + 1]).mean() > 1 for i in range(NUM_VIEWS - 1))


def test_whole_table_top_in_view():
    angles = np.linspace(0, 2 * np.pi, 72, endpoint=False)
    rim = np.stack([TABLE_RADIUS * np.cos(angles), TABLE_RADIUS * np.sin(angles), np.zeros_like(angles)], 1)
    tall = np.stack([PLACEMENT_RADIUS * np.cos(angles), PLACEMENT_RADIUS * np.sin(angles), np.full_like(angles, 0.3)], 1)
    for view in range(NUM_VIEWS):
        uv, depth = project(np.concatenate([rim, tall]), view, 256)
        assert (depth > 0).all() and (uv >= 0).all() and (uv <= 256).all()


@pytest.mark.parametrize("name", BY_CATEGORY["small"])
def test_small_objects_cover_a_few_pixels(renderer, name):
    assert renderer.render(one(name, 0.0, 0.0), 0)[1][name] >= 8
    assert renderer.render(one(name, -PLACEMENT_RADIUS, 0.0), 0)[1][name] >= 3  # far edge


def test_parked_objects_leave_no_trace(renderer):
    fresh = TabletopRenderer(64)
    target = one("mug", 0.1, -0.1, 1.0)
    first, _ = fresh.render(target, 5)
    fresh.render(Scene((("laptop", 0.0, 0.1, 0.0), ("dice", -0.3, -0.1, 0.0)), "dice", True, "two_visible"), 5)
    again, visible = fresh.render(target, 5)
    assert np.array_equal(first, again) and set(visible) == {"mug"}


def test_generator_verified_by_segmentation(renderer):
    l3 = verify("L3", 150, seed=777, renderer=renderer, progress=False)
    assert l3["occluded_rate"] >= 0.95
    l2 = verify("L2", 150, seed=777, renderer=renderer, progress=False)
    assert l2["visible_rate"] == 1.0
    l1 = verify("L1", 60, seed=777, renderer=renderer, progress=False)
    assert l1["visible_rate"] == 1.0
    for level in ("L5", "L6"):  # every hidden object of three and four, chains included
        more = verify(level, 60, seed=777, renderer=renderer, progress=False)
        assert more["occluded_rate"] >= 0.95 and more["visible_rate"] == 1.0 and more["occluded_objects"] >= 50


def test_random_looks_change_the_frames_not_what_is_hidden(renderer):
    scenes = [SceneSampler("L3", seed=5).sample(), SceneSampler("L3", seed=6).sample()]
    looks = SceneSampler("L3", seed=5, appearance="random").sample()
    assert looks.objects == scenes[0].objects
    before = renderer.render(scenes[0], 1)[0]
    random_frame, _ = renderer.render(looks, 1)
    renderer.render(scenes[1], 1)
    assert np.abs(random_frame.astype(int) - before.astype(int)).mean() > 2  # other lights, colours, camera
    assert np.array_equal(renderer.render(scenes[0], 1)[0], before)  # the fixed world's frames come back
    checked = verify("L5", 60, seed=779, renderer=renderer, progress=False, appearance="random")
    assert checked["appearance"] == "random" and checked["occluded_rate"] >= 0.95 and checked["visible_rate"] == 1.0


def test_generator_verified_in_the_table_frames():
    """The quick profile's frames (framing=table) crop the view to the table's band: every object
    still shows, and hidden ones stay hidden."""
    table = TabletopRenderer(160, framing="table")  # quick's frames (at 64 px a small object can fall between pixels)
    assert verify("L4", 150, seed=778, renderer=table, progress=False)["visible_rate"] == 1.0
    assert verify("L3", 100, seed=778, renderer=table, progress=False)["occluded_rate"] >= 0.95


@pytest.mark.parametrize("framing, resolution", [("square", 64), ("table", 160)])
def test_frames_are_those_of_sapien_s_own_brdf_table(framing, resolution):
    """The renderer skips SAPIEN's BRDF lookup table (5-6 s on each process's first frame): every
    pixel and every object's pixel count stay as they were with it."""
    ours = TabletopRenderer(resolution, framing=framing)
    sapien_s = TabletopRenderer(resolution, framing=framing, skip_brdf_table=False)
    for level in ("L1", "L2", "L3", "L4"):
        sampler = SceneSampler(level, seed=5)
        for view in range(NUM_VIEWS):
            scene = sampler.sample()
            (rgb, visible), (expected_rgb, expected_visible) = ours.render(scene, view), sapien_s.render(scene, view)
            assert np.array_equal(rgb, expected_rgb) and visible == expected_visible, (level, view)
    assert rgb.std() > 0  # a frame with something in it


@pytest.mark.parametrize("view", [12, -1, 1.5, True, "0"])
def test_bad_view(small_renderer, view):
    with pytest.raises(ValueError, match=r"view must be an integer in 0\.\.11"):
        small_renderer.render(one("dice"), view)


@pytest.mark.parametrize("kwargs,message", [(dict(resolution=8), "resolution must be an integer >= 16, got 8"),
                                            (dict(shader="rt"), "unknown shader 'rt'; valid shaders: minimal, default")])
def test_bad_renderer_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        TabletopRenderer(**kwargs)


def test_no_device_says_run_setup():
    code = "from roep.env import TabletopRenderer\nTabletopRenderer(32)"
    proc = run_cli("-c", code, env={"VK_ICD_FILENAMES": "/nonexistent/icd.json"})
    assert proc.returncode != 0
    assert "RenderDeviceError" in proc.stderr and "scripts/setup.sh" in proc.stderr


def test_the_table_framing_cuts_only_empty_rows():
    # 160 px: the band starts at exactly 16 px, so the table frame is the square frame's rows 16..111
    square, table = TabletopRenderer(160), TabletopRenderer(160, framing="table")
    assert (table.height, table.width) == frame_shape(160, "table") == (96, 160)
    top = int(TABLE_BAND[0] * 160)
    sampler = SceneSampler("L4", seed=21)
    for i in range(24):
        scene, view = sampler.sample(), (5 * i) % NUM_VIEWS
        whole, seen_whole = square.render(scene, view)
        band, seen_band = table.render(scene, view)
        assert band.shape == (96, 160, 3)
        assert seen_band == seen_whole  # every pixel of every object lies in the band
        assert np.abs(band.astype(int) - whole[top:top + 96].astype(int)).max() <= 1
    with pytest.raises(ValueError, match="unknown framing 'wide'; valid framings: square, table"):
        TabletopRenderer(32, framing="wide")


def test_the_table_camera_matches_geometry():
    table = TabletopRenderer(128, framing="table")
    for view in (0, 5):
        for x, y in ((0.0, 0.0), (0.3, -0.2), (-0.3, 0.25)):
            table.render(one("rubiks_cube", x, y), view)
            v, u = np.nonzero(table.segmentation() == table.actor_id("rubiks_cube"))
            pu, pv = project(np.array([[x, y, 0.0285]]), view, 128, "table")[0][0]
            assert abs(u.mean() - pu) < 2 and abs(v.mean() - pv) < 2
