import math

import pytest
import torch
from tensordict.nn import InteractionType, set_interaction_type

from roep.env import MAX_MOVES, ROEPEnv
from roep.env.roep_env import CIRCLE_LEFT, STOP
from roep.choices import CLASSIFIER_FUSIONS
from roep.losses import ROEPLoss
from roep.modules import Agent, Backbone, MemoryCell, mover
from roep.modules import perception
from roep.modules.policies import SEEN, RandomMoves, oracle_target
from roep.objects import NAMES
from roep.rollout import collect_episodes

RES = 32


@pytest.fixture(scope="module")
def agent():
    torch.manual_seed(0)
    return Agent("random", input_size=RES)


def weights_for(fusion, named_weights):
    return named_weights if fusion in CLASSIFIER_FUSIONS else "random"


@pytest.fixture()
def env(small_renderer):
    return ROEPEnv("L3", batch_size=6, resolution=RES, seed=0, renderer=small_renderer)


def groups(agent):
    return {"head": agent.head, "embedding": agent.embedding, "memory": agent.memory, "predictor": agent.predictor,
            "actor": agent.actor, "baseline": agent.baseline}


def test_shapes_and_frozen_backbone(agent, env):
    td = env.reset().set("memory", agent.initial_memory(6))
    out = agent.policy()(td)
    assert out["features"].shape == (6, 128, RES // 8, RES // 8)
    assert out["visual"].shape == (6, 256) and out["word"].shape == (6, 10) and out["memory"].shape == (6, 256)
    assert out["answer_logits"].shape == (6, 2) and out["value"].shape == (6, 1) and out["move"].shape == (6,)
    agent.train()
    assert not agent.backbone.module.training and agent.head.module.training
    assert not any(p.requires_grad for p in agent.backbone.parameters())


def test_backbone_resizes_to_input_size():
    pixels = torch.randint(0, 255, (2, 3, 40, 40), dtype=torch.uint8)
    assert Backbone("random", input_size=64)(pixels).shape == (2, 128, 8, 8)
    # a table frame (profile.framing=table) keeps its aspect: input_size is the width
    wide = torch.randint(0, 255, (2, 3, 24, 40), dtype=torch.uint8)
    backbone = Backbone("random", input_size=80)
    assert backbone(wide).shape == (2, 128, 6, 10)
    resized = torch.nn.functional.interpolate(wide.float(), size=(48, 80), mode="bilinear", antialias=True)
    assert torch.allclose(backbone(wide), backbone(resized.round().clamp(0, 255).to(torch.uint8)), atol=0.5)


def test_memory_cell_formula():
    cell = MemoryCell()
    v, w, m = torch.randn(3, 256), torch.randn(3, 10), torch.randn(3, 256)
    expected = torch.relu(m @ cell.recurrent.weight.T + torch.cat([v, w], -1) @ cell.inputs.weight.T + cell.inputs.bias)
    assert torch.allclose(cell(v, w, m), expected, atol=1e-6)
    assert cell.recurrent.weight.shape == (256, 256) and cell.inputs.weight.shape == (256, 266)


def test_action_mask_and_greedy_moves(agent, env):
    td = env.reset().set("memory", agent.initial_memory(6))
    td["action_mask"] = torch.tensor([[False, False, True]] * 6)
    for _ in range(5):
        assert (agent.policy()(td.clone())["move"] == STOP).all()
    td["action_mask"][:] = True
    with set_interaction_type(InteractionType.DETERMINISTIC):
        out = agent.policy()(td.clone())
        assert torch.equal(out["move"], out["move_logits"].argmax(-1))


def test_stop_when_sure_stops_greedy_episodes_only_where_the_predictor_is_sure(env):
    """acting.stop_when_sure: acting greedily, a step whose answer is likelier than the value stops;
    one below it acts by the greedy rule; sampled moves (training) are never changed; 1.0 adds nothing."""
    from roep.modules.agent import StopWhenSure

    assert len(Agent("random", input_size=RES).actor.module) == 2  # no gate at 1.0
    gate = StopWhenSure(0.9)
    moves = torch.tensor([[2.0, 1.0, 0.0], [2.0, 1.0, 0.0]])
    answers = torch.tensor([[3.0, 0.0], [0.5, 0.0]])  # p = 0.95 and 0.62 of the likelier answer
    made, memory = torch.tensor([0, 0]), torch.zeros(2, 4)
    with set_interaction_type(InteractionType.DETERMINISTIC):
        gated = gate(moves, answers, made, memory)
        assert torch.equal(StopWhenSure(0.9, sure_from=1)(moves, answers, made, memory), moves)  # not at the start view
        assert StopWhenSure(0.9, sure_from=1)(moves, answers, made + 1, memory)[0].argmax().item() == STOP
    assert gated[0].argmax().item() == STOP and torch.equal(gated[1], moves[1])
    with set_interaction_type(InteractionType.RANDOM):
        assert torch.equal(gate(moves, answers, made, memory), moves)
    torch.manual_seed(0)
    agent = Agent("random", input_size=RES, greedy_moves="move_or_stop", stop_when_sure=0.5).eval()
    td = env.reset().set("memory", agent.initial_memory(6))
    with set_interaction_type(InteractionType.DETERMINISTIC):
        assert (agent.policy()(td.clone())["move"] == STOP).all()  # every answer is likelier than 0.5
    with pytest.raises(ValueError, match=r"stop_when_sure=0.3 is not valid; it must be in \[0.5, 1.0\]"):
        Agent("random", input_size=RES, stop_when_sure=0.3)


@pytest.mark.parametrize("fusion", perception.FUSIONS)
@pytest.mark.parametrize("move_input", ["memory", "memory_visual"])
def test_gradient_routing(fusion, move_input, env, named_weights):
    """Each loss alone reaches exactly the parameters the paper says it trains, whatever the head and
    whatever the move policy reads (the visual vector too is detached for it)."""
    torch.manual_seed(0)
    agent = Agent(weights_for(fusion, named_weights), input_size=RES, fusion=fusion, move_input=move_input)
    agent.eval()
    episodes = collect_episodes(env, agent.policy(), agent.initial_memory(6))
    agent.train()
    reaches = {"loss_prediction": {"head", "embedding", "memory", "predictor"},
               "loss_actor": {"actor"}, "loss_baseline": {"baseline"}}
    for key, expected in reaches.items():
        agent.zero_grad(set_to_none=True)
        ROEPLoss(agent, alpha=1.0, beta=1.0)(episodes)[key].backward()
        touched = {name for name, module in groups(agent).items()
                   if any(p.grad is not None and p.grad.abs().sum() > 0 for p in module.parameters())}
        assert touched == expected, key
        assert all(p.grad is None for p in agent.backbone.parameters())


def test_move_policy_reading_the_visual_vector(env, named_weights):
    """move_input=memory_visual: the move policy and its baseline read [m_t, v_t]; the loss recomputes
    the very move probabilities the agent acted with, and they change with v_t alone."""
    torch.manual_seed(0)
    agent = Agent(named_weights, input_size=RES, fusion="detect_inventory", move_input="memory_visual").eval()
    assert agent.actor[0].in_keys == ["memory", "visual"] and agent.baseline.in_keys == ["memory", "visual"]
    episodes = collect_episodes(env, agent.policy(), agent.initial_memory(6), keep=("move_log_prob",))
    steps, loss_fn = episodes["steps"], ROEPLoss(agent)
    states = loss_fn.states(steps)
    assert states["visual"].shape == (6, MAX_MOVES + 1, 3 * (16 + 48 + 1) + len(NAMES))
    log_probs = torch.log_softmax(loss_fn.move_logits(states).masked_fill(~steps["action_mask"], float("-inf")), -1)
    acted = log_probs.gather(-1, steps["move"].unsqueeze(-1)).squeeze(-1)
    mask = steps["mask"]
    assert torch.allclose(acted[mask], steps["move_log_prob"][mask], atol=1e-5)
    blind = states.clone().set("visual", torch.zeros_like(states["visual"]))
    assert not torch.allclose(loss_fn.move_logits(blind)[mask], loss_fn.move_logits(states)[mask])
    assert not torch.allclose(loss_fn.values(blind)[mask], loss_fn.values(states)[mask])
    with pytest.raises(ValueError, match="move_input='view' is not valid; valid choices: memory, memory_visual"):
        Agent("random", input_size=RES, move_input="view")


def test_loss_values(agent, env):
    agent.eval()
    episodes = collect_episodes(env, agent.policy(), agent.initial_memory(6))
    losses = ROEPLoss(agent, alpha=0.5, beta=2.0)(episodes)
    assert set(losses.keys()) == {"loss_prediction", "loss_actor", "loss_baseline", "loss_entropy"}
    assert losses["loss_entropy"].item() == 0  # no entropy bonus unless asked (the paper has none)
    assert 0.3 < losses["loss_prediction"].item() < 1.5  # near log(2) for an untrained predictor
    assert losses["loss_baseline"].item() > 0
    half = ROEPLoss(agent, alpha=0.25, beta=1.0)(episodes)
    assert torch.allclose(half["loss_actor"] * 2, losses["loss_actor"]) and torch.allclose(half["loss_baseline"] * 2, losses["loss_baseline"])
    bonus = ROEPLoss(agent, alpha=0.5, beta=2.0, entropy=0.1)(episodes)
    entropy = -bonus["loss_entropy"].item() / (0.5 * 0.1)  # mean entropy of the move distribution
    assert 0 < entropy <= math.log(3) + 1e-6
    bonus["loss_entropy"].backward()  # finite gradients although masked moves have log-probability -inf
    grads = [p.grad for p in agent.actor.parameters() if p.grad is not None]
    assert grads and all(torch.isfinite(g).all() for g in grads)
    agent.zero_grad()
    fixed = ROEPLoss(agent, train_actor=False)(episodes)
    assert fixed["loss_actor"].item() == 0 and fixed["loss_baseline"].item() == 0
    assert torch.allclose(fixed["loss_prediction"], losses["loss_prediction"])


def test_rollout_records_whole_episodes(agent, env):
    episodes = collect_episodes(env, agent.policy(mover("random", agent)), agent.initial_memory(6))
    steps = episodes["steps"]
    assert steps.shape == (6, MAX_MOVES + 1)
    assert torch.equal(steps["mask"].sum(1), episodes["moves"] + 1)  # one step per move plus the stop
    assert (episodes["reward"].abs() >= 0.5).all()  # +-1 plus 1/(T+2) <= 1/2: never 0


def test_baselines_move_rules(agent, small_renderer):
    env = ROEPEnv("L4", batch_size=8, resolution=RES, seed=1, renderer=small_renderer)
    passive = collect_episodes(env, agent.policy(mover("passive", agent)), agent.initial_memory(8))
    assert (passive["moves"] == 0).all()
    exhaustive = collect_episodes(env, agent.policy(mover("exhaustive", agent)), agent.initial_memory(8))
    assert (exhaustive["moves"] == MAX_MOVES).all()
    assert (exhaustive["steps", "move"][:, :MAX_MOVES] == CIRCLE_LEFT).all()
    assert (env._view == (-MAX_MOVES) % 12).all()


def test_random_moves_average():
    torch.manual_seed(0)
    rule, moves = RandomMoves(), torch.zeros(4000, dtype=torch.long)
    active = torch.ones(4000, dtype=torch.bool)
    for _ in range(MAX_MOVES + 1):
        mask = torch.ones(4000, 3, dtype=torch.bool)
        mask[moves >= MAX_MOVES, :2] = False
        move = rule(mask)
        stepping = active & (move != STOP)
        moves += stepping
        active &= move != STOP
    assert 1.72 < moves.float().mean().item() < 1.92  # 2 (1 - (2/3)^6) = 1.82


def test_oracle_moves_only_when_needed(agent, small_renderer):
    for level, expect_moves in (("L2", False), ("L3", True)):
        env = ROEPEnv(level, batch_size=12, resolution=128, seed=3)  # small objects need the pixels
        eps = collect_episodes(env, agent.policy(mover("oracle", agent)), agent.initial_memory(12))
        hidden_present = torch.tensor([s.query in s.names and s.query == s.names[-1] for s in env.scenes])
        if not expect_moves:
            # both objects in view: the oracle moves only where its rule wants a small object seen
            # from nearer (roep.modules.policies.Seen), which few L2 scenes need
            seen = SEEN.at(128)
            wants = torch.tensor([bool((t := oracle_target(s.query, s.objects, 0, seen)) and any(t)) for s in env.scenes])
            assert torch.equal(eps["moves"] > 0, wants) and (~wants).sum() >= 9
        else:
            assert hidden_present.any()
            assert (eps["moves"][hidden_present] >= 1).all()
            # when the hidden query was on the table, the oracle stops where it can see it
            assert (env._query_pixels[hidden_present] > 0).float().mean() >= 0.9


def test_unknown_policy_and_weights():
    with pytest.raises(ValueError, match="unknown policy 'greedy'; valid policies: learned, passive"):
        mover("greedy", None)
    with pytest.raises(ValueError, match="is not valid; valid choices: auto, imagenet, random or an existing weights file"):
        Backbone("imagenet21k")
