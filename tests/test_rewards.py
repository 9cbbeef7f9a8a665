"""profile.reward: the return the move policy learns from, and an update of the move policy that
changes its move probabilities in the direction its advantage says, for every reward option."""
import copy

import pytest
import torch

from roep.losses.roep_loss import ADVANTAGES, REWARDS, ROEPLoss, internal_reward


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
        logits = loss_fn.agent.actor[0].module(loss_fn.memories(steps)).masked_fill(~steps["action_mask"], float("-inf"))
    return torch.log_softmax(logits, -1).gather(-1, steps["move"].unsqueeze(-1)).squeeze(-1)


@pytest.mark.parametrize("advantage", ADVANTAGES)
@pytest.mark.parametrize("reward", REWARDS)
def test_the_update_follows_the_advantage(played, reward, advantage):
    agent, episodes = played
    agent = copy.deepcopy(agent)  # eval mode throughout: no dropout between the two measurements
    loss_fn = ROEPLoss(agent, alpha=1.0, reward=reward, advantage=advantage)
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
    """profile.prediction_loss=every_step: each episode's mean cross-entropy over the views it saw;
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
    """profile.teacher: an update on the oracle's episodes raises the move policy's probability of the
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
    # profile.imitation: the oracle's labels for the states of any episodes; where it acted itself,
    # they are the moves it made
    assert torch.equal(oracle_moves(taught)[mask], taught["steps", "move"][mask])
    played = collect_episodes(env, agent.policy(), agent.initial_memory(32))
    labels = oracle_moves(played)
    assert (labels[~played["steps", "mask"]] == STOP).all() and labels[played["steps", "mask"]].ne(
        played["steps", "move"][played["steps", "mask"]]).any()  # the policy's own moves are not all the oracle's


def test_a_stricter_teacher_looks_longer(played):
    """profile.teacher_seen_pixels: the teacher's and the imitation targets' pixel floor for seeing an
    object (null: evaluate.py's rule, at the profile's resolution); raised, the oracle labels more of
    the same states with a move."""
    from omegaconf import OmegaConf

    from roep.env.roep_env import STOP
    from roep.learner import teacher_seen
    from roep.modules.policies import SEEN, Seen, oracle_moves

    profile = OmegaConf.create({"resolution": 32, "teacher_seen_pixels": None})
    assert teacher_seen(profile) == SEEN.at(32)
    profile.teacher_seen_pixels = 400
    assert teacher_seen(profile) == Seen(SEEN.share, 400, SEEN.of_largest, 32)
    _, episodes = played
    mask = episodes["steps", "mask"]
    lenient = oracle_moves(episodes, teacher_seen(OmegaConf.create({"resolution": 32, "teacher_seen_pixels": 0})))
    strict = oracle_moves(episodes, teacher_seen(profile))
    assert (strict[mask] != STOP).sum() > (lenient[mask] != STOP).sum()


def test_more_imitation_steps_fit_the_teacher_closer_and_train_the_move_policy_only(smoke_run, small_renderer):
    """profile.imitation_steps: after its usual update on an imitated batch, the learner takes that many
    more steps of the imitation loss alone; the move policy ends nearer the teacher's moves, and the
    rest of the model is what the usual update made it."""
    from omegaconf import OmegaConf

    from roep.learner import ReinforceLearner

    agent, _, taught = taught_episodes(smoke_run, small_renderer)
    stage = OmegaConf.create({"alpha": 1.0, "beta": 1.0, "entropy": 0.0})
    profile = OmegaConf.create({"advantage": "baseline", "reward": "paper", "prediction_loss": "final", "move_states": "training",
                                "replay_updates": 0, "episodes_per_update": 32, "resolution": 32,
                                "teacher_seen_pixels": None})
    optim = OmegaConf.create({"lr": 1e-3, "actor_lr": 5e-3})
    learned = {}
    for steps in (0, 4):
        model = copy.deepcopy(agent)
        meta = {"explore": 0.0, "actor_warmup": 0, "teacher": 32, "imitation": 1.0, "imitation_steps": steps}
        learner = ReinforceLearner(model, stage, profile, optim, "learned", meta)
        torch.manual_seed(0)
        learner.imitate(taught)
        model.eval()
        with torch.no_grad():
            learned[steps] = (model, learner.loss_fn.imitation(taught).item())
    (plain, plain_loss), (more, more_loss) = learned[0], learned[4]
    assert more_loss < plain_loss
    actor = {f"actor.{k}" for k in more.actor.state_dict()}
    changed = [k for k, v in more.state_dict().items() if not torch.equal(v, plain.state_dict()[k])]
    assert changed and set(changed) <= actor, changed


