"""RunLog: the record of one simulation run, saved as ``NAME.npz`` (arrays) + ``NAME.json`` (metadata).

Both files are written atomically (a temporary file in the same folder, then ``os.replace``), so a reader never
sees half a log. The array keys are documented in ``docs/log_format.md``; :data:`REQUIRED_KEYS` lists those every
log has.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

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
