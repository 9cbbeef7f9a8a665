"""learner.reward: the return the move policy learns from, and an update of the move policy that
changes its move probabilities in the direction its advantage says, for every reward option."""
import copy

import pytest
import torch

from roep.losses.roep_loss import REWARDS, ROEPLoss, internal_reward


def test_the_rewards_of_three_stops():
    p_correct, correct, moves = torch.tensor([0.3, 0.9, 0.5]), torch.tensor([False, True, True]), torch.tensor([0, 2, 6])
    latency = 1.0 / (moves + 2.0)
    expected = {"paper": torch.tensor([-1.0, 1.0, 1.0]), "probability": p_correct,
                "clipped_linear": torch.tensor([0.0, 0.4, 0.0])}  # at or below chance: nothing but the latency term
    for reward in REWARDS:
        assert torch.allclose(internal_reward(reward, p_correct, correct, moves), expected[reward] + latency), reward


@pytest.fixture(scope="module")
def played(smoke_run, small_renderer):
    """L3 episodes of the smoke curriculum's L2 model with a fresh move policy (so that it moves)."""
    from roep.checkpoint import load_agent
    from roep.env import ROEPEnv
    from roep.rollout import collect_episodes

    agent, _ = load_agent(smoke_run / "L2" / "final.pt")
    torch.manual_seed(3)
    agent.reset_move_policy()
    agent.eval()
    env = ROEPEnv("L3", batch_size=32, resolution=32, seed=5, renderer=small_renderer, query_pixels=False)
    episodes = collect_episodes(env, agent.policy(), agent.initial_memory(32))
    assert (episodes["moves"] > 0).sum() >= 8  # enough moves to score
    return agent, episodes


def move_log_probs(loss_fn: ROEPLoss, episodes) -> torch.Tensor:
    steps = episodes["steps"]
    with torch.no_grad():
        logits = loss_fn.move_logits(loss_fn.states(steps)).masked_fill(~steps["action_mask"], float("-inf"))
    return torch.log_softmax(logits, -1).gather(-1, steps["move"].unsqueeze(-1)).squeeze(-1)


@pytest.mark.parametrize("reward", REWARDS)
def test_the_update_follows_the_advantage(played, reward):
    agent, episodes = played
    agent = copy.deepcopy(agent)  # eval mode throughout: no dropout between the two measurements
    loss_fn = ROEPLoss(agent, alpha=1.0, reward=reward)
    returns = loss_fn.returns(episodes)
    if reward == "paper":
        assert torch.equal(returns, episodes["reward"])  # the environment's own reward
    else:
        assert ((returns >= 0) & (returns <= 1.5)).all() and not torch.equal(returns, episodes["reward"])
    scored = loss_fn.advantages(episodes)
    mask = episodes["steps", "mask"]
    assert scored[mask].abs().sum() > 0 and (scored[~mask] == 0).all()
    before = move_log_probs(loss_fn, episodes)
    optimizer = torch.optim.SGD(agent.actor.parameters(), lr=1e-3)  # a small step: the first-order regime
    loss_fn(episodes)["loss_actor"].backward()
    optimizer.step()
    change = (move_log_probs(loss_fn, episodes) - before)[mask]
    assert change.abs().max() > 0
    # the step raises the advantage-weighted log-probability of the moves made: the moves scored above
    # what they are compared with become likelier, those below less likely
    assert (scored[mask] * change).sum() > 0  # a sign error in the loss or its advantage fails here


def test_every_step_prediction_loss(played):
    """learner.prediction_loss=every_step: each episode's mean cross-entropy over the views it saw;
    for an episode that stopped at once it is the paper's loss after the last view."""
    agent, episodes = played
    losses = {name: ROEPLoss(agent, prediction=name, train_actor=False) for name in ("final", "every_step")}
    still = episodes[episodes["moves"] == 0]
    assert len(still) > 0
    assert torch.allclose(losses["final"](still)["loss_prediction"], losses["every_step"](still)["loss_prediction"])
    moved = episodes[episodes["moves"] > 0]
    memories = losses["final"].memories(moved["steps"])
    with torch.no_grad():
        per_step = torch.nn.functional.cross_entropy(agent.predictor[0].module(memories).transpose(1, 2),
                                                     moved["label"].long().unsqueeze(1).expand(memories.shape[:2]),
                                                     reduction="none")
    mask = moved["steps", "mask"]
    expected = torch.stack([per_step[i][mask[i]].mean() for i in range(len(moved))]).mean()
    assert torch.allclose(losses["every_step"](moved)["loss_prediction"], expected)
    assert not torch.allclose(losses["final"](moved)["loss_prediction"], expected)


def taught_episodes(smoke_run, small_renderer):
    """The smoke curriculum's L2 model with a fresh move policy, an L3 env, and 32 of its episodes acted
    by the oracle (a teacher's)."""
    from roep.checkpoint import load_agent
    from roep.env import ROEPEnv
    from roep.modules import mover
    from roep.rollout import collect_episodes

    agent, _ = load_agent(smoke_run / "L2" / "final.pt")
    torch.manual_seed(3)
    agent.reset_move_policy()
    agent.eval()
    env = ROEPEnv("L3", batch_size=32, resolution=32, seed=5, renderer=small_renderer, query_pixels=False)
    return agent, env, collect_episodes(env, agent.policy(mover("oracle", agent)), agent.initial_memory(32))


def test_imitation_moves_the_policy_towards_the_teachers_moves(smoke_run, small_renderer):
    """learner.teacher: an update on the oracle's episodes raises the move policy's probability of the
    oracle's moves and leaves the rest of the model to the prediction loss."""
    from roep.env.roep_env import STOP
    from roep.modules.policies import oracle_moves
    from roep.rollout import collect_episodes

    agent, env, taught = taught_episodes(smoke_run, small_renderer)
    assert (taught["moves"] > 0).sum() >= 8 and (taught["moves"] == 0).sum() >= 1  # it moves, and not always
    loss_fn = ROEPLoss(agent)
    before = move_log_probs(loss_fn, taught)
    optimizer = torch.optim.SGD(agent.parameters(), lr=1e-2)
    loss = loss_fn.imitation(taught)
    loss.backward()
    assert all(p.grad is None for p in agent.memory.parameters())  # the memory is detached
    optimizer.step()
    mask = taught["steps", "mask"]
    assert (move_log_probs(loss_fn, taught) - before)[mask].mean() > 0
    assert loss_fn.imitation(taught) < loss
    # learner.imitation: the oracle's labels for the states of any episodes; where it acted itself,
    # they are the moves it made
    assert torch.equal(oracle_moves(taught)[mask], taught["steps", "move"][mask])
    played = collect_episodes(env, agent.policy(), agent.initial_memory(32))
    labels = oracle_moves(played)
    assert (labels[~played["steps", "mask"]] == STOP).all() and labels[played["steps", "mask"]].ne(
        played["steps", "move"][played["steps", "mask"]]).any()  # the policy's own moves are not all the oracle's
