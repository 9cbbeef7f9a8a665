"""Scenes of three and four objects (levels L5 and L6, beyond the paper): which objects hide which.

A layout names, for each object of a kind, the object it hides behind from the start view (or none:
it shows whole). An occluder is of a larger category than what it hides, and a hidden object may
hide another in turn (a chain: a small object behind a medium one behind a large one). The sampler
(roep.scenes.sampler) draws the names and places them; the renderer checks the claims
(roep.env.verify).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from roep.objects import size_rank

from .geometry import Silhouette


@dataclass(frozen=True)
class Layout:
    """`objects` objects; `behind[i]` is the index of the object that hides object i from the start
    view, or None where object i shows whole. An occluder comes before what it hides."""

    behind: tuple[int | None, ...]

    def __post_init__(self):
        for i, occluder in enumerate(self.behind):
            if occluder is not None and not 0 <= occluder < i:
                raise ValueError(f"object {i} hides behind {occluder}, which must come before it")

    @property
    def objects(self) -> int:
        return len(self.behind)

    @property
    def hidden(self) -> tuple[int, ...]:
        return tuple(i for i, occluder in enumerate(self.behind) if occluder is not None)

    def sizes_fit(self, names) -> bool:
        """Whether every occluder is of a larger category than the object it hides."""
        return all(occluder is None or size_rank(names[occluder]) < size_rank(names[i])
                   for i, occluder in enumerate(self.behind))


LAYOUTS = {
    "three_visible": Layout((None, None, None)),
    "three_one_hidden": Layout((None, 0, None)),  # one behind another, the third in view
    "three_two_hidden": Layout((None, 0, 0)),  # two behind one large object
    "three_chain": Layout((None, 0, 1)),  # small behind medium behind large
    "four_visible": Layout((None, None, None, None)),
    "four_one_hidden": Layout((None, 0, None, None)),
    "four_two_hidden": Layout((None, 0, None, 2)),  # two hidden, behind two different objects
}


def hidden_indices(kind: str) -> tuple[int, ...]:
    """Which objects of a scene of `kind` its generator claims hidden from the start view."""
    if kind == "two_occluded":  # (occluder, hidden)
        return (1,)
    return LAYOUTS[kind].hidden if kind in LAYOUTS else ()


def visible_share(target: Silhouette, others) -> float:
    """Share of `target`'s silhouette that none of `others` hides (each only where it is nearer)."""
    samples = target.samples()
    nearer = [o for o in others if o.distance < target.distance
              and not (np.any(o.hi < target.lo) or np.any(o.lo > target.hi))]
    if len(samples) == 0 or not nearer:
        return 1.0
    covered = np.zeros(len(samples), dtype=bool)
    for other in nearer:
        covered |= other.contains(samples)
    return float(1.0 - covered.mean())


def claims_hold(layout: Layout, objects, max_visible: float) -> bool:
    """Whether placed (name, x, y, yaw) objects show as `layout` claims from the start view: each
    object in view whole, each hidden one with at most `max_visible` of its silhouette showing."""
    silhouettes = [Silhouette(*o) for o in objects]
    for i, occluder in enumerate(layout.behind):
        share = visible_share(silhouettes[i], silhouettes[:i] + silhouettes[i + 1:])
        if (occluder is None and share < 1.0) or (occluder is not None and share > max_visible):
            return False
    return True
