"""What a played test set scores: accuracy with its 95% interval, moves and return (the paper's),
the reasoning table's verdicts and the metrics read against them (REFERENCE.md section 5), and the
breakdown by category x label and by pixels seen. Pure functions of the played episodes
(roep.evaluation plays them)."""
from __future__ import annotations

import math

import torch
from tensordict import TensorDict

from roep.env.roep_env import STOP
from roep.modules.policies import SEEN, Seen, best_moves, oracle_target, scene_objects
from roep.objects import CATALOG, NAMES


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% confidence interval of a proportion (Wilson score interval; sane near 0 and 1)."""
    if n == 0:
        return (math.nan, math.nan)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def episode_metrics(episodes: TensorDict) -> dict[str, float]:
    correct = (episodes["answer"] == episodes["label"].long()).float()
    return {"accuracy": correct.mean().item(), "moves": episodes["moves"].float().mean().item(),
            "return": episodes["reward"].mean().item(), "episodes": len(correct)}


def table_says_move(query: str, scene: tuple, seen: Seen = SEEN, most: int = 2) -> bool:
    """The reasoning table, in a world of at most `most` objects: move iff what the answer needs is
    not seen from the start and a view shows it: the queried object, or a place the query could hide
    behind a larger object seen (the oracle's first action, roep.modules.policies.oracle_target)."""
    target = oracle_target(query, scene, 0, seen, most)
    return target is not None and any(target)


def best_first_moves(query: str, scene: tuple, seen: Seen = SEEN, most: int = 2) -> set[int] | None:
    """The first moves that show what is hidden from the start in the fewest moves, or None when
    nothing needs to be seen (the oracle's target, roep.modules.policies)."""
    best = best_moves(query, scene, 0, seen, most)
    return None if best == (STOP,) else set(best)


def query_and_scene(episodes: TensorDict, i: int) -> tuple[str, tuple, int]:
    """Episode i's query word, its scene's (name, x, y, yaw) objects and its level's most objects
    (2, the paper's world, for episodes that do not record it: a training window kept in an older
    checkpoint)."""
    most = episodes.get("most_objects", None)
    return (NAMES[int(episodes["query"][i])], scene_objects(episodes["objects"][i], episodes["poses"][i]),
            2 if most is None else int(most[i]))


def first_move_agreement(episodes: TensorDict, seen: Seen = SEEN) -> float | None:
    """The share of episodes (with a known `first_move`; -1: not recorded) whose first action
    agrees with the reasoning table: a move where it says move, stop where it says stop (the
    training curves' version of `table_agreement`, from the episodes without their steps)."""
    agree = known = 0
    for i in (episodes["first_move"] >= 0).nonzero().flatten().tolist():
        query, scene, most = query_and_scene(episodes, i)
        agree += table_says_move(query, scene, seen, most) == (int(episodes["first_move"][i]) != STOP)
        known += 1
    return agree / known if known else None


def reasoning_metrics(episodes: TensorDict, seen: Seen = SEEN) -> dict[str, float | int | None]:
    """Beyond the paper: agreement of the first move with the reasoning table, moves where none is
    needed, and whether a first move goes to the side that shows the hidden place soonest."""
    agree, idle_moves, best, first_moves = 0, [], 0, 0
    for i in range(len(episodes)):
        query, scene, most = query_and_scene(episodes, i)
        first = int(episodes["steps", "move"][i, 0])
        needed = table_says_move(query, scene, seen, most)
        agree += needed == (first != STOP)
        if not needed:
            idle_moves.append(int(episodes["moves"][i]))
        if first != STOP:
            sides = best_first_moves(query, scene, seen, most)
            if sides is not None:
                first_moves += 1
                best += first in sides
    n = len(episodes)
    return {
        "table_agreement": agree / n if n else None,
        "moves_no_move_needed": sum(idle_moves) / len(idle_moves) if idle_moves else None,
        "episodes_no_move_needed": len(idle_moves),
        "best_side_share": best / first_moves if first_moves else None,
        "episodes_moving_to_hidden": first_moves,
    }


CATEGORY_ORDER = ("large", "medium", "small")
# visible pixels of the queried object, the most the model saw of it in one view: bins (low, high)
PIXEL_BINS = ((0, 0), (1, 9), (10, 29), (30, 99), (100, None))
SEEN_PIXELS = ("steps", "info", "query_pixels")  # what collect_episodes keeps for the breakdown


def _bin_name(low: int, high: int | None) -> str:
    return f"{low}+" if high is None else (str(low) if low == high else f"{low}-{high}")


def _cell(correct: torch.Tensor, mask: torch.Tensor) -> dict:
    n = int(mask.sum())
    return {"accuracy": correct[mask].float().mean().item() if n else None, "episodes": n}


def breakdown(episodes: TensorDict) -> dict:
    """Where a model fails: accuracy by the query's category x label ("small/yes": a small object asked
    about and present), and, for present queries, by the most pixels of it seen in one view of the
    episode (`by_seen_pixels`; None where the episodes did not measure them); `small_by_seen_pixels`,
    the same for small/yes alone, says whether its looks fail because the episode stops before the
    object shows (0 px), because it shows too few pixels, or because the predictor discounts it."""
    correct = episodes["answer"] == episodes["label"].long()
    label = episodes["label"].bool()
    category = [CATALOG[NAMES[int(q)]].category for q in episodes["query"]]
    out = {"by_category_label": {}}
    for name in CATEGORY_ORDER:
        of_category = torch.tensor([c == name for c in category], dtype=torch.bool)
        for answer, present in (("yes", label), ("no", ~label)):
            out["by_category_label"][f"{name}/{answer}"] = _cell(correct, of_category & present)
    pixels = episodes.get(SEEN_PIXELS, None)
    if pixels is None or bool((pixels[episodes["steps", "mask"]] < 0).any()):
        out["by_seen_pixels"] = out["small_by_seen_pixels"] = None
        return out
    seen = torch.where(episodes["steps", "mask"], pixels, -1).max(1).values
    small = torch.tensor([c == "small" for c in category], dtype=torch.bool)
    for key, of in (("by_seen_pixels", label), ("small_by_seen_pixels", label & small)):
        out[key] = {}
        for low, high in PIXEL_BINS:
            in_bin = (seen >= low) if high is None else (seen >= low) & (seen <= high)
            out[key][_bin_name(low, high)] = _cell(correct, of & in_bin)
    return out


def worst_cells(breakdown_of_set: dict, count: int = 3, min_episodes: int = 20) -> list[str]:
    """The `count` least accurate cells of a breakdown with at least `min_episodes` episodes, as text."""
    cells = [(f"{k}", c) for k, c in breakdown_of_set["by_category_label"].items()]
    cells += [(f"present, seen {k} px", c) for k, c in (breakdown_of_set["by_seen_pixels"] or {}).items()]
    cells = sorted((c["accuracy"], k, c["episodes"]) for k, c in cells if c["episodes"] >= min_episodes)
    return [f"{k} {100 * a:.1f}% ({n})" for a, k, n in cells[:count]]


def summarize(episodes: TensorDict, seen: Seen = SEEN) -> dict:
    """A test set's figures; `seen` decides what the reasoning metrics count as seen, as it does
    for the oracle."""
    metrics = episode_metrics(episodes)
    correct = int((episodes["answer"] == episodes["label"].long()).sum())
    metrics["accuracy_ci95"] = list(wilson_interval(correct, len(episodes)))
    metrics.update(reasoning_metrics(episodes, seen))
    metrics["breakdown"] = breakdown(episodes)
    return metrics
