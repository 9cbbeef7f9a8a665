import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.envs import SerialEnv, check_env_specs

from roep.env import MAX_MOVES, ROEPEnv
from roep.env.roep_env import CIRCLE_LEFT, CIRCLE_RIGHT, STOP
from roep.objects import NAMES

RES = 32


@pytest.fixture()
def make_env(small_renderer):
    def make(level="L4", batch_size=4, seed=0, **kw):
        return ROEPEnv(level, batch_size=batch_size, resolution=RES, seed=seed, renderer=small_renderer, **kw)

    return make


def act(env, move, answer):
    b = env.batch_size[0]
    as_tensor = lambda v: torch.as_tensor(v, dtype=torch.int64).expand(b).clone()
    return TensorDict(move=as_tensor(move), answer=as_tensor(answer), batch_size=env.batch_size)


def test_check_env_specs(make_env):
    env = make_env()
    check_env_specs(env)

    obs = env.reset()
    assert obs["pixels"].shape == (4, 3, RES, RES) and obs["pixels"].dtype == torch.uint8
    assert obs["query"].max() < len(NAMES) and (obs["moves"] == 0).all()
    assert obs["action_mask"].all()
    assert set(obs["info"].keys()) == {"label", "kind", "view", "objects", "poses", "most_objects", "query_pixels"}
    assert "label" not in obs.keys()  # ground truth only under info


@pytest.mark.parametrize("level, most", [("L4", 2), ("L5", 3), ("L6", 4)])
def test_levels_of_more_objects_fill_the_object_slots(make_env, level, most):
    env = make_env(level, batch_size=6, seed=1)
    check_env_specs(env)
    info = env.reset()["info"]
    assert (info["most_objects"] == most).all() and info["objects"].shape == (6, 4)
    counts = (info["objects"] >= 0).sum(-1)
    assert ((counts >= 3) & (counts <= most)).all() if level != "L4" else (counts <= 2).all()
    for i, scene in enumerate(env.scenes):  # the slots hold the scene's objects, in order, then -1
        assert [NAMES[k] for k in info["objects"][i].tolist() if k >= 0] == list(scene.names)


def test_table_frames_flow_through_the_env():
    env = ROEPEnv("L4", batch_size=3, resolution=40, framing="table", seed=0)
    check_env_specs(env)
    assert env.reset()["pixels"].shape == (3, 3, 24, 40)
    with pytest.raises(ValueError, match="framing 'table' differ from resolution=40, framing='square'"):
        ROEPEnv("L4", batch_size=3, resolution=40, renderer=env.renderer)


@pytest.mark.parametrize("moves,correct,reward", [(0, True, 1.5), (0, False, -0.5), (2, True, 1.25), (2, False, -0.75)])
def test_reward_values(make_env, moves, correct, reward):
    env = make_env(batch_size=3)
    td = env.reset()
    label = td["info", "label"].long()
    for _ in range(moves):
        td = env.step(act(env, CIRCLE_RIGHT, 0))["next"]
        assert (td["reward"] == 0).all() and not td["done"].any()
    answer = label if correct else 1 - label
    out = env.step(act(env, STOP, 0).update({"answer": answer}))["next"]
    assert out["done"].all()
    assert torch.allclose(out["reward"].squeeze(-1), torch.full((3,), reward))


def test_mask_forces_stop_after_six_moves(make_env):
    env = make_env(batch_size=2)
    td = env.reset()
    for step in range(MAX_MOVES):
        assert td["action_mask"].all()
        td = env.step(act(env, CIRCLE_LEFT, 1))["next"]
    assert (td["moves"] == MAX_MOVES).all()
    assert td["action_mask"].tolist() == [[False, False, True]] * 2
    assert (td["info", "view"] == (-MAX_MOVES) % 12).all()
    out = env.step(act(env, CIRCLE_LEFT, 1))["next"]  # a masked move is taken as stop
    assert out["done"].all() and (out["moves"] == MAX_MOVES).all()
    expected = torch.where(td["info", "label"], 1.0, -1.0) + 1 / (MAX_MOVES + 2)
    assert torch.allclose(out["reward"].squeeze(-1), expected)


