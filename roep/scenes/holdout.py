"""Cross-category object pairs and the paper's "21" and "42" holdout draws."""
from __future__ import annotations

from itertools import combinations, product
from typing import Iterable

import numpy as np

from roep.objects import BY_CATEGORY, CATALOG, get_object

Pair = tuple[str, str]
CATEGORY_PAIRS = tuple(combinations(("large", "medium", "small"), 2))  # (L, M), (L, S), (M, S)
CROSS_PAIRS: dict[tuple[str, str], tuple[Pair, ...]] = {
    cp: tuple(product(BY_CATEGORY[cp[0]], BY_CATEGORY[cp[1]])) for cp in CATEGORY_PAIRS
}  # 3 x 49 = 147 pairs
HOLDOUT_SIZES = (21, 42)


def check_pairs(pairs: Iterable) -> frozenset[frozenset[str]]:
    """Validate unordered cross-category pairs of object names; returns them as frozensets."""
    out = set()
    for pair in pairs:
        names = tuple(pair)
        if len(names) != 2:
            raise ValueError(f"a holdout pair has two object names, got {pair!r}")
        a, b = (get_object(n).name for n in names)
        if CATALOG[a].category == CATALOG[b].category:
            raise ValueError(f"holdout pair ({a!r}, {b!r}) is not cross-category (both {CATALOG[a].category}); "
                             "valid pairs join two of: large, medium, small")
        out.add(frozenset((a, b)))
    return frozenset(out)


def draw_holdout(size: int, seed: int) -> frozenset[frozenset[str]]:
    """The paper's holdout set: size/3 pairs drawn from each of the three category pairs."""
    if size not in HOLDOUT_SIZES:
        raise ValueError(f"unknown holdout size {size!r}; valid sizes: {', '.join(map(str, HOLDOUT_SIZES))}")
    rng = np.random.default_rng(seed)
    held = set()
    for cp in CATEGORY_PAIRS:
        pairs = CROSS_PAIRS[cp]
        for i in rng.choice(len(pairs), size // 3, replace=False):
            held.add(frozenset(pairs[i]))
    return frozenset(held)
