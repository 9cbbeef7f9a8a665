"""Typed configuration: the schema behind conf/*.yaml, registered in Hydra's ConfigStore.

Hydra checks every composed config against these dataclasses (types and keys), and `validate`
refuses bad values with one line naming the value and the valid choices, before any work starts.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, OmegaConf

from roep.errors import ConfigError
from roep.scenes import HOLDOUT_SIZES, LEVELS
from roep.scenes.testsets import TEST_SETS, VALIDATION_SETS, check_test_sets, default_test_sets, split_validation

STAGE_ORDER = ("L1", "L2", "L3", "L4")
HOLDOUT_CHOICES = ("none", *map(str, HOLDOUT_SIZES))
LOGGERS = ("csv", "tensorboard", "wandb")
MAX_SEED = 10**6  # training scene seeds (1000 * seed + stage) then stay below the test seeds (>= 10**9)


@dataclass
class StageConfig:
    level: str = MISSING
    episodes: int = MISSING
    alpha: float = 1e-2
    beta: float = 1.0
    entropy: float = 0.0


@dataclass
class ProfileConfig:
    name: str = MISSING
    resolution: int = MISSING  # frame width in pixels
    framing: str = "square"  # roep.scenes.geometry: square (the whole view) | table (the band holding the table)
    input_size: int = MISSING
    perception_weights: str = "auto"
    fusion: str = "concat"  # the perception head (roep.modules.perception.FUSIONS); concat = the paper's
    # what the move policy and its baseline read (roep.choices.MOVE_INPUTS): memory = the paper's m_t;
    # memory_visual = m_t beside this view's visual vector v_t (ours), both detached;
    # memory_visual_belief = also the predictor's answer logits on m_t (ours), how sure it is now
    move_input: str = "memory"
    # with fusion=detect_tally, the predictor also reads how far the highest count goes beyond one other
    # object named, times this (roep.modules.agent.ExistencePredictor; ours); 0: it does not
    tally_excess: float = 0.0
    lr: float = 1e-4
    actor_lr: Optional[float] = None
    fresh_actor_stages: list[str] = field(default_factory=list)  # stages whose move policy starts afresh
    # episodes at the start of such a stage during which the fresh (uniform) move policy is not
    # updated: the prediction first learns to read the views after moves, then moving can pay
    actor_warmup: int = 0
    episodes: dict[str, int] = field(default_factory=dict)
    # the L4 training episodes of the fixed-move baselines (passive, random, exhaustive), which have no
    # move policy to learn; null: episodes.L4, as the paper's
    baseline_episodes: Optional[int] = None
    parallel_episodes: int = 32
    episodes_per_update: int = 32
    log_every: int = 1000
    checkpoint_every: int = 10000
    keep_checkpoints: int = 2
    test_episodes: int = 10000
    replay_capacity: int = 1024  # episodes kept for extra prediction-only updates
    replay_updates: int = 0  # such updates after every fresh one; 0 = the paper's protocol
    entropy: float = 0.0  # entropy bonus of the move policy, relative to REINFORCE; 0 = the paper's
    # what REINFORCE scores a move against (roep.losses.ADVANTAGES): baseline = the paper's learned
    # b(m_t); stop = the reward that stopping at that step would have earned (ours)
    advantage: str = "baseline"
    # the return the move policy learns from (roep.losses.REWARDS): paper = +-1 for a right or wrong
    # answer; probability, clipped_linear = the predictor's probability of the right answer (IRRL)
    reward: str = "paper"
    # where the existence prediction is supervised (roep.losses): final = after the last view (the
    # paper's); every_step = after every view, so the memory learns to answer from any number of them
    prediction_loss: str = "final"
    # what the move policy and its baseline learn on: "training", the states of the prediction's forward
    # pass (the head's dropout on, as the paper's detached memory) | "acting", the states they acted on
    # (no dropout; roep.losses.ROEPLoss)
    move_states: str = "training"
    # the learning rule (roep.learner.LEARNERS): what a stage collects, which losses and optimiser steps
    learner: str = "reinforce"
    # stage -> share of its episodes acted with random moves, which train only the prediction (via the
    # replay) so that it learns to read the views after moves; none in the paper
    explore: dict[str, float] = field(default_factory=dict)
    # stage -> episodes at its start acted by the oracle (ground truth, in training only), whose moves
    # the learned move policy imitates (cross-entropy) while the prediction learns from the views
    # they reach; none in the paper
    teacher: dict[str, int] = field(default_factory=dict)
    # how many pixels of a partly hidden object (in this profile's frames) the teacher and the imitation
    # targets count as seeing it (roep.modules.policies.Seen.pixels); null: evaluate.py's seen_pixels,
    # the rule the oracle row and the reasoning metrics are scored by. Stricter: a teacher that looks more
    teacher_seen_pixels: Optional[int] = None
    # stage -> weight of a cross-entropy of the move policy towards the oracle's move at every state its
    # own episodes reach (DAgger-like: the teacher labels where the policy went); none in the paper
    imitation: dict[str, float] = field(default_factory=dict)
    # stage -> weight of the move policy's REINFORCE term after its warm-up (missing: 1, the paper's);
    # 0 with imitation: the move policy learns by imitating the oracle alone (DAgger), its baseline
    # still learns its value
    reinforce_weight: dict[str, float] = field(default_factory=dict)
    # extra optimiser steps of the imitation cross-entropy alone (the move policy only) on each batch
    # whose moves it imitates, on its states computed once; 0: none (one step per batch, with the rest)
    imitation_steps: int = 0
    # what the imitation targets say where both sides show the hiding place in as few moves: right
    # (the oracle's own move, circle_right) or split (half each, ours: no side taught over the other)
    imitation_ties: str = "right"
    # how the learned move policy acts when it does not sample (evaluation): argmax over its three
    # actions (the paper's), or move_or_stop (ours: stop unless both moves together are likelier);
    # training samples its moves, so this changes no training
    greedy_moves: str = "argmax"
    # acting greedily, stop wherever the predictor's probability of its own answer exceeds this (ours,
    # BENCHMARKS.md session 20); 1.0: never (the paper's). Changes no training either
    stop_when_sure: float = 1.0
    # stop_when_sure's gate from the view after this many moves on (0: every view, the start view too;
    # ours, session 39: 1 leaves the start view's first action to the move policy)
    stop_when_sure_from: int = 0
    # acting greedily with fusion=detect_tally, stop wherever the memory's count of other objects named
    # exceeds this and the predictor answers no (ours, session 39: two others named prove the query
    # absent); 20.0: never (no view names more others than the catalogue holds)
    stop_when_named: float = 20.0


@dataclass
class PolicyConfig:
    name: str = MISSING
    # this policy's L4 training episodes (the stage's episodes: its value, else profile.episodes.L4)
    l4_episodes: Optional[int] = None


@dataclass
class LoggerConfig:
    backend: str = "csv"


@dataclass
class PerceptionConfig:
    weights: str = "auto"
    input_size: int = 224
    dropout: float = 0.18
    fusion: str = "concat"
    move_input: str = "memory"
    tally_excess: float = 0.0
    autocast: bool = False  # the frozen backbone in float16 on a GPU, bfloat16 on the CPU (torch.autocast)


@dataclass
class EnvConfig:
    workers: Any = 1  # renderer processes (roep.env.workers): an integer >= 1, or auto (from the core count)


@dataclass
class OptimConfig:
    lr: float = 1e-4
    actor_lr: Optional[float] = None  # the move policy's and baseline's learning rate (null: lr, the paper)


@dataclass
class TrainConfig:
    profile: ProfileConfig = MISSING
    policy: PolicyConfig = MISSING
    logger: LoggerConfig = MISSING
    stages: dict[str, StageConfig] = field(default_factory=dict)
    stage: Optional[StageConfig] = None  # set by +stage=Lx: train that stage alone
    seed: int = 0
    holdout: str = "none"
    init_from: Optional[str] = None
    # a run whose finished one-object stage (L1) a holdout run takes over when its settings are the same
    # (held-out pairs do not change it); null: always train it (conf/config.yaml: this seed's holdout=none run)
    holdout_free_from: Optional[str] = None
    resume: bool = False  # continue from the last good checkpoint; finished stages are kept
    # delete a stage's checkpoints once it has finished (final.pt and results.json written): each
    # holds the replay, about 0.5 GB in the quick profile; reproduce.sh sets it
    prune_checkpoints: bool = False
    deterministic: bool = False  # torch.use_deterministic_algorithms (bit-identical reruns on one machine)
    evaluate: bool = True  # evaluate the last stage's model on its test sets after training
    test_sets: Optional[list[str]] = None  # those test sets (null: all that apply, roep.evaluation)
    experiment: str = MISSING
    outputs: str = "outputs"
    run_dir: Optional[str] = None  # null: Hydra's output directory (hydra.run.dir; -m: hydra.sweep.dir/subdir)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    env: EnvConfig = field(default_factory=EnvConfig)
    device: str = "auto"  # where the agent runs (roep.devices): auto (CUDA when there is one) | cpu | cuda | cuda:N


@dataclass
class EvaluateConfig:
    checkpoint: str = MISSING
    test_sets: Optional[list[str]] = None
    episodes: Optional[int] = None
    mover: Optional[str] = None
    batch: int = 50
    # what counts as seeing an object, for the oracle's moves and the reasoning metrics alike
    # (roep.modules.policies.Seen): this share of its silhouette unoccluded, and this many of its pixels
    # in the checkpoint's frames, or for an object that never shows that many, seen_of_largest of the
    # most it shows from any view
    seen_share: float = 0.5
    seen_pixels: int = 40
    seen_of_largest: float = 0.8
    device: str = "auto"  # where the models run: auto | cpu | cuda | cuda:N
    workers: Any = 1  # renderer processes: an integer >= 1, or auto
    autocast: Optional[bool] = None  # the backbone in half precision; null: as the checkpoint was trained
    greedy_moves: Optional[str] = None  # how a learned move policy acts: argmax | move_or_stop; null: its profile's
    stop_when_sure: Optional[float] = None  # stop where the predictor is surer than this (1.0: never); null: its profile's
    stop_when_sure_from: Optional[int] = None  # that gate from the view after this many moves on; null: its profile's
    stop_when_named: Optional[float] = None  # stop where more others are named and the answer is no (20.0: never); null: its profile's


def register() -> None:
    """The schemas in Hydra's ConfigStore, and the `roep.either` resolver (its first argument unless
    that is null) with which hydra.run.dir follows run_dir=X."""
    if not OmegaConf.has_resolver("roep.either"):
        OmegaConf.register_new_resolver("roep.either", lambda value, default: default if value is None else value)
    cs = ConfigStore.instance()
    cs.store(name="base_config", node=TrainConfig)
    cs.store(name="base_evaluate", node=EvaluateConfig)
    for group, node in (("profile", ProfileConfig), ("policy", PolicyConfig), ("logger", LoggerConfig),
                        ("stage", StageConfig)):
        cs.store(group=group, name=f"base_{group}", node=node)


def _choice(name: str, value: Any, choices) -> None:
    if str(value) not in tuple(map(str, choices)):
        raise ConfigError(f"{name}={value!r} is not valid; valid choices: {', '.join(map(str, choices))}")


def check_seed(value: Any) -> int:
    """A run seed: an integer in [0, MAX_SEED), so that its scene seeds stay below the test seeds."""
    text = str(value)
    if not (text.isdigit() and int(text) < MAX_SEED):
        raise ConfigError(f"seed={value!r} is not valid; it must be an integer in [0, {MAX_SEED})")
    return int(text)


def _positive(name: str, value: Any) -> None:
    if not isinstance(value, int) or isinstance(value, bool) or value < 1:
        raise ConfigError(f"{name}={value!r} is not valid; it must be an integer >= 1")


def _count(name: str, value: Any, alternative: str = "") -> None:
    """An integer >= 0; `alternative` says what else the value may be."""
    if not isinstance(value, int) or isinstance(value, bool) or value < 0:
        raise ConfigError(f"{name}={value!r} is not valid; it must be an integer >= 0{alternative}")


def _sure(name: str, value: Any) -> None:
    """A probability the predictor must exceed to stop a greedy episode (roep.modules.agent.StopWhenSure)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.5 <= value <= 1.0:
        raise ConfigError(f"{name}={value!r} is not valid; it must be a probability in [0.5, 1.0] (1.0: never)")


