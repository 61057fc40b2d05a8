"""The plant's per-tick work, compiled: the drives' write and ``mj_step`` at its address.

:func:`drive_write` is :meth:`hqp_bench.model.drives.Drives.write` in one call: the command's
finiteness and length, the saturation clip, the ``saturated`` flags, the reflexes' checks
(torque rate, velocity, acceleration, jerk: :func:`_checks`, also :func:`drive_checks` alone,
:meth:`~hqp_bench.model.drives.Drives.command`) and the actuators' ``ctrl``. The drives'
state machine, the events and the reflex's report stay in Python; the kernel answers with a
code (``codes.DRIVE_*``) and keeps the numbers the checks need in two tables the
:class:`~hqp_bench.model.drives.Drives` own:

* ``fw`` (float64, ``DRIVE_F_BOUND + checks`` rows x n joints): ``DRIVE_F_LO`` / ``DRIVE_F_HI``
  the saturation, ``DRIVE_F_PREV`` the last command applied, ``DRIVE_F_ACC_PREV`` the
  acceleration at it, ``DRIVE_F_DIFF`` the compared quantity of the last check (``|Δτ|``,
  ``|q̇|``, ``|q̈|``, ``|Δq̈|``: after a trip, the tripping check's), then one row per check,
  its per-tick bound;
* ``iw`` (int64): ``DRIVE_I_STATE`` (``DRIVE_WAITING`` for the first command,
  ``DRIVE_ENABLED``, ``DRIVE_REFUSING``), ``DRIVE_I_TICKS`` the commands taken,
  ``DRIVE_I_CHECKS`` how many checks, ``DRIVE_I_JOINT`` the joint a trip names, and from
  ``DRIVE_I_KIND`` on each check's kind (``DRIVE_KIND_*``), in the order they are checked.

:func:`plant_step` is ``mj_step`` called at its address with the plant's handles (the model
and data of :func:`hqp_bench.kernels.mujoco_c.handles`): the same C function the bindings
call, without their conversion of the arguments.
"""

from __future__ import annotations

import math

from numba import njit

from hqp_bench.kernels.build import require_keyed_cache
from hqp_bench.kernels.codes import (DRIVE_APPLIED, DRIVE_BAD_INPUT, DRIVE_ENABLED,
                                     DRIVE_F_ACC_PREV, DRIVE_F_BOUND, DRIVE_F_DIFF, DRIVE_F_HI,
                                     DRIVE_F_LO, DRIVE_F_PREV, DRIVE_I_CHECKS, DRIVE_I_JOINT,
                                     DRIVE_I_KIND, DRIVE_I_STATE, DRIVE_I_TICKS,
                                     DRIVE_KIND_ACCELERATION, DRIVE_KIND_JERK,
                                     DRIVE_KIND_TORQUE_RATE, DRIVE_KIND_VELOCITY, DRIVE_REFUSED,
                                     DRIVE_REFUSING, DRIVE_TRIP, DRIVE_WAITING, DRIVE_ENABLING)
from hqp_bench.kernels.mujoco_calls import _step

require_keyed_cache(__name__)  # (cached under the build key: imported through build.load)


@njit(cache=True, _nrt=False)
def _argmax_ratio(diff, bound):
    """``numpy.argmax(diff / bound)``: the first largest ratio, or the first NaN one."""
    j = 0
    best = diff[0] / bound[0]
    if best != best:
        return 0
    for i in range(1, diff.shape[0]):
        r = diff[i] / bound[i]
        if not r <= best:  # larger, or NaN (which numpy's argmax returns at once)
            best = r
            j = i
            if r != r:
                break
    return j


