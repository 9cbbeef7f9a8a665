"""evaluate.py and roep.evaluation: fixed test sets, intervals, reasoning-table metrics, determinism."""
import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from conftest import run_cli
from roep.choices import NEVER_NAMED
from roep.config import MAX_SEED, STAGE_ORDER
from roep.env import ROEPEnv
from roep.env.roep_env import CIRCLE_LEFT, CIRCLE_RIGHT, MAX_MOVES, STOP, VIEW_DELTA
from roep.evaluation import eval_path
from roep.metrics import best_first_moves, table_says_move, wilson_interval
from roep.modules.policies import oracle_move, oracle_target
from roep.scenes.geometry import NUM_VIEWS
from roep.scenes.layouts import LAYOUTS, claims_hold
from roep.scenes.testsets import TEST_SETS, check_test_sets, seed_of_test_set, split_validation
from roep.bookkeeping import stage_seed
from roep.modules.policies import SEEN, Seen
from roep.scenes import SceneSampler


def test_wilson_interval():
    lo, hi = wilson_interval(50, 100)
    assert lo == pytest.approx(0.4038, abs=1e-3) and hi == pytest.approx(0.5962, abs=1e-3)
    lo, hi = wilson_interval(10, 10)
    assert hi == 1.0 and lo == pytest.approx(0.7225, abs=1e-3)


def test_test_seeds_never_meet_training_seeds():
    from roep.scenes.testsets import RANDOM_SETS

    tests = {seed_of_test_set(name) for name in TEST_SETS}
    assert len(tests) == len(TEST_SETS) - len(RANDOM_SETS)  # a random-looking set plays its plain set's scenes
    highest_training = stage_seed(MAX_SEED - 1, STAGE_ORDER[-1])
    assert min(tests) > highest_training
    assert len({stage_seed(s, st) for s in range(50) for st in STAGE_ORDER}) == 50 * len(STAGE_ORDER)


def test_different_seeds_give_different_scenes():
    def scenes(seed):
        sampler = SceneSampler("L4", seed=seed)
        return [sampler.sample() for _ in range(20)]

    assert scenes(stage_seed(0, "L4")) == scenes(stage_seed(0, "L4"))
    assert scenes(stage_seed(0, "L4")) != scenes(stage_seed(1, "L4"))
    assert scenes(stage_seed(0, "L4")) != scenes(seed_of_test_set("L4"))
    assert scenes(seed_of_test_set("L4-validation")) != scenes(seed_of_test_set("L4"))


def test_validation_sets_keep_the_test_sets_seeds():
    # a set added later must not move an earlier one's seed: the committed results name them
    assert [seed_of_test_set(n) for n in ("L1", "L4", "L3-holdout")] == [10**9, 10**9 + 3, 10**9 + 7]
    assert check_test_sets(["L4-validation"], "none") == ("L4-validation",)
    assert check_test_sets(["L2-validation", "L3-holdout"], "21") == ("L2-validation", "L3-holdout")
    with pytest.raises(ValueError, match="unknown test set 'L7-validation'; valid test sets: L1, L2"):
        check_test_sets(["L7-validation"], "none")
    # written apart, so that choosing a setting on them never replaces the test figures
    assert split_validation(["L3-validation", "L4-validation"]) and not split_validation(["L4"])
    with pytest.raises(ValueError, match="mixes validation and test sets; evaluate L4-validation apart"):
        split_validation(["L4", "L4-validation"])
    assert eval_path("run/L4/final.pt", None, "learned", validation=True).name == "eval_validation.json"
    assert eval_path("run/L4/final.pt", "oracle", "learned", validation=True).name == "eval_oracle_validation.json"
    assert eval_path("run/L4/final.pt", "learned", "learned").name == "eval.json"


