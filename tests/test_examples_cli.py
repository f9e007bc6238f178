"""The rough-floor example and the wbc-twmm command: files written, their formats, help texts and clear errors."""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import runpy
import shutil
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import butter, sosfiltfilt

from wbc_twmm import cli, report
from wbc_twmm.logs import REQUIRED_KEYS, RunLog
from wbc_twmm.plots import DPI, FIGURE_SIZE, ROUGH_FLOOR_FIGURES, cog_figure, save_figure
from wbc_twmm.terrain import random_rough_floor

EXPECTED_PIXELS = (round(FIGURE_SIZE[0] * DPI), round(FIGURE_SIZE[1] * DPI))  # the PNG size the test expects

ROOT = Path(__file__).resolve().parents[1]
FIGURES = [f"{stem}.png" for stem in ROUGH_FLOOR_FIGURES]
LOG_FILES = ["with_rrc.npz", "with_rrc.json", "without_rrc.npz", "without_rrc.json"]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) from the PNG's IHDR chunk (PNG spec: signature, length, b'IHDR', width, height)."""
    header = path.read_bytes()[:24]
    assert header[:8] == PNG_SIGNATURE, f"{path.name} is not a PNG"
    assert header[12:16] == b"IHDR"
    return struct.unpack(">II", header[16:24])


def documented_array_keys() -> dict[str, str]:
    """Key -> shape column of the arrays table in docs/log_format.md."""
    text = (ROOT / "docs" / "log_format.md").read_text()
    section = text.split("## Arrays", 1)[1].split("\n## ", 1)[0]
    return dict(re.findall(r"^\| `(\w+)` \| (\([^)]*\)) \|", section, flags=re.M))


@pytest.fixture(scope="module")
def study(rough_floor_example) -> tuple[Path, subprocess.CompletedProcess]:
    """The example's 3 s study (conftest.py's rough_floor_example: run once per session, all xdist workers read it)."""
    return rough_floor_example


# -- the main job --------------------------------------------------------------------------------------------------
def test_rough_floor_example_writes_every_file(study):
    out, done = study
    assert done.returncode == 0, done.stderr[-3000:]
    for name in [*LOG_FILES, "summary.json", "replay.html", *FIGURES]:
        assert (out / name).is_file(), f"{name} missing; wrote {sorted(p.name for p in out.iterdir())}"


def test_logs_hold_the_documented_keys_and_shapes(study):
    out, _ = study
    documented = documented_array_keys()
    assert set(REQUIRED_KEYS) <= set(documented), "docs/log_format.md misses a required key"
    for stem in ("with_rrc", "without_rrc"):
        with np.load(out / f"{stem}.npz") as data:
            arrays = {k: data[k] for k in data.files}
        assert set(arrays) == set(documented)
        meta = json.loads((out / f"{stem}.json").read_text())
        n = arrays["t"].size
        assert n >= 1 and np.all(np.diff(arrays["t"]) > 0.0)
        # 3 s of 1 ms ticks, unless the run ended early (then its status says so)
        assert (n == round(3.0 / meta["control_period"])) == (meta["status"] == "completed")
        for key, shape in documented.items():
            expected = eval(shape, {"N": n, "nq": 7})  # noqa: S307 - "(N, 2)" from our own doc
            expected = expected if isinstance(expected, tuple) else (expected,)
            assert arrays[key].shape == expected, key
        assert meta["rrc"] == (stem == "with_rrc") and meta["scenario"] == "rough_floor"
        assert meta["duration"] == 3.0


def test_figures_are_pngs_of_the_fixed_size(study):
    out, _ = study
    for name in FIGURES:
        assert png_size(out / name) == EXPECTED_PIXELS, name
        assert (out / name).stat().st_size > 10_000, f"{name} looks empty"


