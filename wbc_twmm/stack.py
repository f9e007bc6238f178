"""Task stack: prioritised levels of tasks solved for joint accelerations (eq 29-31), analytically or as QPs.

A stack is an ordered list of levels; each level is one :class:`~wbc_twmm.tasks.Task` or a weighted
:class:`Group`. Level k is the acceleration constraint A_k·q̈ = b_k with A_k = J_k and b_k = ẍ_des,k − J̇_k·v
(eq 28), its rows scaled by √weight; joint-space tasks measure their rows in the joint weighting W as well (rows
scaled by √W_jj), so that a reference on all joints enters as eq 29's (I − J⁺J)·q̈_null. The unknowns are the
accelerations of the stack's joints (``joints``); the other joints keep the accelerations given to :meth:`solve`.

Methods:
- ``"nullspace"``: strict priority by successive projection (eq 29 generalised to any number of levels):
  q̈ ← q̈ + (A_k·P)⁺·(b_k − A_k·q̈), P ← P − (A_k·P)⁺·A_k·P, with the weighted pseudo-inverse
  W⁻¹Aᵀ(AW⁻¹Aᵀ)⁻¹ (eq 30 corrected), damped near singularities. Level 1 is met exactly when it is feasible;
  each lower level is the least-squares optimum in the null space of the levels above.
- ``"paper"``: eq 31, q̈ = J₁⁺·ẍ_ref + q̈_null: the primary solution plus the lower levels' references added
  without projection. Like the paper, it leaves out J̇·v by default (``drift=None``).
- ``"qp"``: the same strict hierarchy as a sequence of QPs (one per level, each keeping the residuals of the
  levels above as equalities), with joint acceleration, position and velocity bounds and torque bounds.
- ``"qp-paper"``: eq 31 as a QP hierarchy: each level asks for what eq 31's solution gives it, under the same
  bounds; with no bound active it returns eq 31's solution itself.
- ``"qp-weighted"``: a single QP over all levels, each task weighted by its ``weight``, with the same bounds.

The QPs are proxsuite dense QPs built at the first solve and warm-started on every later one, or any installed
``qpsolvers`` solver by name (``solver=``, :mod:`wbc_twmm.tasks.solvers`). With ``contacts``
(:mod:`wbc_twmm.tasks.contacts`) the unknowns of every QP level are z = [q̈, f]: the contact forces enter
M·q̈ + h = Sᵀτ + ΣJcᵀf, each active contact's acceleration is held at its Baumgarte target, and its friction,
normal-force and centre-of-pressure rows bound f. Every method is damped, the damping growing with a level's
residual, so that each level's step is bounded (docs/tasks.md, "Robust solves").
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .tasks.base import JointSpaceTask, Task
from .tasks.checks import finite_vector, positive
from .tasks.configuration import Configuration
from .tasks.contacts import Contact
from .tasks.joints import JointSubset, as_subset
from .tasks.limits import Dynamics, JointLimits
from .tasks.linalg import weighted_pinv
from .tasks.solvers import DEFAULT_SOLVER, check_solver, eliminate, installed_solvers, make_qp

METHODS = ("nullspace", "paper", "qp", "qp-paper", "qp-weighted")
"""The solution methods a :class:`TaskStack` offers."""


_PAPER_METHODS = ("paper", "qp-paper")
"""Methods that follow eq 31 (no projection, no J̇·v by default)."""


class Status(enum.StrEnum):
    """Outcome of a solve."""

    SOLVED = "solved"
    """Every level solved as specified (the primary exactly when it is feasible)."""
    DEGRADED = "degraded"
    """A solution was returned, but damping, bounds or a failed lower level changed it (see the message)."""
    INFEASIBLE = "infeasible"
    """The constraints could not be met; the message says what was returned instead."""


class Group:
    """Several tasks sharing one priority level, traded off by their weights (least squares on √weight·rows).

    Args:
        tasks: the tasks; they must share the same ``movable_joints``.
        name: label for status reports.
    """

    def __init__(self, tasks: Sequence[Task], name: str | None = None) -> None:
        tasks = tuple(tasks)
        if not tasks or not all(isinstance(t, Task) for t in tasks):
            raise ValueError("Group: give one or more Task objects")
        self.tasks = tasks
        self.name = name or "+".join(t.name for t in tasks)


@dataclass
class StackSolution:
    """Result of :meth:`TaskStack.solve`.

    Attributes:
        qdd: joint accelerations over the model's nv [rad/s² or m/s²]; the stack's joints are solved, the others
            hold the ``qdd_other`` given to :meth:`TaskStack.solve` (zero by default).
        qdd_joints: the solved accelerations over the stack's joints, in the order of ``TaskStack.joints``.
        tau: joint torques over ``dynamics.actuated`` [N·m or N] from M·q̈ + h = Sᵀτ; ``None`` without dynamics.
        status: :class:`Status`.
        message: what happened, in words (damping, active or relaxed bounds, fallbacks).
        forces: per contact name, its force in the contact frame: a point contact's (f_t1, f_t2, f_n) [N] in its
            normal basis, a sole's wrench (force [N], torque [N·m]) at the sole frame's origin in the sole frame;
            zero for an inactive contact. Empty without contacts.
        forces_world: the same in world-aligned axes (at the same point).
        contact_variables: the raw force variables per contact (a sole's four corner forces, 12 values).
    The property ``residuals`` gives, per level, ‖J·q̈ + J̇·v − ẍ_des‖ over its tasks, unweighted [task unit/s²]
    (J̇·v left out when the stack does not compensate it). It is computed on demand from the stack's buffers, so it
    is available until the stack's next solve.
    """

    qdd: np.ndarray
    qdd_joints: np.ndarray
    tau: np.ndarray | None
    status: Status
    message: str
    _stack: TaskStack = field(repr=False)
    _generation: int = field(repr=False)
    forces: dict[str, np.ndarray] = field(default_factory=dict)
    forces_world: dict[str, np.ndarray] = field(default_factory=dict)
    contact_variables: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def residuals(self) -> tuple[float, ...]:
        """Per-level residual norms [task unit/s²].

        Raises:
            RuntimeError: the stack has solved again since (its buffers hold another tick).
        """
        if self._stack._generation != self._generation:
            raise RuntimeError("residuals are available only until the stack's next solve")
        return tuple(level.residual(self.qdd_joints) for level in self._stack.levels)


class _Level:
    """A level's tasks, row layout and per-tick buffers."""

    def __init__(self, tasks: tuple[Task, ...], name: str, stack: TaskStack) -> None:
        n = stack.n
        self.tasks = tasks
        self.name = name
        self.m = sum(t.dim for t in tasks)
        self.A = np.zeros((self.m, n))
        self.b = np.zeros(self.m)
        self.slices: list[slice] = []
        scale = []
        start = 0
        for task in tasks:
            sl = slice(start, start + task.dim)
            start += task.dim
            self.slices.append(sl)
            row_scale = np.sqrt(task.weight * task.row_weights)  # per-row weights (e.g. a frame task's axes)
            if isinstance(task, JointSpaceTask):
                pos = _positions(task.joints, stack.joints, f"{task.name}.joints")
                row_scale *= np.sqrt(stack.weights[pos])
                self.A[np.arange(sl.start, sl.stop), pos] = row_scale
            scale.append(row_scale)
        self.scale = np.concatenate(scale)
        movable = {t.movable_joints.names if t.movable_joints else None for t in tasks}
        if len(movable) > 1:
            raise ValueError(f"level {name!r}: the tasks of a group must share the same movable_joints")
        first = tasks[0].movable_joints
        self.mask = np.ones(n, dtype=bool)
        if first is not None:
            self.mask[:] = False
            self.mask[_positions(first, stack.joints, f"{tasks[0].name}.movable_joints")] = True
        self.excluded = np.flatnonzero(~self.mask)
        self.full_joint_pos = None
        only = tasks[0]
        if len(tasks) == 1 and isinstance(only, JointSpaceTask) and not len(self.excluded):
            pos = _positions(only.joints, stack.joints, f"{only.name}.joints")
            if sorted(pos.tolist()) == list(range(n)):
                self.full_joint_pos = pos  # the task is a reference q̈_null on every stack joint
        self.damped = False
        self.damping_used = 0.0  # λ_k of the last damped inverse [σ units]
        self.single = len(tasks) == 1
        self.joint_space = self.single and isinstance(only, JointSpaceTask)
        self.unit_scale = bool(np.all(self.scale == 1.0))
        self.identity_order = self.full_joint_pos is not None and bool(np.all(self.full_joint_pos == np.arange(n)))
        self.to_stack_order = None if self.full_joint_pos is None else np.argsort(self.full_joint_pos)
        self.pending: tuple | None = None  # (jacobian, acceleration, drift, cols, drift?) not yet put in A, b

    def assemble(self, config: Configuration, cols: np.ndarray, drift: bool) -> None:
        """Update the tasks and fill A (scaled Jacobian columns of the stack's joints) and b (scaled targets)."""
        self.pending = None
        if self.single:
            task = self.tasks[0]
            task.update(config)
            self.fill(task.jacobian, task.acceleration, task.drift if drift else None, cols, drift)
            return
        for task, sl in zip(self.tasks, self.slices, strict=True):
            task.update(config)
            scale = self.scale[sl]
            target = task.acceleration - task.drift if drift else task.acceleration
            self.b[sl] = target * scale
            if not isinstance(task, JointSpaceTask):
                rows = self.A[sl]
                np.take(task.jacobian, cols, axis=1, out=rows)
                rows *= scale[:, None]

    def fill(
        self, jacobian: np.ndarray, acceleration: np.ndarray, drift_term: np.ndarray | None, cols, drift: bool
    ) -> None:
        """A and b of a single-task level from its task's (already updated) arrays."""
        if self.joint_space:
            self.b = acceleration if self.unit_scale else acceleration * self.scale
            return
        A = jacobian[:, cols] if isinstance(cols, slice) else jacobian.take(cols, axis=1)
        b = acceleration - drift_term if drift else acceleration
        if not self.unit_scale:
            A = A * self.scale[:, None]
            b = b * self.scale
        self.A, self.b = A, b

    def reference(self) -> np.ndarray:
        """q̈_null in stack order, for a full-joint level (unscaled)."""
        acc = self.tasks[0].acceleration
        return acc if self.identity_order else acc.take(self.to_stack_order)

    def residual(self, x: np.ndarray) -> float:
        """‖J·q̈ + J̇·v − ẍ_des‖ over the level's rows, unscaled."""
        if self.pending is not None:  # the fast path left A and b unassembled: build them from that tick's arrays
            self.fill(*self.pending)
            self.pending = None
        r = (self.A @ x - self.b) / self.scale
        return float(np.sqrt(r @ r))


@dataclass
class _Hard:
    """The constraints every QP level keeps, over z = [q̈ of the stack's joints, contact forces]."""

    E: np.ndarray | None
    e: np.ndarray | None
    C: np.ndarray | None
    l: np.ndarray | None  # noqa: E741 (proxsuite's name)
    u: np.ndarray | None
    lb: np.ndarray | None
    ub: np.ndarray | None


class _ContactLevel:
    """The active contacts' rows Jc·q̈ = a_c* − J̇c·v as the first level of the analytic hierarchy."""

    name = "contacts"
    full_joint_pos = None
    excluded = np.zeros(0, dtype=np.intp)

    def __init__(self, A: np.ndarray, b: np.ndarray) -> None:
        self.A, self.b = A, b
        self.m = len(b)
        self.damped = False
        self.damping_used = 0.0


def _positions(subset: JointSubset, stack_joints: JointSubset, field: str) -> np.ndarray:
    try:
        return subset.positions_in(stack_joints)
    except ValueError as err:
        raise ValueError(f"{field}: {err}") from None


class TaskStack:
    """An ordered list of priority levels solved for joint accelerations.

    Args:
        model: the Pinocchio model the tasks were built on.
        levels: highest priority first; each a :class:`~wbc_twmm.tasks.Task` or a :class:`Group`.
        method: one of :data:`METHODS`.
        joints: the joints solved for (default: all); e.g. the paper's (body, arm1, arm2, arm3).
        weights: diagonal of W (eq 30), one positive value per velocity coordinate of ``joints`` (or a scalar);
            the paper's virtual inertia I_vn.
        damping: λ_max of the damped pseudo-inverse (σ units: task unit/rad, after √weight and W^(-1/2) scaling).
        threshold: ε, the singular value below which damping starts (≥ damping).
        max_step: q̈_max [rad/s²], the step a level may ask for before its damping grows with its residual r:
            ε_k = max(ε, ‖r‖/q̈_max), λ_k = λ·ε_k/ε; each analytic level's step is then at most
            1.155·min(‖r‖/ε, q̈_max) in the W-norm for the default λ = ε/2 (docs/tasks.md, "Robust solves").
        drift: subtract J̇·v from the task accelerations; default: yes, except for ``"paper"`` (eq 31).
        limits: joint acceleration/position/velocity limits over ``joints`` (enforced by the QP methods,
            reported as a degraded status when an analytic solution violates them).
        dynamics: equation of motion and torque limits (enforced by the QP methods); torques are returned.
        contacts: :class:`~wbc_twmm.tasks.contacts.PointContact` / ``PlaneContact`` objects; their forces become
            unknowns of M·q̈ + h = Sᵀτ + ΣJcᵀf (needs ``dynamics``; methods "nullspace", "qp", "qp-weighted").
            "qp" and "qp-weighted" enforce their acceleration, friction, normal-force and CoP constraints;
            "nullspace" puts their accelerations first in the hierarchy and returns the least-norm forces that
            balance the passive joints, reporting what it breaks. Switch one on or off between ticks with
            ``contact.activate()`` / ``contact.deactivate()``.
        regularization: ρ, weight of the tie-break ‖q̈ − q̈_analytic‖²_W in each QP level relative to the level's
            ‖A‖²_F; the level's damping is μ = max(ρ·‖A‖²_F, damping²) (see docs/tasks.md, "Robust solves").
            Default 1e-6, and 1e-8 with contacts (their forces couple the tie-break to the tasks: at 1e-6 a COM
            primary kept a 1e-6 m/s² bias when a friction cone bound).
        eps_abs: QP tolerance. max_iter: QP iteration limit.
        solver: the QP back-end, ``"proxqp"`` (warm-started proxsuite, the default) or any installed ``qpsolvers``
            solver by name (:func:`~wbc_twmm.tasks.solvers.installed_solvers`).
        qp_shortcut: let "qp" and "qp-paper" return the analytic solution without calling the solver when it is
            provably the QP's optimum (no ``movable_joints``, no damping, within the bounds; with dynamics, the
            analytic forces meeting the passive rows and every torque, cone and CoP row too; the argument is in
            :meth:`_qp_solve` and :meth:`_analytic_is_optimal`). ``False`` always runs the solver (tests,
            comparisons).

    Raises:
        ValueError: bad method, a task twice, a task's joints outside the stack's, bad weights or limits, an
            unknown solver (the message lists the installed ones), contacts without dynamics.
    """

    def __init__(
        self,
        model: pin.Model,
        levels: Sequence[Task | Group],
        *,
        method: str = "nullspace",
        joints: JointSubset | Sequence[str] | None = None,
        weights: float | Sequence[float] | np.ndarray = 1.0,
        damping: float = 1e-3,
        threshold: float = 2e-3,
        max_step: float = 1e4,
        drift: bool | None = None,
        limits: JointLimits | None = None,
        dynamics: Dynamics | None = None,
        regularization: float | None = None,
        eps_abs: float = 1e-10,
        max_iter: int = 1000,
        contacts: Sequence[Contact] = (),
        solver: str = DEFAULT_SOLVER,
        qp_shortcut: bool = True,
    ) -> None:
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        self.model = model
        self.method = method
        self.joints = as_subset(model, joints, "joints") or JointSubset.all(model)
        self.n = n = self.joints.nv
        self.weights = _positive_vector("weights", weights, n)
        self._w_inv = 1.0 / self.weights
        self._unit_weights = bool(np.all(self.weights == 1.0))
        self.damping = positive("damping", damping)
        self.threshold = positive("threshold", threshold)
        if self.threshold < self.damping:
            raise ValueError(f"threshold ({threshold}) must be at least damping ({damping})")
        self.max_step = positive("max_step", max_step)
        self.drift = (method not in _PAPER_METHODS) if drift is None else bool(drift)
        if regularization is None:
            regularization = 1e-8 if len(contacts) else 1e-6
        self.regularization = positive("regularization", regularization)
        self._eps_abs = positive("eps_abs", eps_abs)
        if not (isinstance(max_iter, int) and max_iter > 0):
            raise ValueError(f"max_iter must be a positive integer, got {max_iter!r}")
        self._max_iter = max_iter
        levels = list(levels)
        if not levels:
            raise ValueError("levels: give at least one task")
        seen: set[int] = set()
        self.levels: list[_Level] = []
        for k, entry in enumerate(levels):
            if isinstance(entry, Group):
                tasks, name = entry.tasks, entry.name
            elif isinstance(entry, Task):
                tasks, name = (entry,), entry.name
            else:
                raise ValueError(f"levels[{k}] must be a Task or a Group, got {type(entry).__name__}")
            for task in tasks:
                if id(task) in seen:
                    raise ValueError(f"task {task.name!r} appears twice in the stack")
                seen.add(id(task))
                if tuple(task.model.names) != tuple(model.names):
                    raise ValueError(f"task {task.name!r} was built on a different model")
            self.levels.append(_Level(tasks, name, self))
        if method == "qp-weighted" and any(len(lv.excluded) for lv in self.levels):
            raise ValueError("qp-weighted cannot honour movable_joints; use method 'qp' or restrict 'joints'")
        self._limits = None if limits is None else limits.compile(n, self.joints, model)
        self._dyn = None if dynamics is None else dynamics.compile(model)
        self._dyn_data = model.createData() if dynamics is not None else None
        self._others = np.setdiff1d(np.arange(model.nv), self.joints.idx_v)
        self.solver = check_solver(solver)
        self._qps: list | None = None
        self._rescuer = None  # the active-set back-end tried after a proxqp failure (False: none installed)
        self._w_norm = self.weights / float(np.mean(self.weights))
        self._coordinate_names = [
            name if model.nvs[jid] == 1 else f"{name}[{i}]"
            for name, jid in zip(self.joints.names, self.joints.joint_ids, strict=True)
            for i in range(model.nvs[jid])
        ]
        self._setup_contacts(model, contacts, dynamics)
        self._checked_model: int | None = id(model)
        self.last_solution: StackSolution | None = None
        self._generation = 0
        self._cols = self.joints.index_v
        self._qp_shortcut = bool(qp_shortcut)  # return the analytic solution when it is the QP's optimum
        self._fast = self._fast_plan()
        self._tick_hard: _Hard | None = None  # the QP constraints of the last general-path QP solve

    def _setup_contacts(self, model: pin.Model, contacts: Sequence[Contact], dynamics: Dynamics | None) -> None:
        """Validate the contacts and allocate their force variables once (all of them, active or not)."""
        self.contacts: tuple[Contact, ...] = tuple(contacts)
        names = [c.name for c in self.contacts]
        for c in self.contacts:
            if not isinstance(c, Contact):
                raise ValueError(f"contacts: give PointContact/PlaneContact objects, got {type(c).__name__}")
            if tuple(c.model.names) != tuple(model.names):
                raise ValueError(f"contact {c.name!r} was built on a different model")
        if len(set(names)) != len(names):
            raise ValueError(f"contacts: names must be distinct, got {names}")
        if self.contacts and dynamics is None:
            raise ValueError("contacts need dynamics=Dynamics(...): their forces enter M·q̈ + h = Sᵀτ + ΣJcᵀf")
        if self.contacts and self.method in _PAPER_METHODS:
            raise ValueError(f"contacts: method {self.method!r} takes none; use 'nullspace', 'qp' or 'qp-weighted'")
        self._force_slices: list[slice] = []  # each contact's variables within the forces (z[n:])
        start = 0
        for c in self.contacts:
            self._force_slices.append(slice(start, start + c.n_forces))
            start += c.n_forces
        self._nf = start
        self._force_map = np.zeros((model.nv, self._nf))  # Σ Jcᵀ·G per unit force variable, this tick
        self._zero_forces = np.zeros(self._nf)
        # The QPs see the forces in units of the robot's weight, φ = f/(m·g), and the dynamics rows divided by m·g,
        # so that every variable and row is of order one (proxsuite's tolerance is absolute).
        self._force_unit = max(pin.computeTotalMass(model) * 9.81, 1.0)
        self._force_reg = self.regularization  # ρ on φ
        self._contact_level: _ContactLevel | None = None

    # -- solving ------------------------------------------------------------------------------------------------
    def solve(self, configuration: Configuration, qdd_other: np.ndarray | None = None) -> StackSolution:
        """Update every task from ``configuration`` and solve for the joint accelerations.

        Args:
            configuration: the current state (its kinematics already run by ``Configuration.update``).
            qdd_other: accelerations of the joints outside the stack, over the model's nv (entries of the
                stack's joints are ignored); they enter the dynamics. Zero when omitted.

        Raises:
            ValueError: a configuration of another model, or bad ``qdd_other``.
            TaskTargetError: a task without target.
        """
        if id(configuration.model) != self._checked_model:
            if tuple(configuration.model.names) != tuple(self.model.names):
                raise ValueError("configuration: built on a different model than the stack")
            self._checked_model = id(configuration.model)
        qdd = np.zeros(self.model.nv) if qdd_other is None else finite_vector("qdd_other", qdd_other, self.model.nv)
        cols = self.joints.idx_v
        if self._fast is not None:
            solution = self._solve_fast(configuration, qdd)
            if solution is not None:
                return solution
            for level in self.levels:  # the fast path declined after updating the tasks: assemble A and b
                level.fill(*level.pending)
                level.pending = None
        else:
            for level in self.levels:
                level.assemble(configuration, cols, self.drift)
        if self.contacts:
            self._update_contacts(configuration)
        dyn = self._dynamics(configuration, qdd) if self._dyn is not None else None
        bounds = None
        if self._limits is not None:
            bounds = self._limits.acceleration_bounds(configuration.q[self.joints.idx_q], configuration.v[cols])
        notes: list[str] = []
        status = Status.SOLVED
        forces = self._zero_forces
        if self.method == "nullspace":
            x = self._nullspace(None, self._analytic_levels())
            if self.contacts:
                forces = self._analytic_forces(dyn, x)
        elif self.method == "paper":
            x = self._paper()
        else:
            x, forces, status = self._qp_solve(dyn, bounds, qdd, notes)
        if self.contacts and not all(c.active for c in self.contacts):
            forces = forces.copy()
            for contact, sl in zip(self.contacts, self._force_slices, strict=True):
                if not contact.active:
                    forces[sl] = 0.0  # fixed to zero by its bounds; the solver's tolerance residue is cut
        damped = [lv.name for lv in self._analytic_levels() if lv.damped]
        if damped:
            notes.append(f"damped near a singularity on {damped}")
        if self.method not in _PAPER_METHODS or len(self.levels) == 1:  # eq 31 adds lower references unprojected
            self._note_unmet_primary(x, notes)
        qdd[cols] = x
        tau = None
        if dyn is not None:
            mass, nle, _ = dyn
            act = self._dyn.actuated.idx_v
            tau = mass[act] @ qdd + nle[act]
            if self._nf:
                tau -= self._force_map[act] @ forces
        if self.method in ("nullspace", "paper") and (bounds is not None or tau is not None):
            notes.extend(self._violations(x, forces, bounds, tau, dyn))
        if status is Status.SOLVED and notes:
            status = Status.DEGRADED
        return self._finish(qdd, x, tau, status, notes, forces)

    def _finish(
        self,
        qdd: np.ndarray,
        x: np.ndarray,
        tau: np.ndarray | None,
        status: Status,
        notes: list[str],
        forces: np.ndarray | None = None,
    ) -> StackSolution:
        self._generation += 1
        message = "; ".join(notes) if notes else "all levels solved"
        local, world, raw = {}, {}, {}
        for contact, sl in zip(self.contacts, self._force_slices, strict=True):
            raw[contact.name] = forces[sl].copy()
            local[contact.name], world[contact.name] = contact.wrench(raw[contact.name])
        solution = StackSolution(qdd, x, tau, status, message, self, self._generation, local, world, raw)
        self.last_solution = solution
        return solution

    # -- fast path: one primary, optionally a joint-space level below it, in one compiled kernel ----------------
    def _fast_plan(self) -> tuple | None:
        """Whether :meth:`_solve_fast` applies: ``(closed form?, kernel, mode, second level's columns)``, else ``None``.

        It applies to "paper", "nullspace" and (without dynamics) "qp" and "qp-paper" stacks whose first level is
        one task that may move every stack joint, followed by nothing or by one joint-space task: on every stack
        joint (a q̈_null reference, eq 29 and 31; the paper's COG + RRC stack), or, for the projected methods, on
        some of the joints (a posture over a floating base's actuated joints). A primary of 1-2 rows followed by
        nothing or a reference on every joint goes to :func:`~wbc_twmm.tasks._kernels.prioritised_solve` (the
        controller's fused tick calls it too), the rest to :func:`~wbc_twmm.tasks._kernels.hierarchy_solve`. The
        kernels are imported here (numba), not with the module.
        """
        first, rest = self.levels[0], self.levels[1:]
        if self.method == "qp-weighted" or self._dyn is not None:
            return None
        if not first.single or first.joint_space or len(first.excluded) or first.m > self.n:
            return None
        if len(rest) > 1 or (rest and not (rest[0].joint_space and not len(rest[0].excluded))):
            return None
        project = self.method not in _PAPER_METHODS
        if not rest:
            mode, sel = 0, np.zeros(0, dtype=np.int64)
        elif rest[0].full_joint_pos is not None:
            mode, sel = (2 if project else 1), rest[0].full_joint_pos.astype(np.int64)
        elif project:
            mode, sel = 3, _positions(rest[0].tasks[0].joints, self.joints, "joints").astype(np.int64)
        else:
            return None  # eq 31 with a reference on some joints: the general path
        if first.m <= 2 and mode != 3:
            from .tasks._kernels import prioritised_solve

            return True, prioritised_solve, mode, sel
        from .tasks._kernels import hierarchy_solve

        return False, hierarchy_solve, mode, np.ascontiguousarray(sel)

    def _solve_fast(self, configuration: Configuration, qdd: np.ndarray) -> StackSolution | None:
        """The same solution as the general path, with fewer array operations (one compiled kernel).

        :func:`~wbc_twmm.tasks._kernels.prioritised_solve` (1-2 rows, closed form) and
        :func:`~wbc_twmm.tasks._kernels.hierarchy_solve` (any rows, Cholesky) compute eq 30's J⁺b when the gram
        matrix J·W⁻¹·Jᵀ has every eigenvalue above ε_k² (the undamped case of
        :func:`~wbc_twmm.tasks.linalg.weighted_pinv`, same test, ε_k scaled by the level's residual as in
        :meth:`_pinv`), then eq 31's J⁺b + φ, or eq 29's J⁺b + (I − J⁺J)·φ as φ + J⁺·(b − J·φ) (the same vector,
        one product fewer), or :meth:`_nullspace`'s projected second level. When damping is needed, or a QP bound
        is active, it returns ``None`` after updating the tasks, and :meth:`solve` continues on the general path.
        """
        closed_form, kernel, mode, sel = self._fast
        cols, drift = self._cols, self.drift
        first = self.levels[0]
        task = first.tasks[0]
        task.update(configuration)
        jac, acc = task.jacobian, task.acceleration
        drift_term = task.drift if drift else None
        first.pending = (jac, acc, drift_term, cols, drift)
        A = jac[:, cols] if isinstance(cols, slice) else jac.take(cols, axis=1)
        b = acc - drift_term if drift else acc
        if not first.unit_scale:
            A = A * first.scale[:, None]
            b = b * first.scale
        w_inv, x = self._w_inv, np.empty(self.n)
        if mode:
            second = self.levels[1]
            ref_task = second.tasks[0]
            ref_task.update(configuration)
            second.pending = (ref_task.jacobian, ref_task.acceleration, None, cols, False)  # a joint-space task
        if not A.flags.c_contiguous:
            A = np.ascontiguousarray(A)  # a stack on some of the joints: one compiled signature per kernel
        if closed_form:
            phi = second.reference() if mode else w_inv  # any array of the right size without a reference (unread)
            solved = kernel(A, b, w_inv, phi, mode > 0, mode == 2, self.threshold, self.max_step, x)
        else:
            ref = ref_task.acceleration if mode else w_inv[:0]
            if not (b.flags.c_contiguous and ref.flags.c_contiguous):
                b, ref = np.ascontiguousarray(b), np.ascontiguousarray(ref)  # one compiled signature
            solved = kernel(A, b, w_inv, sel, self.levels[-1].scale, ref, mode, self.threshold, self.max_step, x)
        if not solved:
            return None
        notes: list[str] = []
        if self._limits is not None:
            lb, ub, relaxed = self._limits.acceleration_bounds(
                configuration.q[self.joints.idx_q], configuration.v[self.joints.idx_v]
            )
            pairs = list(zip(lb.tolist(), x.tolist(), ub.tolist(), strict=True))
            if self.method in ("qp", "qp-paper"):
                if not self._qp_shortcut or relaxed.any() or not all([lo <= u <= hi for lo, u, hi in pairs]):
                    return None  # a bound is active (or relaxed): the QP has work to do
            elif not all([lo - 1e-9 <= u <= hi + 1e-9 for lo, u, hi in pairs]):
                notes.append(f"acceleration/position/velocity bounds violated (method {self.method!r} ignores them)")
        elif self.method in ("qp", "qp-paper") and not self._qp_shortcut:
            return None
        for level in self.levels:
            level.damped = False
        qdd[cols] = x
        return self._finish(qdd, x, None, Status.DEGRADED if notes else Status.SOLVED, notes)

    def _dynamics(self, configuration: Configuration, qdd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(M, h, bias): bias = h + M·q̈ of the joints outside the stack (their accelerations are given)."""
        data = self._dyn_data
        mass = pin.crba(self.model, data, configuration.q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        nle = pin.nonLinearEffects(self.model, data, configuration.q, configuration.v).copy()
        bias = nle + mass[:, self._others] @ qdd[self._others] if len(self._others) else nle
        return mass, nle, bias

    def _request_scale(self, residual: float) -> float:
        """ε_k/ε = λ_k/λ = max(1, ‖r‖/(ε·q̈_max)) for a request of norm ``residual``.

        The compiled kernels' ``eps_squared`` is the same formula on the fast path and the controller's fused tick.
        """
        return max(1.0, residual / (self.threshold * self.max_step))

    def _pinv(self, A: np.ndarray, level: _Level | None, residual: float = 0.0) -> np.ndarray:
        """W-weighted pseudo-inverse, damped for a level's step, exact (rank-truncated) when ``level`` is None.

        The damping scales with the level's residual r (the step it asks for): ε_k = max(ε, ‖r‖/max_step) and
        λ_k = λ·ε_k/ε, so that the step ‖Δq̈‖_W ≤ 1.155·‖r‖/ε_k = 1.155·min(‖r‖/ε, max_step) for λ = ε/2 (the
        largest of σ/(σ² + λ_k²(1 − σ²/ε_k²)) over σ, and 1/σ ≤ 1/ε_k above ε_k; docs/tasks.md).
        """
        w_inv = None if self._unit_weights else self._w_inv
        scale = self._request_scale(residual)
        lam, eps = self.damping * scale, self.threshold * scale
        pinv, damped = weighted_pinv(A, w_inv, lam, eps, exact=level is None)
        if level is not None and damped:
            level.damped = True
            level.damping_used = max(getattr(level, "damping_used", 0.0), lam)
        return pinv

    def _nullspace(self, partial: list[np.ndarray] | None = None, levels: Sequence | None = None) -> np.ndarray:
        """Strict-priority solution; ``partial`` receives the solution after each level (for the QP's tie-break).

        ``levels``: the hierarchy (default: the stack's levels; with contacts, the contact level first).
        """
        levels = self.levels if levels is None else levels
        n = self.n
        x = np.zeros(n)
        proj = None  # the null-space projector of the levels above; None means identity
        first: tuple[np.ndarray, np.ndarray] | None = None  # (A⁺, A) of level 1
        for k, level in enumerate(levels):
            level.damped, level.damping_used = False, 0.0
            if level.full_joint_pos is not None:
                # A reference φ on every joint, measured in W: x + P·(φ − x). Nothing is left for lower levels.
                phi = level.reference()
                if proj is not None:
                    x = x + proj @ (phi - x)
                elif first is not None:  # eq 29: P = I − J⁺J of the primary, never formed
                    exact, A1 = first
                    step = phi - x
                    x = x + step - exact @ (A1 @ step)
                else:
                    x = phi
                if partial is not None:
                    partial.extend([x] * (len(levels) - k))
                return x
            if first is not None:
                proj = np.eye(n) - first[0] @ first[1]
                first = None
            A_proj = level.A if proj is None else level.A @ proj
            A_step = A_proj
            if len(level.excluded):
                A_step = level.A @ self._masked(proj, level)
            r = level.b if k == 0 else level.b - level.A @ x
            pinv = self._pinv(A_step, level, math.sqrt(float(r @ r)))
            x = pinv @ r if k == 0 else x + pinv @ r
            if partial is not None:
                partial.append(x)
            if k == len(levels) - 1:
                break
            exact = pinv if (A_step is A_proj and not level.damped) else self._pinv(A_proj, None)
            if k == 0 and not len(level.excluded):
                first = (exact, A_proj)  # P = I − J⁺J is built only if a later level needs it
            else:
                proj = (np.eye(n) if proj is None else proj) - exact @ A_proj
        return x

    def _masked(self, proj: np.ndarray | None, level: _Level) -> np.ndarray:
        """Projector onto range(P) ∩ {q̈: q̈_j = 0 for the joints the level may not move}."""
        base = np.eye(self.n) if proj is None else proj
        rows = base[level.excluded]
        return base - self._pinv(rows, None) @ rows

    def _paper(self) -> np.ndarray:
        x = np.zeros(self.n)
        for level in self.levels:
            level.damped, level.damping_used = False, 0.0
            if level.full_joint_pos is not None:
                x = x + level.reference()
            else:
                A = level.A if not len(level.excluded) else level.A * level.mask  # W⁻¹ masked: fixed joints
                x = x + self._pinv(A, level, math.sqrt(float(level.b @ level.b))) @ level.b
        return x

    # -- QP -------------------------------------------------------------------------------------------------------
    def _build_qps(self) -> list:
        """One back-end per level (one for "qp-weighted"); each sizes its QPs from the reduced problems it is given."""
        count = 1 if self.method == "qp-weighted" else len(self.levels)
        return [make_qp(self.solver, self._eps_abs, self._max_iter) for _ in range(count)]

    def _hard(self, dyn, bounds, qdd: np.ndarray) -> _Hard:
        """The constraints every level keeps, over z = [q̈ (n), f (n_forces)]: dynamics, contacts, cones, bounds.

        Equalities: the passive rows M_p·q̈ + h_p − J_pᵀ·f = 0 and each active contact's Jc·q̈ = a_c* − J̇c·v (an
        inactive contact's rows are zero). Inequalities: τ_min ≤ M_a·q̈ + h_a − J_aᵀ·f ≤ τ_max, and each active
        contact's friction, normal-force and CoP rows (an inactive one's are unbounded). Box: the joint bounds on
        q̈, and zero forces for the inactive contacts. Forces as φ = f/(m·g), dynamics rows divided by m·g.
        """
        n, nz = self.n, self.n + self._nf
        cols = self.joints.idx_v
        E_rows, e_vals, C_rows, l_vals, u_vals = [], [], [], [], []
        lb = ub = None
        if dyn is not None:
            mass, _, bias = dyn
            unit = self._force_unit if self._nf else 1.0
            force_map = self._force_map
            act = self._dyn.actuated.idx_v
            C_rows.append(np.hstack([mass[np.ix_(act, cols)] / unit, -force_map[act]]))
            l_vals.append((self._dyn.tau_lo - bias[act]) / unit)
            u_vals.append((self._dyn.tau_hi - bias[act]) / unit)
            if self._dyn.passive is not None:
                pas = self._dyn.passive.idx_v
                E_rows.append(np.hstack([mass[np.ix_(pas, cols)] / unit, -force_map[pas]]))
                e_vals.append(-bias[pas] / unit)
        if self.contacts:
            lb, ub = np.full(nz, -np.inf), np.full(nz, np.inf)
            for contact, local in zip(self.contacts, self._force_slices, strict=True):
                sl = slice(n + local.start, n + local.stop)
                rows = np.zeros((contact.dim, nz))
                cone = np.zeros((len(contact.cone), nz))
                cone[:, sl] = contact.cone
                if contact.active:
                    rows[:, :n] = contact.jacobian[:, cols]
                    target = contact.acceleration - contact.drift
                    if len(self._others):
                        target = target - contact.jacobian[:, self._others] @ qdd[self._others]
                    e_vals.append(target)
                    l_vals.append(contact.cone_lo / self._force_unit)
                    u_vals.append(contact.cone_hi / self._force_unit)
                else:
                    e_vals.append(np.zeros(contact.dim))
                    l_vals.append(np.full(len(contact.cone), -np.inf))
                    u_vals.append(np.full(len(contact.cone), np.inf))
                    lb[sl] = ub[sl] = 0.0
                E_rows.append(rows)
                C_rows.append(cone)
        if bounds is not None:
            if lb is None:
                lb, ub = bounds[0], bounds[1]
            else:
                lb[:n], ub[:n] = bounds[0], bounds[1]
        E = np.vstack(E_rows) if E_rows else None
        C = np.vstack(C_rows) if C_rows else None
        return _Hard(
            E,
            np.concatenate(e_vals) if E_rows else None,
            C,
            np.concatenate(l_vals) if C_rows else None,
            np.concatenate(u_vals) if C_rows else None,
            lb,
            ub,
        )

    def _qp_solve(self, dyn, bounds, qdd: np.ndarray, notes: list[str]) -> tuple[np.ndarray, np.ndarray, Status]:
        """(q̈ of the stack's joints, contact forces, status) from the QP hierarchy (or the single weighted QP)."""
        if self._qps is None:
            self._qps = self._build_qps()
        if bounds is not None and bounds[2].any():
            relaxed = bounds[2]
            names = [self._coordinate_name(i) for i in np.flatnonzero(relaxed)]
            notes.append(f"position/velocity limits unreachable within the acceleration bounds on {names}")
        hard = self._tick_hard = self._hard(dyn, bounds, qdd)
        if self.method == "qp-weighted":
            w_half = np.sqrt(self._w_inv)
            for level in self.levels:  # near a singularity (σ < ε) the damping shapes the answer: say where
                sigma = np.linalg.svd(level.A * w_half, compute_uv=False)
                level.damped = bool(len(sigma)) and float(sigma.min()) < self.threshold
            A_all = np.vstack([lv.A for lv in self.levels])
            b_all = np.concatenate([lv.b for lv in self.levels])
            scale = _objective_scale(A_all)
            # Damping λ scaled with the request like the analytic levels': ‖q̈‖_W ≤ (ε/2λ)·min(‖b‖/ε, max_step).
            lam = self.damping * self._request_scale(math.sqrt(float(b_all @ b_all)))
            H, g = self._objective(A_all, b_all, scale, np.zeros(self.n), self._zero_forces, lam)
            z, ok, name = self._qps[0].solve(H, g, hard.E, hard.e, hard.C, hard.l, hard.u, hard.lb, hard.ub)
            if not ok:
                rescued = self._rescue(H, g, hard.E, hard.e, hard)
                if rescued is None:
                    return self._fallback(name, 1, dyn, hard, notes)
                z, backup = rescued
                notes.append(f"the weighted QP ended with {name}; solved again by {backup}")
            self._note_active_bounds(z, hard, None, notes, lam)
            return z[: self.n], z[self.n :] * self._force_unit, Status.SOLVED
        if self.method == "qp-paper":
            return self._qp_paper(dyn, hard, notes)
        # Tie-break toward the analytic strict-priority solution of each level: when no bound is active it is that
        # level's optimum, so the regularisation then biases nothing; otherwise it picks the closest optimum.
        targets: list[np.ndarray] = []
        self._nullspace(targets, self._analytic_levels())
        if self._contact_level is not None:
            targets = targets[1:]
        # Shortcut. Without dynamics, movable_joints restrictions or damping, the final analytic solution x lies in
        # the set of minimisers of every level (given the levels above) of the unbounded hierarchy. If x also lies
        # within the bounds, each bounded QP reaches the unbounded optimum, so its equalities for the levels below
        # are the unbounded ones; the last QP then has x as its unique minimiser (least squares optimal, tie-break
        # term zero). So x is the QP hierarchy's answer, obtained without calling the solver.
        forces = self._analytic_forces(dyn, targets[-1]) / self._force_unit if self.contacts else self._zero_forces
        if self._qp_shortcut and self._analytic_is_optimal(dyn, targets[-1], hard.lb, hard.ub, hard, forces):
            return targets[-1], forces * self._force_unit, Status.SOLVED
        return self._sequential_qps(targets, forces, hard, dyn, notes)

    def _qp_paper(self, dyn, hard: _Hard, notes: list[str]) -> tuple[np.ndarray, np.ndarray, Status]:
        """Eq 31 as a QP hierarchy: each level asks for what eq 31's solution x₃₁ gives it, under the bounds.

        With b_k = A_k·x₃₁ every level is met exactly by x₃₁, so when x₃₁ satisfies the bounds it is the answer
        (the paper's method, unchanged); when a bound binds, level 1 keeps as much of the paper's primary task
        acceleration as the bounds allow, the lower levels what remains, and the tie-break pulls toward x₃₁.
        """
        x_paper = self._paper()
        if self._qp_shortcut and self._analytic_is_optimal(dyn, x_paper, hard.lb, hard.ub):
            return x_paper, self._zero_forces, Status.SOLVED
        requested = [level.b for level in self.levels]
        for level in self.levels:
            level.b = level.A @ x_paper
        try:
            return self._sequential_qps([x_paper] * len(self.levels), self._zero_forces, hard, dyn, notes)
        finally:
            for level, b in zip(self.levels, requested, strict=True):
                level.b = b

    def _objective(
        self, A: np.ndarray, b: np.ndarray, scale: float, target: np.ndarray, force_target: np.ndarray, lam: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """H, g of (‖A·q̈ − b‖² + μ·‖q̈ − t‖²_W + ρ_f·‖f − f_t‖²)/‖A‖²_F.

        μ = max(ρ·‖A‖²_F, λ²): ``lam`` is the damping λ_k of the level's analytic inverse (0 when undamped).
        """
        n, nz = self.n, self.n + self._nf
        mu = max(self.regularization, lam * lam / scale)
        reg_w = mu * self._w_norm
        H = np.zeros((nz, nz))
        H[:n, :n] = (A.T @ A) / scale
        H[np.arange(n), np.arange(n)] += reg_w
        g = np.empty(nz)
        g[:n] = -(A.T @ b) / scale - reg_w * target
        if self._nf:
            H[np.arange(n, nz), np.arange(n, nz)] = self._force_reg
            g[n:] = -self._force_reg * force_target
        return H, g

    def _sequential_qps(self, targets, forces, hard: _Hard, dyn, notes: list[str]) -> tuple:
        """One QP per level, each keeping the levels above at their optimum (strict priority); ``forces``: φ_t."""
        n, nz = self.n, self.n + self._nf
        z_prev = np.zeros(nz)
        for k, (level, qp) in enumerate(zip(self.levels, self._qps, strict=True)):
            lam = level.damping_used if level.damped else 0.0
            H, g = self._objective(level.A, level.b, _objective_scale(level.A), targets[k], forces, lam)
            blocks = [np.hstack([lv.A, np.zeros((lv.m, nz - n))]) for lv in self.levels[:k]]
            values = [lv.A @ z_prev[:n] for lv in self.levels[:k]]
            if len(level.excluded):
                blocks.append(np.eye(nz)[level.excluded])
                values.append(z_prev[level.excluded])
            if hard.E is not None:
                blocks.append(hard.E)
                values.append(hard.e)
            A_eq = b_eq = None
            if blocks:
                A_eq, b_eq = np.vstack(blocks), np.concatenate(values)
            start = z_prev if k else None  # meets the frozen levels exactly: they are eliminated around it
            z, ok, name = qp.solve(H, g, A_eq, b_eq, hard.C, hard.l, hard.u, hard.lb, hard.ub, start)
            if ok and not level.damped and np.abs(z[:n] - targets[k]).max() > 1e-9 * (1.0 + np.abs(targets[k]).max()):
                # A bound moved the optimum away from the tie-break target, which then biases the level by O(ρ):
                # proximal steps (the same QP, tie-break toward the last solution) shrink the bias geometrically,
                # at a rate ρ/(σ² + ρ) per direction, slow where the level's gain σ on the bound's face is small
                # (icub, a foot primary beside a sole whose cone binds: 2.3e-8 m/s² after one step, ∝ ρ).
                for step in range(_PROXIMAL_STEPS):
                    H, g = self._objective(level.A, level.b, _objective_scale(level.A), z[:n], z[n:], 0.0)
                    z_next, ok_next, name_next = qp.solve(
                        H, g, A_eq, b_eq, hard.C, hard.l, hard.u, hard.lb, hard.ub, start
                    )
                    if not ok_next:
                        if step == 0:
                            z, ok, name = z_next, ok_next, name_next
                        break  # a later step failed: keep the last solved one
                    moved = np.abs(z_next[:n] - z[:n]).max()
                    z, name = z_next, name_next
                    if moved <= 1e-12 * (1.0 + np.abs(z[:n]).max()) or not _binds(z, hard):
                        break  # converged, or no bound binds (the move was the solver's tolerance, not a bias)
            if ok and not math.isfinite(float(z @ z)):
                ok, name = False, f"{name} with a non-finite solution"
            if not ok:
                rescued = self._rescue(H, g, A_eq, b_eq, hard, start)
                if rescued is not None:
                    z, backup = rescued
                    ok = True
                    notes.append(f"QP of level {k + 1} ({level.name!r}) ended with {name}; solved again by {backup}")
            if not ok:
                if k == 0:
                    return self._fallback(name, 1, dyn, hard, notes)
                notes.append(f"QP of level {k + 1} ({level.name!r}) ended with {name}: kept the levels above")
                return z_prev[:n], z_prev[n:] * self._force_unit, Status.DEGRADED
            z_prev = z
        self._note_active_bounds(z_prev, hard, targets, notes)
        return z_prev[:n], z_prev[n:] * self._force_unit, Status.SOLVED

    def _rescue(self, H, g, A_eq, b_eq, hard: _Hard, start=None) -> tuple[np.ndarray, str] | None:
        """(z, solver) of the same QP by an installed active-set solver after proxqp failed on it, else ``None``.

        proxqp's iterations can stall on a degenerate contact QP that an active-set method solves (icub with a
        sole switched back on under a conflicting foot task: PROXQP_MAX_ITER_REACHED, quadprog solved it).
        """
        if self.solver != DEFAULT_SOLVER:
            return None
        if self._rescuer is None:
            installed = installed_solvers()
            backup = next((name for name in _RESCUE_SOLVERS if name in installed), None)
            self._rescuer = False if backup is None else make_qp(backup, self._eps_abs, self._max_iter)
        if self._rescuer is False:
            return None
        z, ok, _ = self._rescuer.solve(H, g, A_eq, b_eq, hard.C, hard.l, hard.u, hard.lb, hard.ub, start)
        if not ok or not math.isfinite(float(z @ z)):
            return None
        return z, self._rescuer.name

    def _note_active_bounds(self, z: np.ndarray, hard: _Hard, targets, notes: list[str], lam: float = 0.0) -> None:
        """Name the bounds the solution sits on (zero slack) when a level's residual exceeds its unbounded one's.

        A level lost something to the bounds if its residual is worse than that of the analytic target (the
        unbounded hierarchy; for "qp-weighted", the weighted least squares without bounds); the bounds named are
        the ones at zero slack (≤ 1e-9 relative), not inferred from the residual. Nothing is said when no bound is
        at zero slack: a worse residual then comes from the damping, which has its own note (for "qp-weighted",
        whose damping ``lam`` has no analytic counterpart, the note is written here).
        """
        n = self.n
        weighted = targets is None
        if weighted:  # qp-weighted: compare with the unbounded, undamped weighted least squares
            A_all = np.vstack([lv.A for lv in self.levels])
            b_all = np.concatenate([lv.b for lv in self.levels])
            targets = [self._weighted_reference(A_all, b_all, hard)] * len(self.levels)
        lost = []
        for k, level in enumerate(self.levels):
            res = level.residual(z[:n])
            free = level.residual(targets[k])
            if res > free + 1e-6 * (1.0 + float(np.abs(level.b / level.scale).max())):
                lost.append(f"{level.name!r} residual {res:.3g} (unbounded {free:.3g})")
        if not lost:
            return
        active = []
        if hard.lb is not None:
            x, lb, ub = z[:n], hard.lb[:n], hard.ub[:n]
            tol = 1e-9 * (1.0 + np.abs(x))
            at = np.flatnonzero((x - lb <= tol) | (ub - x <= tol))
            if len(at):
                active.append(f"joint bounds on {[self._coordinate_name(i) for i in at]}")
        if hard.C is not None:
            row = hard.C @ z
            tol = 1e-9 * (1.0 + np.abs(row))
            at = (row - hard.l <= tol) | (hard.u - row <= tol)
            n_act = 0 if self._dyn is None else self._dyn.actuated.nv
            if at[:n_act].any():
                act = self._dyn.actuated
                names = [j for j, jid in zip(act.names, act.joint_ids, strict=True) for _ in range(self.model.nvs[jid])]
                active.append(f"torque bounds on {[names[i] for i in np.flatnonzero(at[:n_act])]}")
            start = n_act
            for contact in self.contacts:
                stop = start + len(contact.cone)
                if contact.active and at[start:stop].any():
                    active.append(f"friction/normal-force/CoP bounds of contact {contact.name!r}")
                start = stop
        if active:
            notes.append(f"bounds active ({'; '.join(active)}): " + ", ".join(lost))
        elif weighted:
            notes.append(f"damped (λ = {lam:.3g}, the request exceeds ε·max_step or σ is small): " + ", ".join(lost))

    def _note_unmet_primary(self, x: np.ndarray, notes: list[str]) -> None:
        """Say why the first level is not met when its residual exceeds 1e-6·(1 + max|ẍ_des|) (general path).

        The reason is true by construction: "unreachable" when the level alone (undamped least squares over the
        joints it may move, under the equalities every level keeps, no bounds) cannot be met either (its rows have
        no q̈ at this tick: fewer movable joints than rows, a singular pose); for "qp-weighted" else "traded off by
        the weights"; for the hierarchies nothing more when the damping or a bound already explains it.
        """
        first = self.levels[0]
        residual = first.residual(x)
        tol = 1e-6 * (1.0 + float(np.abs(first.b / first.scale).max()))
        weighted = self.method == "qp-weighted"
        if residual <= tol or (not weighted and any("damped" in n or "bounds" in n for n in notes)):
            return
        best = first.residual(self._primary_optimum())
        if best > tol:
            notes.append(f"{first.name!r} unreachable: residual {residual:.3g} (at best {best:.3g} without bounds)")
        elif weighted:
            notes.append(f"{first.name!r} not met (residual {residual:.3g}): traded off by the weights")
        else:
            notes.append(f"{first.name!r} not met: residual {residual:.3g} (reachable to {best:.3g})")

    def _primary_optimum(self) -> np.ndarray:
        """q̈ of the undamped least squares of the first level alone, under this tick's hard equalities, no bounds."""
        first = self.levels[0]
        A = first.A * first.mask if len(first.excluded) else first.A
        if self.method not in ("nullspace", "paper"):
            return self._weighted_reference(A, first.b, self._tick_hard)
        if self._contact_level is None:
            return np.linalg.lstsq(A, first.b, rcond=None)[0]
        z0, Z = eliminate(self._contact_level.A, self._contact_level.b, self.n)
        return z0 + Z @ np.linalg.lstsq(A @ Z, first.b - A @ z0, rcond=None)[0]

    def _weighted_reference(self, A: np.ndarray, b: np.ndarray, hard: _Hard) -> np.ndarray:
        """q̈ of the undamped least squares min ‖A·q̈ − b‖ under the equalities every level keeps, without bounds.

        The equalities are the passive dynamics, the active contacts' accelerations and the inactive contacts' zero
        forces: without them a floating base would "meet" the tasks by floating, and every tick of a stack with
        contacts would read as damped.
        """
        n, nz = self.n, self.n + self._nf
        rows, values = ([hard.E], [hard.e]) if hard.E is not None else ([], [])
        if hard.lb is not None and (hard.lb == hard.ub).any():
            fixed = np.flatnonzero(hard.lb == hard.ub)
            rows.append(np.eye(nz)[fixed])
            values.append(hard.lb[fixed])
        if not rows:
            return np.linalg.lstsq(A, b, rcond=None)[0]
        z0, Z = eliminate(np.vstack(rows), np.concatenate(values), nz)
        u = np.linalg.lstsq(A @ Z[:n], b - A @ z0[:n], rcond=None)[0]
        return z0[:n] + Z[:n] @ u

    def _analytic_is_optimal(
        self,
        dyn,
        x: np.ndarray,
        lb: np.ndarray | None,
        ub: np.ndarray | None,
        hard: _Hard | None = None,
        forces: np.ndarray | None = None,
    ) -> bool:
        """Whether the strict-priority solution ``x`` is the hierarchical QP's solution (see :meth:`_qp_solve`).

        With dynamics, z = (x, φ) with φ the analytic forces (least-norm, balancing the passive rows) must also meet
        the equalities (passive dynamics, contact accelerations, to 1e-9) and every inequality: each level's
        objective is then at its unbounded minimum at x, and the tie-breaks (toward x and φ) are zero there, so z is
        every level's unique optimum (how the contact QP of a humanoid standing, no bound binding, gets its
        answer exactly, without the solver's 1e-10 tolerance on the priorities).
        """
        if any(len(lv.excluded) or lv.damped for lv in self.levels):
            return False
        if dyn is None:
            return lb is None or bool(np.all((lb <= x) & (x <= ub)))
        if hard is None or forces is None:
            return False
        z = np.concatenate([x, forces])
        if hard.E is not None and np.abs(hard.E @ z - hard.e).max() > 1e-9 * (1.0 + np.abs(hard.e).max()):
            return False
        if hard.C is not None:
            row = hard.C @ z
            if not np.all((hard.l <= row) & (row <= hard.u)):
                return False
        return hard.lb is None or bool(np.all((hard.lb <= z) & (z <= hard.ub)))

    def _fallback(self, name: str, level: int, dyn, hard: _Hard, notes: list[str]):
        x = self._nullspace(None, self._analytic_levels())
        if hard.lb is not None:
            x = np.clip(x, hard.lb[: self.n], hard.ub[: self.n])
        notes.append(
            f"QP of level {level} ended with {name}: returned the unbounded null-space solution"
            + (" clipped to the acceleration bounds" if hard.lb is not None else "")
        )
        forces = self._analytic_forces(dyn, x) if self.contacts else self._zero_forces
        return x, forces, Status.INFEASIBLE

    # -- contacts -------------------------------------------------------------------------------------------------
    def _update_contacts(self, configuration: Configuration) -> None:
        """Contact Jacobians, drifts, Baumgarte targets and force maps of this tick; the contact level's rows."""
        cols = self.joints.idx_v
        rows, values = [], []
        for contact, sl in zip(self.contacts, self._force_slices, strict=True):
            contact.update(configuration)
            self._force_map[:, sl] = contact.force_map
            if contact.active:
                rows.append(contact.jacobian[:, cols])
                values.append(contact.acceleration - contact.drift)
        self._contact_level = _ContactLevel(np.vstack(rows), np.concatenate(values)) if rows else None

    def _analytic_levels(self) -> list:
        """The levels of the analytic hierarchy: the active contacts first (hard), then the stack's."""
        return self.levels if self._contact_level is None else [self._contact_level, *self.levels]

    def _analytic_forces(self, dyn, x: np.ndarray) -> np.ndarray:
        """Least-norm contact forces that give the passive rows M_p·q̈ + h_p = J_pᵀ·f (zero without passive joints)."""
        forces = np.zeros(self._nf)
        if dyn is None or self._dyn.passive is None:
            return forces
        mass, _, bias = dyn
        pas = self._dyn.passive.idx_v
        free = np.concatenate(
            [np.arange(sl.start, sl.stop) for c, sl in zip(self.contacts, self._force_slices, strict=True) if c.active]
            or [np.zeros(0, dtype=np.intp)]
        )
        if len(free):
            rhs = mass[np.ix_(pas, self.joints.idx_v)] @ x + bias[pas]
            forces[free] = np.linalg.lstsq(self._force_map[np.ix_(pas, free)], rhs, rcond=1e-12)[0]
        return forces

    def _coordinate_name(self, i: int) -> str:
        """The name of the joint that owns the stack's velocity coordinate ``i``."""
        return self._coordinate_names[i]

    def _violations(self, x: np.ndarray, forces: np.ndarray, bounds, tau: np.ndarray | None, dyn) -> list[str]:
        """What an analytic solution breaks: the bounds, torque limits, friction cones and passive dynamics."""
        notes = []
        if bounds is not None:
            lb, ub, _ = bounds
            if (x < lb - 1e-9).any() or (x > ub + 1e-9).any():
                notes.append(f"acceleration/position/velocity bounds violated (method {self.method!r} ignores them)")
        if tau is not None and self._dyn is not None:
            if (tau < self._dyn.tau_lo - 1e-9).any() or (tau > self._dyn.tau_hi + 1e-9).any():
                notes.append(f"torque bounds violated (method {self.method!r} ignores them)")
        for contact, sl in zip(self.contacts, self._force_slices, strict=True):
            row = contact.cone @ forces[sl]
            if contact.active and ((row < contact.cone_lo - 1e-9).any() or (row > contact.cone_hi + 1e-9).any()):
                notes.append(f"friction/normal-force/CoP bounds of {contact.name!r} violated (method {self.method!r})")
        if self.contacts and dyn is not None and self._dyn.passive is not None:
            mass, _, bias = dyn
            pas = self._dyn.passive.idx_v
            gap = mass[np.ix_(pas, self.joints.idx_v)] @ x + bias[pas] - self._force_map[pas] @ forces
            if float(np.abs(gap).max()) > 1e-6 * (1.0 + float(np.abs(bias[pas]).max())):
                notes.append(f"the contacts cannot balance the passive joints (gap {np.abs(gap).max():.3g} N or N·m)")
        return notes

    # -- reporting ----------------------------------------------------------------------------------------------
    def set_acceleration_bounds(self, lower: np.ndarray, upper: np.ndarray) -> None:
        """Replace the acceleration bounds for the next solves, e.g. motor current limits mapped each tick.

        Args:
            lower: q̈ lower bounds over the stack's joints [rad/s²] (``-inf`` for none).
            upper: q̈ upper bounds [rad/s²] (``inf`` for none).

        Raises:
            ValueError: the stack was built without ``limits``, wrong sizes, NaN, or lower > upper.
        """
        if self._limits is None:
            raise ValueError("set_acceleration_bounds: build the stack with limits=JointLimits(...) first")
        lower = np.asarray(lower, dtype=float)
        upper = np.asarray(upper, dtype=float)
        if lower.shape != (self.n,) or upper.shape != (self.n,):
            raise ValueError(f"acceleration bounds must have shape ({self.n},)")
        if not (lower <= upper).all():  # also false for a NaN
            raise ValueError(f"acceleration bounds must be ordered numbers, got {lower} .. {upper}")
        self._limits.qdd_lo[:] = lower
        self._limits.qdd_hi[:] = upper

    def dump_status(self, solution: StackSolution | None = None) -> str:
        """A readable table: each level's tasks, weight, error and residual with units, then the status."""
        solution = solution or self.last_solution
        fresh = solution is not None and solution._generation == self._generation
        residuals = solution.residuals if fresh else None
        lines = [f"TaskStack method={self.method!r} joints={list(self.joints.names)}"]
        for k, level in enumerate(self.levels):
            res = "" if residuals is None else f"  residual {residuals[k]:.3e}"
            lines.append(f"  level {k + 1} {level.name!r}{res}{' [damped]' if level.damped else ''}")
            for task in level.tasks:
                err = float(np.sqrt(task.error @ task.error))
                lines.append(
                    f"    {type(task).__name__:<20} {task.name!r:<12} dim {task.dim}  weight {task.weight:g}"
                    f"  |error| {err:.3e} {task.unit}  (residual in {task.acceleration_unit})"
                )
        if solution is not None:
            lines.append(f"  status {solution.status.value}: {solution.message}")
        return "\n".join(lines)


_RESCUE_SOLVERS = ("quadprog", "daqp")
"""Active-set back-ends, in order, that re-solve a QP level proxqp failed on (when installed)."""

_PROXIMAL_STEPS = 4
"""At most this many proximal re-solves per QP level when a bound moved its optimum off the tie-break target."""


def _binds(z: np.ndarray, hard: _Hard) -> bool:
    """Whether an inequality or a (non-fixed) variable bound is at zero slack (≤ 1e-9 relative) at ``z``."""
    if hard.lb is not None:
        tol = 1e-9 * (1.0 + np.abs(z))
        free = hard.lb < hard.ub
        if (free & ((z - hard.lb <= tol) | (hard.ub - z <= tol))).any():
            return True
    if hard.C is not None:
        row = hard.C @ z
        tol = 1e-9 * (1.0 + np.abs(row))
        if ((row - hard.l <= tol) | (hard.u - row <= tol)).any():
            return True
    return False


def _objective_scale(A: np.ndarray) -> float:
    """‖A‖_F², so that each QP's Hessian is of order one and its tolerance is relative."""
    flat = A.ravel()
    return max(float(flat @ flat), 1e-12)


def _positive_vector(field: str, value: float | Sequence[float] | np.ndarray, size: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(size, float(arr))
    arr = finite_vector(field, arr, size)
    if (arr <= 0.0).any():
        raise ValueError(f"{field} must be positive, got {arr}")
    return arr
