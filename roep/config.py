"""Typed configuration: the schema behind conf/*.yaml, registered in Hydra's ConfigStore.

Hydra checks every composed config against these dataclasses (types and keys), and `validate`
refuses bad values with one line naming the value and the valid choices, before any work starts.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, OmegaConf

from roep.errors import ConfigError
from roep.scenes import HOLDOUT_SIZES, LEVELS
from roep.scenes.appearance import APPEARANCES
from roep.scenes.testsets import TEST_SETS, VALIDATION_SETS, check_test_sets, default_test_sets, split_validation

STAGE_ORDER = ("L1", "L2", "L3", "L4", "L5", "L6")  # L5, L6: beyond the paper, after its L4 (+stage=L5)
HOLDOUT_CHOICES = ("none", *map(str, HOLDOUT_SIZES))
LOGGERS = ("csv", "tensorboard", "wandb")
MAX_SEED = 10**6  # training scene seeds (1000 * seed + stage) then stay below the test seeds (>= 10**9)


def every_stage() -> dict[str, float]:
    """A per-stage setting that is off in every stage (each key there, so that one can be overridden)."""
    return dict.fromkeys(STAGE_ORDER, 0.0)


@dataclass
class StageConfig:
    level: str = MISSING
    episodes: int = MISSING
    alpha: float = 1e-2
    beta: float = 1.0
    rehearse: Optional[str] = None  # training only: a level whose scenes are mixed in (roep.scenes.SceneSampler)
    rehearse_share: float = 0.0  # the share of the stage's episodes drawn from it


@dataclass
class ProfileConfig:
    """The budget and the frames (conf/profile/); the method comes from the groups its defaults pick."""
    name: str = MISSING
    resolution: int = MISSING  # frame width in pixels
    framing: str = "square"  # roep.scenes.geometry: square (the whole view) | table (the band holding the table)
    input_size: int = MISSING  # the width the backbone reads
    backbone: str = "auto"  # the frozen backbone's weights: auto | imagenet | random | PATH
    # the backbone of the runs in randomised looks (Table VI's ours_random, roep.harder); null: backbone
    backbone_random_looks: Optional[str] = None
    lr: float = 1e-4  # Adam's learning rate
    episodes: dict[str, int] = field(default_factory=dict)  # training episodes per stage
    # the L4 training episodes of the fixed-move baselines (passive, random, exhaustive), which have no
    # move policy to learn; null: episodes.L4, as the paper's
    baseline_episodes: Optional[int] = None
    parallel_episodes: int = 32
    episodes_per_update: int = 32
    log_every: int = 1000
    checkpoint_every: int = 10000
    keep_checkpoints: int = 2
    test_episodes: int = 10000


@dataclass
class LearnerConfig:
    """How a stage learns (conf/learner/; roep.learner). The paper's rule is the default of every key."""
    name: str = "reinforce"  # the learning rule (roep.learner.LEARNERS), which a user may extend
    actor_lr: Optional[float] = None  # the move policy's and its baseline's learning rate; null: profile.lr
    entropy: float = 0.0  # entropy bonus of the move policy, relative to REINFORCE
    # the return the move policy learns from (roep.losses.REWARDS): paper = +-1 for a right or wrong
    # answer; probability, clipped_linear = the predictor's probability of the right answer (IRRL)
    reward: str = "paper"
    # where the existence prediction is supervised (roep.losses): final = after the last view (the
    # paper's); every_step = after every view, so the memory learns to answer from any number of them
    prediction_loss: str = "final"
    replay_updates: int = 0  # prediction-only updates on replayed episodes after each fresh one
    replay_capacity: int = 1024  # episodes the replay keeps
    fresh_actor_stages: list[str] = field(default_factory=list)  # stages whose move policy starts afresh
    # share of such a stage's episodes during which the fresh (uniform) move policy is not updated:
    # the prediction first learns to read the views after moves, then moving can pay
    actor_warmup: float = 0.0
    # stage -> share of its episodes acted with random moves, which train only the prediction (via the
    # replay) so that it learns to read the views after moves
    explore: dict[str, float] = field(default_factory=every_stage)
    # stage -> share of its episodes, at its start, acted by the oracle (ground truth, in training
    # only), whose moves the move policy imitates (cross-entropy) while the prediction learns
    teacher: dict[str, float] = field(default_factory=every_stage)
    # stage -> weight of a cross-entropy of the move policy towards the oracle's move at every state its
    # own episodes reach (DAgger-like: the teacher labels where the policy went)
    imitation: dict[str, float] = field(default_factory=every_stage)