def test_summary_and_table_agree_with_the_logs(study):
    out, done = study

    def reject(constant: str) -> None:
        raise AssertionError(f"summary.json is not strict JSON: {constant}")

    summary = json.loads((out / "summary.json").read_text(), parse_constant=reject)
    for stem, label in (("with_rrc", "with RRC"), ("without_rrc", "without RRC")):
        log = RunLog.load(out / stem)
        run = summary["runs"][stem]
        assert run["status"] == log.status
        assert run["t_end"] == pytest.approx(log["t"][-1])
        # independent of the metrics code: the error's RMS and the largest tilt straight from the arrays
        error = log["cog"] - log["cog_cmd"]
        assert run["cog_x_rms"] == pytest.approx(np.sqrt(np.mean(error[:, 0] ** 2)), rel=1e-9)
        assert run["max_tilt"] == pytest.approx(np.max(np.abs(log["theta_body"])), rel=1e-9)
        assert label in done.stdout
    status_row = next(line for line in done.stdout.splitlines() if line.startswith("status"))
    assert status_row.split()[1:] == [summary["runs"]["with_rrc"]["status"], summary["runs"]["without_rrc"]["status"]]
    # The vibration recomputed from the logs: the COG error through a 2nd-order Butterworth high-pass at 1 Hz,
    # zero phase (scipy, written here), RMS per axis; and the reductions from those numbers.
    vibration = {}
    for stem in ("with_rrc", "without_rrc"):
        log = RunLog.load(out / stem)
        sos = butter(2, 1.0, "highpass", fs=1.0 / np.median(np.diff(log["t"])), output="sos")
        filtered = sosfiltfilt(sos, log["cog"] - log["cog_cmd"], axis=0)
        vibration[stem] = np.sqrt(np.mean(filtered**2, axis=0))
        run = summary["runs"][stem]
        assert (run["vibration_x"], run["vibration_z"]) == pytest.approx(tuple(vibration[stem]), rel=1e-9)
    expected = 100.0 * (1.0 - vibration["with_rrc"] / vibration["without_rrc"])
    reduction = summary["vibration_reduction_percent"]
    assert (reduction["x"], reduction["z"]) == pytest.approx(tuple(expected), rel=1e-9)
    assert summary["arrival_not_slower"] in (True, False, None)


def _made_up(vibration_x: float, vibration_z: float, arrival: float) -> dict:
    return {"vibration_x": vibration_x, "vibration_z": vibration_z, "arrival_time": arrival}


@pytest.mark.parametrize(
    ("with_rrc", "without_rrc", "x", "z", "not_slower"),
    [
        (_made_up(1.0, 2.0, 10.0), _made_up(4.0, 4.0, 12.0), 75.0, 50.0, True),
        (_made_up(3.0, 2.0, 10.5), _made_up(2.0, 4.0, 10.0), -50.0, 50.0, False),  # worse in x, later
        (_made_up(1.0, 1.0, 10.0), _made_up(2.0, 2.0, 10.0), 50.0, 50.0, True),  # arriving together is not slower
        (_made_up(1.0, 1.0, math.nan), _made_up(2.0, 2.0, 10.0), 50.0, 50.0, False),  # only the baseline arrives
        (_made_up(1.0, 1.0, 10.0), _made_up(2.0, 2.0, math.nan), 50.0, 50.0, True),  # only RRC arrives
        (_made_up(1.0, 1.0, math.nan), _made_up(2.0, 2.0, math.nan), 50.0, 50.0, None),  # neither arrives
        (_made_up(1.0, 0.0, 10.0), _made_up(0.0, 0.0, 10.0), math.nan, math.nan, True),  # nothing to reduce
    ],
)
def test_compare_rrc_on_made_up_metrics(with_rrc, without_rrc, x, z, not_slower):
    """Reductions 100·(1 − with/without) and the arrival verdict, hand-computed for made-up inputs."""
    result = report.compare_rrc(with_rrc, without_rrc)
    got = result["vibration_reduction_percent"]
    for value, expected in ((got["x"], x), (got["z"], z)):
        assert math.isnan(value) if math.isnan(expected) else value == pytest.approx(expected, rel=1e-12)
    assert result["arrival_not_slower"] is not_slower


def test_replay_is_self_contained_html(study):
    out, _ = study
    html = (out / "replay.html").read_text()
    assert "<html" in html[:2000].lower() and len(html) > 100_000  # meshcat's bundle is inlined