def test_reasoning_table():
    alone = (("cracker_box", 0.0, 0.0, 0.0),)
    assert table_says_move("marble", alone)  # one Large seen, query Small: look behind it
    assert table_says_move("apple", alone)  # query Medium
    assert not table_says_move("laptop", alone)  # query Large: nothing Large hides behind it
    assert not table_says_move("cracker_box", alone)
    assert not table_says_move("cracker_box", (("marble", 0.0, 0.0, 0.0),))  # one Small seen
    apart = (("cracker_box", -0.2, 0.25, 0.0), ("apple", 0.2, -0.25, 0.0))
    assert not table_says_move("marble", apart)  # two objects seen: there are no more
    sampler = SceneSampler("L3", seed=3)
    scene = next(s for s in iter(sampler.sample, None) if s.label)
    sides = best_first_moves(scene.query, scene.objects)
    if table_says_move(scene.query, scene.objects):
        assert sides and sides <= {CIRCLE_LEFT, CIRCLE_RIGHT}
    assert best_first_moves("cracker_box", alone) is None


def test_reasoning_table_for_more_objects():
    """In a world of at most `most` objects the table looks while fewer are seen and a larger one
    seen could hide the query; at most two objects, it gives the paper's table (above)."""
    three = (("cracker_box", -0.2, 0.25, 0.0), ("apple", 0.2, -0.25, 0.0), ("mug", -0.25, -0.2, 0.0))
    assert claims_hold(LAYOUTS["three_visible"], three, 0.35)  # all three in view from the start
    assert not table_says_move("marble", three, most=3)  # three seen of at most three
    assert table_says_move("marble", three, most=4)  # a fourth could hide behind any of them
    assert best_first_moves("marble", three, most=4) <= {CIRCLE_LEFT, CIRCLE_RIGHT}
    assert not table_says_move("laptop", three, most=4)  # nothing seen hides a large object
    assert table_says_move("mug", three, most=3) is False  # the query itself in view
    # a marble behind the box, the apple in view: the unseen marble must be seen, whatever is asked
    hidden = (("cracker_box", 0.1, 0.0, np.pi / 2), ("marble", -0.05, 0.0, 0.0), ("apple", 0.2, -0.3, 0.0))
    assert claims_hold(LAYOUTS["three_one_hidden"], hidden, 0.35)
    assert table_says_move("dice", hidden, most=3) and table_says_move("marble", hidden, most=3)
    assert not table_says_move("dice", hidden[:1] + hidden[2:], most=2)  # two seen of at most two
    view, moves = 0, 0  # the oracle walks round until the marble shows, then stops
    while (move := oracle_move("dice", hidden, view, most=3)) != STOP:
        view, moves = (view + VIEW_DELTA[move]) % NUM_VIEWS, moves + 1
    assert 1 <= moves <= MAX_MOVES and oracle_target("dice", hidden, view, most=3) is None


def test_random_sets_are_the_plain_episodes_in_random_looks():
    from roep.scenes.testsets import RANDOM_SETS, appearance_of_test_set, default_test_sets

    for name, plain in RANDOM_SETS.items():
        assert seed_of_test_set(name) == seed_of_test_set(plain) and TEST_SETS[name] == TEST_SETS[plain]
        assert appearance_of_test_set(name) == "random" and appearance_of_test_set(plain) == "fixed"
    assert default_test_sets("none") == ("L1", "L2", "L3", "L4")  # the paper's, until a model trains on L5
    assert default_test_sets("none", "L5")[4:] == ("L5", "L6", "L4-random", "L5-random")


def test_holdout_sets_need_a_holdout_model():
    assert check_test_sets(["L1", "L3-holdout"], "21") == ("L1", "L3-holdout")
    with pytest.raises(ValueError, match="need a model trained with a holdout"):
        check_test_sets(["L3-holdout"], "none")


