"""The paper's recurrent agent as TensorDict modules (paper section IV-A, REFERENCE.md section 6).

    pixels -> backbone (frozen) -> features -> head -> visual (v_t)
    query  -> embedding -> word (w)
    visual, word, memory (m_{t-1}) -> memory cell -> memory (m_t)
    memory -> predictor -> answer_logits -> answer
    memory.detach() -> actor -> move_logits -> move (masked by action_mask)
    memory.detach() -> baseline -> value
    (move_input=memory_visual, ours: the actor and the baseline read [memory, visual], both detached)

The memory is carried from step to step in the tensordict under "memory" and starts at zero.
(fusion=detect_tally, ours: v_t's last number, how many objects other than the queried one the view
names, skips the memory cell; the memory carries its highest value so far as one more entry, which
the predictor reads and the move policy and the baseline do not.)
"""
from __future__ import annotations

import torch
from tensordict.nn import (
    InteractionType,
    ProbabilisticTensorDictModule,
    ProbabilisticTensorDictSequential,
    TensorDictModule,
    TensorDictSequential,
)
from tensordict.nn.probabilistic import interaction_type
from torch import nn
from torchrl.modules import MaskedCategorical

from roep.choices import GREEDY_MOVES, MOVE_INPUTS, NEVER_NAMED, NEVER_SURE
from roep.env import ANSWERS, MOVES
from roep.env.roep_env import STOP
from roep.objects import NAMES

from .perception import VISUAL_DIM, Backbone, head_inputs, perception_head

WORD_DIM = 10
MEMORY_DIM = 256


class MemoryCell(nn.Module):
    """m_t = ReLU(W_m m_{t-1} + W_c [v_t, w] + b).

    tally=True (fusion=detect_tally): v_t's last number, the count of other objects named, stays out
    of the formula, and the memory ends with its highest value so far: [m_t, max(c_{t-1}, count_t)].
    A view that names two objects other than the queried one proves it absent, whichever view it
    was. `memory_dim` is m_t's size, without that entry; the move policy and the baseline read m_t
    alone (their Detached `widths`)."""

    def __init__(self, visual_dim: int = VISUAL_DIM, word_dim: int = WORD_DIM, memory_dim: int = MEMORY_DIM,
                 tally: bool = False):
        super().__init__()
        self.tally, self.memory_dim = tally, memory_dim
        self.recurrent = nn.Linear(memory_dim, memory_dim, bias=False)  # W_m
        self.inputs = nn.Linear(visual_dim - tally + word_dim, memory_dim)  # W_c and b

    def forward(self, visual, word, memory):
        if not self.tally:
            return torch.relu(self.recurrent(memory) + self.inputs(torch.cat([visual, word], dim=-1)))
        m = torch.relu(self.recurrent(memory[..., :self.memory_dim])
                       + self.inputs(torch.cat([visual[..., :-1], word], dim=-1)))
        return torch.cat([m, torch.maximum(memory[..., self.memory_dim:], visual[..., -1:])], dim=-1)


class Detached(nn.Module):
    """Runs `net` on its inputs detached and joined: the actor's and the baseline's losses stop at the
    memory (and at the visual vector where they read it). `widths`: the leading numbers of each input
    it reads (None: all of them)."""

    def __init__(self, net: nn.Module, widths: list[int] | None = None):
        super().__init__()
        self.net, self.widths = net, widths

    def forward(self, *inputs):
        if self.widths is not None:
            inputs = [x[..., :w] for x, w in zip(inputs, self.widths, strict=True)]
        return self.net(torch.cat([x.detach() for x in inputs], dim=-1))


class Argmax(nn.Module):
    def forward(self, logits):
        return logits.argmax(dim=-1)


class MoveOrStop(MaskedCategorical):
    """The move distribution, whose greedy action decides to move before where: stop unless the two
    circling moves together are likelier, then the likelier of them. Argmax over the three actions
    stops whenever the policy's wish to move is split between the sides (p = 0.3 / 0.3 / 0.4 stops)."""

    @property
    def mode(self) -> torch.Tensor:
        probs = self.probs
        moving = probs[..., :STOP]
        return torch.where(moving.sum(-1) > probs[..., STOP], moving.argmax(-1), STOP)


