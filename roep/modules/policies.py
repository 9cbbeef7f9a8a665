"""Move rules: the paper's three baselines and our ground-truth oracle.

Each writes `move` into the tensordict, like the learned actor; the baselines share the agent's
network for prediction, so only the prediction path is trained with them.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np
import torch
from torch import nn
from tensordict.nn import TensorDictModule

from roep.choices import POLICIES
from roep.env.roep_env import CIRCLE_LEFT, CIRCLE_RIGHT, MAX_MOVES, STOP, VIEW_DELTA
from roep.objects import CATALOG, NAMES, size_rank
from roep.scenes.geometry import NUM_VIEWS, Silhouette, camera_pose, visible_fraction

@dataclass(frozen=True)
class Seen:
    """What the oracle and the reasoning metrics count as seeing an object from a view: at least
    `share` of its silhouette unoccluded, and at least `pixels` of it showing in a frame `resolution`
    pixels wide, or, for an object that never shows that many, `of_largest` of the most it shows
    unoccluded from any of the 12 views (so a small object is looked at from near enough; 0 turns
    the pixel floor off); for an object that nothing hides from the view, `clear_of_largest` of it
    where that is set (None: `of_largest`)."""

    share: float = 0.5
    pixels: int = 40
    of_largest: float = 0.8
    resolution: int = 256  # the model's frames (profile.resolution): pixels scale with its square
    clear_of_largest: float | None = None

    def at(self, resolution: int) -> "Seen":
        """The same rule for frames `resolution` pixels wide."""
        return replace(self, resolution=int(resolution))


SEEN = Seen()  # evaluate.py's seen_share / seen_pixels / seen_of_largest defaults, at the checkpoint's resolution


class Passive(nn.Module):
    """Stop at once."""

    def forward(self, moves):
        return torch.full_like(moves, STOP)


class RandomMoves(nn.Module):
    """Uniform over the allowed moves (stop included): 1.82 moves on average with at most 6."""

    def forward(self, action_mask):
        # drawn from the CPU's generator on every device: the same moves on a GPU as on the CPU
        return torch.multinomial(action_mask.float().cpu(), 1).squeeze(-1).to(action_mask.device)


class Exhaustive(nn.Module):
    """circle_left until the sixth move, then stop."""

    def forward(self, moves):
        return torch.where(moves < MAX_MOVES, CIRCLE_LEFT, STOP)


@lru_cache(maxsize=4096)
def silhouette(obj: tuple, view: int) -> Silhouette:
    """The silhouette of a placed (name, x, y, yaw) object from `view`: each object of a scene is the
    target of one test and the occluder in the others, so it is projected once (read-only)."""
    return Silhouette(*obj, view=view)


@lru_cache(maxsize=4096)
def largest_pixels(obj: tuple, resolution: int) -> float:
    """The most pixels a placed object covers, unoccluded, from any of the 12 views."""
    return max(silhouette(obj, v).pixels(resolution) for v in range(NUM_VIEWS))


def seen_from(target, others, view: int, seen: Seen = SEEN) -> bool:
    """Whether `others` leave enough of `target` showing from `view` for it to count as `seen`."""
    target = tuple(target)
    sil = silhouette(target, view)
    share = min((visible_fraction(sil, silhouette(tuple(o), view)) for o in others), default=1.0)
    if share < seen.share or not seen.pixels:  # the pixel floor's 12 views only where it can decide
        return share >= seen.share
    showing = share * sil.pixels(seen.resolution)
    if showing >= seen.pixels:  # above the floor whatever the most it ever shows
        return True
    of_largest = seen.of_largest if share < 1.0 or seen.clear_of_largest is None else seen.clear_of_largest
    return showing >= min(seen.pixels, of_largest * largest_pixels(target, seen.resolution))


class Sight(Sequence):
    """Whether each of the 12 views shows one object of a scene, decided for a view when it is first
    read: the oracle mostly asks about the view it stands at and the next few, not all twelve."""

    def __init__(self, target: tuple, others: tuple, seen: Seen):
        self.target, self.others, self.seen = target, others, seen
        self._views: dict[int, bool] = {}

    def __len__(self) -> int:
        return NUM_VIEWS

    def __getitem__(self, view: int) -> bool:
        if not 0 <= view < NUM_VIEWS:
            raise IndexError(view)
        if view not in self._views:
            self._views[view] = seen_from(self.target, self.others, view, self.seen)
        return self._views[view]


@lru_cache(maxsize=4096)
def visibility(query: str, objects: tuple, seen: Seen = SEEN) -> tuple[Sight, ...]:
    """For each object of the scene, then for each object larger than the query a probe of the
    query's size hidden just behind it from the start view (a place the query could hide), which
    of the 12 views show it."""
    rows = [Sight(o, tuple(p for p in objects if p is not o), seen) for o in objects]
    for occluder in (o for o in objects if size_rank(o[0]) < size_rank(query)):
        ray = np.array(occluder[1:3]) - camera_pose(0)[0][:2]
        ray /= np.linalg.norm(ray)
        depth = CATALOG[occluder[0]].footprint_radius + CATALOG[query].footprint_radius + 0.01
        probe = (query, *(np.array(occluder[1:3]) + depth * ray).tolist(), 0.0)
        rows.append(Sight(probe, tuple(objects), seen))
    return tuple(rows)


class AnyOf(Sequence):
    """The views that show at least one of several targets: the oracle goes to the nearest."""

    def __init__(self, targets: list[Sequence[bool]]):
        self.targets = targets

    def __len__(self) -> int:
        return NUM_VIEWS

    def __getitem__(self, view: int) -> bool:
        if not 0 <= view < NUM_VIEWS:
            raise IndexError(view)
        return any(target[view] for target in self.targets)


def scene_objects(objects: torch.Tensor, poses: torch.Tensor) -> tuple:
    """A scene's (name, x, y, yaw) objects from the env's `info` tensors of one batch element."""
    return tuple((NAMES[int(k)], *map(float, p)) for k, p in zip(objects, poses) if k >= 0)


def moves_to_see(target: Sequence[bool], view: int) -> dict[int, int]:
    """For circle_right and circle_left, the moves from `view` to the first view that shows `target`."""
    return {move: next(k for k in range(1, NUM_VIEWS) if target[(view + delta * k) % NUM_VIEWS])
            for move, delta in VIEW_DELTA.items()}


def oracle_target(query: str, objects: tuple, view: int, seen: Seen = SEEN, most: int = 2) -> AnyOf | None:
    """The views that show what must still be seen before answering, or None to answer now.

    The reasoning table with perfect perception, in a world of at most `most` objects (the level's
    prior, roep.scenes.MOST_OBJECTS): the queried object, while it is on the table and hidden;
    otherwise, while fewer than `most` objects are seen and one of them is larger than the query
    (it could hide the query), the objects not seen from here, or where every object is seen, the
    places behind those larger ones. With at most two objects: the place behind the only object
    seen, when it is larger than the query.
    """
    rows = visibility(query, objects, seen)
    names = [o[0] for o in objects]
    if query in names:
        target = rows[names.index(query)]
        return None if target[view] else AnyOf([target])
    shown = [i for i in range(len(objects)) if rows[i][view]]
    larger = [i for i in range(len(objects)) if size_rank(names[i]) < size_rank(query)]
    hiders = [i for i in shown if i in larger]
    if len(shown) >= most or not hiders:
        return None  # every object the world holds is seen, or nothing seen could hide the query
    unseen = [rows[i] for i in range(len(objects)) if i not in shown]
    places = [rows[len(objects) + larger.index(i)] for i in hiders]  # each probe's row follows the objects'
    targets = unseen or [place for place in places if not place[view]]
    return AnyOf(targets) if targets else None


def best_moves(query: str, objects: tuple, view: int, seen: Seen = SEEN, most: int = 2) -> tuple[int, ...]:
    """The oracle's equally good actions from `view`: (STOP,) when nothing is left to see (or no view
    shows it), else the sides that show it in the fewest moves, circle_right first."""
    target = oracle_target(query, objects, view, seen, most)
    if target is None or not any(target):
        return (STOP,)
    steps = moves_to_see(target, view)
    return tuple(move for move in (CIRCLE_RIGHT, CIRCLE_LEFT) if steps[move] == min(steps.values()))


def oracle_move(query: str, objects: tuple, view: int, seen: Seen = SEEN, most: int = 2) -> int:
    """The oracle's action from `view`: the first of its best moves (circle_right on a tie)."""
    return best_moves(query, objects, view, seen, most)[0]


