"""Randomised appearance (`env.appearance=random`, the paper's "randomized lighting conditions" for
sim-to-real): the lights, the table and floor colours, the small objects' colours and the camera's
height and pitch, drawn per episode within the bounds below.

Drawn from a generator of its own, seeded from the sampler's seed, so a sampler draws the very same
scenes with either setting: `L4-random` is `L4`'s test episodes in random looks (roep.scenes.testsets).
The generator's claims and the oracle are decided with the fixed camera; the renderer checks that
hidden objects stay hidden under the jitter (roep.env.verify --appearance random).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

APPEARANCES = ("fixed", "random")
TABLE_COLOR = (0.55, 0.60, 0.66)
FLOOR_COLOR = (0.36, 0.33, 0.30)

# name -> (low, high) of each drawn value, uniform; colours per channel
BOUNDS = {
    "light": (0.6, 1.4),  # intensity scale of every light, ambient and directional
    "light_tint": (0.85, 1.15),  # per channel, the lights' colour
    "light_turn": (-np.pi, np.pi),  # the directional lights turned about the vertical, radians
    "table_color": (0.25, 0.85),  # per channel
    "floor_color": (0.15, 0.60),  # per channel
    "small_tint": (0.6, 1.4),  # per channel, multiplies the small objects' colours (clipped to 1)
    "camera_height": (-0.03, 0.03),  # metres above or below the ring's 1.082 m
    "camera_pitch": (np.deg2rad(-2.0), np.deg2rad(2.0)),  # radians more or less than the 25 degrees down
}


@dataclass(frozen=True)
class Appearance:
    """How one episode looks. The defaults are the fixed world's."""

    light: float = 1.0
    light_tint: tuple[float, float, float] = (1.0, 1.0, 1.0)
    light_turn: float = 0.0
    table_color: tuple[float, float, float] = TABLE_COLOR
    floor_color: tuple[float, float, float] = FLOOR_COLOR
    small_tint: tuple[float, float, float] = (1.0, 1.0, 1.0)
    camera_height: float = 0.0
    camera_pitch: float = 0.0


FIXED = Appearance()


def check_appearance(appearance) -> str:
    if appearance not in APPEARANCES:
        raise ValueError(f"unknown appearance {appearance!r}; valid appearances: {', '.join(APPEARANCES)}")
    return appearance


def appearance_rng(seed: int | None) -> np.random.Generator:
    """The looks' own generator for a sampler seeded with `seed` (a stream apart from the scenes')."""
    return np.random.default_rng(None if seed is None else [int(seed), 0x100c5])


def draw_appearance(rng: np.random.Generator) -> Appearance:
    """One episode's looks, each value uniform within BOUNDS."""
    def one(name):
        return float(rng.uniform(*BOUNDS[name]))

    def rgb(name):
        return tuple(float(v) for v in rng.uniform(*BOUNDS[name], size=3))

    return Appearance(light=one("light"), light_tint=rgb("light_tint"), light_turn=one("light_turn"),
                      table_color=rgb("table_color"), floor_color=rgb("floor_color"), small_tint=rgb("small_tint"),
                      camera_height=one("camera_height"), camera_pitch=one("camera_pitch"))
