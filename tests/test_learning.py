"""Does the paper's agent learn at all? A short L1 training run, evaluated on fresh episodes."""
from omegaconf import OmegaConf

from roep.env import ROEPEnv, camera_settings
from roep.evaluation import evaluate_policy
from roep.checkpoint import load_agent

from conftest import ROOT, run_cli

# quick's L1 is acted by the oracle (learner.teacher): one view per episode; 1024 of them train here in
# about 170 s beside other work and reach 0.94 on the episodes below (entry 18)
EPISODES = 1024
TEST_SEED = 987_654  # far from the training seeds (1000 * seed + stage)
TEST_EPISODES = 500
# Chance is 0.5; a 500-episode estimate has a standard deviation of at most 0.022, so 0.8 is far
# above chance. Measured: docs/training.md, "How fast it learns".
MIN_ACCURACY = 0.8


def test_l1_accuracy_rises_above_chance(tmp_path):
    proc = run_cli("train.py", "profile=quick", "+stage=L1", f"stage.episodes={EPISODES}", f"run_dir={tmp_path}",
                   "evaluate=false",
                   timeout=400)
    assert proc.returncode == 0, proc.stderr[-3000:]
    agent, state = load_agent(tmp_path / "L1" / "final.pt")
    quick = OmegaConf.load(ROOT / "conf" / "profile" / "quick.yaml")
    assert state["meta"]["backbone_weights"].startswith(f"file:{quick.backbone} (sha256 ")
    env = ROEPEnv("L1", batch_size=50, seed=TEST_SEED, **camera_settings(state["config"]["profile"]))
    metrics = evaluate_policy(agent, agent.policy(), env, TEST_EPISODES)
    assert metrics["episodes"] == TEST_EPISODES
    assert metrics["accuracy"] >= MIN_ACCURACY, metrics
