"""Push recovery: the push is a body-rate impulse at its time; the bisection finds each condition's threshold."""

import numpy as np
import pytest

from wbc_twmm.sweep import SweepResult, case_key
from wbc_twmm.sweep.case import simulate_case
from wbc_twmm.sweep.study import Study
from wbc_twmm.sweep.threshold import largest_survived


def test_the_push_adds_its_rate_to_the_body_rate_at_its_time():
    base = {"scenario": "standing", "floor.kind": "flat", "duration": 0.3, "push.time": 0.1}
    pushed = simulate_case(Study("p", fixed={**base, "push.rate": 2.0}).cases()[0])
    calm = simulate_case(Study("c", fixed={**base, "push.rate": 0.0}).cases()[0])
    t, jump = pushed["t"], pushed["body_rate"] - calm["body_rate"]
    at = int(np.searchsorted(t, 0.1 - 1e-9))  # the tick ending at 0.1 s: logged, then pushed
    assert t[at] == pytest.approx(0.1) and np.all(jump[: at + 1] == 0.0)
    # One control period later the 2 rad/s are there, less what the balance loop took out in 1 ms.
    assert 1.95 < jump[at + 1] <= 2.0 and jump[at + 2] < jump[at + 1]


def _fake_run(thresholds, calls):
    def run(study):
        calls.append(len(study.cases()))
        rows = []
        for case in study.cases():
            condition = case["variant"].split(" (at ")[0]
            survived = case["push.rate"] < thresholds[condition]
            rows.append({"key": case_key(case), "status": "completed" if survived else "fell", "error": ""})
        return SweepResult(rows, [r["key"] for r in rows], [], None)

    return run


def test_bisection_brackets_each_threshold_within_the_tolerance():
    thresholds = {"a": 3.3, "b": 0.7, "c": 21.0}
    conditions = {c: {"scenario": "standing"} for c in thresholds}
    calls = []
    found = largest_survived("t", conditions, "push.rate", high=8.0, tolerance=0.01, run=_fake_run(thresholds, calls))
    for c, true in thresholds.items():
        assert found[c].survived < true <= found[c].fell and found[c].fell - found[c].survived <= 0.01
        assert found[c].fell_status == "fell"
    assert calls[0] == 6  # the first round also checks that every condition survives no push


def test_bisection_refuses_a_condition_that_fails_without_a_push():
    run = _fake_run({"a": -1.0}, [])
    with pytest.raises(ValueError, match="a: does not survive push.rate = 0"):
        largest_survived("t", {"a": {}}, "push.rate", high=8.0, tolerance=0.1, run=run)


def test_a_condition_that_survives_the_limit_reports_no_fall():
    run = _fake_run({"a": 9.0}, [])
    found = largest_survived("t", {"a": {}}, "push.rate", high=1.0, tolerance=0.1, limit=4.0, run=run)
    assert found["a"].survived == 4.0 and found["a"].fell is None