def test_eval_json_of_the_curriculum(smoke_run):
    report = json.loads((smoke_run / "L4" / "eval.json").read_text())
    assert list(report["test_sets"]) == ["L1", "L2", "L3", "L4"] and report["test_episodes"] == 16
    assert (report["seen_share"], report["seen_pixels"], report["seen_of_largest"]) == (SEEN.share, SEEN.pixels, SEEN.of_largest)
    for name, r in report["test_sets"].items():
        lo, hi = r["accuracy_ci95"]
        assert lo <= r["accuracy"] <= hi and r["episodes"] == 16 and r["seed"] == seed_of_test_set(name)
        assert 0.0 <= r["table_agreement"] <= 1.0
        assert r["episodes_no_move_needed"] <= 16
    holdout = json.loads((smoke_run.parent / "learned-holdout_21-seed1" / "L4" / "eval.json").read_text())
    assert list(holdout["test_sets"]) == ["L1", "L2-training", "L3-training", "L2-holdout", "L3-holdout"]
    assert holdout["test_sets"]["L3-holdout"]["pairs"] == "holdout"


def test_oracle_agrees_with_the_reasoning_table(smoke_run):
    report = json.loads((smoke_run / "L4" / "eval_oracle.json").read_text())
    assert report["policy"] == "oracle" and report["trained_policy"] == "learned"
    for r in report["test_sets"].values():
        assert r["table_agreement"] >= 0.9
        assert r["best_side_share"] in (None, 1.0)  # it always takes the shorter way round
    assert report["test_sets"]["L3"]["moves"] > 0


