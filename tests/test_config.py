import re

import pytest
import yaml
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from conftest import ROOT
from roep.choices import CLASSIFIER_FUSIONS
from roep.config import (STAGE_ORDER, ActingConfig, ConfigError, LearnerConfig, LoggerConfig, PerceptionConfig, PolicyConfig,
                         ProfileConfig, StageConfig, TrainConfig, register, validate)

register()
CONF = ROOT / "conf"


def make(*overrides):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose("config", overrides=list(overrides))


@pytest.mark.parametrize("group,schema", [("profile", ProfileConfig), ("stage", StageConfig),
                                          ("policy", PolicyConfig), ("logger", LoggerConfig),
                                          ("learner", LearnerConfig), ("acting", ActingConfig)])
def test_yaml_matches_dataclass(group, schema):
    files = sorted((CONF / group).glob("*.yaml"))
    assert files
    for path in files:
        keys = set(yaml.safe_load(path.read_text())) - {"defaults"}
        assert keys == set(schema.__dataclass_fields__), path.name


def test_perception_is_its_group_and_the_backbone_the_profiles():
    """conf/perception/ holds the head's keys, config.yaml the backbone's (which the profile names)."""
    top = yaml.safe_load((CONF / "config.yaml").read_text())["perception"]
    for path in sorted((CONF / "perception").glob("*.yaml")):
        assert set(yaml.safe_load(path.read_text())) | set(top) == set(PerceptionConfig.__dataclass_fields__), path.name


@pytest.mark.parametrize("group,schema", [("perception", PerceptionConfig), ("learner", LearnerConfig),
                                          ("acting", ActingConfig)])
def test_each_groups_paper_option_is_the_paper(group, schema):
    """The dataclasses' defaults are the paper's method (roep.config), and each group's paper option
    sets exactly them: a head on concat features, REINFORCE + cross-entropy alone, argmax acting."""
    paper = yaml.safe_load((CONF / group / "paper.yaml").read_text())
    assert paper == {key: value for key, value in OmegaConf.to_container(OmegaConf.structured(schema)).items()
                     if key in paper}
    ours = yaml.safe_load((CONF / group / "ours.yaml").read_text())
    assert ours != paper  # the quick reproduction departs in every group


def test_paper_groups_are_the_papers_method():
    cfg = make("profile=quick", "perception=paper", "learner=paper", "acting=paper", "perception.weights=random")
    assert cfg.perception.fusion == "concat" and cfg.perception.move_input == "memory"  # the actor reads the memory only
    assert cfg.learner.actor_lr is None and cfg.learner.reward == "paper" and cfg.learner.entropy == 0.0
    assert cfg.learner.replay_updates == 0 and cfg.learner.fresh_actor_stages == []
    off = dict.fromkeys(STAGE_ORDER, 0.0)  # no oracle, no random moves, in any stage
    assert cfg.learner.teacher == off and cfg.learner.imitation == off and cfg.learner.explore == off
    assert cfg.acting.greedy_moves == "argmax" and cfg.acting.stop_when_sure == 1.0 and cfg.acting.stop_when_named == 20
    assert cfg.profile.episodes.L4 == make("profile=quick").profile.episodes.L4  # the budget stays the profile's
    validate(cfg)


def test_a_profile_picks_its_groups():
    quick, paper = make("profile=quick"), make("profile=paper")
    assert quick.perception.fusion == "detect_tally" and quick.learner.teacher.L3 > 0 and quick.acting.stop_when_sure < 1
    assert paper.perception.fusion == "concat" and not any(paper.learner.teacher.values())
    assert paper.acting.greedy_moves == "argmax"
    assert make("profile=quick", "learner=paper").learner.replay_updates == 0  # the command line picks over the profile


@pytest.mark.parametrize("profile", ["smoke", "quick", "paper"])
@pytest.mark.parametrize("policy", ["learned", "passive", "random", "exhaustive"])
def test_every_combination_composes_and_validates(profile, policy):
    # a random backbone where the profile's head can take one (detect_tally reads its file's classifier)
    own = make(f"profile={profile}").perception.fusion in CLASSIFIER_FUSIONS
    cfg = make(f"profile={profile}", f"policy={policy}", *([] if own else ["perception.weights=random"]))
    obj = OmegaConf.to_object(cfg)
    assert isinstance(obj, TrainConfig) and isinstance(obj.stages["L3"], StageConfig)
    assert [s.level for s in obj.stages.values()] == ["L1", "L2", "L3", "L4"]
    validate(cfg)