@njit(cache=True, _nrt=False)
def _checks(tau, qd, qacc, fw, iw):
    """The drives' answer to the command ``tau`` with the velocity ``qd`` and the last tick's
    acceleration ``qacc`` (all of n entries, checked by the callers): ``DRIVE_ENABLING`` for
    the first command (it enables the drives: nothing to compare with), ``DRIVE_REFUSED``
    after a trip, ``DRIVE_TRIP + k`` when check ``k`` trips now (its joint in
    ``iw[DRIVE_I_JOINT]``, the compared values in ``fw[DRIVE_F_DIFF]``), else
    ``DRIVE_APPLIED``. The checks run in their order; a check trips when one joint's value
    exceeds its bound, and names the joint of the largest value / bound."""
    n = tau.shape[0]
    state = iw[DRIVE_I_STATE]
    prev = fw[DRIVE_F_PREV]
    acc_prev = fw[DRIVE_F_ACC_PREV]
    if state == DRIVE_WAITING:
        for i in range(n):
            prev[i] = tau[i]
            acc_prev[i] = qacc[i]
        iw[DRIVE_I_STATE] = DRIVE_ENABLED
        iw[DRIVE_I_TICKS] = 1
        return DRIVE_ENABLING
    if state != DRIVE_ENABLED:
        return DRIVE_REFUSED
    diff = fw[DRIVE_F_DIFF]
    for k in range(iw[DRIVE_I_CHECKS]):
        kind = iw[DRIVE_I_KIND + k]
        if kind == DRIVE_KIND_JERK and iw[DRIVE_I_TICKS] < 2:
            continue  # no acceleration before the first step
        bound = fw[DRIVE_F_BOUND + k]
        over = False
        for i in range(n):
            if kind == DRIVE_KIND_TORQUE_RATE:
                v = tau[i] - prev[i]
            elif kind == DRIVE_KIND_VELOCITY:
                v = qd[i]
            elif kind == DRIVE_KIND_ACCELERATION:
                v = qacc[i]
            else:  # jerk: the change of the acceleration over the last tick
                v = qacc[i] - acc_prev[i]
            v = abs(v)
            diff[i] = v
            if v > bound[i]:
                over = True
        if over:
            iw[DRIVE_I_JOINT] = _argmax_ratio(diff, bound)
            iw[DRIVE_I_STATE] = DRIVE_REFUSING
            return DRIVE_TRIP + k
    for i in range(n):
        prev[i] = tau[i]
        acc_prev[i] = qacc[i]
    iw[DRIVE_I_TICKS] += 1
    return DRIVE_APPLIED


@njit(cache=True, _nrt=False)
def drive_checks(tau, qd, qacc, fw, iw):
    """:func:`_checks` alone (``Drives.command``); ``DRIVE_BAD_INPUT`` when a vector has not
    the drives' n entries or the tables not their layout (nothing changed)."""
    n = fw.shape[1]
    if tau.shape[0] != n or qd.shape[0] != n or qacc.shape[0] != n \
            or iw.shape[0] < DRIVE_I_KIND + iw[DRIVE_I_CHECKS] \
            or fw.shape[0] < DRIVE_F_BOUND + iw[DRIVE_I_CHECKS]:
        return DRIVE_BAD_INPUT
    return _checks(tau, qd, qacc, fw, iw)


@njit(cache=True, _nrt=False)
def drive_write(tau, qd, qacc, fw, iw, applied, saturated, ctrl):
    """A tick's write (``Drives.write``): ``DRIVE_BAD_INPUT``, having changed nothing, when
    ``tau`` has not n finite entries; else the checks' code (:func:`_checks`), with
    ``applied`` the command clipped at ``[fw[DRIVE_F_LO], fw[DRIVE_F_HI]]`` and ``saturated``
    where that changed it, both 0 / False when the drives do not apply it, and ``ctrl`` (the
    actuators' controls) ``applied``."""
    n = fw.shape[1]
    if tau.shape[0] != n or qd.shape[0] != n or qacc.shape[0] != n or applied.shape[0] != n \
            or saturated.shape[0] != n or ctrl.shape[0] != n \
            or iw.shape[0] < DRIVE_I_KIND + iw[DRIVE_I_CHECKS] \
            or fw.shape[0] < DRIVE_F_BOUND + iw[DRIVE_I_CHECKS]:
        return DRIVE_BAD_INPUT
    for i in range(n):
        if not math.isfinite(tau[i]):
            return DRIVE_BAD_INPUT
    code = _checks(tau, qd, qacc, fw, iw)
    if code == DRIVE_APPLIED or code == DRIVE_ENABLING:
        lo = fw[DRIVE_F_LO]
        hi = fw[DRIVE_F_HI]
        for i in range(n):
            x = tau[i]
            v = x if x <= hi[i] else hi[i]  # (numpy's minimum, then maximum)
            v = v if v >= lo[i] else lo[i]
            applied[i] = v
            saturated[i] = v != x
            ctrl[i] = v
    else:  # refused: no motor torque
        for i in range(n):
            applied[i] = 0.0
            saturated[i] = False
            ctrl[i] = 0.0
    return code


@njit(cache=True, _nrt=False)
def plant_step(at, hd):
    """``mj_step`` of the model and data ``hd`` (``[mjModel*, mjData*, nv]``) at its address
    in ``at`` (:data:`hqp_bench.kernels.build.mujoco_at`)."""
    _step(at, (hd[0], hd[1]))


__all__ = ["drive_checks", "drive_write", "plant_step"]
