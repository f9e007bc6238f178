"""Loading robots shipped by example-robot-data (version 6 has no Python module, only its data files)."""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

import pinocchio as pin


def example_robot_data_share() -> Path:
    """The ``share`` folder of example-robot-data: pass it as ``package_dirs`` so ``package://`` paths resolve.

    Raises:
        FileNotFoundError: example-robot-data is not installed.
    """
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as err:
        raise FileNotFoundError("example-robot-data is not installed (pip install example-robot-data)") from err
    share = Path(str(dist.locate_file("cmeel.prefix/share")))
    if not (share / "example-robot-data" / "robots").is_dir():
        raise FileNotFoundError(f"example-robot-data's robots folder is missing under {share}")
    return share


def load_panda() -> pin.Model:
    """Kinematic and inertial model of the Franka Emika Panda (7 arm joints + 2 finger joints), fixed base."""
    urdf = example_robot_data_share() / "example-robot-data" / "robots" / "panda_description" / "urdf" / "panda.urdf"
    return pin.buildModelFromUrdf(str(urdf))