def best_moves_of(query, moves, view, objects, poses, most, seen: Seen = SEEN) -> list[tuple[int, ...]]:
    """Per batch row of `info` tensors: the oracle's best moves from where it stands (best_moves), and
    only STOP once it has made MAX_MOVES."""
    return [(STOP,) if moves[i] >= MAX_MOVES else
            best_moves(NAMES[int(query[i])], scene_objects(objects[i], poses[i]), int(view[i]), seen, int(most[i]))
            for i in range(len(moves))]


class Oracle(nn.Module):
    """Ground truth from `info`: moves only while the queried object could be hidden from the current
    view, towards the side that shows the hiding place in fewer moves; evaluation only. `seen`: how
    much of an object must show for it to count as seen."""

    def __init__(self, seen: Seen = SEEN):
        super().__init__()
        self.seen = seen

    def forward(self, query, moves, view, objects, poses, most_objects):
        best = best_moves_of(query, moves, view, objects, poses, most_objects, self.seen)
        return torch.tensor([first for first, *_ in best], dtype=moves.dtype, device=moves.device).reshape(moves.shape)


def best_moves_at_real_steps(episodes, seen: Seen = SEEN) -> tuple[torch.Tensor, torch.Tensor, list[tuple[int, ...]]]:
    """The episodes' real steps (episode i, step k) and the oracle's best moves at each, from where
    they stood."""
    steps = episodes["steps"]
    i, k = steps["mask"].nonzero().unbind(1)
    return i, k, best_moves_of(episodes["query"][i], k, steps["view"][i, k], episodes["objects"][i],
                               episodes["poses"][i], episodes["most_objects"][i], seen)


