"""Table III over seeds (roep.report): the means, spreads and per-seed figures of summary.json."""
import pytest

from roep.report import breakdown_table, mean_breakdown, seeds_entry, seeds_table


def cell(accuracy, episodes):
    return {"accuracy": accuracy, "episodes": episodes}


def report(accuracy, moves, agreement, small_yes, pixels=True):
    breakdown = {"by_category_label": {"large/yes": cell(1.0, 10), "small/yes": cell(small_yes, 8)},
                 "by_seen_pixels": {"0": cell(0.5, 4), "100+": cell(None, 0)} if pixels else None}
    return {"test_sets": {"L4": {"accuracy": accuracy, "moves": moves, "table_agreement": agreement,
                                 "moves_no_move_needed": None, "best_side_share": 0.5, "breakdown": breakdown}}}


def test_seeds_entry_gives_means_spreads_and_each_seed():
    row = seeds_entry({0: report(0.9, 1.0, 0.8, 0.5), 1: report(0.8, 0.0, 0.6, 0.7), 2: report(0.7, 2.0, None, 0.9)},
                      ["L1", "L4"])
    assert set(row) == {"L4"}  # a test set no model was evaluated on has no entry
    l4 = row["L4"]
    assert l4["accuracy"] == pytest.approx(0.8) and l4["moves"] == pytest.approx(1.0)
    assert l4["accuracy_sd"] == pytest.approx(0.1) and l4["moves_sd"] == pytest.approx(1.0)
    assert l4["seeds"] == {"0": {"accuracy": 0.9, "moves": 1.0}, "1": {"accuracy": 0.8, "moves": 0.0},
                           "2": {"accuracy": 0.7, "moves": 2.0}}
    assert l4["table_agreement"] == pytest.approx(0.7)  # the mean of the seeds that have it
    assert l4["moves_no_move_needed"] is None and l4["best_side_share"] == 0.5
    small = l4["breakdown"]["by_category_label"]["small/yes"]
    assert small == {"accuracy": pytest.approx(0.7), "episodes": 24}
    assert l4["breakdown"]["by_seen_pixels"]["100+"] == {"accuracy": None, "episodes": 0}


def test_one_seed_has_no_spread_and_a_missing_pixel_breakdown_stays_missing():
    row = seeds_entry({0: report(0.9, 1.0, 0.8, 0.5, pixels=False)}, ["L4"])["L4"]
    assert row["accuracy_sd"] is None and row["moves_sd"] is None
    assert mean_breakdown([row["breakdown"]])["by_seen_pixels"] is None


def test_tables_from_the_rows():
    rows = {"Final": seeds_entry({0: report(0.9, 1.0, 0.8, 0.5), 1: report(0.8, 0.0, 0.6, 0.7)}, ["L4"])}
    table = seeds_table(rows, {"Final": {"L4": (97.2, 0.71)}}, ["L4"])
    assert table.loc[0, "seeds"] == 2 and table.loc[0, "accuracy %"] == pytest.approx(85.0)
    assert table.loc[0, "accuracy sd"] == pytest.approx(7.0711, abs=1e-3) and table.loc[0, "paper moves"] == 0.71
    cells = breakdown_table(rows, ["L4"])
    assert cells.loc[0, "small/yes"] == pytest.approx(60.0) and cells.loc[0, "seen 0 px"] == pytest.approx(50.0)


def test_a_stage_acted_by_the_teacher_keeps_its_place_in_the_training_curves(tmp_path, monkeypatch):
    """A stage with no logged window of its own (all its episodes the teacher's) is drawn as a shaded
    span of its length, so the next stage's curve starts after it, not at 0."""
    import json

    import roep.report as report

    run = tmp_path / "run"
    (run / "L1").mkdir(parents=True)
    (run / "L1" / "results.json").write_text(json.dumps({"taught_episodes": 64}))
    scalars = run / "L2" / "logs" / "scalars"
    scalars.mkdir(parents=True)
    for key, values in (("accuracy", (0.8, 0.9)), ("moves", (0.0, 0.0))):
        (scalars / f"{key}.csv").write_text("".join(f"{e},{v}\n" for e, v in zip((16, 32), values)))
    drawn = {}
    monkeypatch.setattr(report, "save_figure", lambda fig, out, dpi=100: drawn.setdefault("fig", fig) and out)
    report.training_curves({"seed 0": run}, tmp_path / "curves.png", stages=("L1", "L2"))
    accuracy_axis = drawn["fig"].axes[0]
    (line,) = [line for line in accuracy_axis.get_lines() if line.get_label().startswith("L2")]
    assert list(line.get_xdata()) == [64 + 16, 64 + 32]
    assert len(accuracy_axis.patches) == 1  # L1's shaded span