def test_evaluation_is_deterministic_and_paired(smoke_run, tmp_path):
    """reproduce evaluated every model together; evaluate.py alone gives the very same numbers."""
    earlier = json.loads((smoke_run / "L2" / "eval.json").read_text())["test_sets"]["L3"]
    copy = tmp_path / "L2" / "final.pt"
    copy.parent.mkdir()
    copy.write_bytes((smoke_run / "L2" / "final.pt").read_bytes())
    proc = run_cli("evaluate.py", f"checkpoint={copy.parent}", "test_sets=[L3]", timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    again = json.loads((copy.parent / "eval.json").read_text())["test_sets"]["L3"]
    assert again == earlier
    assert "L3" in proc.stdout and "accuracy" in proc.stdout and "worst:" in proc.stdout


def test_validation_sets_are_written_apart_from_the_test_figures(smoke_run, tmp_path):
    """A setting chosen on the validation sets (python -m roep.sweep) never replaces eval.json."""
    copy = tmp_path / "L4" / "final.pt"
    copy.parent.mkdir()
    copy.write_bytes((smoke_run / "L4" / "final.pt").read_bytes())
    (copy.parent / "eval.json").write_text((smoke_run / "L4" / "eval.json").read_text())
    test = (copy.parent / "eval.json").read_text()
    proc = run_cli("evaluate.py", f"checkpoint={copy}", "test_sets=[L4-validation]", "episodes=4", timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (copy.parent / "eval.json").read_text() == test
    report = json.loads((copy.parent / "eval_validation.json").read_text())
    assert list(report["test_sets"]) == ["L4-validation"]
    assert report["test_sets"]["L4-validation"]["seed"] == seed_of_test_set("L4-validation") != seed_of_test_set("L4")
    assert report["test_sets"]["L4-validation"]["level"] == "L4"


def test_models_played_together_share_frames_and_keep_their_own_episodes(small_renderer):
    from roep.evaluation import Player, SharedViews, run_together
    from roep.modules import Agent, mover

    agents = [Agent(weights="random", input_size=32) for _ in range(2)]
    movers = ["exhaustive", "random"]

    def players(renderer):
        return [Player(a, a.policy(mover(m, a)), ROEPEnv("L3", batch_size=4, resolution=32, seed=5, renderer=renderer,
                                                        query_pixels=False)) for a, m in zip(agents, movers)]

    alone = [run_together([p], 8, seed=3)[0][0] for p in players(small_renderer)]
    shared = SharedViews(small_renderer)
    together = [played for played, _ in run_together(players(shared), 8, shared=shared, seed=3)]
    for a, b in zip(alone, together):
        assert torch.equal(a["answer"], b["answer"]) and torch.equal(a["moves"], b["moves"])
        assert torch.equal(a["steps", "view"], b["steps", "view"])
    assert together[0]["moves"].eq(6).all() and together[1]["moves"].float().mean() < 6
    assert shared.memo.reused > 0 and not shared.frames  # cleared after the last batch
    assert all(a.backbone.module.memo is None for a in agents)


def test_random_baseline_alone_equals_its_evaluation_beside_the_others(smoke_run, tmp_path):
    from roep.evaluation import evaluate_checkpoint

    run = smoke_run.parent / "random-holdout_none-seed0" / "L4"
    earlier = json.loads((run / "eval.json").read_text())["test_sets"]
    copy = tmp_path / "final.pt"
    copy.write_bytes((run / "final.pt").read_bytes())
    report, _ = evaluate_checkpoint(copy, list(earlier), progress=False)
    assert report["test_sets"] == earlier and report["test_sets"]["L4"]["moves"] > 0


def test_breakdown_by_category_label_and_seen_pixels():
    from tensordict import TensorDict

    from roep.metrics import breakdown, worst_cells
    from roep.objects import NAMES

    q = [NAMES.index("cracker_box"), NAMES.index("marble"), NAMES.index("marble"), NAMES.index("marble")]
    label = torch.tensor([True, True, True, False])
    answer = torch.tensor([1, 0, 1, 0])  # right, wrong, right, right
    mask = torch.tensor([[True, False], [True, True], [True, True], [True, False]])
    pixels = torch.tensor([[400, 0], [0, 3], [0, 50], [0, 0]])  # the most seen in one view: 400, 3, 50, 0
    episodes = TensorDict(query=torch.tensor(q), label=label, answer=answer,
                          steps=TensorDict(mask=mask, info=TensorDict(query_pixels=pixels, batch_size=[4, 2]),
                                           batch_size=[4, 2]), batch_size=[4])
    cells = breakdown(episodes)
    assert cells["by_category_label"]["large/yes"] == {"accuracy": 1.0, "episodes": 1}
    assert cells["by_category_label"]["small/yes"] == {"accuracy": 0.5, "episodes": 2}
    assert cells["by_category_label"]["small/no"] == {"accuracy": 1.0, "episodes": 1}
    assert cells["by_category_label"]["medium/no"] == {"accuracy": None, "episodes": 0}
    seen = cells["by_seen_pixels"]
    assert list(seen) == ["0", "1-9", "10-29", "30-99", "100+"]
    assert seen["1-9"] == {"accuracy": 0.0, "episodes": 1} and seen["30-99"] == {"accuracy": 1.0, "episodes": 1}
    assert seen["100+"] == {"accuracy": 1.0, "episodes": 1} and seen["0"]["episodes"] == 0  # absent ones not counted
    assert worst_cells(cells, count=2, min_episodes=1) == ["present, seen 1-9 px 0.0% (1)", "small/yes 50.0% (2)"]
    small = cells["small_by_seen_pixels"]  # the two present marbles, not the cracker box
    assert small["1-9"] == {"accuracy": 0.0, "episodes": 1} and small["30-99"] == {"accuracy": 1.0, "episodes": 1}
    assert sum(c["episodes"] for c in small.values()) == 2
    unmeasured = episodes.clone()
    unmeasured["steps", "info", "query_pixels"] = torch.full((4, 2), -1)
    assert breakdown(unmeasured)["by_seen_pixels"] is None and breakdown(unmeasured)["small_by_seen_pixels"] is None


def test_eval_json_breaks_failures_down(smoke_run):
    report = json.loads((smoke_run / "L4" / "eval.json").read_text())
    for r in report["test_sets"].values():
        cells = r["breakdown"]["by_category_label"]
        assert len(cells) == 6 and sum(c["episodes"] for c in cells.values()) == r["episodes"]
        present = sum(c["episodes"] for k, c in cells.items() if k.endswith("/yes"))
        assert sum(c["episodes"] for c in r["breakdown"]["by_seen_pixels"].values()) == present


def test_seen_share_decides_what_counts_as_seen():
    """evaluate.py seen_share=S: the oracle (and the reasoning metrics) count a partly hidden object
    as seen only once a share S of its silhouette shows."""
    from roep.modules.policies import oracle_target
    from roep.scenes.geometry import Silhouette, visible_fraction

    sampler = SceneSampler("L3", seed=3)
    for _ in range(2000):
        scene = sampler.sample()
        occluder, hidden = scene.objects
        share = visible_fraction(Silhouette(*hidden, view=0), Silhouette(*occluder, view=0))
        if scene.label and scene.query == hidden[0] and 0.1 < share < 0.3:
            break
    else:
        pytest.fail("no L3 scene with a partly hidden queried object")
    little, much = Seen(0.05, 0), Seen(0.5, 0)
    assert oracle_target(scene.query, scene.objects, 0, little) is None  # enough of it shows: answer now
    assert oracle_target(scene.query, scene.objects, 0, much) is not None  # too little: go and look
    assert table_says_move(scene.query, scene.objects, much) and not table_says_move(scene.query, scene.objects, little)


def test_seen_pixels_is_a_floor_counted_in_the_models_frames():
    """seen_pixels=P: a partly hidden object counts as seen only once P of its pixels show at the
    checkpoint's resolution; an object that never shows P counts once seen_of_largest of the most it
    shows from any view does."""
    from roep.modules.policies import seen_from, silhouette
    from roep.scenes.geometry import NUM_VIEWS, visible_fraction

    sampler = SceneSampler("L3", seed=5)
    for _ in range(2000):
        scene = sampler.sample()
        occluder, hidden = scene.objects
        sil = silhouette(tuple(hidden), 0)
        share = visible_fraction(sil, silhouette(tuple(occluder), 0))
        if 0.2 < share < 0.8 and sil.pixels(160) * share > 20:
            break
    else:
        pytest.fail("no L3 scene with a partly hidden object of more than 20 visible pixels")
    showing = share * sil.pixels(160)
    assert seen_from(hidden, [occluder], 0, Seen(0.05, int(showing) - 1, resolution=160))
    assert not seen_from(hidden, [occluder], 0, Seen(0.05, int(showing) + 1, resolution=160))
    assert seen_from(hidden, [occluder], 0, Seen(0.05, int(showing) + 1, resolution=320))  # 4x the pixels at 320 px
    assert sil.pixels(320) == pytest.approx(4 * sil.pixels(160))

    alone = tuple(occluder)
    sizes = [silhouette(alone, v).pixels(160) for v in range(NUM_VIEWS)]
    near, far = sizes.index(max(sizes)), sizes.index(min(sizes))
    never = Seen(1.0, pixels=int(max(sizes)) + 100, of_largest=1.0, resolution=160)  # more than it ever shows
    assert sizes[far] < max(sizes)
    assert seen_from(alone, [], near, never) and not seen_from(alone, [], far, never)
    assert seen_from(alone, [], far, Seen(1.0, never.pixels, sizes[far] / max(sizes) - 1e-6, 160))
    # clear_of_largest: the share for an object nothing hides, alone here
    assert seen_from(alone, [], far, replace(never, clear_of_largest=sizes[far] / max(sizes) - 1e-6))
    fraction = showing / max(silhouette(tuple(hidden), v).pixels(160) for v in range(NUM_VIEWS))
    strict = Seen(0.05, int(showing) + 1, of_largest=fraction + 1e-6, resolution=160)
    assert not seen_from(hidden, [occluder], 0, strict)  # partly hidden: the strict share still decides
    assert not seen_from(hidden, [occluder], 0, replace(strict, clear_of_largest=0.0))


def test_the_oracles_views_are_decided_on_first_reading_as_if_all_at_once():
    """visibility() decides a view of a row only when it is read (the oracle mostly reads the view it
    stands at); whatever the order, each view's answer is seen_from's for that view."""
    from roep.modules.policies import oracle_move, seen_from, visibility
    from roep.scenes.geometry import NUM_VIEWS

    sampler, seen = SceneSampler("L4", seed=9), Seen(0.5, 40, 0.8, 160)
    moved = 0
    for _ in range(40):
        scene = sampler.sample()
        moved += oracle_move(scene.query, scene.objects, 0, seen) != STOP
        rows = visibility(scene.query, scene.objects, seen)
        assert len(rows) >= len(scene.objects)
        for k, (obj, row) in enumerate(zip(scene.objects, rows)):
            others = [o for j, o in enumerate(scene.objects) if j != k]
            assert len(row) == NUM_VIEWS and list(row)[::-1] == [row[v] for v in reversed(range(NUM_VIEWS))]
            assert tuple(row) == tuple(seen_from(obj, others, v, seen) for v in range(NUM_VIEWS))
        with pytest.raises(IndexError):
            rows[0][NUM_VIEWS]
    assert 0 < moved < 40  # scenes where the oracle moves and scenes where it does not


def test_seen_defaults_are_the_evaluate_configs():
    from roep.config import EvaluateConfig

    assert (EvaluateConfig.seen_share, EvaluateConfig.seen_pixels, EvaluateConfig.seen_of_largest) == (
        SEEN.share, SEEN.pixels, SEEN.of_largest)


def test_first_move_agreement_counts_recorded_first_actions():
    from tensordict import TensorDict

    from roep.metrics import first_move_agreement, table_says_move
    from roep.objects import word_index
    from roep.scenes import SceneSampler

    scenes = [SceneSampler(level, seed=4).sample() for level in ("L3", "L3", "L1", "L1")]
    needed = [table_says_move(s.query, s.objects) for s in scenes]
    objects, poses = torch.full((4, 2), -1), torch.zeros(4, 2, 3)
    for i, s in enumerate(scenes):
        for j, (name, x, y, yaw) in enumerate(s.objects):
            objects[i, j], poses[i, j] = word_index(name), torch.tensor([x, y, yaw])
    first = torch.tensor([CIRCLE_LEFT if needed[0] else STOP, STOP if needed[1] else CIRCLE_LEFT, STOP, -1])
    episodes = TensorDict(query=torch.tensor([word_index(s.query) for s in scenes]), objects=objects, poses=poses,
                          first_move=first, batch_size=[4])
    assert needed[2] is False  # one object: nothing to look behind
    assert first_move_agreement(episodes) == pytest.approx(2 / 3)  # right, wrong, right; the -1 is not counted
    assert first_move_agreement(episodes[3:]) is None


def test_an_interrupted_evaluation_goes_on_from_the_next_test_set(smoke_run, tmp_path, monkeypatch):
    """Each finished test set is kept (eval.partial.json) until eval.json is written: run again, an
    interrupted evaluation plays only the rest, and gives the numbers of one uninterrupted run."""
    import roep.evaluation as evaluation

    run = smoke_run.parent / "random-holdout_none-seed0" / "L4"
    earlier = json.loads((run / "eval.json").read_text())["test_sets"]
    copy = tmp_path / "final.pt"
    copy.write_bytes((run / "final.pt").read_bytes())
    played, real = [], evaluation.run_together

    def interrupted_after_one(players, episodes, desc=None, **kw):
        if played:
            raise KeyboardInterrupt
        played.append(desc)
        return real(players, episodes, desc, **kw)

    monkeypatch.setattr(evaluation, "run_together", interrupted_after_one)
    with pytest.raises(KeyboardInterrupt):
        evaluation.evaluate_checkpoint(copy, ["L1", "L3"], progress=True)
    partial = evaluation.partial_path(tmp_path / "eval.json")
    assert not (tmp_path / "eval.json").exists() and list(json.loads(partial.read_text())["test_sets"]) == ["L1"]

    def counted(players, episodes, desc=None, **kw):
        played.append(desc)
        return real(players, episodes, desc, **kw)

    monkeypatch.setattr(evaluation, "run_together", counted)
    report, _ = evaluation.evaluate_checkpoint(copy, ["L1", "L3"], progress=True)
    assert played == ["L1", "L3"]  # L1 once, before the interruption
    assert report["test_sets"] == {name: earlier[name] for name in ("L1", "L3")}
    assert not partial.exists()
    # an evaluation with other settings (here the seen rule) plays the kept test sets again
    played.clear()
    monkeypatch.setattr(evaluation, "run_together", interrupted_after_one)
    with pytest.raises(KeyboardInterrupt):
        evaluation.evaluate_checkpoint(copy, ["L1", "L3"], progress=True)
    monkeypatch.setattr(evaluation, "run_together", counted)
    report, _ = evaluation.evaluate_checkpoint(copy, ["L1", "L3"], progress=True, seen=Seen(0.9, 40))
    assert played == ["L1", "L1", "L3"] and report["seen_share"] == 0.9 and not partial.exists()


def test_move_or_stop_moves_where_the_wish_to_move_is_split_between_the_sides():
    """acting.greedy_moves=move_or_stop: stop unless both moves together are likelier, then the likelier
    side. It moves wherever argmax moves, to the same side, and also where argmax stops only because
    the moves' probability is split (0.3 / 0.3 / 0.4)."""
    from torchrl.modules import MaskedCategorical

    from roep.modules.agent import MoveOrStop

    probs = torch.tensor([[0.3, 0.3, 0.4], [0.1, 0.2, 0.7], [0.2, 0.5, 0.3]])
    everywhere = torch.ones(3, 3, dtype=torch.bool)
    assert MoveOrStop(logits=probs.log(), mask=everywhere).deterministic_sample.tolist() == [CIRCLE_LEFT, STOP,
                                                                                              CIRCLE_RIGHT]
    no_moves_left = torch.tensor([[False, False, True]])  # after the last move only stopping is allowed
    assert MoveOrStop(logits=probs[:1].log(), mask=no_moves_left).deterministic_sample.item() == STOP
    logits = torch.randn(2000, 3, generator=torch.Generator().manual_seed(0))
    mask = torch.ones(2000, 3, dtype=torch.bool)
    argmax = MaskedCategorical(logits=logits, mask=mask).deterministic_sample
    ours = MoveOrStop(logits=logits, mask=mask).deterministic_sample
    assert torch.equal(ours[argmax != STOP], argmax[argmax != STOP])
    assert (ours != STOP).sum() > (argmax != STOP).sum()


def test_the_greedy_move_rule_is_recorded_and_another_one_evaluates_again(smoke_run, tmp_path):
    """eval.json records the greedy move rule; an evaluation by another rule is not fresh (the
    reproduction and train.py play it again), the checkpoint's own acting group is the default."""
    import roep.evaluation as evaluation
    from roep.checkpoint import load_agent

    copy = tmp_path / "final.pt"
    copy.write_bytes((smoke_run / "L4" / "final.pt").read_bytes())
    agent = load_agent(copy)[0]
    assert agent.greedy_moves == "move_or_stop" and agent.stop_when_sure == 0.99  # smoke acts by acting=ours
    report, out = evaluation.evaluate_checkpoint(copy, ["L3"], progress=False, greedy_moves="argmax",
                                                 stop_when_sure=1.0, stop_when_sure_from=0, stop_when_named=NEVER_NAMED)
    assert report["greedy_moves"] == "argmax" == json.loads(out.read_text())["greedy_moves"]
    assert evaluation.is_fresh(out, copy, {"greedy_moves": "argmax"})
    assert not evaluation.is_fresh(out, copy, {"greedy_moves": "move_or_stop"})
    ours, _ = evaluation.evaluate_checkpoint(copy, ["L3"], progress=False, stop_when_sure=1.0, stop_when_sure_from=0,
                                             stop_when_named=NEVER_NAMED)
    assert ours["greedy_moves"] == "move_or_stop" and evaluation.is_fresh(out, copy, {"greedy_moves": "move_or_stop"})
    assert report["test_sets"]["L3"]["moves"] <= ours["test_sets"]["L3"]["moves"]
    # stop_when_sure: recorded the same way; a sure predictor stops episodes the rule alone goes on with
    assert ours["stop_when_sure"] == 1.0 and evaluation.is_fresh(out, copy, {"stop_when_sure": 1.0})
    sure, _ = evaluation.evaluate_checkpoint(copy, ["L3"], progress=False, stop_when_sure=0.5, stop_when_sure_from=0,
                                             stop_when_named=NEVER_NAMED)
    assert sure["stop_when_sure"] == 0.5 and not evaluation.is_fresh(out, copy, {"stop_when_sure": 1.0})
    assert sure["test_sets"]["L3"]["moves"] == 0  # at 0.5 the predictor is always sure enough, so it never looks
    late, _ = evaluation.evaluate_checkpoint(copy, ["L3"], progress=False, stop_when_sure=0.5, stop_when_sure_from=1)
    assert late["stop_when_sure_from"] == 1 and late["stop_when_named"] == NEVER_NAMED
    assert late["test_sets"]["L3"]["moves"] <= 1  # after one move it is sure enough
    assert evaluation.is_fresh(out, copy, {"stop_when_sure": 0.5, "stop_when_sure_from": 1})
    assert not evaluation.is_fresh(out, copy, {"stop_when_sure": 0.5, "stop_when_sure_from": 0})


def test_a_checkpoint_acts_by_its_runs_acting_group():
    """checkpoint_acting reads the run's acting group; a run from before the groups had its settings in
    the profile (roep.checkpoint.grouped_config), where an absent one was the ungated default of then."""
    from omegaconf import OmegaConf

    from conftest import ROOT
    from roep.checkpoint import checkpoint_acting, grouped_config, load_agent

    ours = dict(OmegaConf.load(ROOT / "conf" / "acting" / "ours.yaml"))
    assert checkpoint_acting({"config": {"acting": ours}}) == ours
    ungated = {"stop_when_sure": 1.0, "stop_when_sure_from": 0, "stop_when_named": NEVER_NAMED}
    old = {"profile": {"name": "mine", "greedy_moves": "move_or_stop", "stop_when_sure": 0.9}}
    assert checkpoint_acting({"config": grouped_config(old)}) == {**ungated, "greedy_moves": "move_or_stop",
                                                                  "stop_when_sure": 0.9}
    with pytest.raises(TypeError, match="load_agent: no acting setting 'stop_when'; valid: greedy_moves, stop_when_sure"):
        load_agent("unread.pt", stop_when=0.9)


def test_a_tag_names_the_eval_file_and_leaves_the_models_own(smoke_run, tmp_path):
    """evaluate.py tag=NAME (the ablation's rows): eval_NAME.json, acting as told; eval.json is not touched."""
    import roep.evaluation as evaluation

    copy = tmp_path / "final.pt"
    copy.write_bytes((smoke_run / "L4" / "final.pt").read_bytes())
    own, own_path = evaluation.evaluate_checkpoint(copy, ["L3"], progress=False)
    before = own_path.read_bytes()
    report, out = evaluation.evaluate_checkpoint(copy, ["L3"], progress=False, tag="argmax", greedy_moves="argmax")
    assert out.name == "eval_argmax.json" and report["greedy_moves"] == "argmax" != own["greedy_moves"]
    assert own_path.read_bytes() == before
    job = evaluation.EvalJob(copy, ["L3"], acting={"greedy_moves": "argmax"}, tag="argmax")
    assert job.out == out and evaluation.is_fresh(out, copy, job.acting)