def _named(name: str, value: Any) -> None:
    """A count of other objects named that StopWhenSure's count gate must exceed."""
    from roep.choices import NEVER_NAMED

    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= NEVER_NAMED:
        raise ConfigError(f"{name}={value!r} is not valid; it must be a count in [0, {NEVER_NAMED:g}] ({NEVER_NAMED:g}: never)")


def validate(cfg) -> None:
    """Check every value that would fail later, cheaply: no rendering, no model building."""
    # no torch here (roep.choices; only the classifier's heads open their weights file): a bad value is
    # answered before torch's import, about 3 s
    from roep.choices import (ADVANTAGES, BUILTIN_LEARNERS, CLASSIFIER_FUSIONS, FRAMINGS, FUSIONS, GREEDY_MOVES,
                              IMITATION_TIES, MOVE_INPUTS, NEVER_NAMED, POLICIES, MOVE_STATES, PREDICTION_LOSSES, REWARDS,
                              check_weights, keeps_classifier)
    from roep.devices import check_device, check_workers

    check_device(cfg.device)
    check_workers(cfg.env.workers)
    _choice("policy", cfg.policy.name, POLICIES)
    if cfg.policy.name == "oracle":
        raise ConfigError("policy=oracle is evaluation-only (it reads the ground truth); "
                          f"train one of: {', '.join(p for p in POLICIES if p != 'oracle')}")
    _choice("holdout", cfg.holdout, HOLDOUT_CHOICES)
    check_seed(cfg.seed)
    _choice("logger", cfg.logger.backend, LOGGERS)
    stages = {"stage": cfg.stage} if cfg.stage is not None else {f"stages.{k}": v for k, v in cfg.stages.items()}
    for key, stage in stages.items():
        _choice(f"{key}.level", stage.level, LEVELS)
        _positive(f"{key}.episodes", stage.episodes)
        if stage.alpha < 0 or stage.beta < 0 or stage.entropy < 0:
            raise ConfigError(f"{key}: alpha={stage.alpha}, beta={stage.beta} and entropy={stage.entropy} "
                              "must be >= 0")
    p = cfg.profile
    for name in ("resolution", "input_size", "parallel_episodes", "episodes_per_update", "log_every",
                 "checkpoint_every", "keep_checkpoints", "test_episodes"):
        _positive(f"profile.{name}", p[name])
    _positive("profile.replay_capacity", p.replay_capacity)
    if not isinstance(p.actor_warmup, int) or p.actor_warmup < 0:
        raise ConfigError(f"profile.actor_warmup={p.actor_warmup!r} is not valid; it must be an integer >= 0")
    if not isinstance(p.replay_updates, int) or p.replay_updates < 0:
        raise ConfigError(f"profile.replay_updates={p.replay_updates!r} is not valid; it must be an integer >= 0")
    if p.resolution < 16:
        raise ConfigError(f"profile.resolution={p.resolution} is not valid; it must be >= 16")
    _choice("profile.framing", p.framing, FRAMINGS)
    _choice("profile.advantage", p.advantage, ADVANTAGES)
    _choice("profile.reward", p.reward, REWARDS)
    _choice("profile.prediction_loss", p.prediction_loss, PREDICTION_LOSSES)
    _choice("profile.move_states", p.move_states, MOVE_STATES)
    if p.learner not in BUILTIN_LEARNERS:  # a learning rule of one's own, registered in roep.learner
        from roep.learner import LEARNERS

        _choice("profile.learner", p.learner, LEARNERS)
    for name in cfg.profile.fresh_actor_stages:
        _choice("profile.fresh_actor_stages", name, STAGE_ORDER)
    for name, share in cfg.profile.explore.items():
        _choice("profile.explore", name, STAGE_ORDER)
        if not 0 <= share < 1:
            raise ConfigError(f"profile.explore.{name}={share!r} is not valid; it must be in [0, 1)")
        if share > 0 and p.replay_updates == 0:
            raise ConfigError(f"profile.explore.{name}={share!r} needs profile.replay_updates >= 1 "
                              "(exploration episodes train the prediction through the replay)")
    for name, episodes in cfg.profile.teacher.items():
        _choice("profile.teacher", name, STAGE_ORDER)
        _count(f"profile.teacher.{name}", episodes)
    if p.baseline_episodes is not None:
        _positive("profile.baseline_episodes", p.baseline_episodes)
    if p.teacher_seen_pixels is not None:
        _count("profile.teacher_seen_pixels", p.teacher_seen_pixels, " (or null: evaluate.py's seen_pixels)")
    _count("profile.imitation_steps", p.imitation_steps)
    _choice("profile.imitation_ties", p.imitation_ties, IMITATION_TIES)
    _choice("profile.greedy_moves", p.greedy_moves, GREEDY_MOVES)
    _sure("profile.stop_when_sure", p.stop_when_sure)
    _count("profile.stop_when_sure_from", p.stop_when_sure_from, " (0: every view)")
    _named("profile.stop_when_named", p.stop_when_named)
    if p.stop_when_named < NEVER_NAMED and cfg.perception.fusion != "detect_tally":
        raise ConfigError(f"profile.stop_when_named={p.stop_when_named} reads detect_tally's count; perception.fusion="
                          f"{cfg.perception.fusion} has none (give perception.fusion=detect_tally, or {NEVER_NAMED:g}: never)")
    for key in ("imitation", "reinforce_weight"):
        for name, weight in cfg.profile[key].items():
            _choice(f"profile.{key}", name, STAGE_ORDER)
            if not weight >= 0:
                raise ConfigError(f"profile.{key}.{name}={weight!r} is not valid; it must be >= 0")
    _choice("perception.fusion", cfg.perception.fusion, FUSIONS)
    _choice("perception.move_input", cfg.perception.move_input, MOVE_INPUTS)
    if not cfg.perception.tally_excess >= 0:
        raise ConfigError(f"perception.tally_excess={cfg.perception.tally_excess!r} is not valid; it must be >= 0 "
                          "(0: the predictor does not read the count's excess)")
    if cfg.perception.tally_excess and cfg.perception.fusion != "detect_tally":
        raise ConfigError(f"perception.tally_excess={cfg.perception.tally_excess} reads detect_tally's count; perception.fusion="
                          f"{cfg.perception.fusion} has none (give perception.fusion=detect_tally)")
    try:
        check_weights(cfg.perception.weights)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if cfg.perception.fusion in CLASSIFIER_FUSIONS and not keeps_classifier(cfg.perception.weights):
        raise ConfigError(f"perception.fusion={cfg.perception.fusion} needs a backbone file that keeps its pretraining "
                          f"classifier; perception.weights={cfg.perception.weights!r} has none (python -m roep.pretrain "
                          f"--classifier-for FILE adds one)")
    if cfg.run_dir is not None and not str(cfg.run_dir).strip():
        raise ConfigError(f"run_dir={cfg.run_dir!r} is not valid; give a directory (or leave it out: Hydra's)")
    if cfg.init_from is not None and not Path(cfg.init_from).is_file():
        raise ConfigError(f"init_from={cfg.init_from!r}: no such checkpoint file")
    check_test_sets(cfg.test_sets or (), cfg.holdout)
    chosen_on = [name for name in cfg.test_sets or () if name in VALIDATION_SETS]
    if chosen_on:
        raise ConfigError(f"test_sets={list(cfg.test_sets)}: {', '.join(chosen_on)} is a validation set, played by "
                          f"evaluate.py (test_sets=[{chosen_on[0]}]), not after training; valid test sets: "
                          f"{', '.join(default_test_sets(cfg.holdout))}")
    if not cfg.optim.lr > 0:
        raise ConfigError(f"optim.lr={cfg.optim.lr} is not valid; it must be > 0")
    if cfg.optim.actor_lr is not None and not cfg.optim.actor_lr > 0:
        raise ConfigError(f"optim.actor_lr={cfg.optim.actor_lr} is not valid; it must be > 0 (or null: optim.lr)")


