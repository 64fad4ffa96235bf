"""The physics seam: N ≥ 1 simulations of one MuJoCo model behind (N, ·) state arrays.

Everything above this module (the env core, the tasks, the envs, the controllers) reads and writes
the simulations only through the arrays and methods of a physics object:

- ``qpos``, ``qvel``, ``ctrl``: live (N, nq), (N, nv), (N, nu) arrays (writes go to the simulation);
- ``time`` (N,) and ``warnings`` (N, 3), live counts of MuJoCo's bad-state warnings (bad qpos, qvel,
  qacc: a step that raised one diverged);
- ``output(name)``: a live (N, ...) view of a derived field (``site_xpos``, ``site_xquat``, ``cvel``,
  ``subtree_com``), current after ``step(..., kinematics=True)`` or ``forward``;
- ``expand(name)``: a writable (N, ...) per-simulation model field (payload, friction) and
  ``set_const(ids)`` after a change of mass (``mj_setConst``);
- ``step(ids, nstep, kinematics)``, ``reset(ids, qpos)``, ``forward(ids)``, ``get_data(i, into)``;
- ``sync()``: bring the arrays that are copies rather than views (one MjData's ``time``) up to date
  with the simulations, after a change made to them from outside (the env core calls it before a step).

Two backends: :class:`BatchPhysics` on ``mujoco.batch`` (the vector envs: one call steps every
simulation, on several threads) and :class:`DataPhysics`, one ``MjData`` (the single env, N = 1: its
``env.unwrapped.data`` stays the live MjData that Gymnasium's MuJoCo envs expose). A GPU backend (MuJoCo
Warp) would be a third class with these members; nothing above this module would change.
"""

from __future__ import annotations

from typing import Any

import mujoco
import mujoco.batch
import numpy as np

__all__ = ["BatchPhysics", "DataPhysics", "make_physics"]

_BAD = sorted(int(w) for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                               mujoco.mjtWarning.mjWARN_BADQACC))
# the three are consecutive: one basic slice of the warning counters serves every step
_BAD_SLICE = slice(_BAD[0], _BAD[-1] + 1)
assert list(range(_BAD_SLICE.start, _BAD_SLICE.stop)) == _BAD
_STAGE_NONE, _STAGE_VEL = int(mujoco.mjtStage.mjSTAGE_NONE), int(mujoco.mjtStage.mjSTAGE_VEL)


class BatchPhysics:
    """N simulations on ``mujoco.batch`` (persistent), stepped in one call on ``nthread`` threads."""

    def __init__(self, model: mujoco.MjModel, n: int, nthread: int = 1) -> None:
        self.model, self.n = model, int(n)
        self.batch = b = mujoco.batch.Batch(model, self.n, nthread=int(nthread), persistent=True)
        self.qpos, self.qvel, self.ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
        self._time = b.bind("time")
        self.warnings = b.warning[:, _BAD_SLICE, 1]  # a view: it sees every step's counts

    @property
    def nthread(self) -> int:
        return self.batch.nthread

    @property
    def time(self) -> np.ndarray:
        return self._time

    def sync(self) -> None:
        """Nothing to do: every array is a view of the batch."""

    def output(self, name: str) -> np.ndarray:
        return self.batch.bind(name)

    def expand(self, name: str) -> np.ndarray:
        return self.batch.expand(name)

    def set_const(self, ids: np.ndarray) -> None:
        self.batch.set_const(ids)

    def step(self, ids: np.ndarray | None, nstep: int, kinematics: bool = False) -> None:
        self.batch.step(ids=ids, nstep=nstep, stage=_STAGE_VEL if kinematics else _STAGE_NONE)

    def reset(self, ids: np.ndarray, qpos: np.ndarray) -> None:
        self.batch.reset(ids=ids, stage=_STAGE_NONE)
        self.qpos[ids] = qpos
        self.batch.forward(ids=ids)

    def forward(self, ids: np.ndarray, kinematics_only: bool = False) -> None:
        self.batch.forward(ids=ids, stage=_STAGE_VEL) if kinematics_only else self.batch.forward(ids=ids)

    def get_data(self, i: int, into: mujoco.MjData | None = None) -> mujoco.MjData:
        return self.batch.get_data(i, into)


class DataPhysics:
    """One simulation (N = 1) on an ``MjData``; the (1, ·) arrays are views of its fields."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData | None = None) -> None:
        self.model, self.n = model, 1
        self.data = d = mujoco.MjData(model) if data is None else data
        self.qpos, self.qvel, self.ctrl = d.qpos[None], d.qvel[None], d.ctrl[None]
        self.warnings = d.warning.number[None, _BAD_SLICE]  # a live view of MuJoCo's warning counters
        self.nthread = 1
        self.time = np.array([d.time])
        """(1,): the simulation's time (MjData's is a number, not an array to view), rewritten after each
        step, reset and forward of this object and by :meth:`sync`."""

    def sync(self) -> None:
        """The time array read again from the MjData (changed from outside, e.g. by ``mj_step`` on it)."""
        self.time[0] = self.data.time

    def output(self, name: str) -> np.ndarray:
        return getattr(self.data, name)[None]

    def expand(self, name: str) -> np.ndarray:
        return getattr(self.model, name)[None]  # the model is this simulation's own

    def set_const(self, ids: np.ndarray) -> None:
        if len(ids):
            mujoco.mj_setConst(self.model, self.data)

    def step(self, ids: np.ndarray | None, nstep: int, kinematics: bool = False) -> None:
        if ids is not None and not len(ids):
            return
        m, d = self.model, self.data
        mujoco.mj_step(m, d, nstep=nstep)
        self.time[0] = d.time
        if kinematics:  # what BatchPhysics's stage VEL makes current and the tasks read
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_comVel(m, d)

    def reset(self, ids: np.ndarray, qpos: np.ndarray) -> None:
        if len(ids):
            mujoco.mj_resetData(self.model, self.data)
            self.data.qpos[:] = qpos[0]
            mujoco.mj_forward(self.model, self.data)
            self.time[0] = self.data.time

    def forward(self, ids: np.ndarray, kinematics_only: bool = False) -> None:
        if len(ids):
            m, d = self.model, self.data
            if kinematics_only:
                mujoco.mj_kinematics(m, d)
                mujoco.mj_comPos(m, d)
                mujoco.mj_comVel(m, d)
            else:
                mujoco.mj_forward(m, d)
            self.time[0] = d.time

    def get_data(self, i: int, into: mujoco.MjData | None = None) -> mujoco.MjData:
        return self.data


def make_physics(model: mujoco.MjModel, n: int, backend: str = "batch", nthread: int = 1,
                 data: mujoco.MjData | None = None) -> Any:
    """``"batch"``: :class:`BatchPhysics`; ``"data"``: :class:`DataPhysics` (N = 1, on ``data`` if given)."""
    if backend == "data":
        if n != 1:
            raise ValueError(f"the MjData backend runs one simulation, not {n}")
        return DataPhysics(model, data)
    if backend == "batch":
        return BatchPhysics(model, n, nthread)
    raise ValueError(f"unknown physics backend {backend!r}; valid: batch, data")
