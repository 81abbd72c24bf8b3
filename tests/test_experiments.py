"""The experiment outputs: the report's table and statistics, the CSV, and that the
committed sweep is what the code computes today."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from experiments.configs import Configuration, configurations, load_space
from experiments.report import (
    CSV_HEADER,
    readme_table,
    statistics,
    summarise,
    trial_rows,
    write_csv,
    write_markdown,
)
from experiments.reproduce import COMMITTED, differences
from experiments.sweep import JobResult
from rdw_core.space import PhysicalSpace
from rdw_sim import TrialResult

LAYOUTS = Path(__file__).resolve().parent.parent / "experiments" / "layouts"

SQUARE = PhysicalSpace.rectangle(5, 5, name="5 x 5 m")


def _trial(resets: int) -> TrialResult:
    return TrialResult(
        common_resets=resets,
        resets_triggered=(resets, 0),
        virtual_distance=(400.0, 402.0),
        physical_distance=(390.0, 392.0),
        mean_translation_gain=(1.1, 1.2),
        injected_rotation=(3.0, 5.0),
        sim_time=700.0,
        completed=True,
    )


def _results() -> tuple[list[Configuration], list[JobResult]]:
    configs = [Configuration("A-2", "A", (SQUARE, SQUARE))]
    results = [
        JobResult("A-2", "none", [_trial(r) for r in (10, 12, 14, 16)], 1.0),
        JobResult("A-2", "bottleneck", [_trial(r) for r in (4, 5, 6, 7)], 2.0),
    ]
    return configs, results


def test_summary_and_report_say_what_the_trials_say(tmp_path: Path) -> None:
    configs, results = _results()
    summary = summarise(configs, ["none", "bottleneck"], results)
    (entry,) = summary["configurations"]
    assert entry["methods"]["none"]["median"] == 13.0
    assert entry["methods"]["bottleneck"]["q1"] == pytest.approx(4.75)
    assert entry["methods"]["bottleneck"]["distance_between_resets"] == pytest.approx(
        sum(401.0 / r for r in (4, 5, 6, 7)) / 4
    )
    assert entry["mannwhitney_p"]["none"] < 0.05 * 1  # one comparison: not adjusted away
    path = tmp_path / "report.md"
    write_markdown(path, summary, ["none", "bottleneck"], "fairwalk sim", 3.0, None)
    text = path.read_text()
    assert "| none | 13.0 | 11.5-14.5 | 13.00 |" in text
    assert "| bottleneck | 5.5 |" in text
    assert text.count("| reference (R2G) |") == 1 and "| the paper's method |" in text


def test_fairwalk_is_tested_against_every_method_and_its_ratio_reported(tmp_path: Path) -> None:
    configs = [Configuration("A-2", "A", (SQUARE, SQUARE))]
    resets = {"none": (20, 21, 22, 23, 24), "s2c": (18, 19, 20, 21, 22),
              "thomas-apf": (9, 10, 11, 12, 13), "bottleneck": (10, 11, 12, 13, 14),
              "fairwalk": (5, 6, 7, 8, 9)}  # fmt: skip
    methods = list(resets)
    results = [JobResult("A-2", m, [_trial(r) for r in v], 1.0) for m, v in resets.items()]
    (entry,) = summarise(configs, methods, results)["configurations"]
    # Four comparisons each way, Bonferroni: p multiplied by four (and capped at one).
    assert set(entry["mannwhitney_p_fairwalk"]) == {"none", "s2c", "thomas-apf", "bottleneck"}
    assert set(entry["mannwhitney_p"]) == {"none", "s2c", "thomas-apf", "fairwalk"}
    o = entry["ordering"]
    assert o["fairwalk_ratio"] == pytest.approx(7 / 11)  # against thomas-apf, the best other
    assert o["beats_apfs"] is False  # thomas-apf has the lower median
    # Five trials a side cannot reach p < 0.01 after four comparisons: no claim is made.
    assert o["paper_holds"] is False and o["fairwalk_lowest"] is False
    summary = {"configurations": [entry]}
    path = tmp_path / "report.md"
    write_markdown(path, summary, methods, "fairwalk sim", 3.0, None)
    text = path.read_text()
    assert "## Where the paper's ordering holds" in text
    assert "| A-2 | **no** | **no** | **no** | 0.636 |" in text
    # Rows in groups: the paper's method, FairWalk's, the paper's baselines, APFs, reference.
    rows = [line.split(" | ")[0][2:] for line in text.splitlines() if line.startswith("| ")]
    assert rows[-5:] == ["bottleneck", "fairwalk", "s2c", "thomas-apf", "none"]
    assert readme_table(summary, methods)[2] == "| A-2 | 12 | **7** | 20 | 11 | 22 |"


@pytest.mark.parametrize("run", [COMMITTED.parent, COMMITTED.parent / "held_out"])
def test_readme_table_is_the_committed_runs(run: Path) -> None:
    summary = json.loads((run / "summary.json").read_text())
    methods = list(summary["configurations"][0]["methods"])
    table = "\n".join(readme_table(summary, methods))
    assert table in (Path(__file__).parent.parent / "README.md").read_text()


def test_identical_groups_have_no_difference() -> None:
    out = statistics({"a": [3, 3, 3], "bottleneck": [3, 3, 3]})
    assert out["kruskal_p"] is None and out["mannwhitney_p"] == {"a": 1.0}
    assert out["mannwhitney_p_fairwalk"] == {}  # fairwalk did not run


def test_the_csv_holds_one_row_per_trial(tmp_path: Path) -> None:
    configs, results = _results()
    path = tmp_path / "trials.csv"
    write_csv(path, results, configs)
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == CSV_HEADER
    assert rows[1:] == trial_rows(results, configs)
    assert rows[1][:6] == ["A-2", "A", "none", "0", "10", "10 0"]
    assert rows[1][6:] == ["401.000", "391.000", "40.100", "1.1500", "4.000", "700.00", "1"]


def test_the_committed_sweep_is_reproduced() -> None:
    # The first trial of a job depends on its seed alone, so it is checked as is; rooms
    # with obstacles use the padding, the reset rule's corners and R2G.
    assert differences(COMMITTED, trials=1, methods=["none"], names=["D1"]) == []


def test_sim_takes_controller_params_a_buffer_and_per_user_speeds(tmp_path: Path) -> None:
    import json

    from experiments.cli import controller_params
    from experiments.errors import ExperimentError
    from fairwalk.cli import main

    p = controller_params(["k=6", "min_radius=5", "segment_policy=skeleton"], 0.2)
    assert (p.k, p.min_radius, p.segment_policy, p.buffer) == (6, 5.0, "skeleton", 0.2)
    for bad in (["nope=1"], ["k=six"], ["k"], ["k=0"]):
        with pytest.raises(ExperimentError):
            controller_params(bad, 0.4)
    layouts = sorted(
        (Path(__file__).resolve().parent.parent / "experiments/layouts").glob("*.json")
    )
    out = tmp_path / "sim"
    argv = ["sim", "--spaces", str(layouts[0]), str(layouts[1]), "--method", "none",
            "--trials", "2", "--workers", "1", "--distance", "30", "--buffer", "0.2",
            "--param", "k=6", "--speeds", "1.0", "1.3", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    settings = json.loads((out / "summary.json").read_text())["settings"]
    assert settings["speeds"] == [1.0, 1.3] and settings["params"]["buffer"] == 0.2
    assert settings["params"]["k"] == 6 and settings["dt"] == 0.05
    assert "reset buffer 0.2 m" in (out / "report.md").read_text()
    assert main([*argv[:-2], "--speeds", "1.0", "--out", str(out)]) == 2  # 1 speed, 2 users


def test_sim_names_a_distance_step_or_speed_that_cannot_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # A negative distance ran no trial and reported 0 resets; speeds of 0 ended in a
    # ZeroDivisionError traceback; a step of 0 was said to cross the buffer.
    from fairwalk.cli import main
    from rdw_sim import SimConfig
    from rdw_sim.errors import InvalidSetupError

    rooms = [str(LAYOUTS / "c1_1.json"), str(LAYOUTS / "c1_2.json")]
    for extra, named in [
        (["--distance", "-5"], "distance=-5.0 must be a number above 0"),
        (["--dt", "0"], "dt=0.0 must be a finite number above 0"),
        (["--speeds", "0", "1"], "speeds=(0.0, 1.0) must all be finite and above 0"),
        (["--distance", "nan"], "distance=nan"),
    ]:
        argv = ["sim", "--spaces", *rooms, "--method", "none", "--trials", "1", *extra,
                "--out", str(tmp_path)]  # fmt: skip
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert named in err and "Traceback" not in err, err
    with pytest.raises(InvalidSetupError, match="turn_rate"):
        SimConfig(turn_rate=0.0)


def test_the_held_out_rooms_are_none_of_the_sweeps() -> None:
    held_out = configurations("H")
    swept = {s.content_key for c in configurations("all") for s in c.spaces}
    assert [c.name for c in held_out] == ["H1", "H2", "H3", "H4"]
    assert {c.users for c in held_out} == {2, 3, 4}
    for c in held_out:
        assert c.experiment == "H"
        assert not swept & {s.content_key for s in c.spaces}, c.name
    assert "H1" not in {c.name for c in configurations("all")}  # all stays the paper's A-D


def test_a_nameless_layout_file_keeps_the_floor_its_obstacles_enclose(tmp_path: Path) -> None:
    bars = [
        [[2, 2], [8, 2], [8, 2.5], [2, 2.5]],
        [[2, 7.5], [8, 7.5], [8, 8], [2, 8]],
        [[2, 2], [2.5, 2], [2.5, 8], [2, 8]],
        [[7.5, 2], [8, 2], [8, 8], [7.5, 8]],
    ]
    layout = {"boundary": [[0, 0], [10, 0], [10, 10], [0, 10]], "obstacles": bars}
    path = tmp_path / "courtyard.json"
    path.write_text(json.dumps(layout))
    space = load_space(path)
    assert space.name == "courtyard"
    assert space.content_key == PhysicalSpace.from_dict(layout).content_key
    assert space.area == pytest.approx(100 - 4 * 6 * 0.5 + 4 * 0.25)  # the courtyard's 25 m2 too
