"""The largest value of one axis a run survives, per condition, by bisection on the sweep machinery.

Each round runs one case per unfinished condition (all conditions of a round in parallel, through
:func:`~wbc_twmm.sweep.runner.run_sweep`, so rounds already in the store are not rerun). A run *survives* when its
status is ``completed``; survival is assumed to be monotone in the axis (below the threshold every value survives).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

from .runner import SweepResult, run_sweep
from .study import Study, case_key


@dataclass(frozen=True)
class Threshold:
    """Bisection result of one condition: ``survived`` < threshold ≤ ``fell``, both evaluated.

    Attributes:
        survived: the largest value evaluated that survived.
        fell: the smallest value evaluated that did not (``None`` if even ``limit`` survived).
        fell_status: that run's status (``fell``, ``nonfinite``, ...).
        runs: cases evaluated for this condition.
    """

    survived: float
    fell: float | None
    fell_status: str
    runs: int


def largest_survived(
    name: str,
    conditions: Mapping[str, Mapping],
    axis: str,
    high: float,
    tolerance: float,
    low: float = 0.0,
    limit: float | None = None,
    run: Callable[[Study], SweepResult] | None = None,
) -> dict[str, Threshold]:
    """Bisect ``axis`` in [``low``, ``high``] for each condition until the bracket is narrower than ``tolerance``.

    Args:
        name: the studies' name (one per round, ``name`` + round number).
        conditions: condition label -> axis values of its cases (``fixed`` values of a study), without ``axis``.
        axis: the axis bisected (e.g. ``push.rate``).
        high: first upper value; doubled (up to ``limit``) while a condition survives it.
        tolerance: bracket width at which a condition is done (same unit as the axis).
        low: a value every condition must survive (checked in the first round).
        limit: the largest value tried (default 8·``high``).
        run: runs a study (default :func:`run_sweep` with its defaults).

    Raises:
        ValueError: a case ends in ``error``, or a condition does not survive ``low``.
    """
    run = run or (lambda study: run_sweep(study, progress=False))
    limit = 8.0 * high if limit is None else limit
    bracket = {c: [low, None, high, ""] for c in conditions}  # survived, fell, next value, fell status
    runs = dict.fromkeys(conditions, 0)
    first = True
    for round_ in range(200):
        todo = {c: b[2] for c, b in bracket.items() if b[2] is not None}
        if not todo:
            break
        variants = {f"{c}": {**conditions[c], axis: value} for c, value in todo.items()}
        if first:
            variants |= {f"{c} (at {low:g})": {**conditions[c], axis: low} for c in todo}
        study = Study(name=f"{name}-{round_}", grid={"variant": list(variants)}, variants=variants)
        rows = {r["key"]: r for r in run(study).rows}
        for case in study.cases():
            row, label = rows[case_key(case)], case["variant"]
            if row["status"] == "error":
                raise ValueError(f"{label}: {axis} = {case[axis]!r} raised: {row['error']}")
            condition = label.split(" (at ")[0]
            runs[condition] += 1
            b, value = bracket[condition], case[axis]
            if label != condition:
                if row["status"] != "completed":
                    raise ValueError(f"{condition}: does not survive {axis} = {low!r} ({row['status']})")
            elif row["status"] == "completed":
                b[0] = value
            else:
                b[1], b[3] = value, row["status"]
        first = False
        for b in bracket.values():
            if b[1] is None:
                b[2] = None if b[0] >= limit else min(2.0 * b[0], limit)
            else:
                b[2] = None if b[1] - b[0] <= tolerance else 0.5 * (b[0] + b[1])
    return {c: Threshold(b[0], b[1], b[3], runs[c]) for c, b in bracket.items()}