def test_paper_profile_is_the_paper_protocol():
    cfg = make("profile=paper")
    assert [cfg.stages[s].episodes for s in ("L1", "L2", "L3", "L4")] == [900_000, 900_000, 400_000, 400_000]
    assert [cfg.stages[s].alpha for s in ("L1", "L2", "L3", "L4")] == [1e-2, 1e-2, 1e-2, 1e-4]
    assert cfg.profile.lr == 1e-4 and cfg.profile.test_episodes == 10_000
    assert cfg.profile.resolution == 256 and cfg.perception.input_size == 224 and cfg.perception.weights == "auto"
    assert cfg.perception.dropout == 0.18
    for group in ("perception", "learner", "acting"):  # the paper's method in every group
        assert cfg[group] == OmegaConf.merge(cfg[group], yaml.safe_load((CONF / group / "paper.yaml").read_text()))


def test_stage_overrides():
    cfg = make("+stage=L3", "stage.episodes=5", "profile=smoke")
    assert cfg.stage.level == "L3" and cfg.stage.episodes == 5 and cfg.stages.L3.episodes == 32
    cfg = make("stages.L2.episodes=7", "profile=smoke")
    assert cfg.stages.L2.episodes == 7 and cfg.stages.L1.episodes == 32 and cfg.stage is None


@pytest.mark.parametrize("profile", ["smoke", "quick", "paper"])
def test_baselines_train_l4_for_the_profiles_baseline_episodes(profile):
    learned = make(f"profile={profile}", "+stage=L4")
    own = learned.profile.baseline_episodes
    assert learned.stage.episodes == learned.stages.L4.episodes == learned.profile.episodes.L4
    for policy in ("passive", "random", "exhaustive"):
        cfg = make(f"profile={profile}", f"policy={policy}", "+stage=L4")
        assert cfg.stage.episodes == (cfg.profile.episodes.L4 if own is None else own)
        assert make(f"profile={profile}", f"policy={policy}", "+stage=L4", "stage.episodes=5").stage.episodes == 5
        assert make(f"profile={profile}", f"policy={policy}", "+stage=L4",
                    "profile.baseline_episodes=7").stage.episodes == 7
    assert make(f"profile={profile}", "policy=oracle", "+stage=L4").stage.episodes == learned.profile.episodes.L4


def _hydra_run_dir(*overrides):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose("config", overrides=list(overrides), return_hydra_config=True).hydra.run.dir


def test_run_dir_names_the_experiment():
    from roep.bookkeeping import default_run_dir

    cfg = make("profile=smoke", "policy=random", "holdout=21", "seed=2")
    assert cfg.run_dir is None  # Hydra's output directory, named after the experiment
    assert str(default_run_dir(cfg)) == "outputs/smoke/random-holdout_21-seed2"  # the same without a Hydra app
    assert _hydra_run_dir("profile=smoke", "policy=random", "holdout=21", "seed=2") == str(default_run_dir(cfg))
    assert _hydra_run_dir("profile=smoke", "outputs=/tmp/x") == "/tmp/x/smoke/learned-holdout_none-seed0"
    assert _hydra_run_dir("profile=smoke", "run_dir=/tmp/y") == "/tmp/y"  # Hydra's files go with the run


def test_evaluate_config_matches_dataclass():
    from roep.config import EvaluateConfig

    keys = set(yaml.safe_load((CONF / "evaluate.yaml").read_text())) - {"defaults", "hydra"}
    assert keys == set(EvaluateConfig.__dataclass_fields__)


