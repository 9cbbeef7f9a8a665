import collections
import time

import numpy as np
import pytest

from roep.objects import CATALOG, CATEGORIES, NAMES
from roep.scenes import CROSS_PAIRS, KINDS, LEVELS, Scene, SceneSampler, check_pairs, draw_holdout, validate_scene
from roep.scenes.geometry import PLACEMENT_RADIUS, TABLE_RADIUS, Silhouette, visible_fraction
from roep.scenes.appearance import BOUNDS, FIXED
from roep.scenes.layouts import LAYOUTS, Layout, hidden_indices, visible_share

N = 600
FEWER = 240  # L5 and L6: a scene costs about ten of the paper's levels'


@pytest.fixture(scope="module")
def samples():
    out = {}
    for level in LEVELS:
        sampler = SceneSampler(level, seed=3)
        out[level] = [sampler.sample() for _ in range(FEWER if level in ("L5", "L6") else N)]
    return out


def _rank(name):
    return CATEGORIES.index(CATALOG[name].category)


def test_scene_is_frozen_dataclass(samples):
    scene = samples["L1"][0]
    assert set(scene.__dataclass_fields__) == {"objects", "query", "label", "kind", "appearance"}
    assert scene.appearance == FIXED
    with pytest.raises(Exception):
        scene.query = "dice"
    name, x, y, yaw = scene.objects[0]
    assert isinstance(name, str) and all(isinstance(v, float) for v in (x, y, yaw))


THREE = {"three_visible", "three_one_hidden", "three_two_hidden", "three_chain"}


@pytest.mark.parametrize("level,kinds", [("L1", {"one"}), ("L2", {"two_visible"}), ("L3", {"two_occluded"}),
                                         ("L4", {"one", "two_visible", "two_occluded"}), ("L5", THREE),
                                         ("L6", THREE | {"four_visible", "four_one_hidden", "four_two_hidden"})])
def test_levels_have_their_kinds(samples, level, kinds):
    counts = collections.Counter(s.kind for s in samples[level])
    assert set(counts) == kinds and set(KINDS) >= kinds
    n = len(samples[level])
    for kind in kinds:  # 1/3 each in L4: binomial sd of the share is 0.019 at N=600 (L6: 1/7, 0.023 at 240)
        assert abs(counts[kind] / n - 1 / len(kinds)) < 0.08
    for s in samples[level]:
        assert len(s.objects) == (LAYOUTS[s.kind].objects if s.kind in LAYOUTS else 1 if s.kind == "one" else 2)


@pytest.mark.parametrize("level", ["L5", "L6"])
def test_layout_scenes_hide_what_they_claim(samples, level):
    sampler = SceneSampler(level, seed=0)
    for s in samples[level]:
        layout = LAYOUTS[s.kind]
        assert len(set(s.names)) == len(s.names) and layout.sizes_fit(s.names)
        silhouettes = [Silhouette(*o) for o in s.objects]
        for i, occluder in enumerate(layout.behind):
            others = silhouettes[:i] + silhouettes[i + 1:]
            if occluder is None:
                assert visible_share(silhouettes[i], others) == 1.0
            else:  # the larger occluder comes first and hides most of it
                assert _rank(s.names[occluder]) < _rank(s.names[i])
                assert visible_share(silhouettes[i], others) <= sampler.occluded_max_visible
    chains = [s for s in samples[level] if s.kind == "three_chain"]
    assert chains and all([_rank(n) for n in s.names] == [0, 1, 2] for s in chains)  # large, medium, small


def test_hidden_indices_and_layouts():
    assert hidden_indices("two_occluded") == (1,) and hidden_indices("two_visible") == ()
    assert hidden_indices("three_chain") == (1, 2) and hidden_indices("four_two_hidden") == (1, 3)
    assert not Layout((None, 0, 0)).sizes_fit(("cracker_box", "marble", "wine"))  # a large never hides a large
    with pytest.raises(ValueError, match="must come before it"):
        Layout((1, None))


def test_layout_levels_keep_held_out_pairs_apart():
    held = draw_holdout(42, seed=4)
    sampler = SceneSampler("L5", seed=5, holdout_pairs=held)
    for _ in range(100):
        names = sampler.sample().names
        assert not any(frozenset((a, b)) in held for a in names for b in names if a != b)
    with pytest.raises(ValueError, match="level L5 has three or more objects"):
        SceneSampler("L5", seed=5, holdout_pairs=held, pairs="holdout")


@pytest.mark.parametrize("level", LEVELS)
def test_query_uniform_and_label_balanced(samples, level):
    scenes = samples[level]
    labels = np.mean([s.label for s in scenes])
    assert abs(labels - 0.5) < 0.08
    counts = collections.Counter(s.query for s in scenes)
    assert set(counts) == set(NAMES)
    expected = len(scenes) / len(NAMES)
    chi2 = sum((counts[n] - expected) ** 2 / expected for n in NAMES)
    assert chi2 < 45.3  # the 0.1% quantile of chi-square with 20 degrees of freedom