def test_moves_change_the_view_and_the_frame(make_env):
    env = make_env(batch_size=2)
    td = env.reset()
    right = env.step(act(env, CIRCLE_RIGHT, 0))["next"]
    assert (right["info", "view"] == 1).all() and (right["moves"] == 1).all()
    assert not torch.equal(right["pixels"], td["pixels"])
    back = env.step(act(env, CIRCLE_LEFT, 0))["next"]
    left = env.step(act(env, CIRCLE_LEFT, 0))["next"]
    assert (back["info", "view"] == 0).all() and (left["info", "view"] == 11).all()
    assert torch.equal(back["pixels"], td["pixels"]) and (left["moves"] == 3).all()


def test_partial_reset_renders_only_what_is_needed(make_env, monkeypatch):
    env = make_env(batch_size=4)
    env.reset()
    calls = []
    original = env.renderer.render
    monkeypatch.setattr(env.renderer, "render", lambda scene, view, **kw: calls.append(view) or original(scene, view, **kw))
    env.step(act(env, CIRCLE_RIGHT, 0))
    assert len(calls) == 4
    calls.clear()
    env.step(TensorDict(move=torch.tensor([STOP, CIRCLE_LEFT, STOP, STOP]), answer=torch.zeros(4, dtype=torch.int64),
                        batch_size=[4]))
    assert calls == []  # stopped elements need no frame; element 1 is back at view 0, seen this episode
    env.step(TensorDict(move=torch.tensor([STOP, CIRCLE_LEFT, STOP, STOP]), answer=torch.zeros(4, dtype=torch.int64),
                        batch_size=[4]))
    assert calls == [11]  # only element 1 sees a new view
    scenes = list(env.scenes)
    calls.clear()
    reset = torch.tensor([[True], [False], [True], [False]])
    td = env.reset(TensorDict(_reset=reset, batch_size=[4]))
    assert len(calls) == 2
    assert env.scenes[1] is scenes[1] and env.scenes[3] is scenes[3]
    assert env.scenes[0] is not scenes[0] and env.scenes[2] is not scenes[2]
    assert td["moves"].tolist()[0] == 0 and td["moves"].tolist()[2] == 0


def test_seeding(make_env):
    def rollout(seed):
        env = make_env(seed=seed)
        env.set_seed(seed)
        torch.manual_seed(0)
        return env.rollout(12, break_when_any_done=False)

    a, b, c = rollout(5), rollout(5), rollout(6)
    assert torch.equal(a["pixels"], b["pixels"]) and torch.equal(a["next", "reward"], b["next", "reward"])
    assert torch.equal(a["info", "poses"], b["info", "poses"])
    assert not torch.equal(a["info", "poses"], c["info", "poses"])


def test_serial_env_and_collector(small_renderer):
    env = SerialEnv(2, lambda: ROEPEnv("L4", batch_size=2, resolution=RES, seed=0))
    check_env_specs(env)
    env.close()
    collector = Collector(lambda: ROEPEnv("L3", batch_size=3, resolution=RES, seed=1), policy=None,
                          frames_per_batch=12, total_frames=24)
    batches = list(collector)
    collector.shutdown()
    assert len(batches) == 2 and batches[0].numel() == 12
    assert all(b["next", "done"].any() for b in batches)


@pytest.mark.parametrize("kwargs,message", [
    (dict(level="L9"), r"unknown level 'L9'; valid levels"),
    (dict(batch_size=0), "batch_size must be an integer >= 1, got 0"),
    (dict(resolution=8), "resolution must be an integer >= 16, got 8"),
    (dict(holdout_pairs=[("dice", "spoon")]), r"unknown object 'spoon'"),
    (dict(holdout_pairs=[("dice", "marble")]), "not cross-category"),
])
def test_bad_input(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ROEPEnv(**kwargs)


def test_rgb_only_frames_are_the_same_frames():
    from roep.env import TabletopRenderer

    renderer = TabletopRenderer(RES)
    fast = ROEPEnv("L3", batch_size=2, resolution=RES, seed=4, renderer=renderer, query_pixels=False).reset()
    full = ROEPEnv("L3", batch_size=2, resolution=RES, seed=4, renderer=renderer).reset()
    assert torch.equal(fast["pixels"], full["pixels"])
    assert (fast["info", "query_pixels"] == -1).all() and (full["info", "query_pixels"] >= 0).all()
