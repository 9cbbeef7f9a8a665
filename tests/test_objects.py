import itertools

import numpy as np
import pytest

from roep.objects import BY_CATEGORY, CATALOG, NAMES, get_object, word_index

TABLE_I = {
    "large": ["cracker_box", "cleanser", "laptop", "pitcher", "desktop_plant", "wine", "teddy_bear"],
    "medium": ["apple", "baseball", "foam_brick", "mug", "rubiks_cube", "meat_can", "coffee_can"],
    "small": ["bolt", "dice", "key", "marble", "card", "battery", "button_battery"],
}


def test_catalog_is_table_one():
    assert list(NAMES) == [n for c in ("large", "medium", "small") for n in TABLE_I[c]]
    for category, names in TABLE_I.items():
        assert list(BY_CATEGORY[category]) == names
        assert all(CATALOG[n].category == category for n in names)


@pytest.mark.parametrize("name", NAMES)
def test_category_size_rules_on_built_models(name):
    spec = CATALOG[name]
    height = spec.height  # measured on the primitives, not copied from the table
    if spec.category == "large":
        assert height >= 0.21
    elif spec.category == "medium":
        assert 0.05 <= height <= 0.14
    else:
        assert height <= 0.03


@pytest.mark.parametrize("name", NAMES)
def test_models_match_real_sizes(name):
    spec = CATALOG[name]
    extent = spec.points.max(axis=0) - spec.points.min(axis=0)
    width, depth, height = spec.size
    assert extent[2] == pytest.approx(height, rel=0.15, abs=0.002)
    # The footprint may grow by attachments (handles, spouts, a leaning screen) but not shrink.
    assert max(extent[:2]) >= 0.9 * max(width, depth)
    assert max(extent[:2]) <= 1.5 * max(width, depth)


def _signature(name):
    """Dominant colour and primitive kind (those of the largest part) and the rounded extents."""
    spec = CATALOG[name]
    volumes = [np.prod(np.ptp(p.points(), axis=0) + 1e-4) for p in spec.parts]
    main = spec.parts[int(np.argmax(volumes))]
    extent = np.ptp(spec.points, axis=0)
    return main.color, main.kind, extent


@pytest.mark.parametrize("a,b", list(itertools.combinations(NAMES, 2)))
def test_no_two_objects_share_shape_and_colour(a, b):
    colour_a, kind_a, ext_a = _signature(a)
    colour_b, kind_b, ext_b = _signature(b)
    same_colour = np.allclose(colour_a, colour_b, atol=0.1)
    same_shape = kind_a == kind_b and np.allclose(ext_a, ext_b, rtol=0.25)
    assert not (same_colour and same_shape)


def _parts_above(name, z):
    return [p for p in CATALOG[name].parts if p.points()[:, 2].min() >= z - 1e-6]


def test_recognisable_silhouettes():
    # mug: a handle part outside the body's radius
    body_r = CATALOG["mug"].parts[0].dims[0]
    assert any(np.linalg.norm(p.points()[:, :2], axis=1).max() > body_r + 0.01 for p in CATALOG["mug"].parts[1:])
    # wine: a neck narrower than the body above it
    wine = CATALOG["wine"].parts
    assert any(p.kind == "cylinder" and p.dims[0] < wine[0].dims[0] / 2 for p in _parts_above("wine", 0.2))
    # laptop: a thin tall screen above the base
    assert any(np.ptp(p.points()[:, 2]) > 0.18 for p in CATALOG["laptop"].parts)
    # plant: a pot and green foliage spheres above it
    plant = CATALOG["desktop_plant"]
    assert sum(p.kind == "sphere" for p in _parts_above("desktop_plant", 0.1)) >= 3
    assert plant.parts[0].color != plant.parts[-1].color


def test_unknown_object_is_refused():
    with pytest.raises(ValueError, match=r"unknown object 'spoon'.*valid objects: cracker_box"):
        get_object("spoon")
    with pytest.raises(ValueError, match="unknown object"):
        word_index("Marble")
    assert word_index("button_battery") == 20