def test_a_run_that_fell_still_gets_its_figures_and_table(study, tmp_path, run_cli):
    out, _ = study
    log = RunLog.load(out / "with_rrc")
    short = RunLog({k: v[:400] for k, v in log.arrays.items()}, {**log.metadata, "status": "fell"})
    short.metadata["status_detail"] = "|θ0| = 0.501 rad > 0.5 at t = 0.400 s"
    short.save(tmp_path / "fell")
    code, stdout, stderr = run_cli("plot", str(tmp_path / "fell.npz"), "--out", str(tmp_path / "figs"))
    assert code == 0, stderr
    assert sorted(p.name for p in (tmp_path / "figs").iterdir()) == sorted(FIGURES)
    table = report.format_table({"with RRC": report.run_metrics(short), "without RRC": report.run_metrics(log)})
    assert "fell" in table.splitlines()[1] and "|θ0| = 0.501 rad" in table
    assert f"{0.4:.2f}" in next(line for line in table.splitlines() if line.startswith("simulated time"))
    legend = [t.get_text() for t in cog_figure({"with RRC": short}, "x").axes[0].get_legend().get_texts()]
    assert any("fell at 0.40 s" in text for text in legend)


def test_a_run_that_blew_up_is_measured_and_replayed_up_to_the_blow_up(study, tmp_path, run_cli):
    out, _ = study
    log = RunLog.load(out / "with_rrc")
    arrays = {k: v[:300].copy() for k, v in log.arrays.items()}
    for key in ("q", "cog", "theta_body"):
        arrays[key][-2:] = np.inf
    RunLog(arrays, {**log.metadata, "status": "nonfinite"}).save(tmp_path / "blown")
    code, stdout, stderr = run_cli("replay", str(tmp_path / "blown.npz"))
    assert code == 0, stderr
    assert f"non-finite from t = {arrays['t'][-2]:.4f} s" in stdout and (tmp_path / "blown.html").is_file()
    result = report.run_metrics(RunLog.load(tmp_path / "blown"))
    assert result["status"] == "nonfinite" and result["t_end"] == pytest.approx(arrays["t"][-1])
    assert result["max_tilt"] == pytest.approx(np.max(np.abs(arrays["theta_body"][:-2])))


# -- the command line -----------------------------------------------------------------------------------------------
SUBCOMMANDS = [[], ["run"], ["run", "rough-floor"], ["run", "paper-sim"], ["replay"], ["plot"], ["analyze"], ["bench"]]


@pytest.mark.parametrize("words", SUBCOMMANDS, ids=lambda w: " ".join(w) or "wbc-twmm")
def test_help_of_every_subcommand(run_cli, words):
    code, stdout, _ = run_cli(*words, "--help")
    assert code == 0
    assert stdout.startswith("usage: wbc-twmm")
    assert len(stdout.splitlines()) >= 4


