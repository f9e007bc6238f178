"""``wbc-twmm run rough-floor --design``: the enhanced design from the command line (issue #17, item 4)."""

from __future__ import annotations

import json
from dataclasses import asdict

import pytest

from wbc_twmm import cli, load_robot, report
from wbc_twmm.enhanced import enhanced_gains
from wbc_twmm.gains import Gains, designed
from wbc_twmm.logs import RunLog

SHORT = ["run", "rough-floor", "--rrc-only", "--duration", "1", "--no-progress", "--plates", "flat"]


def test_design_enhanced_runs_the_enhanced_controller_and_says_so(tmp_path, run_cli):
    out = tmp_path / "enhanced"
    code, _, stderr = run_cli(*SHORT, "--design", "enhanced", "--out", str(out))
    assert code == 0, stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["design"] == "enhanced"
    log = RunLog.load(out / "with_rrc.npz")
    assert log.metadata["design"] == "enhanced"
    assert log.metadata["gains"] == json.loads(json.dumps(asdict(enhanced_gains(load_robot()))))


def test_gain_options_modify_the_chosen_designs_gains():
    parse = cli.build_parser().parse_args
    enhanced = cli._rough_floor_gains(parse(["run", "rough-floor", "--design", "enhanced", "--kvd-hf", "30"]))
    start = enhanced_gains(load_robot())
    assert enhanced.kvd_hf == 30.0
    assert enhanced.kvd_hf_corner == start.kvd_hf_corner and enhanced.kr == start.kr  # the rest stays enhanced
    assert enhanced.kr != designed(load_robot()).kr
    paper = cli._rough_floor_gains(parse(["run", "rough-floor", "--kvd-hf", "30"]))
    assert paper.kr == designed(load_robot()).kr and paper.kvd_hf_corner == designed(load_robot()).kvd_hf_corner
    assert cli._rough_floor_gains(parse(["run", "rough-floor", "--design", "enhanced"])) is None


@pytest.mark.parametrize("option", [["--accelerometer", "0.1"], ["--body-angle-crossover", "0.5"]])
def test_design_enhanced_refuses_the_body_angle_estimator_in_one_line(tmp_path, run_cli, option):
    out = tmp_path / "refused"
    code, stdout, stderr = run_cli(*SHORT, "--design", "enhanced", *option, "--out", str(out))
    assert code == 2
    assert stderr.count("\n") == 1 and option[0] in stderr and "--design enhanced" in stderr
    assert "Traceback" not in stderr and stdout == ""
    assert not out.exists()  # refused before any simulation: nothing written


def test_unknown_design_is_a_usage_error(run_cli):
    code, _, stderr = run_cli("run", "rough-floor", "--design", "magic")
    assert code == 2 and "--design" in stderr and stderr.count("\n") == 1


def test_design_all_runs_the_three_designs_beside_the_bound(tmp_path, run_cli):
    out = tmp_path / "all"
    short = [w for w in SHORT if w != "--rrc-only"]
    code, stdout, stderr = run_cli(*short, "--design", "all", "--out", str(out))
    assert code == 0, stderr
    for stem, design, rrc in (
        ("without_rrc", "paper", False),
        ("with_rrc", "paper", True),
        ("enhanced", "enhanced", True),
    ):
        log = RunLog.load(out / f"{stem}.npz")
        assert log.metadata["design"] == design and bool(log.metadata["rrc"]) is rrc
    designs = json.loads((out / "summary.json").read_text())["designs"]
    assert list(designs) == ["paper baseline", "paper + RRC", "enhanced", "bound"]
    assert designs["paper baseline"]["edge_ratio"] == {"x": 1.0, "z": 1.0}
    assert "vibration_change_percent" not in designs["bound"]  # the bound is a linear computation, not a run
    for axis in "xz":  # the full-information optimum is below every linear controller (the Riccati solution)
        assert designs["bound"]["edge_ratio"][axis] < min(
            designs[d]["edge_ratio"][axis] for d in designs if d != "bound"
        )
    header = next(line for line in stdout.splitlines() if line.split()[-1:] == ["bound"])
    assert header.split()[:2] == ["paper", "baseline"] and "plate edge, linearised" in stdout


@pytest.mark.parametrize("option", [["--no-rrc"], ["--kvd-hf", "30"], ["--accelerometer", "0.1"]])
def test_design_all_refuses_options_that_pick_runs_or_gains(tmp_path, run_cli, option):
    out = tmp_path / "refused"
    code, stdout, stderr = run_cli("run", "rough-floor", "--design", "all", *option, "--out", str(out))
    assert code == 2 and option[0] in stderr and "--design all" in stderr and stderr.count("\n") == 1
    assert not out.exists()


def test_compare_designs_on_made_up_metrics_and_its_refusal():
    """Changes against the baseline by hand: 0.1 / 0.2 mm against 0.4 / 0.4 mm is −75% / −50%; the edge ratio of
    (1, 3) against (2, 4) is 0.5 / 0.75; the bound has no run. Without a baseline it names what is missing."""
    results = {
        "paper baseline": {"vibration_x": 4e-4, "vibration_z": 4e-4},
        "enhanced": {"vibration_x": 1e-4, "vibration_z": 2e-4},
    }
    edges = {"paper baseline": [2.0, 4.0], "enhanced": [1.0, 3.0], "bound": [0.2, 0.4]}
    comparison = report.compare_designs(results, edges)
    assert comparison["enhanced"]["vibration_change_percent"] == pytest.approx({"x": -75.0, "z": -50.0})
    assert comparison["enhanced"]["edge_ratio"] == pytest.approx({"x": 0.5, "z": 0.75})
    assert comparison["bound"] == {"edge_ratio": pytest.approx({"x": 0.1, "z": 0.1})}
    assert "bound" in report.format_design_comparison(comparison).splitlines()[0]
    with pytest.raises(ValueError, match="paper baseline"):
        report.compare_designs({"enhanced": results["enhanced"]}, edges)


def test_khv_z_is_checked():
    with pytest.raises(ValueError, match="Gains.khv_z"):
        Gains(khv_z=-1.0)
    assert Gains(khv_z=200.0).cog_damping == (60.0, 200.0) and Gains().cog_damping == (60.0, 60.0)
