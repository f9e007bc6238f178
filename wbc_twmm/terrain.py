"""Terrain profiles for the wheel: a flat floor and iron plates (rectangular steps with sharp edges).

The ground is the line z = 0; each plate is a rectangle [x_start, x_start + length] × [0, thickness] lying on it.
The surface is therefore a polyline, and the wheel (a circle) meets it at segment interiors and at convex corners
(a plate's top edges): :meth:`Terrain.contacts` returns every feature that the circle penetrates, so a plate edge
is hit as a corner rather than stepped over.
"""

from __future__ import annotations

import bisect
import math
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
        ValueError: a non-positive length or thickness, or two plates that overlap or touch.
    """

    def __init__(self, plates: Iterable[Plate | Sequence[float]] = ()) -> None:
        parsed = sorted((p if isinstance(p, Plate) else Plate(*p) for p in plates), key=lambda p: p.x_start)
        for a, b in zip(parsed, parsed[1:], strict=False):
            if b.x_start <= a.x_end:
                raise ValueError(f"plates overlap or touch: {a} and {b}")
        self.plates: tuple[Plate, ...] = tuple(parsed)
        self._starts = [p.x_start for p in parsed]
        self._spans = [(p.x_start, p.x_end, p.thickness) for p in parsed]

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
        foot need no feature of their own: a circle there touches the floor and the face.

        Args:
            cx: circle centre x [m].
            cz: circle centre z [m].
            radius: circle radius [m].
        """
        found: list[ContactPoint] = []
        spans = self._spans
        first = max(bisect.bisect_left(self._starts, cx - radius) - 1, 0)
        last = bisect.bisect_right(self._starts, cx + radius)
        on_plate = False
        for a, b, h in spans[first:last]:
            if a < cx < b:  # above the plate top
                on_plate = True
                if h < cz < h + radius:
                    found.append(ContactPoint(cx, h, 0.0, 1.0, radius - (cz - h)))
            elif cx <= a and cx > a - radius:  # left of the plate: its left face or top-left corner
                if cz >= h:
                    dist = math.hypot(a - cx, cz - h)
                    if 0.0 < dist < radius:
                        found.append(ContactPoint(a, h, (cx - a) / dist, (cz - h) / dist, radius - dist))
                elif cz > 0.0:
                    found.append(ContactPoint(a, cz, -1.0, 0.0, radius - (a - cx)))
            elif cx >= b and cx < b + radius:  # right of the plate: its right face or top-right corner
                if cz >= h:
                    dist = math.hypot(cx - b, cz - h)
                    if 0.0 < dist < radius:
                        found.append(ContactPoint(b, h, (cx - b) / dist, (cz - h) / dist, radius - dist))
                elif cz > 0.0:
                    found.append(ContactPoint(b, cz, 1.0, 0.0, radius - (cx - b)))
        if not on_plate and 0.0 < cz < radius:
            found.append(ContactPoint(cx, 0.0, 0.0, 1.0, radius - cz))
        return found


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
