"""What the tracking tasks (centre of mass, frames) share: the target check, the PD law and the drift read on demand.

- :func:`pd_acceleration`: the desired task acceleration ẍ_des = ẍ_ff + Kp·e + Kd·ė (eq 32-33);
- :class:`TrackingTask`: a task whose ``set_target`` fills ``_target`` and whose drift J̇·v (eq 28) is formed when
  first read after :meth:`~wbc_twmm.tasks.base.Task.update`, from the same tick's state (a stack that never reads
  it, e.g. at a velocity-level solve, never pays the second-order kinematics pass).
"""

from __future__ import annotations

import abc
from typing import Any

import numpy as np

from .base import Task, TaskTargetError
from .configuration import Configuration, StaleStateError


def pd_acceleration(
    kp: np.ndarray, kd: np.ndarray, error: np.ndarray, error_rate: np.ndarray, feedforward: np.ndarray | None
) -> np.ndarray:
    """ẍ_des = ẍ_ff + Kp·e + Kd·ė (eq 32-33) [unit/s²], without the feed-forward term when it is ``None``.

    Args:
        kp: Kp [1/s²] per row.
        kd: Kd [1/s] per row.
        error: e = x_ref − x [unit].
        error_rate: ė = ẋ_ref − ẋ [unit/s].
        feedforward: ẍ_ff [unit/s²], or ``None`` (zero).
    """
    acceleration = kp * error + kd * error_rate
    return acceleration if feedforward is None else acceleration + feedforward


class TrackingTask(Task):
    """A task with a target and a drift J̇·v computed on first read (see the module's docstring).

    A subclass sets ``self._target`` (``None`` until ``set_target``), starts its ``update`` with
    :meth:`_require_target`, ends it with :meth:`_updated`, and implements :meth:`_drift_now`.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._bound: Configuration | None = None  # the configuration read by the last update
        self._generation = 0  # its generation at that update
        self._drift: np.ndarray | None = None  # J̇·v of that update, once read

    def _require_target(self) -> Any:
        """The target, or TaskTargetError before ``set_target``."""
        target = self._target
        if target is None:
            raise TaskTargetError(f"{self.name}: call set_target() before solving")
        return target

    def _updated(self, configuration: Configuration) -> None:
        """Record that ``update`` has read ``configuration`` at its present state (the drift is formed later)."""
        self._bound = configuration
        self._generation = configuration.generation
        self._drift = None

    @abc.abstractmethod
    def _drift_now(self, configuration: Configuration) -> np.ndarray:
        """J̇·v on the task's rows, ``configuration`` being at the state of the last update."""

    @property
    def drift(self) -> np.ndarray:
        """J̇·v [unit/s²] on the task's rows at the state of the last update (eq 28); zeros before any update.

        Raises:
            StaleStateError: the configuration was updated since the task was.
        """
        if self._drift is None:
            configuration = self._bound
            if configuration is None:
                return np.zeros(self.dim)
            if configuration.generation != self._generation:
                raise StaleStateError(f"{self.name}.drift: the configuration changed since the task's update")
            self._drift = self._drift_now(configuration)
        return self._drift