@pytest.mark.parametrize("level", LEVELS)
def test_scene_matches_label(samples, level):
    for s in samples[level]:
        assert (s.query in s.names) == s.label


@pytest.mark.parametrize("level", LEVELS)
def test_objects_on_table_and_apart(samples, level):
    for s in samples[level]:
        validate_scene(s)
        for name, x, y, _ in s.objects:
            r = np.hypot(x, y)
            assert r <= PLACEMENT_RADIUS + 1e-9 and r + CATALOG[name].footprint_radius <= TABLE_RADIUS + 1e-9
        if len(s.objects) == 2:
            (a, xa, ya, _), (b, xb, yb, _) = s.objects
            assert np.hypot(xa - xb, ya - yb) > CATALOG[a].footprint_radius + CATALOG[b].footprint_radius
            assert a != b


def test_occlusion_scenes_are_cross_category_and_hidden(samples):
    sampler = SceneSampler("L3", seed=0)
    for s in samples["L3"]:
        occluder, hidden = s.objects
        assert _rank(occluder[0]) < _rank(hidden[0])  # the larger object hides the smaller one
        assert visible_fraction(Silhouette(*hidden), Silhouette(*occluder)) <= sampler.occluded_max_visible


def test_visible_scenes_have_no_overlap_from_start_view(samples):
    for s in samples["L2"]:
        a, b = (Silhouette(*o) for o in s.objects)
        assert visible_fraction(a, b) == 1.0 and visible_fraction(b, a) == 1.0


def test_visible_fraction_detects_a_hidden_object():
    # A marble straight behind a cracker box, seen from the start camera on the +x axis.
    box, marble = Silhouette("cracker_box", 0.1, 0.0, np.pi / 2), Silhouette("marble", -0.05, 0.0, 0.0)
    assert visible_fraction(marble, box) == 0.0
    assert visible_fraction(box, marble) == 1.0  # the farther marble hides nothing
    side = Silhouette("marble", 0.1, 0.3, 0.0)
    assert visible_fraction(side, box) == 1.0


def test_silhouette_contains_the_points_inside_one_of_its_parts():
    """Silhouette.contains tests all parts' edges in one product; a point is inside where it is inside
    one part's convex hull (matplotlib's polygon test as the reference, away from the edges)."""
    from matplotlib.path import Path
    from scipy.spatial import ConvexHull

    from roep.scenes.geometry import placed_part_points, project

    rng = np.random.default_rng(0)
    for name, view in (("cracker_box", 0), ("pitcher", 5), ("desktop_plant", 9), ("marble", 3)):
        sil = Silhouette(name, 0.05, -0.1, 0.7, view=view)
        hulls = []
        for part in placed_part_points(name, 0.05, -0.1, 0.7):
            uv, _ = project(part, view, 256, "square")
            hulls.append(Path(uv[ConvexHull(uv).vertices]))
        points = rng.uniform(sil.lo - 2, sil.hi + 2, size=(4000, 2))
        inside = sil.contains(points)
        far_from_edges = np.all([~h.contains_points(points, radius=0.02) | h.contains_points(points, radius=-0.02)
                                 for h in hulls], axis=0)
        reference = np.any([h.contains_points(points) for h in hulls], axis=0)
        assert far_from_edges.mean() > 0.95 and 0 < reference.sum() < len(points)
        assert np.array_equal(inside[far_from_edges], reference[far_from_edges]), name
        assert np.array_equal(sil.samples(), sil.samples()) and not sil.samples().flags.writeable


def test_seeding_reproduces_and_seeds_differ():
    s1, s2, s3 = SceneSampler("L4", seed=11), SceneSampler("L4", seed=11), SceneSampler("L4", seed=12)
    first = [s1.sample() for _ in range(50)]
    assert first == [s2.sample() for _ in range(50)]
    assert first != [s3.sample() for _ in range(50)]
    s1.reseed(11)
    assert [s1.sample() for _ in range(50)] == first


@pytest.mark.parametrize("size", [21, 42])
def test_holdout_draw(size):
    held = draw_holdout(size, seed=0)
    assert len(held) == size
    for cp, pairs in CROSS_PAIRS.items():
        assert len(pairs) == 49
        assert sum(frozenset(p) in held for p in pairs) == size // 3
    assert draw_holdout(size, seed=0) == held
    assert draw_holdout(size, seed=1) != held


def test_holdout_pairs_never_appear_in_training_scenes():
    held = draw_holdout(42, seed=4)
    for level in ("L2", "L3", "L4"):
        sampler = SceneSampler(level, seed=5, holdout_pairs=held)
        for _ in range(400):
            s = sampler.sample()
            assert frozenset(s.names) not in held


