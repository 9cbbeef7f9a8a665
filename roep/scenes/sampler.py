"""Scene generation with controlled occlusion (paper section III-B, REFERENCE.md section 4).

Plain numpy: a scene is decided from object footprints, heights and silhouettes projected from the
fixed start view (view 0), without rendering. The renderer checks these claims (roep.env.verify).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from itertools import combinations
from typing import Iterable

import numpy as np

from roep.objects import CATALOG, NAMES, get_object, size_rank

from .appearance import FIXED, Appearance, appearance_rng, check_appearance, draw_appearance
from .geometry import PLACEMENT_RADIUS, TABLE_RADIUS, Silhouette, camera_pose, visible_fraction
from .holdout import Pair, check_pairs
from .layouts import LAYOUTS, claims_hold

PAPER_KINDS = ("one", "two_visible", "two_occluded")
KINDS = PAPER_KINDS + tuple(LAYOUTS)  # appended: a kind's index (the env's info.kind) stays
LEVELS = {"L1": ("one",), "L2": ("two_visible",), "L3": ("two_occluded",), "L4": PAPER_KINDS,
          "L5": tuple(k for k, layout in LAYOUTS.items() if layout.objects == 3), "L6": tuple(LAYOUTS)}
LEVEL_NAMES = {"L1": "L1-1-vis", "L2": "L2-2-vis", "L3": "L3-2-occ", "L4": "L4-overall",
               "L5": "L5-3-obj", "L6": "L6-4-obj"}
# the most objects a level's scenes hold: the prior the reasoning table and the oracle reason with
# (two objects seen in a world of at most two leave nothing to hide the query)
MOST_OBJECTS = {"L1": 2, "L2": 2, "L3": 2, "L4": 2, "L5": 3, "L6": 4}
PAIR_SETS = ("train", "holdout")
GAP = 0.005  # minimum free space between footprints, metres


@dataclass(frozen=True)
class Scene:
    """One episode's world: objects as (name, x, y, yaw) in the table frame, the query and its answer."""

    objects: tuple[tuple[str, float, float, float], ...]
    query: str
    label: bool
    kind: str
    appearance: Appearance = FIXED  # how it looks (env.appearance=random draws it per episode)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(o[0] for o in self.objects)


def check_level(level) -> str:
    if level not in LEVELS:
        raise ValueError(f"unknown level {level!r}; valid levels: {', '.join(LEVELS)}")
    return level


