"""Argument types of the ``wbc-twmm`` command line and its subcommands (``type=`` of ``add_argument``).

Each one turns the option's text into its value or raises ``argparse.ArgumentTypeError`` with a one-line message,
which argparse prints as ``PROG: error: argument --NAME: MESSAGE`` (status 2, before any simulation). Standard
library only, so that ``wbc-twmm --help`` stays light (:mod:`wbc_twmm.cli`).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

__all__ = [
    "PORT_MAX",
    "duration",
    "non_negative_float",
    "non_negative_int",
    "number",
    "output_path",
    "port",
    "positive_float",
    "positive_int",
]

PORT_MAX = 65535
"""The largest TCP port number."""

_T = TypeVar("_T", int, float)


def _parse(convert: Callable[[str], _T], text: str, noun: str) -> _T:
    """``convert(text)``, or ArgumentTypeError ``'TEXT' is not NOUN``."""
    try:
        return convert(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not {noun}") from None


def _require(ok: bool, requirement: str, text: str) -> None:
    """ArgumentTypeError ``REQUIREMENT, got 'TEXT'`` unless ``ok``."""
    if not ok:
        raise argparse.ArgumentTypeError(f"{requirement}, got {text!r}")


def number(text: str) -> float:
    """A finite real number."""
    value = _parse(float, text, "a number")
    _require(math.isfinite(value), "must be finite", text)
    return value


def positive_float(text: str) -> float:
    """A finite number > 0."""
    value = number(text)
    _require(value > 0.0, "must be positive", text)
    return value


def non_negative_float(text: str) -> float:
    """A finite number >= 0."""
    value = number(text)
    _require(value >= 0.0, "must be >= 0", text)
    return value


def duration(text: str) -> float:
    """A simulated duration [s]: a finite number > 0."""
    value = _parse(float, text, "a number of seconds")
    _require(math.isfinite(value) and value > 0.0, "must be a positive number of seconds", text)
    return value


def non_negative_int(text: str) -> int:
    """An integer >= 0 (e.g. a seed)."""
    value = _parse(int, text, "an integer")
    _require(value >= 0, "must be a non-negative integer", text)
    return value


def positive_int(text: str) -> int:
    """An integer >= 1 (e.g. a number of worker processes)."""
    value = _parse(int, text, "an integer")
    _require(value >= 1, "must be a positive integer", text)
    return value


def port(text: str) -> int:
    """A TCP port number in 0..:data:`PORT_MAX` (0: any free one)."""
    value = _parse(int, text, "a port number")
    _require(0 <= value <= PORT_MAX, f"must be a port number in 0..{PORT_MAX} (0: any free one)", text)
    return value


def output_path(text: str) -> Path:
    """A non-empty path, ``~`` expanded (whether it can be written is the command's check, before it runs)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must not be empty")
    return Path(text).expanduser()
