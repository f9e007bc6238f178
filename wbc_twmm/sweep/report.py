"""What a sweep says: RRC's reductions per group with bootstrap confidence intervals, the runs that stayed up, figures.

The RRC on/off cases of the same floor, plant, gains, sensors and push (every parameter equal but ``rrc``) form a
pair; a pair counts when both runs completed. RRC's reduction of a metric m is 100·(1 − m_on/m_off) [%]
(:func:`wbc_twmm.report.compare_rrc` for the vibration). Its mean over the pairs of a group gets a percentile
bootstrap confidence interval (resampling the pairs, ``numpy.random.default_rng(seed)``).
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..report import compare_rrc, json_ready

REDUCED = ("vibration_x", "vibration_z", "arm_vibration_x", "arm_vibration_z")
"""Metrics whose reduction by RRC the summary reports."""
BOOTSTRAP_RESAMPLES = 4000
"""Resamples of the bootstrap."""
_NOT_AXES = ("rrc", "floor.seed", "sensors.seed", "variant")


def reduction(with_rrc: dict, without_rrc: dict, metric: str) -> float:
    """RRC's reduction of ``metric`` [%], 100·(1 − with/without); NaN if the run without has none."""
    if metric in ("vibration_x", "vibration_z"):
        return compare_rrc(with_rrc, without_rrc)["vibration_reduction_percent"][metric[-1]]
    off = without_rrc[metric]
    return 100.0 * (1.0 - with_rrc[metric] / off) if off > 0.0 else float("nan")


def pairs(rows: Sequence[dict]) -> list[tuple[dict, dict]]:
    """(with RRC, without RRC) rows of the same case apart from ``rrc``, in key order of the RRC row."""
    by_rest: dict[str, dict[bool, dict]] = defaultdict(dict)
    for row in rows:
        rest = {k: v for k, v in row["params"].items() if k != "rrc"}
        by_rest[json.dumps(rest, sort_keys=True)][row["params"]["rrc"]] = row
    found = [(p[True], p[False]) for p in by_rest.values() if True in p and False in p]
    return sorted(found, key=lambda pair: pair[0]["key"])


def bootstrap_ci(
    values: Sequence[float], level: float = 0.95, resamples: int = BOOTSTRAP_RESAMPLES, seed: int = 0
) -> tuple[float, float, float]:
    """(mean, low, high): the mean of ``values`` and its percentile bootstrap interval at ``level``.

    NaN values are dropped; no value gives NaNs, one value an interval of zero width.
    """
    data = np.asarray([v for v in values if math.isfinite(v)], dtype=float)
    if data.size == 0:
        return math.nan, math.nan, math.nan
    rng = np.random.default_rng(seed)
    means = data[rng.integers(0, data.size, size=(resamples, data.size))].mean(axis=1)
    tail = 50.0 * (1.0 - level)
    low, high = np.percentile(means, [tail, 100.0 - tail])
    return float(data.mean()), float(low), float(high)


def _group_label(row: dict, group_by: str) -> str:
    value = row["params"].get(group_by)
    return str(value) if value is not None else "all"


def summarise(rows: Sequence[dict], group_by: str, seed: int = 0) -> dict:
    """Per group of ``group_by`` (sorted; then ``"all"``): cases, fraction stayed up, RRC's mean reductions, 95% CIs.

    Returns:
        ``{group: {"cases", "stayed_up": {"with_rrc", "without_rrc"}, "pairs", "reduction": {metric: {"mean",
        "low", "high", "median", "min", "max"}}}}``; fractions in [0, 1], reductions in %.
    """
    by_label: dict[str, list[dict]] = defaultdict(list)
    for row in rows:
        by_label[_group_label(row, group_by)].append(row)
    groups = {label: by_label[label] for label in sorted(by_label)}
    if len(groups) > 1:
        groups["all"] = list(rows)
    out = {}
    for label, members in groups.items():
        stayed = {}
        for rrc, name in ((True, "with_rrc"), (False, "without_rrc")):
            runs = [r for r in members if r["params"]["rrc"] is rrc]
            stayed[name] = sum(r["status"] == "completed" for r in runs) / len(runs) if runs else math.nan
        good = [(a, b) for a, b in pairs(members) if a["status"] == b["status"] == "completed"]
        reductions = {}
        for metric in REDUCED:
            values = [reduction(a["metrics"], b["metrics"], metric) for a, b in good]
            mean, low, high = bootstrap_ci(values, seed=seed)
            finite = [v for v in values if math.isfinite(v)]
            reductions[metric] = {
                "mean": mean,
                "low": low,
                "high": high,
                "median": float(np.median(finite)) if finite else math.nan,
                "min": min(finite, default=math.nan),
                "max": max(finite, default=math.nan),
            }
        out[label] = {"cases": len(members), "stayed_up": stayed, "pairs": len(good), "reduction": reductions}
    return out