def test_entry_point_and_examples_answer_help(capsys, monkeypatch):
    # The console script pip installs beside this interpreter (found even when its venv is not activated), else on
    # PATH; a missing one is a broken install, not a reason to skip.
    script = shutil.which(
        "wbc-twmm", path=os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")])
    )
    assert script is not None, "the console script wbc-twmm is not installed (pip install -e .)"
    for command in ([script, "--help"], [sys.executable, "-m", "wbc_twmm.cli", "--help"]):
        done = subprocess.run(command, capture_output=True, text=True, timeout=60)
        assert done.returncode == 0, done.stderr
        assert "COMMAND" in done.stdout
    bad = subprocess.run([script, "run", "rough-floor", "--bogus"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--bogus" in bad.stderr  # the console script passes main's status through
    # The examples run as scripts (__main__, their folder first on sys.path), here in this process: a spawned
    # interpreter would only add the library's imports, which the two lines above and test_start_up_... cover.
    for example in ("rough_floor.py", "parameter_variation.py"):
        path = ROOT / "examples" / example
        monkeypatch.setattr(sys, "argv", [str(path), "--help"])
        monkeypatch.setattr(sys, "path", [str(path.parent), *sys.path])
        with pytest.raises(SystemExit) as exit_:
            runpy.run_path(str(path), run_name="__main__")
        out, err = capsys.readouterr()
        assert exit_.value.code == 0, err
        assert out.startswith(f"usage: {example}") and "--out" in out


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["run", "rough-floor", "--bogus"], "unrecognized arguments: --bogus"),
        (["run", "rough-floor", "--plates", "0.6:0.3"], "--plates: plate 1 '0.6:0.3' is not X0:LEN:THICK"),
        (["run", "rough-floor", "--plates", "0.6:0.3:x"], "--plates"),
        (["run", "rough-floor", "--plates", "0.6:0.3:0.004,0.8:0.3:0.004"], "overlap"),
        (["run", "rough-floor", "--duration", "-1"], "--duration: must be a positive number of seconds"),
        (["run", "rough-floor", "--plates", "random:1.5"], "integer seed"),
        (["run", "rough-floor", "--kvd-hf", "0"], "--kvd-hf: must be positive"),
        (["run", "rough-floor", "--accelerometer", "-0.1"], "--accelerometer: must be >= 0"),
        (["run", "rough-floor", "--body-angle-crossover", "nan"], "--body-angle-crossover: must be finite"),
        (["run", "rough-floor", "--method", "magic"], "--method: invalid choice: 'magic'"),
        (["run", "rough-floor", "--no-rrc", "--rrc-only"], "not allowed with argument --no-rrc"),
        (["run", "paper-sim", "--lines", "1,5"], "--lines"),
        (["run", "walk"], "invalid choice: 'walk'"),
        (["bench", "--only", "gpu"], "invalid choice: 'gpu'"),
        ([], "required: COMMAND"),
    ],
)
def test_bad_arguments_give_one_line_and_status_2(run_cli, argv, needle):
    code, stdout, stderr = run_cli(*argv)
    assert code == 2
    assert stdout == ""
    assert len(stderr.strip().splitlines()) == 1, stderr
    assert "error:" in stderr and needle in stderr


def test_plates_are_parsed_into_triples():
    assert cli.parse_plates("0.6:0.3:0.004, 1.4:0.25:0.005") == [(0.6, 0.3, 0.004), (1.4, 0.25, 0.005)]
    assert cli.parse_plates("flat") == []
    assert cli.parse_plates("random:2") == [tuple(p) for p in random_rough_floor(2).as_list()]
    with pytest.raises(ValueError, match="integer seed"):
        cli.parse_plates("random:x")
    with pytest.raises(ValueError, match="thickness"):
        cli.parse_plates("0.6:0.3:0")


def _malformed_logs(folder: Path, good: Path) -> dict[str, Path]:
    folder.mkdir()
    cases = {"missing": folder / "missing.npz"}
    (folder / "text.npz").write_text("not a log\n")
    cases["not an archive"] = folder / "text.npz"
    (folder / "cut.npz").write_bytes(good.read_bytes()[:2000])
    cases["truncated"] = folder / "cut.npz"
    np.savez(folder / "other.npz", a=np.zeros(3))
    cases["missing keys"] = folder / "other.npz"
    with np.load(good) as data:
        arrays = {k: data[k] for k in data.files}
    np.savez(folder / "ragged.npz", **{**arrays, "cog": arrays["cog"][:-5]})
    cases["ragged"] = folder / "ragged.npz"
    np.savez(folder / "badmeta.npz", **arrays)
    (folder / "badmeta.json").write_text("{not json")
    cases["bad metadata"] = folder / "badmeta.npz"
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(folder / "crc.npz", "w", zipfile.ZIP_STORED) as dst:
        for item in src.infolist():
            dst.writestr(item.filename, src.read(item.filename))
    data = bytearray((folder / "crc.npz").read_bytes())
    data[200] ^= 0xFF  # inside the first member's data: a CRC error on reading
    (folder / "crc.npz").write_bytes(bytes(data))
    cases["corrupt member"] = folder / "crc.npz"
    return cases


@pytest.mark.parametrize("command", ["plot", "replay"])
def test_unreadable_or_malformed_log_is_a_clear_error(study, tmp_path, run_cli, command):
    out, _ = study
    for case, path in _malformed_logs(tmp_path / "logs", out / "with_rrc.npz").items():
        code, _, stderr = run_cli(command, str(path), "--out", str(tmp_path / "out"))
        assert code == 1, case
        lines = stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("wbc-twmm: error:") and path.stem in lines[0], (case, stderr)


