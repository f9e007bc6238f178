"""Loading robots shipped by example-robot-data (version 6 has no Python module, only its data files).

:func:`load_example_robot` loads any of them by name, offline, from the installed package's ``share`` folder:
the kinematic and inertial model, its visual (and on request collision) geometry, a reference configuration
from the SRDF, and whether the root is a free flyer. :func:`example_robots` lists the names it knows: those of
:data:`ROBOTS` (the usual names, with the URDF, SRDF, root and posture example-robot-data's own loader uses) and
every other URDF found in the robots folder, named after its file (e.g. ``"ur10_robot"``, ``"tiago_dual"``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
import pinocchio as pin


@dataclass(frozen=True)
class RobotSpec:
    """Where a robot's files are and how to build it.

    Attributes:
        urdf: URDF path relative to example-robot-data's ``robots`` folder.
        srdf: SRDF path likewise (reference configurations), or ``None``.
        free_flyer: whether the root is a floating base (humanoids, quadrupeds, flying robots).
        posture: name of the SRDF reference configuration used as q0 (``None``: the first one, else neutral).
    """

    urdf: str
    srdf: str | None = None
    free_flyer: bool = False
    posture: str | None = None


ROBOTS: dict[str, RobotSpec] = {
    # fixed-base arms
    "ur3": RobotSpec("ur_description/urdf/ur3_robot.urdf"),
    "ur5": RobotSpec("ur_description/urdf/ur5_robot.urdf", "ur_description/srdf/ur5.srdf"),
    "ur5_gripper": RobotSpec("ur_description/urdf/ur5_gripper.urdf", "ur_description/srdf/ur5_gripper.srdf"),
    "ur5_limited": RobotSpec(
        "ur_description/urdf/ur5_joint_limited_robot.urdf", "ur_description/srdf/ur5_joint_limited_robot.srdf"
    ),
    "ur10": RobotSpec("ur_description/urdf/ur10_robot.urdf"),
    "panda": RobotSpec("panda_description/urdf/panda.urdf", "panda_description/srdf/panda.srdf", posture="default"),
    "kinova": RobotSpec(
        "kinova_description/robots/kinova.urdf", "kinova_description/srdf/kinova.srdf", False, "arm_up"
    ),
    "xarm7": RobotSpec("xarm_description/urdf/xarm7.urdf", "xarm_description/srdf/xarm7.srdf"),
    "z1": RobotSpec("z1_description/urdf/z1.urdf", "z1_description/srdf/z1.srdf", False, "arm_up"),
    "double_pendulum": RobotSpec("double_pendulum_description/urdf/double_pendulum.urdf"),
    "baxter": RobotSpec("baxter_description/urdf/baxter.urdf", "baxter_description/srdf/baxter_manipulation.srdf"),
    # quadrupeds
    "solo8": RobotSpec("solo_description/robots/solo.urdf", "solo_description/srdf/solo.srdf", True, "standing"),
    "solo12": RobotSpec("solo_description/robots/solo12.urdf", "solo_description/srdf/solo.srdf", True, "standing"),
    "anymal": RobotSpec(
        "anymal_b_simple_description/robots/anymal.urdf", "anymal_b_simple_description/srdf/anymal.srdf", True
    ),
    "anymal_c": RobotSpec(
        "anymal_c_simple_description/urdf/anymal.urdf", "anymal_c_simple_description/srdf/anymal.srdf", True
    ),
    "hyq": RobotSpec("hyq_description/robots/hyq_no_sensors.urdf", "hyq_description/srdf/hyq.srdf", True, "standing"),
    "a1": RobotSpec("a1_description/urdf/a1.urdf", "a1_description/srdf/a1.srdf", True),
    "go1": RobotSpec("go1_description/urdf/go1.urdf", "go1_description/srdf/go1.srdf", True),
    "go2": RobotSpec("go2_description/urdf/go2.urdf", "go2_description/srdf/go2.srdf", True),
    "b1": RobotSpec("b1_description/urdf/b1.urdf", "b1_description/srdf/b1.srdf", True),
    # bipeds and humanoids
    "talos": RobotSpec("talos_data/robots/talos_reduced.urdf", "talos_data/srdf/talos.srdf", True, "half_sitting"),
    "talos_arm": RobotSpec(
        "talos_data/robots/talos_left_arm.urdf", "talos_data/srdf/talos.srdf", False, "half_sitting"
    ),
    "talos_full": RobotSpec("talos_data/robots/talos_full_v2.urdf", "talos_data/srdf/talos.srdf", True, "half_sitting"),
    "romeo": RobotSpec("romeo_description/urdf/romeo.urdf", "romeo_description/srdf/romeo.srdf", True, "half_sitting"),
    "icub": RobotSpec("icub_description/robots/icub_reduced.urdf", "icub_description/srdf/icub.srdf", True),
    "simple_humanoid": RobotSpec(
        "simple_humanoid_description/urdf/simple_humanoid.urdf",
        "simple_humanoid_description/srdf/simple_humanoid.srdf",
        True,
        "half_sitting",
    ),
    "g1": RobotSpec("g1_description/urdf/g1_29dof_rev_1_0.urdf", None, True),
    "bolt": RobotSpec("bolt_description/robots/bolt.urdf", "bolt_description/srdf/bolt.srdf", True),
    "human": RobotSpec("human_description/robots/human.urdf", None, True),
    "laikago": RobotSpec("laikago_description/urdf/laikago.urdf", None, True),
    "quadruped": RobotSpec("quadruped_description/urdf/quadruped.urdf", None, True),
}
"""The robots known by their usual names. Every other URDF of the folder is known by its file name."""

_FLOATING_SRDF = re.compile(r'type\s*=\s*"floating"|name\s*=\s*"root_joint"\s+value\s*=\s*"(\s*\S+){7}\s*"')


def example_robot_data_share() -> Path:
    """The ``share`` folder of example-robot-data: pass it as ``package_dirs`` so ``package://`` paths resolve.

    Raises:
        FileNotFoundError: example-robot-data is not installed.
    """
    import importlib.metadata  # here, not at import time: it costs about 0.1 s (issue 14, import hygiene)

    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as err:
        raise FileNotFoundError("example-robot-data is not installed (pip install example-robot-data)") from err
    share = Path(str(dist.locate_file("cmeel.prefix/share")))
    if not (share / "example-robot-data" / "robots").is_dir():
        raise FileNotFoundError(f"example-robot-data's robots folder is missing under {share}")
    return share


def _robots_dir() -> Path:
    return example_robot_data_share() / "example-robot-data" / "robots"


def _discovered(robots: Path) -> dict[str, RobotSpec]:
    """A spec for every URDF of the robots folder, named after its file.

    The SRDF is the one of the same name in the robot's ``srdf`` folder, else the folder's only SRDF. The root is
    a free flyer as for the robots of :data:`ROBOTS` in the same folder when they all agree (e.g. ``romeo_small``
    like ``romeo``), else when that SRDF declares a floating virtual joint or a 7-valued ``root_joint`` state.
    """
    found: dict[str, RobotSpec] = {}
    by_file = {spec.urdf: spec for spec in ROBOTS.values()}
    roots: dict[str, set[bool]] = {}
    for spec in ROBOTS.values():
        roots.setdefault(spec.urdf.split("/")[0], set()).add(spec.free_flyer)
    for urdf in sorted(robots.glob("*/*/*.urdf")):
        if str(urdf.relative_to(robots)) in by_file:  # a file of ROBOTS under its file name: the same spec
            found.setdefault(urdf.stem, by_file[str(urdf.relative_to(robots))])
            continue
        folder = urdf.parents[1]
        srdfs = sorted((folder / "srdf").glob("*.srdf"))
        same = [s for s in srdfs if s.stem == urdf.stem]
        srdf = same[0] if same else (srdfs[0] if len(srdfs) == 1 else None)
        same_folder = roots.get(folder.name, set())
        if len(same_folder) == 1:
            floating = next(iter(same_folder))
        else:
            floating = srdf is not None and bool(_FLOATING_SRDF.search(srdf.read_text(errors="replace")))
        found.setdefault(
            urdf.stem,
            RobotSpec(
                str(urdf.relative_to(robots)),
                None if srdf is None else str(srdf.relative_to(robots)),
                floating,
            ),
        )
    return found


def _catalogue() -> dict[str, RobotSpec]:
    robots = _robots_dir()
    known = {name: spec for name, spec in ROBOTS.items() if (robots / spec.urdf).is_file()}
    for name, spec in _discovered(robots).items():
        known.setdefault(name, spec)
    return known


def example_robots() -> list[str]:
    """The names :func:`load_example_robot` accepts (those of :data:`ROBOTS` that are installed, then file names)."""
    return sorted(_catalogue())


@dataclass
class ExampleRobot:
    """A robot of example-robot-data.

    Attributes:
        name: the name it was loaded by.
        model: kinematic and inertial model; a free-flyer root joint is named ``"root_joint"``.
        q0: reference configuration (SRDF state ``posture``, else the model's neutral), shape (nq,).
        free_flyer: whether the root joint is a free flyer (its first 7 q and 6 v coordinates).
        urdf: the URDF file. srdf: the SRDF file or ``None``.
        posture: the name of the SRDF state q0 was read from, or ``None`` (neutral).
    The geometry is loaded on first access (0.3-1 s with meshes): ``visual_model`` and ``collision_model``.
    """

    name: str
    model: pin.Model
    q0: np.ndarray
    free_flyer: bool
    urdf: Path
    srdf: Path | None
    posture: str | None
    _package_dirs: list[str] = field(repr=False, default_factory=list)

    @cached_property
    def visual_model(self) -> pin.GeometryModel:
        """Visual geometry (meshes and primitives) of the URDF."""
        return self._geometry(pin.GeometryType.VISUAL)

    @cached_property
    def collision_model(self) -> pin.GeometryModel:
        """Collision geometry of the URDF."""
        return self._geometry(pin.GeometryType.COLLISION)

    def _geometry(self, kind: pin.GeometryType) -> pin.GeometryModel:
        return pin.buildGeomFromUrdf(self.model, str(self.urdf), kind, package_dirs=self._package_dirs)

    @property
    def actuated_joints(self) -> tuple[str, ...]:
        """Names of the joints with a degree of freedom other than the free-flyer root."""
        m = self.model
        start = 2 if self.free_flyer else 1
        return tuple(m.names[i] for i in range(start, m.njoints) if m.nvs[i] > 0)


def load_example_robot(name: str, free_flyer: bool | None = None) -> ExampleRobot:
    """Load a robot of example-robot-data by name, offline.

    Args:
        name: one of :func:`example_robots` (e.g. ``"ur5"``, ``"panda"``, ``"solo12"``, ``"talos"``, ``"romeo"``).
        free_flyer: add a ``pin.JointModelFreeFlyer`` root; ``None``: as the robot is (humanoids, quadrupeds and
            robots whose SRDF declares a floating root get one, arms do not).

    Returns:
        An :class:`ExampleRobot`.

    Raises:
        ValueError: an unknown name (the message lists the known ones).
        FileNotFoundError: example-robot-data is not installed.
    """
    catalogue = _catalogue()
    spec = catalogue.get(name) if isinstance(name, str) else None
    if spec is None:
        raise ValueError(f"name: unknown robot {name!r}; example-robot-data has: {', '.join(sorted(catalogue))}")
    if free_flyer is not None and not isinstance(free_flyer, bool):
        raise ValueError(f"free_flyer must be True, False or None, got {free_flyer!r}")
    robots = _robots_dir()
    floating = spec.free_flyer if free_flyer is None else free_flyer
    urdf = robots / spec.urdf
    model = (
        pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer()) if floating else pin.buildModelFromUrdf(str(urdf))
    )
    srdf = None if spec.srdf is None else robots / spec.srdf
    q0, posture = pin.neutral(model), None
    if srdf is not None and srdf.is_file():
        pin.loadReferenceConfigurations(model, str(srdf), False)
        states = [entry.key() for entry in model.referenceConfigurations]
        posture = (
            spec.posture
            if spec.posture in states
            else next(
                (s for s in ("half_sitting", "standing", "default") if s in states), states[0] if states else None
            )
        )
        if posture is not None:
            q0 = np.array(model.referenceConfigurations[posture])
    return ExampleRobot(name, model, q0, floating, urdf, srdf, posture, [str(example_robot_data_share())])


def load_panda() -> pin.Model:
    """Kinematic and inertial model of the Franka Emika Panda (7 arm joints + 2 finger joints), fixed base."""
    urdf = example_robot_data_share() / "example-robot-data" / "robots" / "panda_description" / "urdf" / "panda.urdf"
    return pin.buildModelFromUrdf(str(urdf))