GREEDY = {"argmax": MaskedCategorical, "move_or_stop": MoveOrStop}  # acting.greedy_moves -> the distribution
assert tuple(GREEDY) == GREEDY_MOVES
RULED_OUT = -1e4  # the logit of a move that StopWhenSure rules out
NO = ANSWERS.index("no")
assert NEVER_NAMED == len(NAMES) - 1  # no view names more other objects than the catalogue holds


class StopWhenSure(nn.Module):
    """Acting greedily (evaluation), stop wherever the predictor's probability of its own answer exceeds
    `sure` (acting.stop_when_sure), from the view after `sure_from` moves on (acting.stop_when_sure_from;
    0: every view): a look cannot change an answer it is that sure of. And, with `named` below
    NEVER_NAMED (acting.stop_when_named, fusion=detect_tally), wherever the memory's count of other
    objects named (its last entry) exceeds `named` and the predictor answers no: the reasoning table's
    rule that two objects in view leave nothing hidden, as a world of two objects at most proves the
    query absent once two others are named. The answer must agree, since a query in view that the
    classifier also names as another object adds to the count (BENCHMARKS.md, "Acting"). Sampled moves
    (training) are left as they are."""

    def __init__(self, sure: float, sure_from: int = 0, named: float = NEVER_NAMED):
        super().__init__()
        self.sure, self.sure_from, self.named = sure, sure_from, named

    def forward(self, move_logits: torch.Tensor, answer_logits: torch.Tensor, moves: torch.Tensor,
                memory: torch.Tensor) -> torch.Tensor:
        if interaction_type() not in (InteractionType.DETERMINISTIC, InteractionType.MODE):
            return move_logits
        probs = answer_logits.softmax(-1)
        stop = (probs.amax(-1) > self.sure) & (moves >= self.sure_from)
        if self.named < NEVER_NAMED:
            stop |= (memory[..., -1] > self.named) & (probs.argmax(-1) == NO)
        stop_only = torch.full_like(move_logits, RULED_OUT)
        stop_only[..., STOP] = 0.0
        return torch.where(stop.unsqueeze(-1), stop_only, move_logits)


MOVE_KEYS = {"memory": ["memory"], "memory_visual": ["memory", "visual"]}
assert tuple(MOVE_KEYS) == MOVE_INPUTS


def move_keys(move_input: str) -> list[str]:
    """What the move policy and its baseline read (roep.choices.MOVE_INPUTS), in order."""
    if move_input not in MOVE_INPUTS:
        raise ValueError(f"move_input={move_input!r} is not valid; valid choices: {', '.join(MOVE_INPUTS)}")
    return MOVE_KEYS[move_input]


def action_head(widths: list[int]) -> nn.Module:
    return Detached(nn.Sequential(nn.Linear(sum(widths), 128), nn.ReLU(), nn.Linear(128, len(MOVES))), widths)