def test_plot_and_replay_of_a_good_log(study, tmp_path, run_cli):
    out, _ = study
    code, stdout, stderr = run_cli("replay", str(out / "without_rrc.npz"), "--out", str(tmp_path / "r.html"))
    assert code == 0, stderr
    assert (tmp_path / "r.html").stat().st_size > 10_000 and "r.html" in stdout
    logs = [str(out / "with_rrc.npz"), str(out / "without_rrc.npz")]
    code, _, stderr = run_cli("plot", *logs, "--out", str(tmp_path / "plots"))
    assert code == 0, stderr
    assert png_size(tmp_path / "plots" / "fig16_link1.png") == EXPECTED_PIXELS


def test_analyze_prints_the_rrc_design_and_the_certificate(run_cli):
    code, stdout, stderr = run_cli("analyze")
    assert code == 0, stderr
    assert "designed gains" in stdout and "closed-loop certificate" in stdout
    assert len(re.findall(r"^  with(out)? RRC: (STABLE|UNSTABLE), spectral radius", stdout, flags=re.M)) == 2
    # eq 15: ωa = sqrt(Kf/Ma) with Ma the link-side inertia beyond the joint (point masses at the link tips,
    # nominal pose (0.5, -1.2, 0.0073), Table VII masses and lengths), computed here by hand
    masses, lengths, pose = (1.06, 0.84, 0.5), (0.2, 0.2, 0.18), (0.5, -1.2, 0.0073)
    row = next(line for line in stdout.splitlines() if line.strip().startswith("arm3"))
    ma3 = masses[2] * lengths[2] ** 2
    assert float(row.split()[1]) == pytest.approx(ma3, abs=1e-4)
    angle = np.cumsum(pose)
    tips = np.cumsum([[lengths[k] * np.sin(angle[k]), lengths[k] * np.cos(angle[k])] for k in range(3)], axis=0)
    ma1 = sum(m * np.sum(tip**2) for m, tip in zip(masses, tips, strict=True))
    row1 = next(line for line in stdout.splitlines() if line.strip().startswith("arm1"))
    assert float(row1.split()[1]) == pytest.approx(ma1, abs=1e-4)


def test_save_figure_writes_the_fixed_size(tmp_path):
    log = RunLog({k: np.zeros((5, 2)) for k in ("cog", "cog_cmd")} | {"t": np.arange(5.0)}, {"status": "completed"})
    path = save_figure(cog_figure({"a": log}, "z"), tmp_path / "sub" / "f.png")
    assert png_size(path) == EXPECTED_PIXELS
    with pytest.raises(ValueError, match="axis"):
        cog_figure({"a": log}, "y")
    with pytest.raises(ValueError, match="at least one"):
        cog_figure({}, "x")


@pytest.fixture(scope="module")
def option_run(tmp_path_factory) -> RunLog:
    """``run rough-floor --rrc-only`` for 0.5 s with the options the next two tests check, run once for both: a
    random floor, extra body damping and an accelerometer as the inclinometer (independent settings: the floor,
    two gains, the sensor model and the estimator's crossover)."""
    out = tmp_path_factory.mktemp("options") / "run"
    argv = ["run", "rough-floor", "--rrc-only", "--duration", "0.5", "--no-progress", "--out", str(out)]
    argv += ["--plates", "random:1", "--kvd-hf", "35", "--kvd-hf-corner", "5", "--accelerometer", "0.125"]
    stderr = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(stderr):
        code = cli.main(argv)
    assert code == 0, stderr.getvalue()
    return RunLog.load(out / "with_rrc.npz")


def test_rough_floor_run_takes_a_random_floor_and_the_body_damping_option(option_run):
    log = option_run
    assert log.metadata["gains"]["kvd_hf"] == 35.0 and log.metadata["gains"]["kvd_hf_corner"] == 5.0
    assert log.metadata["terrain"] == random_rough_floor(1).as_list()


def test_rough_floor_run_takes_an_accelerometer_inclinometer(option_run):
    log = option_run
    assert log.status == "completed"
    assert log.metadata["sensors"]["inclinometer_height"] == 0.125
    gains = log.metadata["gains"]
    assert gains["body_angle_crossover"] == cli.ACCELEROMETER_CROSSOVER and gains["inclinometer_apparent_vertical"]