@pytest.mark.parametrize("overrides,message", [
    (["policy=oracle"], "policy=oracle is evaluation-only"),
    (["holdout=13"], "holdout='13' is not valid; valid choices: none, 21, 42"),
    (["env.appearance=foggy"], "env.appearance='foggy' is not valid; valid choices: fixed, random"),
    (["stages.L2.episodes=-5"], "stages.L2.episodes=-5 is not valid; it must be an integer >= 1"),
    (["+stage=L2", "stage.level=L7"], "stage.level='L7' is not valid; valid choices: L1, L2, L3, L4, L5, L6"),
    (["+stage=L5", "stage.rehearse=L0"], "stage.rehearse='L0' is not valid; valid choices: L1, L2, L3, L4, L5, L6"),
    (["+stage=L5", "stage.rehearse_share=2"], "stage.rehearse_share=2.0 is not valid; it must be in [0, 1]"),
    (["perception.weights=/no/such.pt"], "perception.weights='/no/such.pt' is not valid"),
    (["init_from=/no/such.pt"], "init_from='/no/such.pt': no such checkpoint file"),
    (["profile.resolution=8"], "profile.resolution=8 is not valid"),
    (["perception.fusion=sum"], "perception.fusion='sum' is not valid; valid choices: concat, detect_inventory, "
                                "detect_tally"),
    (["perception.fusion=detect_inventory", "perception.weights=random", "acting=paper"], "perception.fusion=detect_inventory needs a backbone file that keeps "
                                             "its pretraining classifier; perception.weights="),
    (["perception.move_input=view"], "perception.move_input='view' is not valid; valid choices: memory, memory_visual"),
    (["seed=1000000"], "seed=1000000 is not valid; it must be an integer in [0, 1000000)"),
    (["learner.actor_lr=0"], "learner.actor_lr=0.0 is not valid"),
    (["learner.fresh_actor_stages=[L7]"], "learner.fresh_actor_stages='L7' is not valid; valid choices: L1"),
    (["learner.entropy=-1"], "learner.entropy=-1.0 is not valid; it must be >= 0"),
    (["learner.reward=bonus"], "learner.reward='bonus' is not valid; valid choices: paper, probability"),
    (["learner.prediction_loss=all"], "learner.prediction_loss='all' is not valid; valid choices: final, every_step"),
    (["learner.actor_warmup=2"], "learner.actor_warmup=2.0 is not valid; it must be a share in [0, 1]"),
    (["+learner.explore.L7=0.5"], "learner.explore='L7' is not valid; valid choices: L1"),
    (["learner.explore={L3: 1.0}"], "learner.explore.L3=1.0 is not valid; it must be a share in [0, 1)"),
    (["learner.teacher={L3: -1}"], "learner.teacher.L3=-1.0 is not valid; it must be a share in [0, 1]"),
    (["+learner.teacher.L7=0.5"], "learner.teacher='L7' is not valid; valid choices: L1"),
    (["learner.imitation={L4: -0.5}"], "learner.imitation.L4=-0.5 is not valid; it must be >= 0"),
    (["learner.explore={L3: 0.5}", "learner.replay_updates=0"], "learner.explore.L3=0.5 needs learner.replay_updates >= 1"),
    (["learner.name=ppo"], "learner.name='ppo' is not valid; valid choices: reinforce"),
    (["profile.baseline_episodes=0"], "profile.baseline_episodes=0 is not valid; it must be an integer >= 1"),
    (["acting.greedy_moves=sample"], "acting.greedy_moves='sample' is not valid; valid choices: argmax, move_or_stop"),
    (["acting.stop_when_sure=1.5"], "acting.stop_when_sure=1.5 is not valid; it must be a probability in [0.5, 1.0] "
                                    "(1.0: never)"),
    (["acting.stop_when_sure_from=-1"], "acting.stop_when_sure_from=-1 is not valid; it must be an integer >= 0 "
                                        "(0: every view)"),
    (["acting.stop_when_named=25"], "acting.stop_when_named=25.0 is not valid; it must be a count in [0, 20] (20: never)"),
    (["perception=paper", "acting=two_objects"], "acting.stop_when_named=1.9 reads detect_tally's count; perception.fusion=concat has none"),
    (["test_sets=[L2-holdout]"], "unknown test set 'L2-holdout'"),
    (["test_sets=[L4,L4-validation]"], "L4-validation is a validation set, played by evaluate.py"),
    (["run_dir=' '"], "run_dir=' ' is not valid; give a directory"),
])
def test_validate_refuses_bad_values(overrides, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        validate(make("profile=smoke", *overrides))


@pytest.mark.parametrize("launcher, target", [
    ("submitit_slurm", "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher"),
    ("slurm", "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher"),
    ("submitit_local", "hydra_plugins.hydra_submitit_launcher.submitit_launcher.LocalLauncher"),
])
def test_cluster_launchers_compose(launcher, target):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=[f"hydra/launcher={launcher}", "holdout=21"], return_hydra_config=True)
    assert cfg.hydra.launcher._target_ == target
    if launcher == "slurm":
        assert cfg.hydra.launcher.gpus_per_node == 1 and cfg.hydra.launcher.timeout_min == 1440
    assert cfg.hydra.sweep.subdir == "learned-holdout_21-seed0"  # readable job names