def test_reinforce_weight_scales_the_policy_gradient_and_zero_leaves_imitation_alone(played):
    """profile.reinforce_weight: the move policy's REINFORCE term is scaled by the stage's weight; at 0
    an update on its own episodes leaves the move policy as it was, unless it imitates the oracle
    (DAgger), and its baseline learns either way."""
    from omegaconf import OmegaConf

    from roep.learner import ReinforceLearner

    agent, episodes = played
    stage = OmegaConf.create({"alpha": 1.0, "beta": 1.0, "entropy": 0.0})
    profile = OmegaConf.create({"advantage": "baseline", "reward": "paper", "prediction_loss": "final", "move_states": "training",
                                "replay_updates": 0, "episodes_per_update": 32, "resolution": 32,
                                "teacher_seen_pixels": None})
    optim = OmegaConf.create({"lr": 1e-3, "actor_lr": 5e-3})

    def update(weight: float, imitation: float):
        model = copy.deepcopy(agent)
        meta = {"explore": 0.0, "actor_warmup": 0, "teacher": 0, "imitation": imitation, "imitation_steps": 0,
                "reinforce_weight": weight}
        learner = ReinforceLearner(model, stage, profile, optim, "learned", meta)
        torch.manual_seed(0)  # the same dropout in every update
        learner.update(episodes, len(episodes))
        moved = lambda module, new: any(not torch.equal(v, new.state_dict()[k]) for k, v in module.state_dict().items())
        return learner.losses, moved(agent.actor, model.actor), moved(agent.baseline, model.baseline)

    full, half = update(1.0, 0.0)[0], update(0.5, 0.0)[0]
    assert full["loss_actor"] != 0 and torch.allclose(half["loss_actor"], 0.5 * full["loss_actor"])
    losses, actor_moved, baseline_moved = update(0.0, 0.0)
    assert losses["loss_actor"] == 0 and not actor_moved and baseline_moved
    losses, actor_moved, _ = update(0.0, 1.0)
    assert losses["loss_actor"] == 0 and losses["loss_imitation"] > 0 and actor_moved


def test_split_ties_teach_both_best_sides_and_the_update_follows_them(smoke_run, small_renderer):
    """profile.imitation_ties=split: where both sides show the hiding place in as few moves, the
    imitation target gives each half, elsewhere it is the oracle's move; a step on it leaves
    circle_left higher against circle_right at those ties than a step on the oracle's own moves does,
    and the learner imitates those targets when the stage's meta asks for them."""
    from omegaconf import OmegaConf

    from roep.env.roep_env import CIRCLE_LEFT, CIRCLE_RIGHT, STOP
    from roep.learner import ReinforceLearner, teacher_seen
    from roep.modules.policies import oracle_moves, oracle_targets

    agent, _, taught = taught_episodes(smoke_run, small_renderer)
    mask = taught["steps", "mask"]
    right, split = oracle_targets(taught), oracle_targets(taught, ties="split")
    assert torch.equal(right, oracle_moves(taught))
    assert torch.allclose(split[mask].sum(-1), torch.ones(int(mask.sum())))
    assert (split[~mask][:, STOP] == 1).all()  # padding: a plain stop, never scored
    tie = mask & (split[..., CIRCLE_LEFT] == 0.5) & (split[..., CIRCLE_RIGHT] == 0.5)
    assert tie.sum() >= 2 and (right[tie] == CIRCLE_RIGHT).all()
    single = mask & ~tie
    assert torch.equal(split[single].argmax(-1), right[single]) and (split[single].max(-1).values == 1).all()
    one_hot = torch.nn.functional.one_hot(right, 3).float()
    assert torch.allclose(ROEPLoss(agent).imitation(taught, one_hot), ROEPLoss(agent).imitation(taught, right))

    def left_over_right(targets) -> torch.Tensor:
        """The move policy's circle_left - circle_right logit at the ties, after one step on `targets`."""
        model = copy.deepcopy(agent)
        loss_fn = ROEPLoss(model)
        if targets is not None:
            optimizer = torch.optim.SGD(model.actor.parameters(), lr=1e-2)
            loss_fn.imitation(taught, targets).backward()
            optimizer.step()
        with torch.no_grad():
            logits = loss_fn.move_logits(loss_fn.policy_states(taught["steps"]))
        return (logits[..., CIRCLE_LEFT] - logits[..., CIRCLE_RIGHT])[tie]

    # the two steps differ only by the ties' targets: to first order, split's raises left there
    before, after_right, after_split = left_over_right(None), left_over_right(right), left_over_right(split)
    assert (after_split - after_right).mean() > 0 and not torch.equal(after_right, before)

    stage = OmegaConf.create({"alpha": 1.0, "beta": 1.0, "entropy": 0.0})
    profile = OmegaConf.create({"advantage": "baseline", "reward": "paper", "prediction_loss": "final", "move_states": "training",
                                "replay_updates": 0, "episodes_per_update": 32, "resolution": 32,
                                "teacher_seen_pixels": None})
    optim = OmegaConf.create({"lr": 1e-3, "actor_lr": 5e-3})
    seen = teacher_seen(profile)  # the learner's: at the profile's resolution
    for ties, targets in (("right", None), ("split", oracle_targets(taught, seen, "split"))):
        meta = {"explore": 0.0, "actor_warmup": 0, "teacher": 32, "imitation": 1.0, "imitation_steps": 0,
                "imitation_ties": ties}
        learner = ReinforceLearner(copy.deepcopy(agent), stage, profile, optim, "learned", meta)
        reference = ROEPLoss(copy.deepcopy(agent).train())
        torch.manual_seed(0)  # the same dropout as the learner's update below
        reference(taught)
        expected = reference.imitation(taught, targets)
        torch.manual_seed(0)
        learner.imitate(taught)
        assert torch.allclose(learner.losses["loss_imitation"], expected), ties
