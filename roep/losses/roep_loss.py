"""The paper's loss: L = L_p + alpha * L_a + beta * L_b (paper section IV-B).

L_p, cross-entropy of the existence prediction after the last step, trains the predictor, memory,
word embedding and perception head. L_a, REINFORCE with the learned baseline, and L_b, the
baseline's squared error to the return, read a detached memory, so they train only the action head
and the baseline. The forward pass is recomputed from the stored backbone features of the episodes
(the frozen backbone is not run again).
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from tensordict import TensorDict, TensorDictBase
from torchrl.objectives import LossModule

from roep.modules.agent import Agent


class ROEPLoss(LossModule):
    """`forward(episodes)` -> TensorDict(loss_prediction, loss_actor, loss_baseline), already weighted.

    train_actor=False (the fixed-rule baselines) leaves the actor and baseline losses at zero.
    entropy > 0 (not in the paper) adds an entropy bonus to the REINFORCE term, relative to it: it
    keeps the move policy exploring when a stage (L3) first rewards moves the earlier ones punished.
    """

    def __init__(self, agent: Agent, alpha: float = 1e-2, beta: float = 1.0, train_actor: bool = True,
                 entropy: float = 0.0):
        super().__init__()
        self.agent = agent
        self.alpha, self.beta, self.train_actor = float(alpha), float(beta), bool(train_actor)
        self.entropy = float(entropy)

    def forward(self, episodes: TensorDictBase) -> TensorDict:
        agent, steps = self.agent, episodes["steps"]
        mask = steps["mask"]  # [B, T]
        b, t = mask.shape
        word = agent.embedding.module(steps["query"][:, 0])
        visual = torch.zeros(b, t, agent.visual_dim)
        visual[mask] = agent.visual(steps["features"][mask], word.unsqueeze(1).expand(b, t, -1)[mask])
        memory = agent.initial_memory(b)
        memories = []
        for i in range(t):
            new = agent.memory.module(visual[:, i], word, memory)
            memory = torch.where(mask[:, i, None], new, memory)  # finished episodes keep their memory
            memories.append(memory)
        memories = torch.stack(memories, dim=1)  # [B, T, 256]
        final = memories[torch.arange(b), mask.sum(1) - 1]
        answer_logits = agent.predictor[0].module(final)
        loss_prediction = F.cross_entropy(answer_logits, episodes["label"].long())
        out = TensorDict(loss_prediction=loss_prediction, batch_size=[])
        zero = torch.zeros((), dtype=loss_prediction.dtype)  # fixed move rules and replayed episodes
        if not self.train_actor:
            return out.update(loss_actor=zero, loss_baseline=zero, loss_entropy=zero)
        logits = agent.actor[0].module(memories)  # detaches its input
        logits = logits.masked_fill(~steps["action_mask"], float("-inf"))
        log_probs = torch.log_softmax(logits, -1)
        log_prob = log_probs.gather(-1, steps["move"].unsqueeze(-1)).squeeze(-1)
        log_prob = torch.where(mask, log_prob, 0.0)
        # real steps only (padding has no allowed move); a masked move's log-probability is -inf:
        # zero it before the product, or the gradient turns NaN
        real, allowed = log_probs[mask], steps["action_mask"][mask]
        entropy = -(real.exp() * torch.where(allowed, real, 0.0)).sum(-1).mean()
        value = agent.baseline.module(memories).squeeze(-1)  # detaches its input
        ret = episodes["reward"].unsqueeze(-1).expand(b, t)  # R_t = R: the only reward is the last one
        advantage = (ret - value).detach()
        loss_actor = -(log_prob * advantage * mask).sum(1).mean()
        loss_baseline = (((ret - value) ** 2) * mask).sum() / mask.sum()
        return out.update(loss_actor=self.alpha * loss_actor, loss_baseline=self.beta * loss_baseline,
                          loss_entropy=-self.alpha * self.entropy * entropy)
