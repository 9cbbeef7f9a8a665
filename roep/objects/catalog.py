"""The 21 objects of the paper's Table I, modelled from primitives at real-world size.

No meshes can be had here (the YCB models are not downloadable), so each object is a handful of
coloured primitives with a recognisable silhouette. Sizes follow REFERENCE.md section 3
(width x depth x height, metres); the category rules of the paper (large >= 0.21 m tall,
medium 0.05-0.14 m, small <= 0.03 m) are asserted on these models by the tests.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from types import MappingProxyType

import numpy as np

from .primitives import (
    Part,
    box,
    capsule,
    lying_cylinder,
    quat_axis_angle,
    sphere,
    upright_cylinder,
)

CATEGORIES = ("large", "medium", "small")


@dataclass(frozen=True)
class ObjectSpec:
    name: str
    category: str
    size: tuple[float, float, float]  # real-world width, depth, height in metres
    parts: tuple[Part, ...]

    @cached_property
    def points(self) -> np.ndarray:
        """Hull points of all parts, object frame (N x 3)."""
        return np.concatenate([p.points() for p in self.parts])

    @cached_property
    def height(self) -> float:
        return float(self.points[:, 2].max())

    @cached_property  # read at every placement try of the scene generator
    def footprint_radius(self) -> float:
        """Radius of the smallest origin-centred circle that holds the object seen from above."""
        return float(np.linalg.norm(self.points[:, :2], axis=1).max())


# Colours (RGB in 0..1), named so that the models below read like a description.
RED, DARK_RED, YELLOW, WHITE, BLACK = (0.80, 0.08, 0.06), (0.45, 0.04, 0.08), (0.95, 0.80, 0.10), (0.95, 0.95, 0.93), (0.05, 0.05, 0.05)
BLUE, LIGHT_BLUE, NAVY, GREEN, DARK_GREEN = (0.10, 0.25, 0.85), (0.45, 0.75, 0.95), (0.08, 0.12, 0.40), (0.15, 0.60, 0.15), (0.05, 0.30, 0.12)
BROWN, TAN, TERRACOTTA, ORANGE, GREY = (0.40, 0.24, 0.10), (0.75, 0.55, 0.32), (0.72, 0.35, 0.20), (0.95, 0.50, 0.05), (0.30, 0.30, 0.32)
SILVER, BRASS, CREAM, PINK, SCREEN = (0.78, 0.78, 0.80), (0.80, 0.62, 0.18), (0.93, 0.88, 0.72), (0.95, 0.45, 0.55), (0.10, 0.20, 0.45)


def _cracker_box() -> tuple[Part, ...]:
    # Red box with a yellow label on both broad faces.
    return (
        box(0.16, 0.06, 0.21, RED),
        box(0.11, 0.002, 0.09, YELLOW, at=(0, 0.031, 0.12)),
        box(0.11, 0.002, 0.09, YELLOW, at=(0, -0.031, 0.12)),
    )


def _cleanser() -> tuple[Part, ...]:
    # Tall flat bottle: body, shoulder, neck and a red cap.
    return (
        box(0.10, 0.065, 0.18, LIGHT_BLUE),
        box(0.07, 0.05, 0.03, LIGHT_BLUE, at=(0.01, 0, 0.195)),
        upright_cylinder(0.014, 0.02, WHITE, at=(0.02, 0), bottom=0.21),
        upright_cylinder(0.017, 0.02, RED, at=(0.02, 0), bottom=0.23),
    )


def _laptop() -> tuple[Part, ...]:
    # Base 33 x 23 cm and a 22 cm screen hinged at the back edge, opened to 110 degrees.
    tilt = np.deg2rad(20.0)  # past vertical
    hinge_y, screen_h = -0.115, 0.22
    centre = (0.0, hinge_y - np.sin(tilt) * screen_h / 2, 0.02 + np.cos(tilt) * screen_h / 2)
    q = quat_axis_angle((1, 0, 0), tilt)  # lean back, away from +y (the keyboard side)
    front = (0.0, centre[1] + 0.006 * np.cos(tilt), centre[2] + 0.006 * np.sin(tilt))
    return (
        box(0.33, 0.23, 0.02, GREY),
        box(0.28, 0.10, 0.002, BLACK, at=(0, 0.03, 0.021)),  # keyboard
        box(0.33, 0.01, screen_h, GREY, at=centre, quat=q),
        box(0.30, 0.002, 0.19, SCREEN, at=front, quat=q),
    )


def _pitcher() -> tuple[Part, ...]:
    return (
        upright_cylinder(0.0735, 0.235, BLUE),
        box(0.03, 0.025, 0.015, BLUE, at=(0.080, 0, 0.225)),  # spout
        box(0.015, 0.02, 0.15, NAVY, at=(-0.095, 0, 0.13)),  # handle grip
        box(0.03, 0.02, 0.015, NAVY, at=(-0.08, 0, 0.2)),
        box(0.03, 0.02, 0.015, NAVY, at=(-0.08, 0, 0.06)),
    )


def _desktop_plant() -> tuple[Part, ...]:
    # Terracotta pot, dark soil, a stem and clustered foliage up to 25 cm.
    leaves = [(0.0, 0.0, 0.205, 0.045), (0.035, 0.01, 0.17, 0.035), (-0.03, 0.025, 0.165, 0.035), (0.0, -0.035, 0.16, 0.035)]
    return (
        box(0.10, 0.10, 0.10, TERRACOTTA),
        box(0.09, 0.09, 0.004, BROWN, at=(0, 0, 0.101)),
        upright_cylinder(0.008, 0.06, DARK_GREEN, bottom=0.10),
        *(sphere(r, GREEN, at=(x, y, z)) for x, y, z, r in leaves),
    )


def _wine() -> tuple[Part, ...]:
    # Dark green bottle with a cream label, a neck and a dark red foil.
    return (
        upright_cylinder(0.0375, 0.20, DARK_GREEN),
        upright_cylinder(0.0378, 0.07, CREAM, bottom=0.06),
        upright_cylinder(0.025, 0.02, DARK_GREEN, bottom=0.20),
        upright_cylinder(0.014, 0.06, DARK_GREEN, bottom=0.22),
        upright_cylinder(0.0145, 0.02, DARK_RED, bottom=0.28),
    )


def _teddy_bear() -> tuple[Part, ...]:
    return (
        sphere(0.06, BROWN, at=(0, 0, 0.075)),  # body
        sphere(0.045, BROWN, at=(0, 0, 0.165)),  # head
        sphere(0.016, BROWN, at=(0.03, 0, 0.2)),  # ears
        sphere(0.016, BROWN, at=(-0.03, 0, 0.2)),
        sphere(0.02, TAN, at=(0, 0.04, 0.155)),  # muzzle
        sphere(0.005, BLACK, at=(0, 0.06, 0.16)),  # nose
        capsule(0.018, 0.03, BROWN, at=(0.06, 0.01, 0.09), quat=quat_axis_angle((0, 1, 0), 0.8)),  # arms
        capsule(0.018, 0.03, BROWN, at=(-0.06, 0.01, 0.09), quat=quat_axis_angle((0, 1, 0), -0.8)),
        capsule(0.022, 0.025, TAN, at=(0.035, 0.04, 0.022), quat=quat_axis_angle((0, 0, 1), np.pi / 2)),  # legs
        capsule(0.022, 0.025, TAN, at=(-0.035, 0.04, 0.022), quat=quat_axis_angle((0, 0, 1), np.pi / 2)),
    )


def _apple() -> tuple[Part, ...]:
    return (
        sphere(0.0375, RED),
        upright_cylinder(0.003, 0.012, BROWN, bottom=0.072),
        box(0.018, 0.008, 0.002, GREEN, at=(0.01, 0, 0.078)),
    )


def _baseball() -> tuple[Part, ...]:
    # White ball with a red seam band.
    return (
        sphere(0.0365, WHITE),
        Part("cylinder", (0.0368, 0.0015), RED, (0, 0, 0.0365), quat_axis_angle((0, 1, 0), 0.6)),
    )


def _foam_brick() -> tuple[Part, ...]:
    return (box(0.05, 0.075, 0.05, PINK),)


def _mug() -> tuple[Part, ...]:
    # Yellow mug with a C-shaped handle.
    return (
        upright_cylinder(0.04, 0.082, YELLOW),
        upright_cylinder(0.035, 0.002, BROWN, bottom=0.081),  # coffee
        box(0.008, 0.012, 0.05, YELLOW, at=(0.058, 0, 0.041)),
        box(0.02, 0.012, 0.008, YELLOW, at=(0.048, 0, 0.062)),
        box(0.02, 0.012, 0.008, YELLOW, at=(0.048, 0, 0.020)),
    )


def _rubiks_cube() -> tuple[Part, ...]:
    # Black core with a differently coloured sticker panel on every side.
    s, t = 0.057, 0.002
    panel = s - 0.006
    return (
        box(s, s, s, BLACK),
        box(panel, panel, t, WHITE, at=(0, 0, s + t / 2)),
        box(t, panel, panel, RED, at=(s / 2 + t / 2, 0, s / 2)),
        box(t, panel, panel, ORANGE, at=(-s / 2 - t / 2, 0, s / 2)),
        box(panel, t, panel, GREEN, at=(0, s / 2 + t / 2, s / 2)),
        box(panel, t, panel, BLUE, at=(0, -s / 2 - t / 2, s / 2)),
    )


def _meat_can() -> tuple[Part, ...]:
    # Rectangular navy can with a yellow band and a silver lid.
    return (
        box(0.10, 0.05, 0.075, NAVY),
        box(0.102, 0.052, 0.025, YELLOW, at=(0, 0, 0.035)),
        box(0.095, 0.045, 0.008, SILVER, at=(0, 0, 0.079)),
    )


def _coffee_can() -> tuple[Part, ...]:
    return (
        upright_cylinder(0.051, 0.132, BROWN),
        upright_cylinder(0.0515, 0.05, BRASS, bottom=0.04),
        upright_cylinder(0.049, 0.008, SILVER, bottom=0.132),
    )


def _bolt() -> tuple[Part, ...]:
    # Lying grey bolt: 3 cm shaft and a 1.3 cm head.
    return (
        lying_cylinder(0.005, 0.03, GREY, at=(0.004, 0, 0.0065)),
        lying_cylinder(0.0065, 0.007, SILVER, at=(-0.0145, 0, 0.0065)),
    )


def _dice() -> tuple[Part, ...]:
    # White die with a black pip on top.
    return (box(0.016, 0.016, 0.016, WHITE), box(0.004, 0.004, 0.0006, BLACK, at=(0, 0, 0.0163)))


def _key() -> tuple[Part, ...]:
    return (
        upright_cylinder(0.011, 0.003, BRASS, at=(-0.0165, 0)),  # bow
        box(0.034, 0.007, 0.003, BRASS, at=(0.0105, 0, 0.0015)),  # blade
        box(0.006, 0.006, 0.003, BRASS, at=(0.024, -0.005, 0.0015)),  # bit
    )


def _marble() -> tuple[Part, ...]:
    return (sphere(0.008, BLUE),)


def _card() -> tuple[Part, ...]:
    # Orange card with a dark stripe.
    return (box(0.085, 0.054, 0.001, ORANGE), box(0.085, 0.012, 0.0004, NAVY, at=(0, 0.012, 0.0012)))


def _battery() -> tuple[Part, ...]:
    # Lying AA cell: black body, copper-coloured end, a small terminal.
    return (
        lying_cylinder(0.007, 0.036, BLACK, at=(-0.0065, 0, 0.007)),
        lying_cylinder(0.007, 0.012, BRASS, at=(0.018, 0, 0.007)),
        lying_cylinder(0.0025, 0.002, SILVER, at=(0.025, 0, 0.007)),
    )


def _button_battery() -> tuple[Part, ...]:
    return (upright_cylinder(0.010, 0.003, SILVER), upright_cylinder(0.007, 0.0004, GREY, bottom=0.003))


_MODELS = {
    # name: (category, real size w x d x h in metres, model)
    "cracker_box": ("large", (0.16, 0.06, 0.21), _cracker_box),
    "cleanser": ("large", (0.10, 0.065, 0.25), _cleanser),
    "laptop": ("large", (0.33, 0.23, 0.22), _laptop),
    "pitcher": ("large", (0.147, 0.147, 0.235), _pitcher),
    "desktop_plant": ("large", (0.10, 0.10, 0.25), _desktop_plant),
    "wine": ("large", (0.075, 0.075, 0.30), _wine),
    "teddy_bear": ("large", (0.15, 0.12, 0.22), _teddy_bear),
    "apple": ("medium", (0.075, 0.075, 0.075), _apple),
    "baseball": ("medium", (0.073, 0.073, 0.073), _baseball),
    "foam_brick": ("medium", (0.05, 0.075, 0.05), _foam_brick),
    "mug": ("medium", (0.08, 0.08, 0.082), _mug),
    "rubiks_cube": ("medium", (0.057, 0.057, 0.057), _rubiks_cube),
    "meat_can": ("medium", (0.10, 0.05, 0.083), _meat_can),
    "coffee_can": ("medium", (0.102, 0.102, 0.14), _coffee_can),
    "bolt": ("small", (0.03, 0.013, 0.013), _bolt),
    "dice": ("small", (0.016, 0.016, 0.016), _dice),
    "key": ("small", (0.055, 0.022, 0.003), _key),
    "marble": ("small", (0.016, 0.016, 0.016), _marble),
    "card": ("small", (0.085, 0.054, 0.001), _card),
    "battery": ("small", (0.05, 0.014, 0.014), _battery),
    "button_battery": ("small", (0.02, 0.02, 0.003), _button_battery),
}

CATALOG: MappingProxyType[str, ObjectSpec] = MappingProxyType(
    {name: ObjectSpec(name, cat, size, build()) for name, (cat, size, build) in _MODELS.items()}
)
NAMES: tuple[str, ...] = tuple(CATALOG)  # the query vocabulary, in Table I order; index = word id
BY_CATEGORY: MappingProxyType[str, tuple[str, ...]] = MappingProxyType(
    {c: tuple(n for n in NAMES if CATALOG[n].category == c) for c in CATEGORIES}
)


def get_object(name: str) -> ObjectSpec:
    """The spec of `name`, or a ValueError naming the valid objects."""
    try:
        return CATALOG[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown object {name!r}; valid objects: {', '.join(NAMES)}") from None


def size_rank(name: str) -> int:
    """0 for large, 1 for medium, 2 for small: a smaller rank can hide a larger one."""
    return CATEGORIES.index(get_object(name).category)


def word_index(name: str) -> int:
    get_object(name)
    return NAMES.index(name)
