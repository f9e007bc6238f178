"""A study: the declarative description of a sweep, and its expansion into cases.

A study names what varies (its *axes*) and how: a ``grid`` (the Cartesian product of each axis's values), a
``random`` sample (``samples`` seeded draws of each axis from a range or a list of choices), or both (every grid
point crossed with the same draws, so that e.g. the RRC on/off cases of one drawn floor and plant pair up).
``variants`` are named sets of axis values (plant variants, typically) picked by the ``variant`` axis.

Every case is a flat dict of plain values: the defaults of :data:`AXES` overridden by the study's ``fixed``
values, the chosen variant and the grid and random values. :func:`case_key` hashes it (sha256 of its canonical
JSON), which keys its row in the store. The axes and their meaning are listed in ``docs/sweeps.md``; the run of one
case is :func:`wbc_twmm.sweep.case.run_case`.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from ..controller import METHODS
from ..gains import Gains
from ..plant import SensorParams
from ..scenarios import DESIGNS, ROUGH_FLOOR_DURATION

SCENARIOS = ("rough_floor", "standing")
"""``rough_floor``: the Section VII drive over the floor; ``standing``: the same robot and floor, no drive."""
FLOORS = ("default", "flat", "random")
"""``floor.kind``: the default rough floor, a flat floor, or :func:`~wbc_twmm.terrain.random_rough_floor`."""
PRESETS = ("nominal", "heavier", "longer")
"""``plant.preset``: the paper's robots (:data:`wbc_twmm.params.PRESETS`)."""
PLANT_SCALES = (
    "mass_scale",
    "arm_mass_scale",
    "length_scale",
    "arm_length_scale",
    "arm_stiffness_scale",
    "arm_damping_scale",
    "wheel_radius_scale",
    "wheel_mass_scale",
    "bearing_friction_scale",
)
"""Factors on the preset's true parameters (the plant's; the controller keeps the nominal robot)."""

_GAIN_FIELDS = {f.name: f for f in fields(Gains)}
_SENSOR_FIELDS = {f.name: f for f in fields(SensorParams)}


def _axes() -> dict[str, tuple[type, object]]:
    axes: dict[str, tuple[type, object]] = {
        "variant": (str, None),
        "scenario": (str, "rough_floor"),
        "duration": (float, ROUGH_FLOOR_DURATION),
        "rrc": (bool, True),
        "method": (str, "paper"),
        "floor.kind": (str, "default"),
        "floor.seed": (int, 0),
        "floor.plates": (int, 4),
        "floor.height_scale": (float, 1.0),
        "floor.gap": (float, 0.05),
        "plant.preset": (str, "nominal"),
        "push.rate": (float, 0.0),
        "push.time": (float, 0.0),
    }
    axes.update({f"plant.{name}": (float, 1.0) for name in PLANT_SCALES})
    return axes


AXES = _axes()
"""Axis name -> (type, default). Besides these, ``design`` picks the controller (``scenarios.DESIGNS``: the paper's
or the enhanced one), ``gains.<field>`` sets a :class:`~wbc_twmm.gains.Gains` field of the design's gains
(``gains.kr`` one value for all three joints) and ``sensors.<field>`` a :class:`~wbc_twmm.plant.SensorParams`
field; they default to the paper's controller, its gains and the default sensors, and are left out of a case
unless set (so adding them kept the keys of the studies that do not use them)."""


class StudyError(ValueError):
    """A study that cannot be run: the message names the field."""


def _flatten(table: Mapping, prefix: str = "") -> dict[str, object]:
    """{"gains": {"kr": 1}} and {"gains.kr": 1} both -> {"gains.kr": 1} (TOML's dotted keys nest)."""
    out: dict[str, object] = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping) and name.split(".")[0] in ("floor", "plant", "push", "gains", "sensors"):
            if not all(isinstance(k, str) for k in value):
                raise StudyError(f"{name}: keys must be strings")
            if not _is_range(value):
                out.update(_flatten(value, f"{name}."))
                continue
        out[name] = value
    return out


def _is_range(value: object) -> bool:
    return isinstance(value, Mapping) and bool(set(value) & {"low", "high", "start", "stop", "choice"})


def _axis_type(name: str) -> tuple[type, object]:
    """(type, default) of axis ``name``; gains/sensors axes take their dataclass field's type."""
    if name in AXES:
        return AXES[name]
    if name == "design":
        return str, None
    group, _, field_name = name.partition(".")
    if group == "gains" and field_name in _GAIN_FIELDS:
        default = _GAIN_FIELDS[field_name].default
        kind = bool if isinstance(default, bool) else float
        return kind, None
    if group == "sensors" and field_name in _SENSOR_FIELDS:
        default = _SENSOR_FIELDS[field_name].default
        kind = int if field_name == "seed" else float
        return kind, None
    known = ", ".join(sorted(AXES))
    raise StudyError(
        f"{name}: unknown axis (known: {known}, design, gains.<Gains field>, sensors.<SensorParams field>)"
    )