def test_holdout_pair_set_uses_only_held_out_pairs():
    held = draw_holdout(21, seed=2)
    for level in ("L2", "L3"):
        sampler = SceneSampler(level, seed=5, holdout_pairs=held, pairs="holdout")
        scenes = [sampler.sample() for _ in range(200)]
        assert all(frozenset(s.names) in held for s in scenes)
        assert np.mean([s.label for s in scenes]) > 0.3


def test_impossible_request_fails_fast():
    everything = [p for pairs in CROSS_PAIRS.values() for p in pairs]
    t = time.time()
    with pytest.raises(ValueError, match="no object pair is allowed"):
        SceneSampler("L3", seed=0, holdout_pairs=everything)
    assert time.time() - t < 5
    # L2 still has same-category pairs, which are never held out
    scenes = [SceneSampler("L2", seed=0, holdout_pairs=everything).sample() for _ in range(20)]
    assert all(CATALOG[s.names[0]].category == CATALOG[s.names[1]].category for s in scenes)


def test_bounded_retries(monkeypatch):
    sampler = SceneSampler("L3", seed=0, max_tries=25)
    monkeypatch.setattr(sampler, "_place", lambda kind, names: None)
    with pytest.raises(RuntimeError, match="could not generate a two_occluded scene in 25 tries"):
        sampler.sample()


@pytest.mark.parametrize("kwargs,message", [
    (dict(level="L7"), r"unknown level 'L7'; valid levels: L1, L2, L3, L4, L5, L6"),
    (dict(level="L3", holdout_pairs=[("marble", "spoon")]), r"unknown object 'spoon'; valid objects"),
    (dict(level="L3", holdout_pairs=[("marble", "dice")]), r"\('marble', 'dice'\) is not cross-category"),
    (dict(level="L3", holdout_pairs=[("marble", "dice", "wine")]), "has two object names"),
    (dict(level="L3", pairs="test"), r"unknown pair set 'test'; valid: train, holdout"),
    (dict(level="L3", pairs="holdout"), "needs a non-empty holdout_pairs"),
    (dict(level="L5", rehearse="L0", rehearse_share=0.2), r"unknown level 'L0'"),
    (dict(level="L5", rehearse="L4", rehearse_share=1.5), r"rehearse_share must be in \[0, 1\], got 1.5"),
])
def test_bad_input(kwargs, message):
    with pytest.raises(ValueError, match=message):
        SceneSampler(**kwargs)


def test_holdout_helpers_refuse_bad_values():
    with pytest.raises(ValueError, match=r"unknown holdout size 13; valid sizes: 21, 42"):
        draw_holdout(13, seed=0)
    assert check_pairs([("wine", "marble")]) == check_pairs([("marble", "wine")])


def test_validate_scene_rejects_overlap_and_unknown_objects():
    with pytest.raises(ValueError, match="overlap"):
        validate_scene(Scene((("wine", 0.0, 0.0, 0.0), ("mug", 0.01, 0.0, 0.0)), "mug", True, "two_visible"))
    with pytest.raises(ValueError, match="unknown object"):
        validate_scene(Scene((("spoon", 0.0, 0.0, 0.0),), "spoon", True, "one"))
    with pytest.raises(ValueError, match="outside the placement disk"):
        validate_scene(Scene((("dice", 0.45, 0.0, 0.0),), "dice", True, "one"))


@pytest.mark.parametrize("level", ["L4", "L5"])
def test_random_looks_are_drawn_per_seed_on_the_same_scenes(level):
    draws = []
    for seed in (21, 21, 22):
        sampler = SceneSampler(level, seed=seed, appearance="random")
        draws.append([sampler.sample() for _ in range(30)])
    assert draws[0] == draws[1]  # the seed decides the looks as it does the scenes
    assert [s.appearance for s in draws[0]] != [s.appearance for s in draws[2]]
    plain = SceneSampler(level, seed=21)
    assert all(s.objects == plain.sample().objects for s in draws[0])  # the fixed world's scenes, other looks
    assert len({s.appearance for s in draws[0]}) == 30
    for s in draws[0]:  # every value within its bounds
        for name, (low, high) in BOUNDS.items():
            value = np.atleast_1d(getattr(s.appearance, name))
            assert ((value >= low) & (value <= high)).all(), name
    with pytest.raises(ValueError, match="unknown appearance 'foggy'; valid appearances: fixed, random"):
        SceneSampler(level, appearance="foggy")


def test_rehearsal_mixes_in_the_other_levels_kinds():
    sampler = SceneSampler("L5", seed=3)
    plain = [sampler.sample() for _ in range(40)]
    unshared = SceneSampler("L5", seed=3, rehearse="L4", rehearse_share=0.0)
    assert [unshared.sample() for _ in range(40)] == plain  # no share: the plain level's very scenes
    mixed = SceneSampler("L5", seed=3, rehearse="L4", rehearse_share=0.25)
    kinds = collections.Counter(mixed.sample().kind in LEVELS["L4"] for _ in range(800))
    assert 0.19 < kinds[True] / 800 < 0.31  # about a quarter of L4's kinds, the rest L5's
