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

The QPs are proxsuite dense QPs built at the first solve and warm-started on every later one.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .tasks.base import JointSpaceTask, Task
from .tasks.checks import finite_vector, positive
from .tasks.configuration import Configuration
from .tasks.joints import JointSubset, as_subset
from .tasks.limits import Dynamics, JointLimits
from .tasks.linalg import weighted_pinv
from .tasks.qp import WarmQP

METHODS = ("nullspace", "paper", "qp", "qp-paper", "qp-weighted")
"""The solution methods a :class:`TaskStack` offers."""


_PAPER_METHODS = ("paper", "qp-paper")
"""Methods that follow eq 31 (no projection, no J̇·v by default)."""


class Status(str, enum.Enum):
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
            row_scale = np.full(task.dim, np.sqrt(task.weight))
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
        drift: subtract J̇·v from the task accelerations; default: yes, except for ``"paper"`` (eq 31).
        limits: joint acceleration/position/velocity limits over ``joints`` (enforced by the QP methods,
            reported as a degraded status when an analytic solution violates them).
        dynamics: equation of motion and torque limits (enforced by the QP methods); torques are returned.
        regularization: weight of ‖q̈ − q̈_above‖²_W in each QP (picks the least-W-norm change, as eq 30 does).
        eps_abs: QP tolerance. max_iter: QP iteration limit.

    Raises:
        ValueError: bad method, a task twice, a task's joints outside the stack's, bad weights or limits.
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
        drift: bool | None = None,
        limits: JointLimits | None = None,
        dynamics: Dynamics | None = None,
        regularization: float = 1e-6,
        eps_abs: float = 1e-10,
        max_iter: int = 1000,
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
        self.drift = (method not in _PAPER_METHODS) if drift is None else bool(drift)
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
        self._limits = None if limits is None else limits.compile(n)
        self._dyn = None if dynamics is None else dynamics.compile(model)
        self._dyn_data = model.createData() if dynamics is not None else None
        self._others = np.setdiff1d(np.arange(model.nv), self.joints.idx_v)
        self._qps: list[WarmQP] | None = None
        self._reg_w = self.regularization * self.weights / float(np.mean(self.weights))
        self._reg_h = np.diag(self._reg_w)
        self._checked_model: int | None = id(model)
        self.last_solution: StackSolution | None = None
        self._generation = 0
        self._cols = self.joints.index_v
        self._qp_shortcut = True  # return the analytic solution when it is the QP's optimum (see _qp_solve)
        self._fast = self._fast_plan()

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
        dyn = self._dynamics(configuration, qdd) if self._dyn is not None else None
        bounds = None
        if self._limits is not None:
            bounds = self._limits.acceleration_bounds(configuration.q[self.joints.idx_q], configuration.v[cols])
        notes: list[str] = []
        status = Status.SOLVED
        if self.method == "nullspace":
            x = self._nullspace()
        elif self.method == "paper":
            x = self._paper()
        else:
            x, status = self._qp_solve(dyn, bounds, notes)
        if any(lv.damped for lv in self.levels):
            notes.append(f"damped near a singularity on {[lv.name for lv in self.levels if lv.damped]}")
        qdd[cols] = x
        tau = None
        if dyn is not None:
            mass, nle, _ = dyn
            act = self._dyn.actuated.idx_v
            tau = mass[act] @ qdd + nle[act]
        if self.method in ("nullspace", "paper") and (bounds is not None or tau is not None):
            notes.extend(self._violations(x, bounds, tau))
        if status is Status.SOLVED and notes:
            status = Status.DEGRADED
        return self._finish(qdd, x, tau, status, notes)

    def _finish(self, qdd: np.ndarray, x: np.ndarray, tau: np.ndarray | None, status: Status, notes: list[str]):
        self._generation += 1
        message = "; ".join(notes) if notes else "all levels solved"
        solution = StackSolution(qdd, x, tau, status, message, self, self._generation)
        self.last_solution = solution
        return solution

    # -- fast path: one primary of 1-2 rows, optionally a reference on every joint, closed-form 2x2 inverse ------
    def _fast_plan(self) -> tuple[np.ndarray, object] | None:
        """Whether :meth:`_solve_fast` applies: ``(W⁻¹ diagonal, the kernel)``, else ``None``.

        It applies to "paper", "nullspace" and (without dynamics) "qp" and "qp-paper" stacks whose first level is
        one task of one or two rows that may move every stack joint, followed by nothing or by one joint-space task
        on every stack joint (a q̈_null reference, eq 29 and 31): the paper's COG + RRC stack. The kernel,
        :func:`wbc_twmm.tasks._kernels.prioritised_solve`, is imported here (numba), not with the module.
        """
        first, rest = self.levels[0], self.levels[1:]
        if self.method == "qp-weighted" or self._dyn is not None:
            return None
        if not first.single or first.joint_space or len(first.excluded) or first.m > 2:
            return None
        if len(rest) > 1 or (rest and rest[0].full_joint_pos is None):
            return None
        from .tasks._kernels import prioritised_solve

        return self._w_inv, prioritised_solve

    def _solve_fast(self, configuration: Configuration, qdd: np.ndarray) -> StackSolution | None:
        """The same solution as the general path, with fewer array operations (one compiled kernel).

        :func:`~wbc_twmm.tasks._kernels.prioritised_solve` computes eq 30's J⁺b with the gram matrix J·W⁻¹·Jᵀ
        inverted in closed form when its smallest eigenvalue is at least ε² (the undamped case of
        :func:`~wbc_twmm.tasks.linalg.weighted_pinv`, same test), then eq 31's J⁺b + φ or eq 29's
        J⁺b + (I − J⁺J)·φ as φ + J⁺·(b − J·φ) (the same vector, one product fewer). When damping is needed, or a
        QP bound is active, it returns ``None`` after updating the tasks, and :meth:`solve` continues on the
        general path.
        """
        w_inv, kernel = self._fast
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
        phi = w_inv  # any array of the right size when there is no reference (not read)
        if len(self.levels) > 1:
            second = self.levels[1]
            ref_task = second.tasks[0]
            ref_task.update(configuration)
            second.pending = (ref_task.jacobian, ref_task.acceleration, None, cols, False)  # a joint-space task
            phi = second.reference()
        x = np.empty(self.n)
        eps2 = self.threshold * self.threshold
        if not kernel(A, b, w_inv, phi, len(self.levels) > 1, self.method not in _PAPER_METHODS, eps2, x):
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

    def _pinv(self, A: np.ndarray, level: _Level | None) -> np.ndarray:
        """W-weighted pseudo-inverse, damped for a level's step, exact (rank-truncated) when ``level`` is None."""
        w_inv = None if self._unit_weights else self._w_inv
        pinv, damped = weighted_pinv(A, w_inv, self.damping, self.threshold, exact=level is None)
        if level is not None:
            level.damped |= damped
        return pinv

    def _nullspace(self, partial: list[np.ndarray] | None = None) -> np.ndarray:
        """Strict-priority solution; ``partial`` receives the solution after each level (for the QP's tie-break)."""
        n = self.n
        x = np.zeros(n)
        proj = None  # the null-space projector of the levels above; None means identity
        first: tuple[np.ndarray, np.ndarray] | None = None  # (A⁺, A) of level 1
        for k, level in enumerate(self.levels):
            level.damped = False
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
                    partial.extend([x] * (len(self.levels) - k))
                return x
            if first is not None:
                proj = np.eye(n) - first[0] @ first[1]
                first = None
            A_proj = level.A if proj is None else level.A @ proj
            A_step = A_proj
            if len(level.excluded):
                A_step = level.A @ self._masked(proj, level)
            pinv = self._pinv(A_step, level)
            if k == 0:
                x = pinv @ level.b
            else:
                x = x + pinv @ (level.b - level.A @ x)
            if partial is not None:
                partial.append(x)
            if k == len(self.levels) - 1:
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
            level.damped = False
            if level.full_joint_pos is not None:
                x = x + level.reference()
            else:
                A = level.A if not len(level.excluded) else level.A * level.mask  # W⁻¹ masked: fixed joints
                x = x + self._pinv(A, level) @ level.b
        return x

    # -- QP -------------------------------------------------------------------------------------------------------
    def _build_qps(self) -> list[WarmQP]:
        n_pass = 0 if self._dyn is None or self._dyn.passive is None else self._dyn.passive.nv
        n_in = 0 if self._dyn is None else self._dyn.actuated.nv
        box = self._limits is not None
        make = lambda n_eq: WarmQP(self.n, n_eq, n_in, box, self._eps_abs, self._max_iter)  # noqa: E731
        if self.method == "qp-weighted":
            return [make(n_pass)]
        qps, above = [], 0
        for level in self.levels:
            qps.append(make(above + len(level.excluded) + n_pass))
            above += level.m
        return qps

    def _qp_solve(self, dyn, bounds, notes: list[str]) -> tuple[np.ndarray, Status]:
        if self._qps is None:
            self._qps = self._build_qps()
        n = self.n
        cols = self.joints.idx_v
        eq_dyn: tuple[np.ndarray, np.ndarray] | None = None
        C = lo = hi = None
        if dyn is not None:
            mass, _, nle = dyn
            act = self._dyn.actuated.idx_v
            C = mass[np.ix_(act, cols)]
            lo, hi = self._dyn.tau_lo - nle[act], self._dyn.tau_hi - nle[act]
            if self._dyn.passive is not None:
                pas = self._dyn.passive.idx_v
                eq_dyn = (mass[np.ix_(pas, cols)], -nle[pas])
        lb = ub = None
        if bounds is not None:
            lb, ub, relaxed = bounds
            if relaxed.any():
                names = [self.joints.names[i] for i in np.flatnonzero(relaxed)] if len(self.joints) == n else relaxed
                notes.append(f"position/velocity limits unreachable within the acceleration bounds on {names}")
        if self.method == "qp-weighted":
            for level in self.levels:
                level.damped = False
            A_all = np.vstack([lv.A for lv in self.levels])
            b_all = np.concatenate([lv.b for lv in self.levels])
            scale = _objective_scale(A_all)
            H = (A_all.T @ A_all) / scale + self._reg_h
            eq = eq_dyn if eq_dyn is not None else (None, None)
            x, ok, name = self._qps[0].solve(H, -(A_all.T @ b_all) / scale, *eq, C, lo, hi, lb, ub)
            if not ok:
                return self._fallback(name, 1, lb, ub, notes)
            return x, Status.SOLVED
        if self.method == "qp-paper":
            return self._qp_paper(dyn, lb, ub, C, lo, hi, eq_dyn, notes)
        # Tie-break toward the analytic strict-priority solution of each level: when no bound is active it is that
        # level's optimum, so the regularisation then biases nothing; otherwise it picks the closest optimum.
        targets: list[np.ndarray] = []
        self._nullspace(targets)
        # Shortcut. Without dynamics, movable_joints restrictions or damping, the final analytic solution x lies in
        # the set of minimisers of every level (given the levels above) of the unbounded hierarchy. If x also lies
        # within the bounds, each bounded QP reaches the unbounded optimum, so its equalities for the levels below
        # are the unbounded ones; the last QP then has x as its unique minimiser (least squares optimal, tie-break
        # term zero). So x is the QP hierarchy's answer, obtained without calling the solver.
        if self._qp_shortcut and self._analytic_is_optimal(dyn, targets[-1], lb, ub):
            return targets[-1], Status.SOLVED
        return self._sequential_qps(targets, C, lo, hi, lb, ub, eq_dyn, notes)

    def _qp_paper(self, dyn, lb, ub, C, lo, hi, eq_dyn, notes: list[str]) -> tuple[np.ndarray, Status]:
        """Eq 31 as a QP hierarchy: each level asks for what eq 31's solution x₃₁ gives it, under the bounds.

        With b_k = A_k·x₃₁ every level is met exactly by x₃₁, so when x₃₁ satisfies the bounds it is the answer
        (the paper's method, unchanged); when a bound binds, level 1 keeps as much of the paper's primary task
        acceleration as the bounds allow, the lower levels what remains, and the tie-break pulls toward x₃₁.
        """
        x_paper = self._paper()
        if self._qp_shortcut and self._analytic_is_optimal(dyn, x_paper, lb, ub):
            return x_paper, Status.SOLVED
        requested = [level.b for level in self.levels]
        for level in self.levels:
            level.b = level.A @ x_paper
        try:
            return self._sequential_qps([x_paper] * len(self.levels), C, lo, hi, lb, ub, eq_dyn, notes)
        finally:
            for level, b in zip(self.levels, requested, strict=True):
                level.b = b

    def _sequential_qps(self, targets, C, lo, hi, lb, ub, eq_dyn, notes: list[str]) -> tuple[np.ndarray, Status]:
        """One warm-started QP per level, each keeping the levels above at their optimum (strict priority)."""
        n = self.n
        reg_w = self._reg_w
        x_prev = np.zeros(n)
        status = Status.SOLVED
        for k, (level, qp) in enumerate(zip(self.levels, self._qps, strict=True)):
            scale = _objective_scale(level.A)
            H = (level.A.T @ level.A) / scale + self._reg_h
            g = -(level.A.T @ level.b) / scale - reg_w * targets[k]
            blocks = [lv.A for lv in self.levels[:k]]
            values = [lv.A @ x_prev for lv in self.levels[:k]]
            if len(level.excluded):
                blocks.append(np.eye(n)[level.excluded])
                values.append(x_prev[level.excluded])
            if eq_dyn is not None:
                blocks.append(eq_dyn[0])
                values.append(eq_dyn[1])
            if len(blocks) > 1:
                A_eq, b_eq = np.vstack(blocks), np.concatenate(values)
            else:
                A_eq, b_eq = (blocks[0], values[0]) if blocks else (None, None)
            x, ok, name = qp.solve(H, g, A_eq, b_eq, C, lo, hi, lb, ub)
            if not ok:
                if k == 0:
                    return self._fallback(name, 1, lb, ub, notes)
                notes.append(f"QP of level {k + 1} ({level.name!r}) ended with {name}: kept the levels above")
                return x_prev, Status.DEGRADED
            x_prev = x
        primary = self.levels[0]
        res = primary.residual(x_prev)
        if res > 1e-6 * (1.0 + float(np.abs(primary.b / primary.scale).max())):
            notes.append(f"bounds active: primary {primary.name!r} residual {res:.3g} (task unit/s²)")
        return x_prev, status

    def _analytic_is_optimal(self, dyn, x: np.ndarray, lb: np.ndarray | None, ub: np.ndarray | None) -> bool:
        """Whether the strict-priority solution ``x`` is the hierarchical QP's solution (see :meth:`_qp_solve`)."""
        if dyn is not None or any(len(lv.excluded) or lv.damped for lv in self.levels):
            return False
        return lb is None or bool(np.all((lb <= x) & (x <= ub)))

    def _fallback(self, name: str, level: int, lb, ub, notes: list[str]) -> tuple[np.ndarray, Status]:
        x = self._nullspace()
        if lb is not None:
            x = np.clip(x, lb, ub)
        notes.append(
            f"QP of level {level} ended with {name}: returned the unbounded null-space solution"
            + (" clipped to the acceleration bounds" if lb is not None else "")
        )
        return x, Status.INFEASIBLE

    def _violations(self, x: np.ndarray, bounds, tau: np.ndarray | None) -> list[str]:
        notes = []
        if bounds is not None:
            lb, ub, _ = bounds
            if (x < lb - 1e-9).any() or (x > ub + 1e-9).any():
                notes.append(f"acceleration/position/velocity bounds violated (method {self.method!r} ignores them)")
        if tau is not None and self._dyn is not None:
            if (tau < self._dyn.tau_lo - 1e-9).any() or (tau > self._dyn.tau_hi + 1e-9).any():
                notes.append(f"torque bounds violated (method {self.method!r} ignores them)")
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
