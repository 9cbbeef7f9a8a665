"""python -m roep.sweep: the stopping rules read off one play without them, checked against real plays."""
import pytest
import torch

from conftest import run_cli
from roep.env import ROEPEnv
from roep.env.roep_env import CIRCLE_LEFT, CIRCLE_RIGHT, STOP
from roep.metrics import table_says_move
from roep.modules.agent import NO
from roep.modules.policies import SEEN


def test_a_sweep_reads_each_rules_play_off_the_play_without_rules(small_renderer):
    """roep.sweep: a stopping rule only turns a move into a stop, so the episodes played with
    stop_when_sure=C (from view K on) are the unruled ones cut where the predictor is first surer than
    C from step K on, with the same answers, moves and reasoning metrics."""
    from roep import sweep
    from roep.evaluation import Player, run_together
    from roep.metrics import query_and_scene
    from roep.modules import Agent

    def play(sure: float, sure_from: int = 0):
        torch.manual_seed(4)
        agent = Agent("random", input_size=32, greedy_moves="move_or_stop", stop_when_sure=sure,
                      stop_when_sure_from=sure_from)
        with torch.no_grad():
            agent.actor[0].module.net[-1].bias.copy_(torch.tensor([3.0, 3.0, -3.0]))  # a policy that keeps moving
        env = ROEPEnv("L3", batch_size=8, resolution=32, seed=9, renderer=small_renderer, query_pixels=False)
        (played, _), = run_together([Player(agent, agent.policy(), env)], 16, keep=("answer_logits", "memory"), seed=1)
        return played

    played = play(1.0)
    unruled = sweep.reduce_play(played, SEEN.at(32))
    assert unruled["moves"].float().mean() > 3  # the unruled policy moves, so a rule has steps to cut
    scenes = [query_and_scene(played, i) for i in range(len(played))]
    assert unruled["needed"].tolist() == [table_says_move(query, scene, SEEN.at(32), most) for query, scene, most in scenes]
    c = unruled["sure"][unruled["mask"]].median().item()
    for sure_from in (0, 1):
        real = play(c, sure_from)
        cut = sweep.figures(unruled, c, sure_from)
        assert 0 < real["moves"].float().mean() < unruled["moves"].float().mean()
        assert cut["moves"] == pytest.approx(real["moves"].double().mean().item())
        assert cut["accuracy"] == pytest.approx(100 * (real["answer"] == real["label"].long()).double().mean().item())
        assert cut["table_agreement"] == pytest.approx(
            (sweep.reduce_play(real, SEEN.at(32))["needed"] == (real["steps", "move"][:, 0] != STOP)).double().mean().item())
    assert sweep.figures(unruled)["moves"] == pytest.approx(unruled["moves"].double().mean().item())


def test_a_sweeps_count_rule_cuts_where_two_others_are_named_and_the_answer_is_no():
    """stop_when_named N: the play is cut at the first step whose count exceeds N and whose answer is
    no; a play without the memory's count cannot be swept for it (one line, no traceback)."""
    from roep import sweep

    left = CIRCLE_LEFT
    play = {"sure": torch.tensor([[0.995, 0.6, 0.6], [0.8, 0.6, 0.6], [0.8, 0.995, 0.6], [0.8, 0.9, 0.7]]),
            "answer": torch.tensor([[1, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 0]]),
            "move": torch.tensor([[left, left, STOP], [STOP, STOP, STOP], [left, left, STOP], [left, left, STOP]]),
            "mask": torch.tensor([[True, True, True], [True, False, False], [True, True, True], [True, True, True]]),
            "moves": torch.tensor([2, 0, 2, 2]), "final_answer": torch.tensor([0, 1, 0, 0]),
            "label": torch.tensor([1, 0, 1, 1]), "needed": torch.tensor([False, True, True, True]),
            "best": [[], [CIRCLE_LEFT], [CIRCLE_LEFT], [CIRCLE_RIGHT]],
            "count": torch.tensor([[2.1, 1.0, 1.0], [1.0, 1.0, 1.0], [2.1, 2.1, 2.1], [1.0, 2.1, 2.1]])}
    # answer 1 is "yes": episode 0's start view is named-out but answered yes, so it is not cut there
    assert NO == 0
    _, ends, answer = sweep.cut(play, named=1.9)
    assert ends.tolist() == [2, 0, 0, 1] and answer.tolist() == [0, 1, 0, 0]
    assert sweep.figures(play, named=2.1)["moves"] == 1.5  # a count at the rule's value does not fire
    assert sweep.figures(play, 0.99)["accuracy"] == 50.0  # episode 0 cut at once, right; 2 after one move, right
    with pytest.raises(ValueError, match="perception.fusion=detect_tally"):
        sweep.cut({**play, "count": None}, named=1.9)


def test_the_sweep_command_agrees_with_the_evaluation(smoke_run, tmp_path):
    """python -m roep.sweep on the smoke model: each setting's row, and its own setting's row equals
    the evaluation of the same episodes by evaluate_checkpoint."""
    import pandas as pd

    import roep.evaluation as evaluation

    copy = tmp_path / "L4" / "final.pt"
    copy.parent.mkdir()
    copy.write_bytes((smoke_run / "L4" / "final.pt").read_bytes())
    report, _ = evaluation.evaluate_checkpoint(copy, ["L3-validation"], progress=False, episodes=16)
    proc = run_cli("-m", "roep.sweep", str(copy), "--sets", "L3-validation", "--episodes", "16", "--sure", "1.0", "0.99",
                   "--sure-from", "0", "1", "--named", "20", "1.9", "--out", str(tmp_path / "sweep.csv"), timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "the same figures as" in proc.stdout and "DIFFERENT" not in proc.stdout
    table = pd.read_csv(tmp_path / "sweep.csv")
    assert len(table) == 8
    own = table[(table.stop_when_sure == 0.99) & (table.stop_when_sure_from == 1) & (table.stop_when_named == 20)]  # acting=ours
    assert own["L3-validation accuracy"].item() == pytest.approx(100 * report["test_sets"]["L3-validation"]["accuracy"])
    bad = run_cli("-m", "roep.sweep", str(copy), "--sets", "L9")
    assert bad.returncode == 2 and "unknown set 'L9'; valid sets: L1, L2" in bad.stderr and "Traceback" not in bad.stderr


def test_the_eval_check_skips_an_eval_file_played_by_another_greedy_rule(tmp_path):
    """A play acts by the checkpoint's own greedy rule; an eval file made by another one is no check of it."""
    import json

    from roep import sweep

    checkpoint = tmp_path / "final.pt"
    report = {"greedy_moves": "argmax", "test_episodes": 4, "test_sets": {"L3": {"accuracy": 1.0}}}
    (tmp_path / "eval.json").write_text(json.dumps(report))
    assert sweep.check_against_eval(str(checkpoint), "L3", {"label": [0] * 4, "greedy_moves": "move_or_stop"}) == ""