def oracle_moves(episodes, seen: Seen = SEEN) -> torch.Tensor:
    """[B, T]: the oracle's move at every real step of `episodes`, from where they stood (STOP on
    padding): a teacher's labels for the states a policy reaches by itself."""
    mask = episodes["steps", "mask"]
    i, k, best = best_moves_at_real_steps(episodes, seen)
    labels = torch.full(mask.shape, STOP, dtype=torch.int64, device=mask.device)
    labels[i, k] = torch.tensor([first for first, *_ in best], dtype=torch.int64, device=mask.device)
    return labels


def mover(policy: str, agent, seen: Seen = SEEN) -> TensorDictModule:
    """The move rule for `policy` (one of POLICIES); `seen` sets what the oracle counts as seen."""
    if policy not in POLICIES:
        raise ValueError(f"unknown policy {policy!r}; valid policies: {', '.join(POLICIES)}")
    if policy == "learned":
        return agent.actor
    if policy == "passive":
        return TensorDictModule(Passive(), in_keys=["moves"], out_keys=["move"])
    if policy == "random":
        return TensorDictModule(RandomMoves(), in_keys=["action_mask"], out_keys=["move"])
    if policy == "exhaustive":
        return TensorDictModule(Exhaustive(), in_keys=["moves"], out_keys=["move"])
    return TensorDictModule(Oracle(seen), out_keys=["move"], in_keys=[
        "query", "moves", ("info", "view"), ("info", "objects"), ("info", "poses"), ("info", "most_objects")])