@dataclass
class SceneSampler:
    """Draws scenes of one curriculum level.

    holdout_pairs: cross-category pairs that never appear together in `pairs="train"` scenes; with
    `pairs="holdout"` two-object scenes use only these pairs (the paper's holdout test sets).
    occluded_max_visible: in occlusion scenes, the share of the smaller object's silhouette that may
    stay visible from the start view (the paper: "not necessarily fully occluded").
    rehearse, rehearse_share: training only: that share of the scenes drawn from another level's kinds
    (L5 and L6 rehearse L4, so that what L4 taught stays); the level's prior (MOST_OBJECTS) holds for all.
    """

    level: str
    seed: int | None = None
    holdout_pairs: Iterable = ()
    pairs: str = "train"
    occluded_max_visible: float = 0.35
    max_tries: int = 2000
    appearance: str = "fixed"  # random: each scene's looks drawn from a generator of their own (roep.scenes.appearance)
    rehearse: str | None = None
    rehearse_share: float = 0.0
    rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self):
        check_level(self.level)
        check_appearance(self.appearance)
        if self.pairs not in PAIR_SETS:
            raise ValueError(f"unknown pair set {self.pairs!r}; valid: {', '.join(PAIR_SETS)}")
        if not 0.0 <= self.occluded_max_visible < 1.0:
            raise ValueError(f"occluded_max_visible must be in [0, 1), got {self.occluded_max_visible!r}")
        if self.max_tries < 1:
            raise ValueError(f"max_tries must be >= 1, got {self.max_tries!r}")
        if self.rehearse is not None:
            check_level(self.rehearse)
        if not 0.0 <= self.rehearse_share <= 1.0:
            raise ValueError(f"rehearse_share must be in [0, 1], got {self.rehearse_share!r}")
        self.holdout_pairs = check_pairs(self.holdout_pairs)
        if self.pairs == "holdout" and not self.holdout_pairs:
            raise ValueError("pairs='holdout' needs a non-empty holdout_pairs")
        if self.pairs == "holdout" and any(kind in LAYOUTS for kind in self._kinds()):
            raise ValueError(f"pairs='holdout' draws two-object scenes; level {self.level} has three or more objects")
        self._pairs = {kind: self._allowed_pairs(kind) for kind in self._kinds() if kind in PAPER_KINDS[1:]}
        for kind, allowed in self._pairs.items():
            if not allowed:
                raise ValueError(f"level {self.level} needs {kind} scenes, but no object pair is allowed "
                                 f"(pairs={self.pairs!r}, {len(self.holdout_pairs)} pairs held out)")
        self.reseed(self.seed)

    def _kinds(self) -> tuple[str, ...]:
        """Every kind it can draw: its level's, and those of the level it rehearses."""
        return LEVELS[self.level] + (LEVELS[self.rehearse] if self.rehearse and self.rehearse_share > 0 else ())

    def reseed(self, seed: int | None) -> None:
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.looks = appearance_rng(seed)

    def _allowed_pairs(self, kind: str) -> list[Pair]:
        out = []
        for i, a in enumerate(NAMES):
            for b in NAMES[i + 1:]:
                cross = CATALOG[a].category != CATALOG[b].category
                if kind == "two_occluded" and not cross:
                    continue
                held = frozenset((a, b)) in self.holdout_pairs
                if (self.pairs == "train" and not held) or (self.pairs == "holdout" and held):
                    out.append((a, b))
        return out

    # ---- sampling ---------------------------------------------------------------------------
    def sample(self) -> Scene:
        """One scene, and with appearance="random" its looks (from their own generator: the scenes are
        those of the fixed world)."""
        scene = self._sample()
        if self.appearance == "random":
            scene = replace(scene, appearance=draw_appearance(self.looks))
        return scene

    def _sample(self) -> Scene:
        level = self.level
        if self.rehearse_share > 0 and self.rehearse and self.rng.random() < self.rehearse_share:
            level = self.rehearse  # without rehearsal the draws are those of the plain level
        kind = str(self.rng.choice(LEVELS[level]))
        if kind in LAYOUTS:
            return self._sample_layout(kind)
        for _ in range(self.max_tries):
            query = NAMES[self.rng.integers(len(NAMES))]
            label = bool(self.rng.random() < 0.5)
            names = self._choose_objects(kind, query, label)
            if names is None:  # no allowed pair fits this query and label: draw them again
                continue
            objects = self._place(kind, names)
            if objects is not None:
                return Scene(objects, query, label, kind)
        raise RuntimeError(f"could not generate a {kind} scene in {self.max_tries} tries "
                           f"(level {self.level}, pairs={self.pairs!r}, {len(self.holdout_pairs)} pairs held out)")

    def _sample_layout(self, kind: str) -> Scene:
        """A scene of three or more objects: the query and label first, then names and places for them
        until the layout's claims hold (so the query stays uniform, whatever fits the layout)."""
        layout = LAYOUTS[kind]
        query = NAMES[self.rng.integers(len(NAMES))]
        label = bool(self.rng.random() < 0.5)
        for _ in range(self.max_tries):
            names = self._layout_names(layout, query, label)
            objects = None if names is None else self._place_layout(layout, names)
            if objects is not None:
                return Scene(objects, query, label, kind)
        raise RuntimeError(f"could not generate a {kind} scene for {query!r} (label {label}) in {self.max_tries} "
                           f"tries (level {self.level}, {len(self.holdout_pairs)} pairs held out)")

    def _layout_names(self, layout, query: str, label: bool) -> tuple[str, ...] | None:
        """Distinct names for the layout's places, the query among them iff `label`, each occluder
        larger than what it hides, no held-out pair together; None where this draw fails."""
        names = [NAMES[i] for i in self.rng.choice(len(NAMES), size=layout.objects, replace=False)]
        if label and query not in names:
            names[self.rng.integers(layout.objects)] = query
        if (query in names) != label or not layout.sizes_fit(names):
            return None
        if any(frozenset(pair) in self.holdout_pairs for pair in combinations(names, 2)):
            return None
        return tuple(names)

    def _place_layout(self, layout, names: tuple[str, ...], tries: int = 100):
        """Poses for `names` as `layout` claims (hidden objects behind their occluders), or None."""
        camera = camera_pose(0)[0][:2]
        for _ in range(tries):
            placed = []
            for name, occluder in zip(names, layout.behind):
                pose = self._pose(name) if occluder is None else self._behind(placed[occluder], name, camera)
                if not (_on_table(pose) and all(_apart(pose, other) for other in placed)):
                    break
                placed.append(pose)
            else:
                if claims_hold(layout, placed, self.occluded_max_visible):
                    return tuple(placed)
        return None

    def _behind(self, occluder, name: str, camera) -> tuple[str, float, float, float]:
        """A pose for `name` just behind `occluder`, on the far side from the start camera."""
        ray = np.array(occluder[1:3]) - camera
        ray /= np.linalg.norm(ray)
        side = np.array([-ray[1], ray[0]])
        r_occ, r_hid = CATALOG[occluder[0]].footprint_radius, CATALOG[name].footprint_radius
        depth = self.rng.uniform(r_occ + r_hid + GAP, r_occ + r_hid + 0.2)
        xy = np.array(occluder[1:3]) + depth * ray + self.rng.uniform(-0.7, 0.7) * r_occ * side
        return (name, float(xy[0]), float(xy[1]), float(self.rng.uniform(-np.pi, np.pi)))

    def _choose_objects(self, kind: str, query: str, label: bool) -> tuple[str, ...] | None:
        if kind == "one":
            if label:
                return (query,)
            others = [n for n in NAMES if n != query]
            return (others[self.rng.integers(len(others))],)
        candidates = [p for p in self._pairs[kind] if (query in p) == label]
        if not candidates:
            return None
        return candidates[self.rng.integers(len(candidates))]

    def _position(self, name: str) -> tuple[float, float]:
        # Uniform in the placement disk, shrunk so that the whole footprint stays on the table.
        radius = min(PLACEMENT_RADIUS, TABLE_RADIUS - CATALOG[name].footprint_radius)
        r = radius * np.sqrt(self.rng.random())
        a = self.rng.uniform(-np.pi, np.pi)
        return r * np.cos(a), r * np.sin(a)

    def _pose(self, name: str) -> tuple[str, float, float, float]:
        x, y = self._position(name)
        return (name, float(x), float(y), float(self.rng.uniform(-np.pi, np.pi)))

    def _place(self, kind: str, names: tuple[str, ...], tries: int = 100):
        """Poses for `names` matching `kind`, or None when `tries` placements all fail."""
        if kind == "one":
            return (self._pose(names[0]),)
        if kind == "two_visible":
            a, b = names
            for _ in range(tries):
                pa, pb = self._pose(a), self._pose(b)
                if not _apart(pa, pb):
                    continue
                sa, sb = Silhouette(*pa), Silhouette(*pb)
                if visible_fraction(sa, sb) == 1.0 and visible_fraction(sb, sa) == 1.0:
                    return (pa, pb) if self.rng.random() < 0.5 else (pb, pa)
            return None
        occluder, hidden = sorted(names, key=size_rank)  # the larger category hides the smaller one
        if size_rank(occluder) == size_rank(hidden):
            raise ValueError(f"occlusion scenes need objects of different categories, got {names}")
        camera = camera_pose(0)[0][:2]
        for _ in range(tries):
            po = self._pose(occluder)
            ph = self._behind(po, hidden, camera)
            if not (_on_table(ph) and _apart(po, ph)):
                continue
            if visible_fraction(Silhouette(*ph), Silhouette(*po)) <= self.occluded_max_visible:
                return (po, ph)
        return None


def _on_table(obj) -> bool:
    name, x, y, _ = obj
    return np.hypot(x, y) <= min(PLACEMENT_RADIUS, TABLE_RADIUS - CATALOG[name].footprint_radius)


def _apart(a, b) -> bool:
    return np.hypot(a[1] - b[1], a[2] - b[2]) > CATALOG[a[0]].footprint_radius + CATALOG[b[0]].footprint_radius + GAP


def validate_scene(scene: Scene) -> Scene:
    """Raise ValueError if `scene` names unknown objects, overlaps or leaves the table."""
    for obj in scene.objects:
        get_object(obj[0])
        if not _on_table(obj):
            raise ValueError(f"object {obj[0]!r} at ({obj[1]:.3f}, {obj[2]:.3f}) is outside the placement disk")
    for i, a in enumerate(scene.objects):
        for b in scene.objects[i + 1:]:
            if not _apart(a, b):
                raise ValueError(f"objects {a[0]!r} and {b[0]!r} overlap")
    get_object(scene.query)
    return scene
