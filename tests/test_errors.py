"""Every bad command-line value: exit code 2 within seconds, one line naming it and the valid choices."""
from concurrent.futures import ThreadPoolExecutor

import pytest
import torch

from conftest import run_cli

# device=cuda is refused where torch finds no CUDA, before any work; valid on a GPU machine
NO_CUDA = [] if torch.cuda.is_available() else [
    (["train.py", "device=cuda"], "device='cuda' is not valid here: CUDA is not available on this machine"),
    (["evaluate.py", "checkpoint=weights/roep_quick_seed0.pt", "device=cuda:0"],
     "device='cuda:0' is not valid here: CUDA is not available on this machine"),
]

CASES = [
    (["train.py", "+stage=L9"], "stage='L9' is not valid; valid choices: L1, L2, L3, L4, L5, L6"),
    (["train.py", "holdout=13"], "holdout='13' is not valid; valid choices: none, 21, 42"),
    (["train.py", "-m", "holdout=21,13"], "holdout='13' is not valid; valid choices: none, 21, 42"),
    (["train.py", "stages.L2.episodes=-5"], "stages.L2.episodes=-5 is not valid; it must be an integer >= 1"),
    (["train.py", "+stage=L1", "stage.episodes=0"], "stage.episodes=0 is not valid; it must be an integer >= 1"),
    (["train.py", "+stage=L4", "stages.L4.episodes=6144"],
     "stages.L4.episodes has no effect with +stage=L4, which trains that stage alone; set it as stage.episodes"),
    (["train.py", "policy=foo"], "policy='foo' is not valid; valid choices: exhaustive, learned, oracle, passive"),
    (["train.py", "profile=fast"], "profile='fast' is not valid; valid choices: paper, quick, smoke"),
    (["train.py", "profile.framing=wide"], "profile.framing='wide' is not valid; valid choices: square, table"),
    (["train.py", "-m", "seed=0,-1"], "seed='-1' is not valid; it must be an integer in [0, 1000000)"),
    (["train.py", "frobnicate=1"], "unknown setting 'frobnicate'; valid settings: "),
    (["train.py", "init_from=/no/such.pt"], "init_from='/no/such.pt': no such checkpoint file"),
    (["train.py", "test_sets=[L3-holdout]"], "unknown test set 'L3-holdout' (the training/holdout sets need"),
    (["evaluate.py", "checkpoint=/no/such.pt"], "checkpoint='/no/such.pt': no such checkpoint file"),
    (["evaluate.py", "checkpoint=/no/such.pt", "mover=foo"], "mover='foo' is not valid; valid choices: learned,"),
    (["evaluate.py", "checkpoint=/no/such.pt", "test_sets=[L7]"], "test_sets='L7' is not valid; valid choices: L1,"),
    (["evaluate.py", "checkpoint=/no/such.pt", "test_sets=[L4,L4-validation]"],
     "test_sets=['L4', 'L4-validation'] mixes validation and test sets; evaluate L4-validation apart"),
    # Hydra's composition and type errors, checked for every value of a sweep before the first job
    (["train.py", "stages.L2.episodes=1.5"],
     "stages.L2.episodes=1.5 is not valid: Value '1.5' of type 'float' could not be converted to Integer"),
    (["train.py", "-m", "stages.L2.episodes=3,1.5"], "stages.L2.episodes=1.5 is not valid: Value '1.5'"),
    (["train.py", "perception.foo=2"],
     "unknown setting 'perception.foo'; valid keys of perception: fusion, move_input, dropout, weights, input_size"),
    (["train.py", "learner.explore={L9: 0.1}"],
     "unknown setting 'learner.explore.L9'; valid keys of learner.explore: L1, L2, L3, L4, L5, L6"),
    (["train.py", "learner=fast"], "learner='fast' is not valid; valid choices: explore, ours, paper"),
    (["train.py", "-m", "acting=paper,greedy"], "acting='greedy' is not valid; valid choices: ours, paper, two_objects"),
    (["train.py", "profile.teacher={L3: 0.5}"],  # the keys that moved from the profiles to the method's groups
     "unknown setting 'profile.teacher'; valid keys of profile: name, resolution, framing, input_size, backbone, backbone_random_looks, lr"),
    (["train.py", "profile.teacher={L3: 0.5}"], "(teacher is a setting of the learner group now: learner.teacher)"),
    (["train.py", "+stage=L1", "stage.foo=1"], "unknown setting 'stage.foo'; valid keys there: level, episodes,"),
    (["train.py", "test_sets=L1"], "test_sets=L1 is not valid: Invalid value assigned: str is not a ListConfig"),
    (["train.py", "seed=0,1"], "Ambiguous value for argument 'seed=0,1': add -m to sweep over its values"),
    (["train.py", "-m", "learner.name=reinforce,ppo"], "learner.name='ppo' is not valid; valid choices: reinforce"),
    (["train.py", "run_dir="], "run_dir='' is not valid; give a directory"),
    (["train.py", "hydra.run.dir="], "hydra.run.dir='' is not valid; give a directory"),
    (["train.py", "-m", "hydra.sweep.dir="], "hydra.sweep.dir='' is not valid; give a directory"),
    (["evaluate.py", "checkpoint=/no/such.pt", "episodes=1.5"], "episodes=1.5 is not valid: Value '1.5'"),
    (["evaluate.py", "checkpoint=README.md", "greedy_moves=max"],
     "greedy_moves='max' is not valid; valid choices: argmax, move_or_stop"),
    (["evaluate.py", "checkpoint=README.md", "stop_when_named=-3"],
     "stop_when_named=-3.0 is not valid; it must be a count in [0, 20] (20: never)"),
    (["evaluate.py", "checkpoint=README.md", "stop_when_sure=0.2"],
     "stop_when_sure=0.2 is not valid; it must be a probability in [0.5, 1.0] (1.0: never)"),
    (["evaluate.py", "checkpoint=README.md", "seen_share=0"], "seen_share=0.0 is not valid; it must be in (0, 1]"),
    (["evaluate.py", "checkpoint=README.md", "tag=../eval"], "tag='../eval' is not valid; it names eval_<tag>.json"),
    (["evaluate.py", "checkpoint=README.md", "seen_pixels=-3"], "seen_pixels=-3 is not valid; it must be an integer >= 0"),
    (["evaluate.py", "checkpoint=README.md", "seen_of_largest=2"], "seen_of_largest=2.0 is not valid; it must be in [0, 1]"),
    # where it runs (roep.devices, roep.env.workers)
    (["train.py", "device=tpu"], "device='tpu' is not valid; valid choices: auto, cpu, cuda, cuda:N"),
    (["train.py", "-m", "env.workers=1,0"], "env.workers=0 is not valid; it must be an integer >= 1 or auto"),
    (["evaluate.py", "checkpoint=/no/such.pt", "workers=two"], "workers='two' is not valid; it must be an integer"),
    # files that are not checkpoints: named, never a traceback
    (["evaluate.py", "checkpoint=README.md"], "checkpoint README.md is truncated or corrupted"),
    # an outputs folder with no runs in it: a user's own outputs/ may hold this run, refused first for that
    (["train.py", "init_from=README.md", "outputs=outputs/no_runs_here"], "checkpoint README.md is truncated or corrupted"),
    (["-m", "roep.evaluation", "README.md"], "checkpoint README.md is truncated or corrupted"),
    (["-m", "roep.checkpoint", "upgrade", "/no/such.pt"], "checkpoint /no/such.pt does not exist"),
    (["-m", "roep.show", "--object", "marbel"], "unknown object 'marbel'; valid objects: cracker_box,"),
    (["-m", "roep.evaluation", "/no/such.pt", "--level", "L7"], "unknown level 'L7'; valid levels: L1, L2, L3, L4, L5, L6"),
    *NO_CUDA,
]


@pytest.fixture(scope="module")
def answers():
    """Every case's process, run a few at a time: each spends its seconds importing, not waiting."""
    with ThreadPoolExecutor(max_workers=3) as pool:
        running = {tuple(args): pool.submit(run_cli, *args, timeout=120) for args, _ in CASES}
        return {args: future.result() for args, future in running.items()}


@pytest.mark.parametrize("args, message", CASES, ids=[" ".join(a) for a, _ in CASES])
def test_bad_value_is_one_clear_line(answers, args, message):
    proc = answers[tuple(args)]
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert message in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
