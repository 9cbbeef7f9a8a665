"""Learning rules: what a stage collects, which losses it takes and which optimiser steps it makes.

The stage loop (`roep.stage.train_stage`) owns the counters, logging, checkpoints
and resume; a learner owns its losses, optimiser and replay, and saves them through `state_dict`.
A new learning rule (another reward, a per-step loss, a schedule) is a `Learner` subclass registered
in `LEARNERS` and chosen with `learner.name=NAME`; resume, logging and checkpointing stay as they are.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase

from roep.losses import ROEPLoss
from roep.modules import Agent, mover
from roep.modules.policies import SEEN, oracle_moves
from roep.rollout import collect_episodes


@dataclass
class Collected:
    """One batch of episodes and what the learner did with it."""

    episodes: TensorDictBase
    on_policy: bool  # acted by the stage's policy, so it counts in the logged metrics
    updated: bool  # an update of the model followed it
    taught: bool = False  # acted by the oracle as a teacher (learner.teacher)


class PredictionReplay:
    """Extra prediction-only updates on recent episodes (a torchrl replay buffer of their features).

    The existence prediction is supervised, so replaying stored frames with their labels is exact;
    the REINFORCE loss is on-policy and is only applied to fresh episodes. Features are kept in
    bfloat16 to halve the memory. `learner.replay_updates=0` (learner=paper) switches it off.
    """

    def __init__(self, loss_fn: ROEPLoss, capacity: int, batch_size: int, updates: int, device="cpu"):
        from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

        self.loss_fn, self.updates, self.device = loss_fn, updates, device
        self.buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(capacity, device=device), batch_size=batch_size)

    def load_state_dict(self, state: dict) -> None:
        self.buffer.load_state_dict(state)
        storage = self.buffer.storage
        if storage._storage is not None:  # checkpoints are read onto the CPU; the replay lives on the agent's device
            storage._storage = storage._storage.to(self.device)

    def update(self, fresh, optimizer) -> None:
        stored = fresh.select("label", ("steps", "mask"), ("steps", "query"), ("steps", "features"))
        stored.set(("steps", "features"), stored["steps", "features"].to(torch.bfloat16))
        self.buffer.extend(stored)
        for _ in range(self.updates):
            batch = self.buffer.sample()
            batch.set(("steps", "features"), batch["steps", "features"].to(torch.float32))
            loss = self.loss_fn(batch)["loss_prediction"]
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()


class Learner(ABC):
    """The interface the stage loop drives: `collect` a batch (updating when one is due), `idle`
    (no half-used episodes: a checkpoint may be taken), `losses` of the last update for the log,
    and `state_dict` / `load_state_dict` for checkpoints."""

    losses: dict[str, torch.Tensor]

    @abstractmethod
    def collect(self, env, progress: dict, total: int) -> Collected:
        """One batch of episodes; `progress` holds the stage's counters, `total` its episode count."""

    @property
    @abstractmethod
    def idle(self) -> bool:
        """True when no collected episode waits for an update."""

    @abstractmethod
    def state_dict(self, replay: bool = True) -> dict:
        """What resuming needs, as tensors and plain values (replay=False: without the replay)."""

    @abstractmethod
    def load_state_dict(self, state: dict) -> None:
        """Restore what state_dict returned (the checkpoint's dict)."""