def validate_evaluation(cfg) -> "Path":
    """Check evaluate.py's values; returns the checkpoint file it will evaluate. Only the checkpoint's
    check imports torch (roep.checkpoint), so the other values are answered without its imports."""
    from roep.choices import GREEDY_MOVES, POLICIES
    from roep.devices import check_device, check_workers

    check_device(cfg.device)
    check_workers(cfg.workers, "workers")

    if cfg.mover is not None:
        _choice("mover", cfg.mover, POLICIES)
    for name in cfg.test_sets or ():
        _choice("test_sets", name, TEST_SETS)
    split_validation(cfg.test_sets or ())
    if cfg.episodes is not None:
        _positive("episodes", cfg.episodes)
    _positive("batch", cfg.batch)
    if cfg.greedy_moves is not None:
        _choice("greedy_moves", cfg.greedy_moves, GREEDY_MOVES)
    if cfg.stop_when_sure is not None:
        _sure("stop_when_sure", cfg.stop_when_sure)
    if cfg.stop_when_sure_from is not None:
        _count("stop_when_sure_from", cfg.stop_when_sure_from, " (0: every view)")
    if cfg.stop_when_named is not None:
        _named("stop_when_named", cfg.stop_when_named)
    if not 0 < cfg.seen_share <= 1:
        raise ConfigError(f"seen_share={cfg.seen_share!r} is not valid; it must be in (0, 1]")
    _count("seen_pixels", cfg.seen_pixels)
    if not 0 <= cfg.seen_of_largest <= 1:
        raise ConfigError(f"seen_of_largest={cfg.seen_of_largest!r} is not valid; it must be in [0, 1]")
    from roep.checkpoint import resolve_checkpoint

    return resolve_checkpoint(cfg.checkpoint)
