"""A run's output files written as one set: they appear together or not at all, the earlier set kept until then.

A study writes every file into a staging folder beside its output folder, ``.NAME.staging-PID`` (same parent, so
the same file system), adds a manifest, ``runset.json`` (the files, their sizes and SHA-256, the command), and only
then puts the staging folder in the output folder's place in one step: Linux's ``renameat2(RENAME_EXCHANGE)``
swaps the two folders atomically, and the earlier set, now under the staging name, is removed. Where the file
system cannot exchange, the earlier folder is renamed aside (``.NAME.old-PID``) and the new one into place with
SIGINT and SIGTERM held back; a run killed outright between the two renames leaves the earlier set under the
``.old`` name, which the next run puts back. So a reader of the output folder sees one complete set: the earlier
one until the new one is complete, then the new one. A run that stops (an error, SIGINT, SIGTERM) removes its
staging folder; one killed outright (SIGKILL) leaves it, and the next run on that folder removes it (the
process id in its name is gone), as it removes hidden ``.*.tmp`` files of interrupted atomic writes.

Why a staging folder and not a manifest that readers check: every reader (a browser opening ``replay.html``, an
image viewer, ``numpy.load``) would have to know the manifest, and a folder of mixed files would still be left
behind; with the swap there is never a mixed folder to detect.

An output folder that holds anything else than the files its kind of run writes is refused before any work, so
that a run never replaces a folder of unrelated files (``--out ~``) or of another kind of run.
"""

from __future__ import annotations

import ctypes
import errno
import hashlib
import json
import os
import re
import shutil
import signal
import sys
import time
from collections.abc import Collection, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from .logs import atomic_write_text

MANIFEST = "runset.json"
"""The manifest of a run-set: ``{"kind", "command", "created", "files": {name: {"bytes", "sha256"}}}``."""

_STAGING = "staging"
_OLD = "old"
_TMP_FILE = re.compile(r"^\..+\.tmp$")  # what logs._atomic_write leaves when killed mid-write
_RENAME_EXCHANGE = 2  # linux/fs.h
_AT_FDCWD = -100


_OPEN: set[OutputSet] = set()  # staged, neither committed nor discarded yet


class OutputPathError(ValueError):
    """An output folder that cannot be written or must not be replaced (the message says why, in one line)."""