def _coerce(name: str, value: object) -> object:
    """One value of axis ``name`` as its type (ints to float for float axes), checked."""
    kind, _ = _axis_type(name)
    if kind is bool:
        if not isinstance(value, bool):
            raise StudyError(f"{name}: expected true or false, got {value!r}")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise StudyError(f"{name}: expected an integer, got {value!r}")
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise StudyError(f"{name}: expected a finite number, got {value!r}")
        return float(value)
    if not isinstance(value, str):
        raise StudyError(f"{name}: expected a string, got {value!r}")
    choices = {"scenario": SCENARIOS, "method": METHODS, "floor.kind": FLOORS, "plant.preset": PRESETS}.get(name)
    choices = DESIGNS if name == "design" else choices
    if choices is not None and value not in choices:
        raise StudyError(f"{name}: must be one of {', '.join(choices)}, got {value!r}")
    return value


def _grid_values(name: str, spec: object) -> list:
    """A grid axis: a list of values, one value, or {start, stop[, step]} (integers, stop excluded)."""
    if isinstance(spec, Mapping):
        if not set(spec) <= {"start", "stop", "step"} or "stop" not in spec:
            raise StudyError(f"grid.{name}: a table must be {{start, stop, step}} (integers, stop excluded)")
        bounds = [spec.get("start", 0), spec["stop"], spec.get("step", 1)]
        if not all(isinstance(b, int) and not isinstance(b, bool) for b in bounds) or bounds[2] == 0:
            raise StudyError(f"grid.{name}: start, stop and step must be integers (step non-zero)")
        values = list(range(*bounds))
    else:
        values = list(spec) if isinstance(spec, list) else [spec]
    if not values:
        raise StudyError(f"grid.{name}: no values")
    coerced = [_coerce(name, v) for v in values]
    if len({json.dumps(v) for v in coerced}) != len(coerced):
        raise StudyError(f"grid.{name}: repeated values")
    return coerced


def _check_random(name: str, spec: object) -> None:
    kind, _ = _axis_type(name)
    if isinstance(spec, list):
        spec = {"choice": spec}
    if not isinstance(spec, Mapping):
        raise StudyError(f"random.{name}: expected {{low, high}} or a list of choices, got {spec!r}")
    if "choice" in spec:
        if set(spec) != {"choice"} or not isinstance(spec["choice"], list) or not spec["choice"]:
            raise StudyError(f"random.{name}: choice must be a non-empty list")
        for v in spec["choice"]:
            _coerce(name, v)
        return
    if set(spec) != {"low", "high"}:
        raise StudyError(f"random.{name}: expected exactly low and high, got {sorted(spec)}")
    if kind not in (int, float):
        raise StudyError(f"random.{name}: a {kind.__name__} axis needs a list of choices, not a range")
    low, high = _coerce(name, spec["low"]), _coerce(name, spec["high"])
    if not low < high:
        raise StudyError(f"random.{name}: low must be below high, got {low!r} and {high!r}")


def _draw(name: str, spec: object, rng: np.random.Generator) -> object:
    kind, _ = _axis_type(name)
    choices = spec if isinstance(spec, list) else spec.get("choice")  # type: ignore[union-attr]
    if choices is not None:
        return _coerce(name, choices[int(rng.integers(len(choices)))])
    low, high = spec["low"], spec["high"]  # type: ignore[index]
    if kind is int:
        return int(rng.integers(low, high + 1))
    return float(rng.uniform(low, high))