@dataclass
class ActingConfig:
    """How the learned move policy acts greedily in evaluation (conf/acting/; roep.modules.agent).
    Training samples its moves, so none of it changes training. The paper's is the default of every key."""
    # argmax over the three actions, or move_or_stop: stop unless both moves together are likelier
    greedy_moves: str = "argmax"
    stop_when_sure: float = 1.0  # stop where the predictor is surer of its answer than this; 1.0: never
    stop_when_sure_from: int = 0  # that rule from the view after this many moves on; 0: every view
    # with fusion=detect_tally, stop where the memory's count of other objects named exceeds this and
    # the predictor answers no (two others named prove the query absent among two objects); 20.0: never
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
    """The model's perception (conf/perception/; roep.modules.perception), on the profile's backbone."""
    fusion: str = "concat"  # the head on the backbone's features (roep.choices.FUSIONS); concat: the paper's
    move_input: str = "memory"  # what the move policy and its baseline read (roep.choices.MOVE_INPUTS)
    dropout: float = 0.18
    weights: str = "auto"  # the backbone's weights (config.yaml: profile.backbone)
    input_size: int = 224  # (config.yaml: profile.input_size)
    autocast: bool = False  # the frozen backbone in float16 on a GPU, bfloat16 on the CPU (torch.autocast)


@dataclass
class EnvConfig:
    workers: Any = 1  # renderer processes (roep.env.workers): an integer >= 1, or auto (from the core count)
    appearance: str = "fixed"  # random: lights, colours and camera jitter drawn per episode (roep.scenes.appearance)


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
    learner: LearnerConfig = field(default_factory=LearnerConfig)
    acting: ActingConfig = field(default_factory=ActingConfig)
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
    tag: Optional[str] = None  # the eval file's name: null (eval.json, eval_<mover>.json) | NAME (eval_NAME.json)


def register() -> None:
    """The schemas in Hydra's ConfigStore, the `roep.under` resolver of hydra.sweep.subdir, and the `roep.either` resolver (its first argument unless
    that is null) with which hydra.run.dir follows run_dir=X."""
    if not OmegaConf.has_resolver("roep.either"):
        OmegaConf.register_new_resolver("roep.either", lambda value, default: default if value is None else value)
    if not OmegaConf.has_resolver("roep.under"):  # a sweep's folder: the experiment, under its swept settings if any
        OmegaConf.register_new_resolver("roep.under", lambda folder, experiment: f"{folder}/{experiment}" if folder else experiment)
    cs = ConfigStore.instance()
    cs.store(name="base_config", node=TrainConfig)
    cs.store(name="base_evaluate", node=EvaluateConfig)
    for group, node in (("profile", ProfileConfig), ("policy", PolicyConfig), ("logger", LoggerConfig),
                        ("stage", StageConfig), ("perception", PerceptionConfig), ("learner", LearnerConfig),
                        ("acting", ActingConfig)):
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


def _share(name: str, value: Any, upto: str = "]") -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0 <= value < 1 if upto == ")" else 0 <= value <= 1):
        raise ConfigError(f"{name}={value!r} is not valid; it must be a share in [0, 1{upto}")


def validate_learner(learner) -> None:
    """The learner group's values (conf/learner/)."""
    from roep.choices import BUILTIN_LEARNERS, PREDICTION_LOSSES, REWARDS

    if learner.name not in BUILTIN_LEARNERS:  # a learning rule of one's own, registered in roep.learner
        from roep.learner import LEARNERS

        _choice("learner.name", learner.name, LEARNERS)
    if learner.actor_lr is not None and not learner.actor_lr > 0:
        raise ConfigError(f"learner.actor_lr={learner.actor_lr} is not valid; it must be > 0 (or null: profile.lr)")
    if not learner.entropy >= 0:
        raise ConfigError(f"learner.entropy={learner.entropy!r} is not valid; it must be >= 0")
    _choice("learner.reward", learner.reward, REWARDS)
    _choice("learner.prediction_loss", learner.prediction_loss, PREDICTION_LOSSES)
    _count("learner.replay_updates", learner.replay_updates)
    _positive("learner.replay_capacity", learner.replay_capacity)
    for name in learner.fresh_actor_stages:
        _choice("learner.fresh_actor_stages", name, STAGE_ORDER)
    _share("learner.actor_warmup", learner.actor_warmup)
    for name, share in learner.explore.items():
        _choice("learner.explore", name, STAGE_ORDER)
        _share(f"learner.explore.{name}", share, ")")
        if share > 0 and learner.replay_updates == 0:
            raise ConfigError(f"learner.explore.{name}={share!r} needs learner.replay_updates >= 1 "
                              "(exploration episodes train the prediction through the replay)")
    for name, share in learner.teacher.items():
        _choice("learner.teacher", name, STAGE_ORDER)
        _share(f"learner.teacher.{name}", share)
    for name, weight in learner.imitation.items():
        _choice("learner.imitation", name, STAGE_ORDER)
        if not weight >= 0:
            raise ConfigError(f"learner.imitation.{name}={weight!r} is not valid; it must be >= 0")