@contextmanager
def signals_held() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back in this block (main thread); they are delivered when it ends."""
    held = {signal.SIGINT, signal.SIGTERM}
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (renameat2 with RENAME_EXCHANGE); ``False`` if the system cannot."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = (ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint)
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
        return False
    raise OSError(code, f"cannot exchange {a} and {b}: {os.strerror(code)}")


def _process_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _fsync_folder(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def read_manifest(folder: str | Path) -> dict | None:
    """The manifest of a run-set folder, or ``None`` if it has none (or an unreadable one)."""
    try:
        manifest = json.loads((Path(folder) / MANIFEST).read_text())
    except (OSError, ValueError):
        return None
    return manifest if isinstance(manifest, dict) else None


def check_output_folder(out: str | Path, kind: str, names: Collection[str]) -> Path:
    """Check, before any work, that ``out`` may receive a run-set of ``kind``; returns it as a Path.

    Allowed: a folder that does not exist yet (its parents are created), an empty folder, or one that holds only
    files among ``names`` or its manifest's (which must say ``kind``) and leftovers of interrupted writes (a set of
    this kind, also one written before manifests existed). A symbolic link stands for the folder it points to.

    Raises:
        OutputPathError: an empty path, a path that exists and is not a folder, a folder holding other files, a
            parent that cannot be created or written.
    """
    if str(out).strip() == "":
        raise OutputPathError("the output folder must not be empty")
    out = Path(out).expanduser()
    if out.is_symlink():  # replace the folder it points to, and keep the link
        out = out.resolve()
    if out.name in ("", ".", ".."):
        raise OutputPathError(f"{str(out)!r}: name the output folder (e.g. out/run), not . or .. or /")
    if out.exists() and not out.is_dir():
        raise OutputPathError(f"{out} exists and is not a folder")
    if out.is_dir():
        manifest = read_manifest(out)
        if manifest is not None and manifest.get("kind") != kind:
            raise OutputPathError(f"{out} holds a {manifest.get('kind')!r} run-set, not a {kind!r} one")
        known = set(names) | set((manifest or {}).get("files") or ()) | {MANIFEST}
        foreign = sorted(
            p.name for p in out.iterdir() if not (p.is_file() and (p.name in known or _TMP_FILE.match(p.name)))
        )
        if foreign:
            shown = ", ".join(repr(n) for n in foreign[:3]) + (", ..." if len(foreign) > 3 else "")
            raise OutputPathError(f"{out} holds files that are not a {kind} run's ({shown}): give a new folder")
    return out


class OutputSet:
    """The files of one run, staged beside the output folder and swapped in by :meth:`commit`.

    Use as a context manager: leaving the block without :meth:`commit` (an error, an interruption) removes the
    staging folder and leaves the output folder as it was.

    Args:
        out: the output folder (checked by :func:`check_output_folder`).
        kind: what run writes it (``"rough_floor"``, ``"paper_simulation"``, ``"plot"``); stored in the manifest.
        names: the file names such a run writes (to recognise a set written before manifests existed).
        command: the command line, stored in the manifest.
        manifest: write the manifest (``False``: the set is its files alone, e.g. ``wbc-twmm plot``'s figures).

    Attributes:
        out: the output folder.
        path: the staging folder: write every file of the run here.

    Raises:
        OutputPathError: as :func:`check_output_folder`, or the staging folder cannot be created.
    """

    def __init__(
        self, out: str | Path, kind: str, names: Collection[str], command: Sequence[str] = (), manifest: bool = True
    ) -> None:
        self.out = check_output_folder(out, kind, names)
        self.kind = kind
        self.command = list(command)
        self.manifest = manifest
        parent = self.out.parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise OutputPathError(f"cannot create the folder {parent}: {err.strerror or err}") from None
        self.path = parent / f".{self.out.name}.{_STAGING}-{os.getpid()}"
        self.committed = False
        with signals_held():  # the staging folder exists only while this set is registered for discarding
            self._clean_stale()
            try:
                if self.path.exists():
                    shutil.rmtree(self.path)
                self.path.mkdir()
            except OSError as err:
                raise OutputPathError(f"cannot write in {parent}: {err.strerror or err}") from None
            _OPEN.add(self)

    def _siblings(self, stage: str) -> list[tuple[Path, int]]:
        pattern = re.compile(rf"^\.{re.escape(self.out.name)}\.{stage}-(\d+)$")
        found = []
        for p in self.out.parent.iterdir():
            match = pattern.match(p.name)
            if match and p.is_dir():
                found.append((p, int(match.group(1))))
        return found

    def _clean_stale(self) -> None:
        """Put back an earlier set left aside by a killed swap; remove dead runs' staging folders and temp files."""
        for old, pid in self._siblings(_OLD):
            if not _process_alive(pid):
                if self.out.exists():
                    shutil.rmtree(old, ignore_errors=True)
                else:
                    os.rename(old, self.out)
        for staging, pid in self._siblings(_STAGING):
            if not _process_alive(pid):
                shutil.rmtree(staging, ignore_errors=True)
        if self.out.is_dir():
            for p in self.out.iterdir():
                if p.is_file() and _TMP_FILE.match(p.name):
                    p.unlink(missing_ok=True)

    def _write_manifest(self) -> None:
        files = {
            p.name: {"bytes": p.stat().st_size, "sha256": _sha256(p)}
            for p in sorted(self.path.iterdir())
            if p.is_file()
        }
        manifest = {
            "kind": self.kind,
            "command": self.command,
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "python": sys.executable,
            "files": files,
        }
        atomic_write_text(self.path / MANIFEST, json.dumps(manifest, indent=2) + "\n")

    def commit(self) -> list[Path]:
        """Write the manifest and put the staged set in the output folder's place; returns the files, as in ``out``.

        SIGINT and SIGTERM are held back while the earlier set is swapped out and removed (a signal that came
        meanwhile is delivered after, with the new set in place).
        """
        if self.manifest:
            self._write_manifest()
        names = sorted(p.name for p in self.path.iterdir())
        with signals_held():
            _fsync_folder(self.path)
            if not self.out.exists():
                os.rename(self.path, self.out)
            elif _exchange(self.path, self.out):
                shutil.rmtree(self.path)
            else:
                aside = self.out.parent / f".{self.out.name}.{_OLD}-{os.getpid()}"
                os.rename(self.out, aside)
                os.rename(self.path, self.out)
                shutil.rmtree(aside)
            _fsync_folder(self.out.parent)
            self.committed = True
            _OPEN.discard(self)
        return [self.out / name for name in names]

    def discard(self) -> None:
        """Remove the staging folder (the output folder is left as it was). Safe to call twice."""
        if not self.committed:
            with signals_held():
                shutil.rmtree(self.path, ignore_errors=True)
                _OPEN.discard(self)

    def __enter__(self) -> OutputSet:
        return self

    def __exit__(self, *exc: object) -> None:
        self.discard()


def discard_open_sets() -> None:
    """Discard every set staged in this process and not committed (a last resort after an interruption)."""
    for output_set in list(_OPEN):
        output_set.discard()
