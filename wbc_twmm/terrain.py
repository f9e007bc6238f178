"""Terrain profiles for the wheel: a flat floor and iron plates (rectangular steps with sharp edges).

The ground is the line z = 0; each plate is a rectangle [x_start, x_start + length] × [0, thickness] lying on it.
The surface is therefore a polyline, and the wheel (a circle) meets it at segment interiors and at convex corners
(a plate's top edges): :meth:`Terrain.contacts` returns every feature that the circle penetrates, so a plate edge
is hit as a corner rather than stepped over.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np


@dataclass(frozen=True)
class Plate:
    """One iron plate: starts at ``x_start`` [m], ``length`` [m] long, ``thickness`` [m] high."""

    x_start: float
    length: float
    thickness: float

    def __post_init__(self) -> None:
        for name in ("x_start", "length", "thickness"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise TypeError(f"Plate.{name} must be a number [m], got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"Plate.{name} must be finite, got {value!r}")
        if self.length <= 0.0:
            raise ValueError(f"Plate.length must be positive, got {self.length!r}")
        if self.thickness <= 0.0:
            raise ValueError(f"Plate.thickness must be positive, got {self.thickness!r}")

    @property
    def x_end(self) -> float:
        """Where the plate ends [m]."""
        return self.x_start + self.length


class ContactPoint(NamedTuple):
    """A penetrating contact: the closest terrain point, the unit normal toward the wheel centre, the depth."""

    x: float
    z: float
    normal_x: float
    normal_z: float
    depth: float


class Terrain:
    """A floor at z = 0 with non-overlapping rectangular plates on it (none: a flat floor).

    Args:
        plates: (x_start, length, thickness) triples or :class:`Plate` objects [m].

    Raises:
        TypeError: ``plates`` is not an iterable of triples of numbers or plates.
        ValueError: a non-positive length or thickness, or two plates that overlap or touch.
    """

    def __init__(self, plates: Iterable[Plate | Sequence[float]] = ()) -> None:
        parsed = sorted(_parse_plates(plates), key=lambda p: p.x_start)
        for a, b in zip(parsed, parsed[1:], strict=False):
            if b.x_start <= a.x_end:
                raise ValueError(f"plates overlap or touch: {a} and {b}")
        self.plates: tuple[Plate, ...] = tuple(parsed)
        self.plate_array = np.array([(p.x_start, p.x_end, p.thickness) for p in parsed], dtype=float).reshape(-1, 3)
        """The plates as rows (x_start, x_end, thickness) [m], sorted: the layout the contact kernel walks."""
        self.plate_array.flags.writeable = False

    def height(self, x: float) -> float:
        """Surface height at ``x`` [m] (the plate top on a plate, 0 elsewhere; an edge counts as on)."""
        for p in self.plates:
            if p.x_start <= x <= p.x_end:
                return p.thickness
        return 0.0

    def as_list(self) -> list[list[float]]:
        """The plates as [[x_start, length, thickness], ...] (JSON-ready)."""
        return [[p.x_start, p.length, p.thickness] for p in self.plates]

    def contacts(self, cx: float, cz: float, radius: float) -> list[ContactPoint]:
        """Every surface feature that a circle penetrates: floor, plate tops, plate faces and plate top corners.

        The surface is the polyline floor - left face - top - right face - floor for each plate. A feature counts
        only where the circle's centre lies in its Voronoi region (a segment's interior strip or a convex
        corner's wedge), so a corner and its adjacent segment never both push. The concave corners at a plate's
        foot need no feature of their own: a circle there touches the floor and the face. The search is the
        compiled :func:`wbc_twmm._plant_kernels.terrain_features`, the one the plant's step runs.

        Args:
            cx: circle centre x [m].
            cz: circle centre z [m].
            radius: circle radius [m].
        """
        from ._plant_kernels import terrain_features  # numba is imported when a contact is first asked for

        rows = np.empty((len(self.plates) + 1, 5))
        count = terrain_features(self.plate_array.ravel(), float(cx), float(cz), float(radius), rows.ravel(), 5)
        return [ContactPoint(*row) for row in rows[:count].tolist()]


def _parse_plates(plates: object) -> list[Plate]:
    """``plates`` as :class:`Plate` objects, or a one-line TypeError/ValueError naming ``plates``."""
    if isinstance(plates, str | bytes) or not isinstance(plates, Iterable):
        raise TypeError(f"plates must be an iterable of (x_start, length, thickness) triples, got {plates!r}")
    parsed = []
    for i, entry in enumerate(plates):
        if isinstance(entry, Plate):
            parsed.append(entry)
            continue
        if isinstance(entry, str | bytes) or not isinstance(entry, Iterable):
            raise TypeError(f"plates[{i}] must be an (x_start, length, thickness) triple, got {entry!r}")
        values = tuple(entry)
        if len(values) != 3:
            raise ValueError(f"plates[{i}] must be an (x_start, length, thickness) triple, got {entry!r}")
        try:
            parsed.append(Plate(*values))
        except (TypeError, ValueError) as err:
            raise type(err)(f"plates[{i}]: {err}") from None
    return parsed


def flat_floor() -> Terrain:
    """A flat floor at z = 0."""
    return Terrain()


DEFAULT_PLATES = ((0.6, 0.3, 0.004), (1.4, 0.25, 0.005), (2.2, 0.4, 0.004), (3.0, 0.3, 0.006))
"""The default rough floor: four iron plates, 4-6 mm thick, along the 3.8 m path of the paper's experiment."""


def rough_floor() -> Terrain:
    """The default rough floor of the paper's experiment (Section VII): iron plates along a 3.8 m path."""
    return Terrain(DEFAULT_PLATES)


def random_rough_floor(
    seed: int,
    plates: int = 4,
    span: tuple[float, float] = (0.3, 3.4),
    length: tuple[float, float] = (0.2, 0.45),
    thickness: tuple[float, float] = (0.004, 0.006),
    gap: float = 0.05,
) -> Terrain:
    """Plates drawn like the default floor's, for checking that a result is not a property of one layout.

    Starts are uniform in ``span``, lengths and thicknesses uniform in their ranges [m], redrawn until every two
    plates are at least ``gap`` apart. The same seed gives the same floor (``numpy.random.default_rng``).

    Raises:
        ValueError: a negative plate count, an empty or reversed range, or no layout found in 1000 draws.
    """
    if plates < 0:
        raise ValueError(f"plates must be non-negative, got {plates!r}")
    for name, (low, high) in (("span", span), ("length", length), ("thickness", thickness)):
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise ValueError(f"{name} must be a finite range (low < high), got {(low, high)!r}")
    rng = np.random.default_rng(seed)
    for _ in range(1000):
        starts = np.sort(rng.uniform(*span, plates))
        lengths, heights = rng.uniform(*length, plates), rng.uniform(*thickness, plates)
        if np.all(starts[1:] >= starts[:-1] + lengths[:-1] + gap):
            return Terrain(zip(starts.tolist(), lengths.tolist(), heights.tolist(), strict=True))
    raise ValueError(f"no layout of {plates} plates with gaps of {gap} m fits in {span} m after 1000 draws")
