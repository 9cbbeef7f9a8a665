"""The paper's loss: L = L_p + alpha * L_a + beta * L_b (paper section IV-B).

L_p, cross-entropy of the existence prediction after the last step, trains the predictor, memory,
word embedding and perception head. L_a, REINFORCE with the learned baseline, and L_b, the
baseline's squared error to the return, read a detached memory (and v_t with move_input=memory_visual),
so they train only the action head and the baseline. The forward pass is recomputed from the stored
backbone features of the episodes (the frozen backbone is not run again).

reward= (not in the paper; Li et al., "Internally Rewarded Reinforcement Learning", ICML 2023) sets the
return the move policy and its baseline learn from, each with the paper's latency term 1/(T+2):
paper, +1 / -1 for a right / wrong answer; probability, the predictor's probability of the right
answer; clipped_linear, that probability above chance (max(p - 1/2, 0)). The predictor's reward is
internal: early in a stage it is noisy, and the hard +-1 passes all of that noise to the policy.

"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from tensordict import TensorDict, TensorDictBase
from torchrl.objectives import LossModule

from roep.choices import PREDICTION_LOSSES, REWARDS
from roep.env.roep_env import episode_reward
from roep.modules.agent import Agent

CHANCE = 0.5  # a yes / no answer


def internal_reward(reward: str, p_correct: torch.Tensor, correct: torch.Tensor, moves: torch.Tensor) -> torch.Tensor:
    """The return of stopping with the answer `correct` after `moves` moves, the predictor giving the
    right answer probability `p_correct` (one of REWARDS; paper = the environment's reward)."""
    if reward == "paper":
        return episode_reward(correct, moves)
    base = p_correct if reward == "probability" else (p_correct - CHANCE).clamp(min=0.0)
    return base + 1.0 / (moves.to(torch.float32) + 2.0)


class ROEPLoss(LossModule):
    """`forward(episodes)` -> TensorDict(loss_prediction, loss_actor, loss_baseline), already weighted.

    train_actor=False (the fixed-rule baselines) leaves the actor and baseline losses at zero.
    entropy > 0 (not in the paper) adds an entropy bonus to the REINFORCE term, relative to it: it
    keeps the move policy exploring when a stage (L3) first rewards moves the earlier ones punished.
    """

    def __init__(self, agent: Agent, alpha: float = 1e-2, beta: float = 1.0, train_actor: bool = True,
                 entropy: float = 0.0, reward: str = "paper", prediction: str = "final"):
        super().__init__()
        for name, value, choices in (("reward", reward, REWARDS), ("prediction", prediction, PREDICTION_LOSSES)):
            if value not in choices:
                raise ValueError(f"{name}={value!r} is not valid; valid choices: {', '.join(choices)}")
        self.agent = agent
        self.alpha, self.beta, self.train_actor = float(alpha), float(beta), bool(train_actor)
        self.entropy, self.reward, self.prediction = float(entropy), reward, prediction

    def states(self, steps: TensorDictBase) -> TensorDict:
        """Every step's visual vector v_t [B, T, V] (0 on padding) and memory m_t [B, T, 256] (padding
        keeps the last), recomputed from the stored features."""
        agent, mask = self.agent, steps["mask"]  # [B, T]
        b, t = mask.shape
        query = steps["query"][:, 0]
        word = agent.embedding.module(query)
        visual = torch.zeros(b, t, agent.visual_dim, device=mask.device)
        visual[mask] = agent.visual(steps["features"][mask], word.unsqueeze(1).expand(b, t, -1)[mask],
                                    query.unsqueeze(1).expand(b, t)[mask])
        memory = agent.initial_memory(b)
        memories = []
        for i in range(t):
            new = agent.memory.module(visual[:, i], word, memory)
            memory = torch.where(mask[:, i, None], new, memory)  # finished episodes keep their memory
            memories.append(memory)
        return TensorDict(visual=visual, memory=torch.stack(memories, dim=1), batch_size=[b, t])

    def memories(self, steps: TensorDictBase) -> torch.Tensor:
        """m_t of every step [B, T, 256], recomputed from the stored features; padding keeps the last."""
        return self.states(steps)["memory"]

    def move_logits(self, states: TensorDictBase) -> torch.Tensor:
        """[B, T, moves]: the action head on what it reads (agent.move_keys) of `states`, detached."""
        return self.agent.actor[0].module(*self.agent.move_inputs(states))

    def values(self, states: TensorDictBase) -> torch.Tensor:
        """[B, T]: the baseline b on what it reads of `states`, detached."""
        return self.agent.baseline.module(*self.agent.move_inputs(states)).squeeze(-1)

    @torch.no_grad()
    def stop_rewards(self, episodes: TensorDictBase) -> torch.Tensor:
        """[B, T]: the reward (self.reward) that stopping at each step would have earned, with the answer
        and the probabilities the agent had there while acting (eval mode: no dropout) and the moves
        made until then."""
        agent, steps = self.agent, episodes["steps"]
        training = agent.training
        agent.eval()
        try:
            logits = agent.predictor[0].module(self.memories(steps))
        finally:
            agent.train(training)
        label = episodes["label"].long().unsqueeze(-1)
        p_correct = torch.softmax(logits, -1).gather(-1, label.expand(logits.shape[:2]).unsqueeze(-1)).squeeze(-1)
        made = torch.arange(logits.shape[1], device=logits.device).expand(logits.shape[:2])  # step t comes after t moves
        return internal_reward(self.reward, p_correct, logits.argmax(-1) == label, made)

    def returns(self, episodes: TensorDictBase, stop: torch.Tensor | None = None) -> torch.Tensor:
        """[B]: the episode's return under self.reward (paper: the environment's own reward); `stop`:
        stop_rewards(episodes) where they are already computed."""
        if self.reward == "paper":
            return episodes["reward"]
        mask = episodes["steps", "mask"]
        last = mask.sum(1) - 1
        stop = self.stop_rewards(episodes) if stop is None else stop
        return stop[torch.arange(len(last), device=mask.device), last]

    def scores(self, episodes: TensorDictBase, value: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """([B, T] return, [B, T] advantage): what the baseline learns and what REINFORCE scores each
        step's move by (0 on padding). The stop rewards, one more pass of the memory, are computed once."""
        steps = episodes["steps"]
        mask = steps["mask"]
        stop = self.stop_rewards(episodes) if self.reward != "paper" else None
        ret = self.returns(episodes, stop).unsqueeze(-1).expand(mask.shape)  # R_t = R: the only reward is the last
        advantage = ret - (self.values(self.states(steps)) if value is None else value)
        return ret, torch.where(mask, advantage, 0.0).detach()

    def advantages(self, episodes: TensorDictBase) -> torch.Tensor:
        """[B, T]: what REINFORCE scores each step's move by (0 on padding)."""
        return self.scores(episodes)[1]

    def imitation(self, episodes: TensorDictBase, targets: torch.Tensor | None = None) -> torch.Tensor:
        """Cross-entropy of the move policy against the moves `targets` [B, T] (None: the moves the
        episodes made, a teacher's), over their real steps; like REINFORCE it reads a detached memory,
        so it trains the action head only."""
        steps = episodes["steps"]
        mask = steps["mask"]
        logits = self.move_logits(self.states(steps))[mask]
        logits = logits.masked_fill(~steps["action_mask"][mask], float("-inf"))
        return F.cross_entropy(logits, (steps["move"] if targets is None else targets)[mask])

    def forward(self, episodes: TensorDictBase) -> TensorDict:
        agent, steps = self.agent, episodes["steps"]
        mask = steps["mask"]  # [B, T]
        b, t = mask.shape
        states = self.states(steps)
        memories = states["memory"]  # [B, T, 256]
        label = episodes["label"].long()
        if self.prediction == "every_step":  # each episode's mean over its views: evidence from any number of them
            per_step = F.cross_entropy(agent.predictor[0].module(memories).transpose(1, 2), label.unsqueeze(1).expand(b, t),
                                       reduction="none")
            loss_prediction = ((per_step * mask).sum(1) / mask.sum(1)).mean()
        else:  # the paper's: after the last view
            final = memories[torch.arange(b, device=mask.device), mask.sum(1) - 1]
            loss_prediction = F.cross_entropy(agent.predictor[0].module(final), label)
        out = TensorDict(loss_prediction=loss_prediction, batch_size=[])
        zero = torch.zeros((), dtype=loss_prediction.dtype, device=loss_prediction.device)  # fixed move rules and replayed episodes
        if not self.train_actor:
            return out.update(loss_actor=zero, loss_baseline=zero, loss_entropy=zero)
        logits = self.move_logits(states)
        logits = logits.masked_fill(~steps["action_mask"], float("-inf"))
        log_probs = torch.log_softmax(logits, -1)
        log_prob = log_probs.gather(-1, steps["move"].unsqueeze(-1)).squeeze(-1)
        log_prob = torch.where(mask, log_prob, 0.0)
        # real steps only (padding has no allowed move); a masked move's log-probability is -inf:
        # zero it before the product, or the gradient turns NaN
        real, allowed = log_probs[mask], steps["action_mask"][mask]
        entropy = -(real.exp() * torch.where(allowed, real, 0.0)).sum(-1).mean()
        value = self.values(states)
        ret, advantage = self.scores(episodes, value)
        loss_actor = -(log_prob * advantage * mask).sum(1).mean()
        loss_baseline = (((ret - value) ** 2) * mask).sum() / mask.sum()
        return out.update(loss_actor=self.alpha * loss_actor, loss_baseline=self.beta * loss_baseline,
                          loss_entropy=-self.alpha * self.entropy * entropy)