@dataclass(frozen=True)
class Study:
    """A sweep, as it appears in a study file (TOML or JSON; ``docs/sweeps.md``).

    Attributes:
        name: the study's name (labels reports).
        fixed: axis -> value for every case (e.g. ``duration``, ``floor.kind``).
        grid: axis -> list of values; every combination is a case.
        random: axis -> {low, high} (uniform; integers inclusive) or a list of choices; ``samples`` draws.
        samples: number of random draws (each crossed with the whole grid); 0 without ``random``.
        seed: seed of the random draws (``numpy.random.default_rng``).
        variants: name -> axis values, picked by the ``variant`` axis (in ``fixed``, ``grid`` or ``random``).
        group_by: the axis the report groups RRC's reductions by (``variant`` if there are variants, else
            ``plant.preset``).
    """

    name: str
    fixed: dict = field(default_factory=dict)
    grid: dict = field(default_factory=dict)
    random: dict = field(default_factory=dict)
    samples: int = 0
    seed: int = 0
    variants: dict = field(default_factory=dict)
    group_by: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise StudyError(f"name: expected a non-empty string, got {self.name!r}")
        for attr in ("fixed", "grid", "random", "variants"):
            if not isinstance(getattr(self, attr), Mapping):
                raise StudyError(f"{attr}: expected a table, got {getattr(self, attr)!r}")
        object.__setattr__(self, "fixed", _flatten(self.fixed))
        object.__setattr__(self, "grid", _flatten(self.grid))
        object.__setattr__(self, "random", _flatten(self.random))
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or self.samples < 0:
            raise StudyError(f"samples: expected a non-negative integer, got {self.samples!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise StudyError(f"seed: expected an integer, got {self.seed!r}")
        if bool(self.random) != (self.samples > 0):
            raise StudyError("samples: a random table needs samples > 0, and samples > 0 needs a random table")
        variants = {}
        for name, values in self.variants.items():
            if not isinstance(values, Mapping):
                raise StudyError(f"variants.{name}: expected a table of axis values, got {values!r}")
            flat = _flatten(values)
            if "variant" in flat:
                raise StudyError(f"variants.{name}: a variant cannot set variant")
            variants[name] = {k: _coerce(k, v) for k, v in flat.items()}
        object.__setattr__(self, "variants", variants)
        seen: dict[str, str] = {}
        for where in ("fixed", "grid", "random"):
            for axis in getattr(self, where):
                if axis in seen:
                    raise StudyError(f"{where}.{axis}: also set in {seen[axis]}")
                seen[axis] = where
        for axis, value in self.fixed.items():
            self._check_value(axis, value, "fixed")
        for axis, spec in self.grid.items():
            values = _grid_values(axis, spec)
            if axis == "variant":
                self._check_variants(values, "grid")
        for axis, spec in self.random.items():
            if axis == "variant":
                self._check_variants(spec if isinstance(spec, list) else (spec or {}).get("choice"), "random")
            else:
                _check_random(axis, spec)
        for name, values in self.variants.items():
            for axis in values:
                if axis in seen:
                    raise StudyError(f"variants.{name}.{axis}: also set in {seen[axis]}")
        if self.variants and "variant" not in seen:
            raise StudyError("variant: the study has variants but no variant axis picks them")
        group = self.group_by or ("variant" if self.variants else "plant.preset")
        if group != "variant":
            _axis_type(group)
        object.__setattr__(self, "group_by", group)

    def _check_value(self, axis: str, value: object, where: str) -> None:
        if axis == "variant":
            self._check_variants([value], where)
        else:
            _coerce(axis, value)

    def _check_variants(self, names: object, where: str) -> None:
        if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
            raise StudyError(f"{where}.variant: expected a non-empty list of variant names")
        for n in names:
            if n not in self.variants:
                raise StudyError(f"{where}.variant: {n!r} is not in variants ({', '.join(self.variants) or 'none'})")

    # -- expansion ------------------------------------------------------------------------------------------
    def cases(self) -> list[dict]:
        """Every case of the study (plain, JSON-ready dicts), in a fixed order."""
        rng = np.random.default_rng(self.seed)
        draws = [{axis: _draw(axis, spec, rng) for axis, spec in self.random.items()} for _ in range(self.samples)] or [
            {}
        ]
        names = list(self.grid)
        values = [_grid_values(n, self.grid[n]) for n in names]
        out = []
        for draw in draws:
            for point in itertools.product(*values):
                out.append(self._resolve({**self.fixed, **draw, **dict(zip(names, point, strict=True))}))
        return out

    def _resolve(self, chosen: dict) -> dict:
        case = {axis: default for axis, (_, default) in AXES.items()}
        if chosen.get("variant") is not None:
            case.update(self.variants[chosen["variant"]])
        case.update({axis: _coerce(axis, v) for axis, v in chosen.items()})
        return dict(sorted(case.items()))

    def as_dict(self) -> dict:
        """The study as plain data (what :func:`study_from_dict` reads)."""
        return {
            "name": self.name,
            "fixed": self.fixed,
            "grid": self.grid,
            "random": self.random,
            "samples": self.samples,
            "seed": self.seed,
            "variants": self.variants,
            "group_by": self.group_by,
        }


def case_key(case: Mapping) -> str:
    """sha256 (hex) of the case's canonical JSON: sorted keys, no spaces, floats as ``repr``."""
    text = json.dumps(case, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


_STUDY_KEYS = {f.name for f in fields(Study)}


def study_from_dict(data: Mapping) -> Study:
    """A :class:`Study` from plain data (a parsed TOML or JSON file).

    Raises:
        StudyError: an unknown top-level field, a missing name, or any field :class:`Study` rejects.
    """
    if not isinstance(data, Mapping):
        raise StudyError(f"study: expected a table, got {type(data).__name__}")
    unknown = sorted(set(data) - _STUDY_KEYS)
    if unknown:
        raise StudyError(f"{unknown[0]}: unknown study field (known: {', '.join(sorted(_STUDY_KEYS))})")
    if "name" not in data:
        raise StudyError("name: missing")
    return Study(**data)


def load_study(path: str | Path) -> Study:
    """Read a study file: ``.toml`` (``tomllib``) or ``.json``.

    Raises:
        StudyError: an unreadable or malformed file, or a bad field (the message names the file and the field).
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise StudyError(f"{path}: cannot read the study file ({err.strerror})") from None
    try:
        if path.suffix == ".toml":
            import tomllib  # Python >= 3.11

            data = tomllib.loads(text)
        elif path.suffix == ".json":
            data = json.loads(text)
        else:
            raise StudyError(f"{path}: a study file must end in .toml or .json")
    except (ValueError, ImportError) as err:
        if isinstance(err, StudyError):
            raise
        raise StudyError(f"{path}: not valid {path.suffix[1:].upper()}: {err}") from None
    try:
        return study_from_dict(data)
    except StudyError as err:
        raise StudyError(f"{path}: {err}") from None
