"""Named joint subsets: which joints a task or a stack may move, and where they live in Pinocchio's q and v."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin


class JointSubset:
    """An ordered set of a model's joints with their indices in the configuration q and the velocity v.

    Joints are named, never indexed by position (Pinocchio orders them depth-first, not as in the URDF).
    Multi-dof joints contribute all their coordinates.

    Attributes:
        names: the joint names, in the order given.
        joint_ids: Pinocchio joint ids.
        idx_q: indices into q of the joints' coordinates, concatenated in the order of ``names``.
        idx_v: indices into v (and into q̈, τ, Jacobian columns), same order.
        index_q: ``idx_q`` as a slice when the coordinates are contiguous and in order (indexing then gives a
            view, which is cheaper), else ``idx_q`` itself.
        index_v: the same for ``idx_v``.
    """

    def __init__(self, model: pin.Model, names: Sequence[str]) -> None:
        if isinstance(names, str):
            names = (names,)
        names = tuple(names)
        if not names:
            raise ValueError("joints: give at least one joint name")
        if len(set(names)) != len(names):
            raise ValueError(f"joints: duplicate joint names in {names}")
        ids, idx_q, idx_v = [], [], []
        for name in names:
            if not isinstance(name, str) or name == "universe" or not model.existJointName(name):
                known = ", ".join(model.names[1:])
                raise ValueError(f"joints: the model has no joint named {name!r} (it has: {known})")
            jid = model.getJointId(name)
            if model.nvs[jid] == 0:
                raise ValueError(f"joints: joint {name!r} has no degree of freedom")
            ids.append(jid)
            idx_q.extend(range(model.idx_qs[jid], model.idx_qs[jid] + model.nqs[jid]))
            idx_v.extend(range(model.idx_vs[jid], model.idx_vs[jid] + model.nvs[jid]))
        self.names: tuple[str, ...] = names
        self.joint_ids: tuple[int, ...] = tuple(ids)
        self.idx_q = np.array(idx_q, dtype=np.intp)
        self.idx_v = np.array(idx_v, dtype=np.intp)
        self.index_q = as_slice(self.idx_q)
        self.index_v = as_slice(self.idx_v)
        self._model_names = tuple(model.names)

    @classmethod
    def all(cls, model: pin.Model) -> JointSubset:
        """Every joint of the model that has a degree of freedom."""
        return cls(model, [model.names[i] for i in range(1, model.njoints) if model.nvs[i] > 0])

    @property
    def nv(self) -> int:
        """Number of velocity coordinates."""
        return len(self.idx_v)

    @property
    def nq(self) -> int:
        """Number of configuration coordinates."""
        return len(self.idx_q)

    def belongs_to(self, model: pin.Model) -> bool:
        """Whether the subset was built on a model with the same joints."""
        return self._model_names == tuple(model.names)

    def positions_in(self, other: JointSubset) -> np.ndarray:
        """Where this subset's velocity coordinates sit inside ``other``'s (``other.idx_v[result] == self.idx_v``).

        Raises:
            ValueError: a joint of this subset is not in ``other``.
        """
        missing = [n for n in self.names if n not in other.names]
        if missing:
            raise ValueError(f"joints {missing} are not among the stack's joints {list(other.names)}")
        where = {int(v): i for i, v in enumerate(other.idx_v)}
        return np.array([where[int(v)] for v in self.idx_v], dtype=np.intp)

    def __iter__(self):
        return iter(self.names)

    def __len__(self) -> int:
        return len(self.names)

    def __repr__(self) -> str:
        return f"JointSubset({list(self.names)})"


def as_slice(indices: np.ndarray) -> slice | np.ndarray:
    """``indices`` as an equal slice when consecutive and increasing (a view, cheaper than a gather), else as is."""
    if len(indices) and bool(np.all(np.diff(indices) == 1)):
        return slice(int(indices[0]), int(indices[-1]) + 1)
    return indices


def as_subset(model: pin.Model, joints: JointSubset | Sequence[str] | str | None, field: str) -> JointSubset | None:
    """A :class:`JointSubset` from names or an existing subset; ``None`` stays ``None``.

    Raises:
        ValueError: naming ``field``, when a name is unknown or the subset belongs to another model.
    """
    if joints is None:
        return None
    if isinstance(joints, JointSubset):
        if not joints.belongs_to(model):
            raise ValueError(f"{field}: the joint subset was built on a different model")
        return joints
    try:
        return JointSubset(model, joints)
    except ValueError as err:
        raise ValueError(f"{field}: {err}") from None