def validate_acting(acting, fusion: str, prefix: str = "acting.") -> None:
    """The acting group's values (conf/acting/; evaluate.py's overrides with prefix="")."""
    from roep.choices import GREEDY_MOVES, NEVER_NAMED

    if acting.get("greedy_moves") is not None:
        _choice(f"{prefix}greedy_moves", acting.greedy_moves, GREEDY_MOVES)
    if acting.get("stop_when_sure") is not None:
        _sure(f"{prefix}stop_when_sure", acting.stop_when_sure)
    if acting.get("stop_when_sure_from") is not None:
        _count(f"{prefix}stop_when_sure_from", acting.stop_when_sure_from, " (0: every view)")
    named = acting.get("stop_when_named")
    if named is not None:
        _named(f"{prefix}stop_when_named", named)
        if named < NEVER_NAMED and fusion is not None and fusion != "detect_tally":
            raise ConfigError(f"{prefix}stop_when_named={named} reads detect_tally's count; perception.fusion="
                              f"{fusion} has none (give perception=ours, or {NEVER_NAMED:g}: never)")


def validate(cfg) -> None:
    """Check every value that would fail later, cheaply: no rendering, no model building."""
    # no torch here (roep.choices; only the classifier's heads open their weights file): a bad value is
    # answered before torch's import, about 3 s
    from roep.choices import CLASSIFIER_FUSIONS, FRAMINGS, FUSIONS, MOVE_INPUTS, POLICIES, check_weights, keeps_classifier
    from roep.devices import check_device, check_workers

    check_device(cfg.device)
    check_workers(cfg.env.workers)
    _choice("env.appearance", cfg.env.appearance, APPEARANCES)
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
        if stage.alpha < 0 or stage.beta < 0:
            raise ConfigError(f"{key}: alpha={stage.alpha} and beta={stage.beta} must be >= 0")
        if stage.rehearse is not None:
            _choice(f"{key}.rehearse", stage.rehearse, LEVELS)
        if not 0.0 <= stage.rehearse_share <= 1.0:
            raise ConfigError(f"{key}.rehearse_share={stage.rehearse_share} is not valid; it must be in [0, 1]")
    p = cfg.profile
    for name in ("resolution", "input_size", "parallel_episodes", "episodes_per_update", "log_every",
                 "checkpoint_every", "keep_checkpoints", "test_episodes"):
        _positive(f"profile.{name}", p[name])
    if p.resolution < 16:
        raise ConfigError(f"profile.resolution={p.resolution} is not valid; it must be >= 16")
    _choice("profile.framing", p.framing, FRAMINGS)
    if p.baseline_episodes is not None:
        _positive("profile.baseline_episodes", p.baseline_episodes)
    if not p.lr > 0:
        raise ConfigError(f"profile.lr={p.lr} is not valid; it must be > 0")
    _choice("perception.fusion", cfg.perception.fusion, FUSIONS)
    _choice("perception.move_input", cfg.perception.move_input, MOVE_INPUTS)
    validate_learner(cfg.learner)
    validate_acting(cfg.acting, cfg.perception.fusion)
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


def validate_evaluation(cfg) -> "Path":
    """Check evaluate.py's values; returns the checkpoint file it will evaluate. Only the checkpoint's
    check imports torch (roep.checkpoint), so the other values are answered without its imports."""
    from roep.choices import POLICIES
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
    validate_acting(cfg, None, prefix="")
    if cfg.tag is not None and not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", str(cfg.tag)):
        raise ConfigError(f"tag={cfg.tag!r} is not valid; it names eval_<tag>.json: letters, digits, '_', '.' and '-'")
    if not 0 < cfg.seen_share <= 1:
        raise ConfigError(f"seen_share={cfg.seen_share!r} is not valid; it must be in (0, 1]")
    _count("seen_pixels", cfg.seen_pixels)
    if not 0 <= cfg.seen_of_largest <= 1:
        raise ConfigError(f"seen_of_largest={cfg.seen_of_largest!r} is not valid; it must be in [0, 1]")
    from roep.checkpoint import resolve_checkpoint

    return resolve_checkpoint(cfg.checkpoint)
