"""RunLog: the record of one simulation run, saved as ``NAME.npz`` (arrays) + ``NAME.json`` (metadata).

Both files are written atomically (a temporary file in the same folder, then ``os.replace``), so a reader never
sees half a log. The array keys are documented in ``docs/log_format.md``; :data:`REQUIRED_KEYS` lists those every
log has. :func:`load_log` reads a log and checks it (what ``wbc-twmm plot`` and ``replay`` accept);
:func:`log_robot_params` and :func:`log_terrain` rebuild the robot and the floor it ran on from its metadata.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .params import RobotParams
from .terrain import Terrain

REQUIRED_KEYS = (
    "t",
    "cog",
    "cog_cmd",
    "cog_measured",
    "theta_body",
    "q_link",
    "q_motor",
    "x_wheel",
    "x_wheel_cmd",
    "tau_reac_est",
    "tau_reac_true",
    "contact_force",
    "command",
)
"""Array keys every RunLog holds (one row per control tick)."""


class LogFormatError(ValueError):
    """A log file that is missing, unreadable or not a RunLog."""


@dataclass
class RunLog:
    """Arrays sampled once per control tick plus JSON-ready metadata.

    Attributes:
        arrays: key -> array with one row per sample (see ``docs/log_format.md``).
        metadata: parameters, gains, terrain, solver, rrc flag, status, ... (JSON-ready).
    """

    arrays: dict[str, np.ndarray]
    metadata: dict = field(default_factory=dict)

    def __getitem__(self, key: str) -> np.ndarray:
        return self.arrays[key]

    @property
    def status(self) -> str:
        """How the run ended: ``completed``, ``fell``, ``nonfinite`` or ``sensor_fault``."""
        return str(self.metadata.get("status", "unknown"))

    def save(self, path: str | Path) -> tuple[Path, Path]:
        """Write ``path`` with suffixes .npz and .json (any suffix given is replaced); returns both paths."""
        base = Path(path).with_suffix("")
        base.parent.mkdir(parents=True, exist_ok=True)
        npz, meta = base.with_suffix(".npz"), base.with_suffix(".json")
        _atomic_write(npz, lambda f: np.savez_compressed(f, **self.arrays))
        _atomic_write(meta, lambda f: f.write(json.dumps(self.metadata, indent=2, sort_keys=True).encode()))
        return npz, meta

    @classmethod
    def load(cls, path: str | Path) -> RunLog:
        """Read a log written by :meth:`save` (``path`` with or without its suffix).

        Raises:
            LogFormatError: a file is missing, unreadable, or lacks a required key.
        """
        base = Path(path).with_suffix("")
        npz, meta = base.with_suffix(".npz"), base.with_suffix(".json")
        try:
            with np.load(npz, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except (OSError, ValueError, EOFError) as err:
            raise LogFormatError(f"cannot read log arrays {npz}: {err}") from err
        missing = [k for k in REQUIRED_KEYS if k not in arrays]
        if missing:
            raise LogFormatError(f"{npz} is not a RunLog: missing arrays {', '.join(missing)}")
        try:
            metadata = json.loads(meta.read_text()) if meta.exists() else {}
        except (OSError, json.JSONDecodeError) as err:
            raise LogFormatError(f"cannot read log metadata {meta}: {err}") from err
        return cls(arrays, metadata)


ARRAY_WIDTHS = {"cog": 2, "cog_cmd": 2, "cog_measured": 2, "q_link": 3, "q_motor": 3, "tau_reac_est": 3}
ARRAY_WIDTHS |= {"tau_reac_true": 3, "contact_force": 2, "command": 4}
"""Array key -> its number of columns, for the 2-D arrays of fixed width (``docs/log_format.md``)."""


def load_log(path: str | Path) -> RunLog:
    """Read a log and check it: one row per sample, the documented widths, ``t`` finite and strictly increasing.

    Raises:
        LogFormatError: a missing, unreadable or malformed log (the message says which file and what).
    """
    npz = Path(path).with_suffix(".npz")
    if not npz.is_file():
        raise LogFormatError(f"no log file {npz}")
    if not zipfile.is_zipfile(npz):
        raise LogFormatError(f"{npz} is not an .npz archive")
    try:
        log = RunLog.load(npz)
    except (zipfile.BadZipFile, zlib.error) as err:
        raise LogFormatError(f"cannot read log arrays {npz}: {err}") from err
    if not isinstance(log.metadata, dict):
        raise LogFormatError(f"{npz.with_suffix('.json')}: the metadata must be a JSON object")
    t = log["t"]
    if t.ndim != 1 or t.size == 0 or not np.issubdtype(t.dtype, np.number) or not np.all(np.isfinite(t)):
        raise LogFormatError(f"{npz}: 't' must be a non-empty, finite 1-D array, got shape {t.shape}")
    backwards = np.nonzero(np.diff(t) <= 0.0)[0]
    if backwards.size:
        i = int(backwards[0])
        raise LogFormatError(
            f"{npz}: 't' must be strictly increasing, but t[{i + 1}] = {t[i + 1]!r} follows t[{i}] = {t[i]!r}"
        )
    for key, value in log.arrays.items():
        width = ARRAY_WIDTHS.get(key)
        if value.shape[:1] != t.shape or (width is not None and value.shape != (t.size, width)):
            expected = f"({t.size}, {width})" if width else f"({t.size}, ...)"
            raise LogFormatError(f"{npz}: array {key!r} has shape {value.shape}, expected {expected}")
    return log


def log_robot_params(metadata: dict, source: str | Path) -> RobotParams:
    """The plant's geometry and masses from a log's metadata (actuators at their defaults: they are not drawn).

    Raises:
        LogFormatError: a ``plant_params`` entry that does not make a :class:`~wbc_twmm.params.RobotParams`.
    """
    p = metadata.get("plant_params")
    if p is None:
        return RobotParams()
    try:
        return RobotParams(
            wheel_mass=p["wheel_mass"],
            wheel_radius=p["wheel_radius"],
            wheel_inertia=p["wheel_inertia"],
            masses=tuple(p["masses"]),
            lengths=tuple(p["lengths"]),
            nominal_arm_pose=tuple(p["nominal_arm_pose"]),
            gravity=p["gravity"],
        )
    except (KeyError, TypeError, ValueError) as err:
        raise LogFormatError(f"{source}: bad 'plant_params' in the metadata: {err!r}") from err


def log_terrain(metadata: dict, source: str | Path) -> Terrain:
    """The floor a log's run drove on, from its metadata (a flat floor if it names none).

    Raises:
        LogFormatError: a ``terrain`` entry that is not a list of plates.
    """
    try:
        return Terrain(metadata.get("terrain", []))
    except (TypeError, ValueError) as err:
        raise LogFormatError(f"{source}: bad 'terrain' in the metadata: {err}") from err


def finite_prefix(log: RunLog) -> RunLog:
    """``log`` up to its first row with a non-finite value in any array (all of it if there is none)."""
    rows = np.column_stack([a.reshape(a.shape[0], -1) for a in log.arrays.values()])
    finite = np.all(np.isfinite(rows), axis=1)
    if finite.all():
        return log
    end = int(np.argmin(finite))
    return RunLog({k: v[:end] for k, v in log.arrays.items()}, log.metadata)


def _atomic_write(path: Path, write) -> None:
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.chmod(temporary, 0o644)  # mkstemp makes it owner-only; a log is an ordinary file
    try:
        with os.fdopen(handle, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write a file atomically (temporary file in the same folder, fsync, ``os.replace``); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _atomic_write(path, lambda f: f.write(data))
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write a UTF-8 text file atomically (summaries, replays)."""
    return atomic_write_bytes(path, text.encode("utf-8"))
