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


@dataclass(frozen=True)
class ContactPoint:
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
        # The surface polyline, from -inf to +inf (far ends at ±1e6 m).
        vertices = [(-1.0e6, 0.0)]
        for p in self.plates:
            vertices += [(p.x_start, 0.0), (p.x_start, p.thickness), (p.x_end, p.thickness), (p.x_end, 0.0)]
        vertices.append((1.0e6, 0.0))
        self._vx = [v[0] for v in vertices]
        self._vz = [v[1] for v in vertices]
        # A vertex is a convex corner (the wheel can touch it alone) where the surface turns clockwise.
        self._convex = [False] * len(vertices)
        for i in range(1, len(vertices) - 1):
            ax, az = self._vx[i] - self._vx[i - 1], self._vz[i] - self._vz[i - 1]
            bx, bz = self._vx[i + 1] - self._vx[i], self._vz[i + 1] - self._vz[i]
            self._convex[i] = ax * bz - az * bx < 0.0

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
        """Every terrain feature (segment interior or convex corner) that a circle penetrates.

        Each feature is counted only where the circle's centre lies in its Voronoi region, so a corner and its
        adjacent segment never both push.

        Args:
            cx: circle centre x [m].
            cz: circle centre z [m].
            radius: circle radius [m].
        """
        vx, vz = self._vx, self._vz
        lo = max(bisect.bisect_left(vx, cx - radius) - 1, 0)
        hi = min(bisect.bisect_right(vx, cx + radius) + 1, len(vx) - 1)
        found: list[ContactPoint] = []
        for i in range(lo, hi):  # segment i runs from vertex i to vertex i + 1
            x0, z0 = vx[i], vz[i]
            dx, dz = vx[i + 1] - x0, vz[i + 1] - z0
            length_sq = dx * dx + dz * dz
            if length_sq == 0.0:
                continue
            s = ((cx - x0) * dx + (cz - z0) * dz) / length_sq
            if 0.0 < s < 1.0:
                length = math.sqrt(length_sq)
                # The air lies to the left of the polyline, which runs toward +x: normal = direction turned +90°.
                self._add(found, x0 + s * dx, z0 + s * dz, cx, cz, radius, -dz / length, dx / length)
        for i in range(max(lo, 1), min(hi + 1, len(vx) - 1)):
            if not self._convex[i]:
                continue
            ax, az = vx[i] - vx[i - 1], vz[i] - vz[i - 1]
            before = (cx - vx[i - 1]) * ax + (cz - vz[i - 1]) * az
            after = (cx - vx[i]) * (vx[i + 1] - vx[i]) + (cz - vz[i]) * (vz[i + 1] - vz[i])
            dist = math.hypot(cx - vx[i], cz - vz[i])
            if after <= 0.0 <= before - (ax * ax + az * az) and dist > 0.0:
                self._add(found, vx[i], vz[i], cx, cz, radius, (cx - vx[i]) / dist, (cz - vz[i]) / dist)
        return found

    @staticmethod
    def _add(
        found: list[ContactPoint], px: float, pz: float, cx: float, cz: float, radius: float, nx: float, nz: float
    ) -> None:
        """Record the feature at (px, pz) with outward normal n if the circle penetrates it from the air side."""
        height = (cx - px) * nx + (cz - pz) * nz  # signed distance of the centre along the normal
        if 0.0 < height < radius:
            found.append(ContactPoint(px, pz, nx, nz, radius - height))


def flat_floor() -> Terrain:
    """A flat floor at z = 0."""
    return Terrain()


DEFAULT_PLATES = ((0.6, 0.3, 0.004), (1.4, 0.25, 0.005), (2.2, 0.4, 0.004), (3.0, 0.3, 0.006))
"""The default rough floor: four iron plates, 4-6 mm thick, along the 3.8 m path of the paper's experiment."""


def rough_floor() -> Terrain:
    """The default rough floor of the paper's experiment (Section VII): iron plates along a 3.8 m path."""
    return Terrain(DEFAULT_PLATES)
