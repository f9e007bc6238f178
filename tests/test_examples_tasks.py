"""The generic-task examples run, stay bounded, and write their replay pages."""

import importlib.util
import math
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def load(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def arm_reach():
    return load("arm_reach")


def test_arm_reach_passes_the_stretched_pose_bounded_and_tracks_elsewhere(arm_reach, tmp_path):
    # Past the far point (reached at half a lap) and back onto the circle.
    summary = arm_reach.run(duration=0.5 * arm_reach.PERIOD + 1.2, out=tmp_path)
    assert summary["finite"]
    assert summary["min_sigma"] < 1e-2  # it did go near the singularity (the start has σ ≈ 0.26 m/rad)
    assert summary["max_qdd"] <= arm_reach.QDD_MAX * (1 + 1e-6)  # the QP's acceleration bound holds
    assert summary["qdd_bound_ticks"] > 0  # and binds near the stretched pose
    assert summary["max_velocity_ratio"] <= 1.0 + 1e-6
    assert summary["min_limit_margin_rad"] > 0.0
    assert summary["max_error_off_mm"] < 2.0  # tracking away from the singular section
    assert summary["max_error_far_mm"] < 50.0  # degraded near the singularity, not lost
    assert summary["statuses"].get("infeasible", 0) == 0
    page = Path(summary["replay"])
    assert page.parent == tmp_path and page.stat().st_size > 100_000
    text = page.read_text()
    assert "<html" in text.lower() and "animation" in text


def test_arm_reach_command_line_rejects_a_bad_duration(arm_reach, capsys):
    with pytest.raises(SystemExit):
        arm_reach.main(["--duration", "-1"])
    assert "duration" in capsys.readouterr().err
    assert math.isclose(arm_reach.circle(arm_reach.np.zeros(3), 0.5 * arm_reach.PERIOD)[3], 0.0, abs_tol=1e-12)