class ReinforceLearner(Learner):
    """The paper's rule, L = L_p + alpha L_a + beta L_b on fresh on-policy episodes, every
    `episodes_per_update` episodes, with our options: prediction-only replay updates after each
    fresh one, exploration episodes (random moves, for the prediction only), an actor warm-up, and
    teacher episodes at a stage's start (the oracle's moves, which the move policy imitates).

    stage: the StageConfig; profile, learner: the run's budget and learning settings; meta: the stage's
    meta (roep.bookkeeping.stage_meta), which states the exploration share, teacher and warm-up in force.
    """

    def __init__(self, agent: Agent, stage, profile, learner, policy_name: str, meta: dict):
        self.agent = agent
        self.acting = agent.policy(mover(policy_name, agent))
        self.explore, self.warmup, self.teacher = meta["explore"], meta["actor_warmup"], meta["teacher"]
        self.imitation = meta["imitation"]
        self.exploring = agent.policy(mover("random", agent)) if self.explore > 0 else None
        # the teacher and the imitation targets see objects as the oracle row and the reasoning metrics do
        self.seen = SEEN.at(profile.resolution)
        self.teaching = agent.policy(mover("oracle", agent, self.seen)) if self.teacher > 0 else None
        self.loss_fn = ROEPLoss(agent, alpha=stage.alpha, beta=stage.beta, train_actor=policy_name == "learned",
                                entropy=learner.entropy, reward=learner.reward, prediction=learner.prediction_loss)
        self.replay = (PredictionReplay(ROEPLoss(agent, train_actor=False, prediction=learner.prediction_loss),
                                        learner.replay_capacity, profile.episodes_per_update, learner.replay_updates,
                                        agent.device)
                       if learner.replay_updates > 0 else None)
        self.optimizer = self.build_optimizer(agent, profile.lr, learner.actor_lr)
        self.episodes_per_update = int(profile.episodes_per_update)
        self.pending: list[TensorDictBase] = []
        self.losses = {}

    @staticmethod
    def build_optimizer(agent: Agent, lr: float, actor_lr: float | None = None) -> torch.optim.Optimizer:
        """Adam; the move policy and its baseline may get their own learning rate (learner.actor_lr).
        Under Adam, alpha barely scales their steps (they see no other loss), so this is the knob."""
        acting = {id(p) for m in (agent.actor, agent.baseline) for p in m.parameters()}
        trainable = [p for p in agent.parameters() if p.requires_grad]
        groups = [{"params": [p for p in trainable if id(p) not in acting]},
                  {"params": [p for p in trainable if id(p) in acting], "lr": actor_lr or lr}]
        return torch.optim.Adam(groups, lr=lr)

    def collect(self, env, progress: dict, total: int) -> Collected:
        agent = self.agent
        agent.eval()  # acting: no dropout; the loss recomputes the forward pass in train mode
        if progress["episodes"] < self.teacher:  # the oracle acts; its moves are the actor's targets
            batch = collect_episodes(env, self.teaching, agent.initial_memory(env.batch_size[0]))
            self.imitate(batch)
            return Collected(batch, on_policy=False, updated=True, taught=True)
        # the exploration share is of the episodes after the teacher's
        if progress["explored"] < self.explore * (progress["episodes"] - progress["taught"]):
            # off-policy for the move policy, so only the prediction learns from it
            batch = collect_episodes(env, self.exploring, agent.initial_memory(env.batch_size[0]))
            agent.train()
            self.replay.update(batch, self.optimizer)
            return Collected(batch, on_policy=False, updated=False)
        batch = collect_episodes(env, self.acting, agent.initial_memory(env.batch_size[0]))
        self.pending.append(batch)
        episodes = progress["episodes"] + len(batch)
        due = sum(len(b) for b in self.pending) >= self.episodes_per_update or episodes >= total
        if due:
            self.update(torch.cat(self.pending), episodes)
            self.pending = []
        return Collected(batch, on_policy=True, updated=due)

    def update(self, fresh: TensorDictBase, episodes: int) -> None:
        self.agent.train()
        losses = self.loss_fn(fresh)
        warm = episodes <= self.warmup  # the move policy stays as initialised
        if warm:  # no REINFORCE term, not even a zero gradient
            zero = torch.zeros((), device=self.agent.device)
            losses.update(loss_actor=zero, loss_entropy=zero)
        elif self.imitation > 0:  # and towards the oracle's move wherever it went
            losses["loss_imitation"] = self.imitation * self.loss_fn.imitation(fresh, oracle_moves(fresh, self.seen))
        self.step(losses, fresh)

    def imitate(self, taught: TensorDictBase) -> None:
        """One update on the teacher's episodes: the prediction as usual, the move policy towards the
        teacher's moves (no REINFORCE: they are not its own)."""
        self.agent.train()
        losses = self.loss_fn(taught)
        zero = torch.zeros((), device=self.agent.device)
        losses.update(loss_actor=zero, loss_baseline=zero, loss_entropy=zero,
                      loss_imitation=self.loss_fn.imitation(taught))
        self.step(losses, taught)

    def step(self, losses, episodes: TensorDictBase) -> None:
        """One optimiser step on the sum of `losses` (kept for the log), then the replay's updates."""
        self.optimizer.zero_grad()
        sum(losses.values()).backward()
        self.optimizer.step()
        self.losses = losses
        if self.replay is not None:
            self.replay.update(episodes, self.optimizer)

    @property
    def idle(self) -> bool:
        return not self.pending

    def state_dict(self, replay: bool = True) -> dict:
        return {"optimizer": self.optimizer.state_dict(),
                "replay": self.replay.buffer.state_dict() if replay and self.replay is not None else None}

    def load_state_dict(self, state: dict) -> None:
        self.optimizer.load_state_dict(state["optimizer"])
        if self.replay is not None:
            self.replay.load_state_dict(state["replay"])


LEARNERS = {"reinforce": ReinforceLearner}
