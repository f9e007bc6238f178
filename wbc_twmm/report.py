"""What a study reports about its runs: the metrics of a run, the RRC comparison, the printed table, strict JSON.

Shared by the ``wbc-twmm`` command, the scripts under ``docs/`` and the tests:

- :func:`run_metrics`: :func:`wbc_twmm.scenarios.metrics` of a run plus how far it got and how it ended;
- :func:`compare_rrc`: the vibration reduction by resonance ratio control [%] (paper Section VII) and the arrival;
- :func:`format_table`: the plain-text table ``wbc-twmm run`` prints (one column per run);
- :func:`compare_designs`, :func:`format_design_comparison`: the paper baseline, the paper with RRC, the enhanced
  design and the full-information bound side by side (``run rough-floor --design all``, issue #17);
- :func:`json_ready`: NaN and infinities as ``null``, numpy scalars as numbers (``summary.json`` is strict JSON).
"""

from __future__ import annotations

import math

import numpy as np

from .logs import RunLog, finite_prefix
from .scenarios import metrics

__all__ = ["compare_designs", "compare_rrc", "format_design_comparison", "format_table", "json_ready", "run_metrics"]

_COMPARED = ("vibration_x", "vibration_z", "arrival_time")


def run_metrics(log: RunLog) -> dict:
    """:func:`wbc_twmm.scenarios.metrics` plus ``t_end``, the last simulated time [s], and ``status_detail``.

    The metrics of a run that blew up (status ``nonfinite``) cover its samples before the first non-finite one.

    Raises:
        TypeError: ``log`` is not a RunLog.
        ValueError: the log has no sample.
    """
    if not isinstance(log, RunLog):
        raise TypeError(f"run_metrics: log must be a RunLog, got {type(log).__name__}")
    if log["t"].size == 0:
        raise ValueError("run_metrics: the log has no sample")
    return {
        **metrics(finite_prefix(log)),
        "t_end": float(log["t"][-1]),
        "status_detail": str(log.metadata.get("status_detail", "")),
    }


def compare_rrc(with_rrc: dict, without_rrc: dict) -> dict:
    """Vibration reduction by RRC [%] (x and z) and whether the arrival with RRC is not slower.

    Args:
        with_rrc: :func:`run_metrics` (or :func:`~wbc_twmm.scenarios.metrics`) of the run with RRC.
        without_rrc: the same of the run without.

    Returns:
        ``{"vibration_reduction_percent": {"x": ..., "z": ...}, "arrival_not_slower": ...}``: a reduction is
        100·(1 − with/without) (NaN when the run without RRC has no vibration); ``arrival_not_slower`` is ``True``
        if the run with RRC arrives no later than the one without (or only it arrives), ``False`` if it arrives
        later or only the run without RRC arrives, ``None`` if neither arrives.

    Raises:
        TypeError: an argument that is not a dict.
        ValueError: a dict without ``vibration_x``, ``vibration_z`` or ``arrival_time`` (the message names it).
    """
    for name, result in (("with_rrc", with_rrc), ("without_rrc", without_rrc)):
        if not isinstance(result, dict):
            raise TypeError(f"compare_rrc: {name} must be a dict of run metrics, got {type(result).__name__}")
        missing = [k for k in _COMPARED if k not in result]
        if missing:
            raise ValueError(f"compare_rrc: {name} lacks {', '.join(missing)} (give run_metrics() of a run)")

    def reduction(key: str) -> float:
        return 100.0 * (1.0 - with_rrc[key] / without_rrc[key]) if without_rrc[key] > 0.0 else float("nan")

    a, b = with_rrc["arrival_time"], without_rrc["arrival_time"]
    if math.isnan(a) and math.isnan(b):
        not_slower = None
    else:
        not_slower = not math.isnan(a) and (math.isnan(b) or a <= b)
    return {
        "vibration_reduction_percent": {"x": reduction("vibration_x"), "z": reduction("vibration_z")},
        "arrival_not_slower": not_slower,
    }


_TABLE_ROWS = (
    ("status", "status", None, ""),
    ("t_end", "simulated time [s]", 1.0, ".2f"),
    ("cog_x_rms", "COG x error RMS [mm]", 1e3, ".2f"),
    ("cog_x_peak", "COG x error peak [mm]", 1e3, ".2f"),
    ("cog_z_rms", "COG z error RMS [mm]", 1e3, ".2f"),
    ("cog_z_peak", "COG z error peak [mm]", 1e3, ".2f"),
    ("vibration_x", "vibration x RMS (> 1 Hz) [mm]", 1e3, ".3f"),
    ("vibration_z", "vibration z RMS (> 1 Hz) [mm]", 1e3, ".3f"),
    ("wheel_rms", "wheel tracking error RMS [mm]", 1e3, ".1f"),
    ("distance", "distance travelled [m]", 1.0, ".3f"),
    ("arrival_time", "arrival (within 2 cm) [s]", 1.0, ".2f"),
    ("max_tilt", "largest body tilt [deg]", 180.0 / math.pi, ".2f"),
)