def format_summary(summary: dict) -> str:
    """The summary as a Markdown table (reductions: mean [95% CI])."""
    head = (
        "| group | cases | stayed up with / without RRC | pairs | vibration x reduction | vibration z reduction"
        " | arm vibration x reduction | arm vibration z reduction |"
    )
    lines = [head, "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for label, s in summary.items():
        cells = []
        for metric in REDUCED:
            r = s["reduction"][metric]
            cells.append(f"{r['mean']:.0f}% [{r['low']:.0f}, {r['high']:.0f}]" if math.isfinite(r["mean"]) else "—")
        up = s["stayed_up"]
        stayed = " / ".join("—" if math.isnan(up[k]) else f"{100 * up[k]:.0f}%" for k in ("with_rrc", "without_rrc"))
        lines.append(f"| {label} | {s['cases']} | {stayed} | {s['pairs']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def varied_axes(rows: Sequence[dict]) -> list[str]:
    """Numeric case parameters that take more than one value over ``rows`` (seeds, rrc and variant excluded)."""
    values: dict[str, set] = defaultdict(set)
    for row in rows:
        for k, v in row["params"].items():
            if k not in _NOT_AXES and isinstance(v, (int, float)) and not isinstance(v, bool):
                values[k].add(v)
    return sorted(k for k, v in values.items() if len(v) > 1)


def write_csv(rows: Sequence[dict], path: Path) -> Path:
    """One line per case: key, status, the parameters, then the metrics (``NaN`` as empty)."""
    import csv

    params = sorted({k for r in rows for k in r["params"]})
    metrics = sorted({k for r in rows for k in r["metrics"]})
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["key", "status", "error", *params, *metrics])
        for r in rows:
            values = [r["params"].get(k) for k in params] + [r["metrics"].get(k) for k in metrics]
            cells = ["" if isinstance(v, float) and not math.isfinite(v) else v for v in values]
            writer.writerow([r["key"], r["status"], r["error"], *cells])
    return path


def figures(rows: Sequence[dict], group_by: str, out: Path) -> list[Path]:
    """The distributions of RRC's reductions per group, reduction vs each varied parameter, metric vs K_r."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    good = [(a, b) for a, b in pairs(rows) if a["status"] == b["status"] == "completed"]
    if good:
        labels = sorted({_group_label(a, group_by) for a, _ in good})
        fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=False)
        for ax, metric in zip(axes, ("vibration_x", "vibration_z"), strict=True):
            data = [
                [reduction(a["metrics"], b["metrics"], metric) for a, b in good if _group_label(a, group_by) == g]
                for g in labels
            ]
            ax.boxplot(data, showfliers=False)
            ax.set_xticks(range(1, len(labels) + 1), labels, rotation=20)
            for i, values in enumerate(data, start=1):
                jitter = np.random.default_rng(i).uniform(-0.15, 0.15, len(values))
                ax.plot(i + jitter, values, ".", alpha=0.6)
            ax.axhline(0.0, color="0.5", lw=0.8)
            ax.set_title(f"RRC's reduction of the {metric.replace('_', ' ')}")
            ax.set_ylabel("reduction [%]")
        fig.tight_layout()
        written.append(_save(fig, out / "reductions.png"))
        axes_varied = varied_axes([a for a, _ in good])
        if axes_varied:
            fig, axes = plt.subplots(1, len(axes_varied), figsize=(4 * len(axes_varied), 3.6), squeeze=False)
            for ax, axis in zip(axes[0], axes_varied, strict=True):
                x = [a["params"][axis] for a, _ in good]
                for metric in ("vibration_x", "vibration_z"):
                    ax.plot(
                        x,
                        [reduction(a["metrics"], b["metrics"], metric) for a, b in good],
                        "o",
                        alpha=0.6,
                        label=metric.replace("_", " "),
                    )
                ax.set_xlabel(axis)
                ax.set_ylabel("reduction [%]")
                ax.legend(fontsize=8)
            fig.tight_layout()
            written.append(_save(fig, out / "reduction_vs_parameters.png"))
    scanned = [r for r in rows if r["status"] == "completed" and "gains.kr" in r["params"]]
    if len({r["params"]["gains.kr"] for r in scanned}) > 1:
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
        for ax, metric in zip(axes, ("vibration_x", "vibration_z"), strict=True):
            for rrc, style in ((True, "o-"), (False, "s--")):
                by_kr: dict[float, list[float]] = defaultdict(list)
                for r in scanned:
                    if r["params"]["rrc"] is rrc:
                        by_kr[r["params"]["gains.kr"]].append(r["metrics"][metric] * 1e3)
                ks = sorted(by_kr)
                if ks:
                    q = np.array([np.percentile(by_kr[k], [25, 50, 75]) for k in ks])
                    ax.plot(ks, q[:, 1], style, label="with RRC" if rrc else "without RRC")
                    ax.fill_between(ks, q[:, 0], q[:, 2], alpha=0.2)
            ax.set_xlabel("K_r [1/(kg·m²)]")
            ax.set_ylabel(f"{metric.replace('_', ' ')} [mm] (median, quartiles)")
            ax.legend(fontsize=8)
        fig.tight_layout()
        written.append(_save(fig, out / "kr_scan.png"))
    return written


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_report(rows: Sequence[dict], group_by: str, out: str | Path, seed: int = 0) -> list[Path]:
    """Write ``summary.json``, ``summary.md``, ``rows.csv`` and the figures into ``out``; returns the paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarise(rows, group_by, seed)
    (out / "summary.json").write_text(json.dumps(json_ready(summary), indent=2, sort_keys=True) + "\n")
    (out / "summary.md").write_text(format_summary(summary) + "\n")
    return [out / "summary.json", out / "summary.md", write_csv(rows, out / "rows.csv"), *figures(rows, group_by, out)]