class Agent(nn.Module):
    """All trainable and frozen parts; `policy(mover)` composes them for acting."""

    def __init__(self, weights: str = "auto", input_size: int = 224, dropout: float = 0.18, fusion: str = "concat",
                 autocast: bool = False, move_input: str = "memory", greedy_moves: str = "argmax",
                 stop_when_sure: float = NEVER_SURE, classifier: dict | None = None,
                 stop_when_sure_from: int = 0, stop_when_named: float = NEVER_NAMED):
        super().__init__()
        if greedy_moves not in GREEDY:
            raise ValueError(f"greedy_moves={greedy_moves!r} is not valid; valid choices: {', '.join(GREEDY)}")
        if not 0.5 <= stop_when_sure <= NEVER_SURE:
            raise ValueError(f"stop_when_sure={stop_when_sure!r} is not valid; it must be in [0.5, 1.0] (1.0: never)")
        if not 0 <= stop_when_sure_from:
            raise ValueError(f"stop_when_sure_from={stop_when_sure_from!r} is not valid; it must be >= 0 (0: every view)")
        if not 0 <= stop_when_named <= NEVER_NAMED:
            raise ValueError(f"stop_when_named={stop_when_named!r} is not valid; it must be in [0, {NEVER_NAMED:g}] "
                             f"({NEVER_NAMED:g}: never)")
        if stop_when_named < NEVER_NAMED and fusion != "detect_tally":
            raise ValueError(f"stop_when_named={stop_when_named!r} reads detect_tally's count; fusion={fusion!r} has none")
        # only acting without sampling (evaluation) reads them
        self.greedy_moves, self.stop_when_sure = greedy_moves, stop_when_sure
        self.stop_when_sure_from, self.stop_when_named = stop_when_sure_from, stop_when_named
        self.backbone = TensorDictModule(Backbone(weights, input_size, autocast), in_keys=["pixels"],
                                         out_keys=["features"])
        # our heads' frozen classifier: the weights file's (a checkpoint passes its own)
        classifier = self.backbone.module.pretrained_classifier if classifier is None else classifier
        head = perception_head(fusion, dropout, WORD_DIM, classifier)
        self.head = TensorDictModule(head, in_keys=head_inputs(fusion), out_keys=["visual"])
        self.visual_dim = head.out_dim
        tally = fusion == "detect_tally"
        self.memory_dim = MEMORY_DIM + tally  # and the highest count so far (detect_tally)
        self.embedding = TensorDictModule(nn.Embedding(len(NAMES), WORD_DIM), in_keys=["query"], out_keys=["word"])
        self.memory = TensorDictModule(MemoryCell(head.out_dim, tally=tally), in_keys=["visual", "word", "memory"],
                                       out_keys=["memory"])
        self.predictor = TensorDictSequential(
            TensorDictModule(nn.Linear(self.memory_dim, len(ANSWERS)), in_keys=["memory"], out_keys=["answer_logits"]),
            TensorDictModule(Argmax(), in_keys=["answer_logits"], out_keys=["answer"]),
        )
        self.move_keys = move_keys(move_input)
        # what the move policy and the baseline read of each: detect_tally's count stays out of both
        widths = {"memory": MEMORY_DIM, "visual": head.out_dim - tally}
        move_widths = [widths[key] for key in self.move_keys]
        gate = ([TensorDictModule(StopWhenSure(stop_when_sure, stop_when_sure_from, stop_when_named),
                                  in_keys=["move_logits", "answer_logits", "moves", "memory"], out_keys=["move_logits"])]
                if stop_when_sure < NEVER_SURE or stop_when_named < NEVER_NAMED else [])
        self.actor = ProbabilisticTensorDictSequential(
            TensorDictModule(action_head(move_widths), in_keys=self.move_keys, out_keys=["move_logits"]),
            *gate,
            ProbabilisticTensorDictModule(
                in_keys={"logits": "move_logits", "mask": "action_mask"}, out_keys=["move"],
                distribution_class=GREEDY[greedy_moves], return_log_prob=True, log_prob_key="move_log_prob",
                default_interaction_type=InteractionType.RANDOM,
            ),
        )
        self.baseline = TensorDictModule(Detached(nn.Linear(sum(move_widths), 1), move_widths), in_keys=self.move_keys,
                                         out_keys=["value"])

    @property
    def weights_used(self) -> str:
        return self.backbone.module.weights_used

    def perceive(self) -> TensorDictSequential:
        """Everything up to the memory update (the part every policy shares)."""
        return TensorDictSequential(self.backbone, self.embedding, self.head, self.memory)

    def policy(self, mover: TensorDictModule | None = None) -> TensorDictSequential:
        """Acting policy: perception, memory, prediction and a move rule (the learned actor by default)."""
        return TensorDictSequential(self.perceive(), self.predictor, self.baseline, mover or self.actor)

    def visual(self, features: torch.Tensor, word: torch.Tensor, query: torch.Tensor) -> torch.Tensor:
        """The perception head on stored backbone features (the word and the query's index matter
        unless fusion=concat)."""
        inputs = {"features": features, "word": word, "query": query}
        return self.head.module(*(inputs[key] for key in self.head.in_keys))

    def move_inputs(self, states) -> list[torch.Tensor]:
        """What the move policy and its baseline read (move_keys) of recomputed `states` (the loss's:
        memory and visual)."""
        return [states[key] for key in self.move_keys]

    def reset_move_policy(self) -> None:
        """Re-initialise the action head and the baseline: a policy that earlier stages taught never
        to move (moves only cost there) explores again."""
        for module in (*self.actor.modules(), *self.baseline.modules()):
            if isinstance(module, nn.Linear):
                module.reset_parameters()

    @property
    def device(self) -> torch.device:
        """Where the agent runs (roep.devices): its memory and every step's observation go there."""
        return self.embedding.module.weight.device

    def initial_memory(self, batch: int) -> torch.Tensor:
        return torch.zeros(batch, self.memory_dim, device=self.device)