def format_table(results: dict[str, dict]) -> str:
    """A plain-text table: one row per metric (with its unit), one column per run (label -> :func:`run_metrics`)."""
    labels = list(results)
    width = max(len(r[1]) for r in _TABLE_ROWS) + 2
    columns = [max(12, len(label) + 2) for label in labels]
    lines = [f"{'':<{width}}" + "".join(f"{label:>{w}}" for label, w in zip(labels, columns, strict=True))]
    for key, name, scale, fmt in _TABLE_ROWS:
        cells = []
        for label, w in zip(labels, columns, strict=True):
            value = results[label][key]
            if scale is None:
                text = str(value)
            elif isinstance(value, float) and math.isfinite(value):
                text = format(scale * value, fmt)
            else:
                text = "never" if key == "arrival_time" else "-"
            cells.append(f"{text:>{w}}")
        lines.append(f"{name:<{width}}" + "".join(cells))
    for label in labels:
        if results[label]["status"] != "completed":
            lines.append(f"{label}: {results[label]['status']}: {results[label]['status_detail']}")
    return "\n".join(lines)


BASELINE = "paper baseline"
"""The label of the run the designs are compared against (the paper's controller without RRC)."""


def compare_designs(results: dict[str, dict], edge_rms: dict[str, np.ndarray]) -> dict:
    """Each design against the paper baseline: its runs' vibration change [%] and its plate-edge cost ratio.

    Args:
        results: label -> :func:`run_metrics`, with :data:`BASELINE` among them.
        edge_rms: label -> per-edge RMS (x, z) [m·√tick] of the linearised closed loop under one plate edge
            (:func:`wbc_twmm.bound.closed_loop_cost`, square-rooted), for the runs' labels and ``"bound"`` (the
            full-information bound, :func:`wbc_twmm.bound.full_information_bound`).

    Returns:
        label -> ``{"vibration_change_percent": {"x", "z"} (runs only), "edge_ratio": {"x", "z"}}``: a change is
        100·(run/baseline − 1), an edge ratio the label's per-edge RMS over the baseline's.

    Raises:
        ValueError: no :data:`BASELINE` among ``results`` or ``edge_rms``.
    """
    if BASELINE not in results or BASELINE not in edge_rms:
        raise ValueError(f"compare_designs: needs the {BASELINE!r} run and its edge cost")
    base, base_edge = results[BASELINE], np.asarray(edge_rms[BASELINE], dtype=float)
    out: dict = {}
    for label in dict.fromkeys([*results, *edge_rms]):
        row: dict = {}
        if label in results:
            row["vibration_change_percent"] = {
                axis: 100.0 * (results[label][f"vibration_{axis}"] / base[f"vibration_{axis}"] - 1.0)
                if base[f"vibration_{axis}"] > 0.0
                else float("nan")
                for axis in "xz"
            }
        if label in edge_rms:
            ratio = np.asarray(edge_rms[label], dtype=float) / base_edge
            row["edge_ratio"] = {"x": float(ratio[0]), "z": float(ratio[1])}
        out[label] = row
    return out


def format_design_comparison(comparison: dict) -> str:
    """The designs side by side (:func:`compare_designs`): vibration change of the runs and plate-edge ratio."""
    labels = list(comparison)
    width = 46
    columns = [max(18, len(label) + 2) for label in labels]
    lines = [f"{'':<{width}}" + "".join(f"{label:>{w}}" for label, w in zip(labels, columns, strict=True))]
    for key, name, fmt in (
        ("vibration_change_percent", "vibration x / z vs paper baseline [%]", "+.1f"),
        ("edge_ratio", "plate edge, linearised: x / z (baseline = 1)", ".4f"),
    ):
        cells = []
        for label, w in zip(labels, columns, strict=True):
            value = comparison[label].get(key)
            text = "-" if value is None else f"{format(value['x'], fmt)} / {format(value['z'], fmt)}"
            cells.append(f"{text:>{w}}")
        lines.append(f"{name:<{width}}" + "".join(cells))
    return "\n".join(lines)


def json_ready(value: object) -> object:
    """NaN and infinities -> None (strict JSON), numpy scalars -> Python numbers, recursively."""
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value
