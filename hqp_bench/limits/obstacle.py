"""Obstacle avoidance (paper eqs. 23-24): one row per close (link geom, obstacle) pair.

For a pair at distance d (``mj_geomDistance``; witness points p_link, p_obs), with
``u_c = (p_link - p_obs)/|...|`` and J_i the translational Jacobian of the link's witness point
(a point fixed in the link), the row is

    u_cᵀ (J_i q̈ + J̇_i q̇)  >=  kp((d_ref + α_c) - d) - kv ḋ,      ḋ = u_cᵀ J_i q̇

i.e. a lower bound on the distance acceleration d̈ ≈ u_cᵀ (J_i q̈ + J̇_i q̇) (the rotation of
u_c and the sliding of the witness points are second order and neglected). Activation: 0 at
d = d_ref + α_c, rising (smoothstep) to 1 at d = d_ref.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from operator import itemgetter
from typing import ClassVar

import mujoco
import numpy as np

from hqp_bench.model.robot import RobotModel
from hqp_bench.kernels.build import mujoco_at
from hqp_bench.spec_base import DampingGain, NonNeg, Positive, Stiffness, SpecProblem, unknown
from hqp_bench.limits.avoidance import (AvoidanceContext, AvoidanceKindSpec, AvoidanceRow,
                                       AvoidanceSource, Hysteresis, activation_ramp,
                                       register_avoidance_kind)


_SPHERE, _CAPSULE = int(mujoco.mjtGeom.mjGEOM_SPHERE), int(mujoco.mjtGeom.mjGEOM_CAPSULE)


def geom_name(model: mujoco.MjModel, g: int) -> str:
    return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"


class ObstacleAvoidance(AvoidanceSource):
    """Eq. (23)-(24) rows for every (arm geom, obstacle geom) pair closer than d_ref + α_c."""

    name = "obstacles"

    def __init__(self, robot: RobotModel, obstacles: Sequence[str], links: Sequence[str] | None = None,
                 d_ref: float = 0.15, alpha: float = 0.05, kp: float = 400.0, kv: float = 40.0,
                 hysteresis: float = 0.1, abrupt: bool = False, enabled: bool = True) -> None:
        m = robot.model
        self.enabled = enabled  # False: only measure distances (the "without avoidance" runs)
        self.robot = robot
        ids = [_geom_id(m, name, "obstacle") for name in obstacles]
        self.obstacles = np.array(ids, dtype=int)
        if links is None:  # every geom on a moving body (a body with a joint in its chain)
            arm = [g for g in range(m.ngeom) if _moves(m, int(m.geom_bodyid[g]))]
        else:
            arm = [_geom_id(m, name, "link") for name in links]
        self.links = np.array(sorted(set(arm) - set(ids)), dtype=int)
        if d_ref <= 0 or alpha <= 0:
            raise ValueError("obstacles: d_ref and alpha must be positive")
        self.d_ref, self.alpha = float(d_ref), float(alpha)
        self.kp, self.kv = float(kp), float(kv)
        self.abrupt = abrupt
        self._hyst = Hysteresis(hysteresis)
        self._fromto = np.zeros(6)
        self._jac = np.zeros((3, robot.n))
        self._jacdot = np.zeros((3, robot.n))
        self.min_distance = np.inf
        self._names = {int(g): geom_name(m, int(g)) for g in np.concatenate([self.links, self.obstacles])}
        # Per pair, fixed: the row key and the link's body (not rebuilt every tick).
        self._keys = {(int(g), int(o)): f"obstacle:{self._names[int(g)]}:{self._names[int(o)]}"
                      for g in self.links for o in self.obstacles}
        self._link_body = {int(g): int(m.geom_bodyid[g]) for g in self.links}
        self._link_list = [int(g) for g in self.links]
        self._bound = np.zeros((self.obstacles.size, self.links.size))
        self._order = np.zeros(self._bound.size, dtype=np.int64)
        # Only spheres and capsules: the compiled core takes the exact distances too. Another
        # geom's distance (convex collision) allocates from MuJoCo's arena, which can run out,
        # and a MuJoCo error inside a kernel call would end the process (through the bindings
        # it is an exception).
        self._primitive = all(int(m.geom_type[g]) in (_SPHERE, _CAPSULE)
                              for g in np.concatenate([self.links, self.obstacles]))
        # per pair taken, in the order taken: its exact distance and witness points
        self._pair_dist = np.zeros(self._bound.size)
        self._pair_fromto = np.zeros((self._bound.size, 6))
        # the compiled pair bounds (hqp_bench.kernels.rows) when the compiled core is in use
        self.kernel = None  # set by use_compiled()
        self._geoms: tuple | None = None  # (data, views of the geoms' data) for the kernel
        # every (link, obstacle, key) in (obstacle, link) order: the pair index of rows()
        self._pairs = [(g, int(o), self._keys[(g, int(o))]) for o in self.obstacles
                       for g in self._link_list]
        self._pair_index = {key: i for i, (_, _, key) in enumerate(self._pairs)}

    def distance(self, link: int, obstacle: int, distmax: float) -> tuple[float, np.ndarray, np.ndarray]:
        """Distance and witness points (on the link, on the obstacle)."""
        d = self._distance(int(link), int(obstacle), distmax)
        return d, self._fromto[:3].copy(), self._fromto[3:].copy()

    def _distance(self, link: int, obstacle: int, distmax: float) -> float:
        """Distance only; the witness points are left in ``self._fromto`` (link, obstacle)."""
        return mujoco.mj_geomDistance(self.robot.model, self.robot.data, link, obstacle,
                                      distmax, self._fromto)

    def rows(self, robot: RobotModel, t: float) -> list[AvoidanceRow]:
        m, d = robot.model, robot.data
        reach = self.d_ref + self.alpha
        distmax = reach * (1.0 + self._hyst.margin) + 0.05
        # beyond this distance a pair is no row (absent, or removed by the hysteresis)
        row_reach = reach + self._hyst.margin * self.alpha
        # A lower bound of every pair's distance, (obstacle, link), and the pairs closest bound
        # first; then the exact distances of those that can matter, into
        # self._pair_dist[:checked], their witness points into self._pair_fromto[:checked], and
        # the smallest of them
        if self.kernel is not None and self._primitive:  # both in one call
            bound, order = self._bound, self._order
            checked, dmin = self.kernel.close_pairs(
                mujoco_at, robot.handles, self.links, self.obstacles, *self._geom_arrays(m, d),
                1e-6, bound, order, distmax, row_reach, bound.size, self._pair_dist,
                self._pair_fromto)
        else:
            bound, order = self._bounds(m, d)
            checked, dmin = self._exact_distances(m, d, bound, order, distmax, row_reach)
        pairs = self._pairs
        fromto = self._pair_fromto
        order = order[:checked].tolist()
        dists = self._pair_dist[:checked].tolist()
        hyst = self._hyst
        found = []  # (pair index, distance, depth, witness points) of the pairs that are rows
        if self.enabled:
            for k in range(checked):
                dist = dists[k]
                u = (reach - dist) / self.alpha  # depth into the activation band
                if hyst.update(pairs[order[k]][2], u):
                    found.append((order[k], dist, u, fromto[k]))
        # a pair held by the hysteresis but not looked at (every held pair looked at is in found)
        if self.enabled and len(hyst.present) > len(found) and checked < bound.size:
            seen = set(order)
            for key in [k for k in hyst.present if self._pair_index[k] not in seen]:
                hyst.update(key, -math.inf)  # a pair not looked at is beyond row_reach
        out = []
        if len(found) > 1:
            found.sort(key=itemgetter(0))  # rows in (obstacle, link) order
        xpos = d.geom_xpos if found else None
        for idx, dist, u, ft in found:
            g, o, key = pairs[idx]
            J, dd, jdqd = self._row(robot, self._link_body[g], ft, xpos[g], xpos[o], robot.qd)
            lower = self.kp * (reach - dist) - self.kv * dd
            beta = 1.0 if self.abrupt else activation_ramp(u)
            out.append(AvoidanceRow(key, J, jdqd, lower, np.inf, beta))
        self.min_distance = dmin
        if self.min_distance == math.inf and self.obstacles.size and self.links.size:
            self.min_distance = self._far_distance()
        return out

    def use_compiled(self, kernel) -> None:
        self.kernel = kernel

    def _exact_distances(self, m: mujoco.MjModel, d: mujoco.MjData, bound: np.ndarray,
                         order: np.ndarray, distmax: float,
                         row_reach: float) -> tuple[int, float]:
        """MuJoCo's distances (``mj_geomDistance``) and witness points of the pairs in
        ``order``, into ``self._pair_dist`` and ``self._pair_fromto``, until the next lower
        bound is at least ``distmax``, or beyond both the smallest distance so far and
        ``row_reach``: the pairs left can change neither. Returns how many were taken and the
        smallest of their distances (inf for none; a NaN distance is no minimum). (The
        compiled core's ``close_pairs`` does the same from the kernel.)"""
        flat = bound.ravel()
        dmin = math.inf
        for k, idx in enumerate(order.tolist()):
            lb = flat[idx]
            if lb >= distmax or (lb > dmin and lb > row_reach):
                return k, dmin
            g, o, _ = self._pairs[idx]
            dist = mujoco.mj_geomDistance(m, d, g, o, distmax, self._pair_fromto[k])
            self._pair_dist[k] = dist
            if dist < dmin:
                dmin = dist
        return len(order), dmin

    def _row(self, robot: RobotModel, body: int, fromto: np.ndarray, x_link: np.ndarray,
             x_obs: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, float, float]:
        """A pair's row from its witness points, the link's a point fixed in ``body``:
        ``(J, ḋ, J̇q̇) = (u_cᵀ J_i, u_cᵀ J_i q̇, u_cᵀ J̇_i q̇)`` with ``J_i`` the translational
        Jacobian of the link's point and ``u_c`` the unit vector obstacle → link, along the
        centre line for touching or penetrating geoms."""
        if self.kernel is not None:  # J_i and J̇_i (mj_jac, mj_jacDot) taken by the kernel
            J = np.empty(qd.shape[0])
            dd, jdqd = self.kernel.pair_row(mujoco_at, robot.handles, body, fromto, x_link,
                                            x_obs, self._jac, self._jacdot, qd, J)
            return J, dd, jdqd
        p_link = fromto[:3]
        mujoco.mj_jac(robot.model, robot.data, self._jac, None, p_link, body)
        mujoco.mj_jacDot(robot.model, robot.data, self._jacdot, None, p_link, body)
        diff = fromto[:3] - fromto[3:]
        norm = math.sqrt(diff @ diff)
        if norm < 1e-9:  # touching or penetrating: push along the centre line
            diff = x_link - x_obs
            norm = math.sqrt(diff @ diff) or 1.0
        uc = diff / norm
        J = uc @ self._jac
        return J, float(J @ qd), float(uc @ (self._jacdot @ qd))

    def _bounds(self, m: mujoco.MjModel, d: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """Lower bounds of the pairs' distances, (obstacle, link), and the flat pair indices
        sorted by them (stable; a NaN bound first, so that such a pair is looked at): the
        capsule and sphere distances from the compiled core when it is loaded (exact up to
        rounding; 1e-6 m taken off), else those of the bounding spheres."""
        out = self._bound
        if self.kernel is not None:
            # (close_pairs taking no exact distance)
            self.kernel.close_pairs(mujoco_at, self.robot.handles, self.links, self.obstacles,
                                    *self._geom_arrays(m, d), 1e-6, out, self._order, 0.0, 0.0, 0,
                                    self._pair_dist, self._pair_fromto)
            return out, self._order
        xpos, rb = d.geom_xpos, m.geom_rbound
        delta = xpos[self.links][None, :, :] - xpos[self.obstacles][:, None, :]
        np.subtract(np.sqrt(np.einsum("oij,oij->oi", delta, delta)) - rb[self.links][None, :],
                    rb[self.obstacles][:, None], out=out)
        flat = out.ravel()
        return out, np.argsort(np.where(np.isnan(flat), -np.inf, flat), kind="stable")

    def _geom_arrays(self, m: mujoco.MjModel, d: mujoco.MjData) -> tuple:
        """The compiled bounds' view of the geoms: (types, sphere, capsule, sizes, positions,
        rotations, bounding radii), the views kept (MjModel and MjData build new ones at every
        attribute access)."""
        geoms = self._geoms
        if geoms is None or geoms[0] is not d:
            geoms = self._geoms = (d, (m.geom_type, _SPHERE, _CAPSULE, m.geom_size, d.geom_xpos,
                                       d.geom_xmat, m.geom_rbound))
        return geoms[1]

    def _far_distance(self, candidates: int = 3) -> float:
        """Minimum distance when every pair is beyond the pre-filter (diagnostics only): the
        exact distance of the few pairs whose bounding spheres are closest."""
        d, rb = self.robot.data.geom_xpos, self.robot.model.geom_rbound
        pairs = [(float(np.linalg.norm(d[g] - d[o]) - rb[g] - rb[o]), int(g), int(o))
                 for o in self.obstacles for g in self.links]
        pairs.sort()
        return min(self.distance(g, o, 10.0)[0] for _, g, o in pairs[:candidates])


def _geom_id(m: mujoco.MjModel, name: str, what: str) -> int:
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
    if g < 0:
        raise KeyError(f"{what} geom {name!r} is not in the model")
    return g


def _moves(m: mujoco.MjModel, body: int) -> bool:
    """True if the body is moved by some joint (it or an ancestor has degrees of freedom)."""
    while body > 0:
        if m.body_jntnum[body] > 0:
            return True
        body = int(m.body_parentid[body])
    return False


@register_avoidance_kind
class ObstacleAvoidanceSpec(AvoidanceKindSpec):
    """``avoidance.obstacles``: eqs. (23)-(24) between the arm geoms (``links``) and every
    scenario obstacle. Without it (or disabled) the distances are still measured."""

    key: ClassVar[str] = "obstacles"

    d_ref: Positive = 0.15
    alpha: Positive = 0.05
    kp: Stiffness = 400.0
    kv: DampingGain = 40.0
    hysteresis: NonNeg = 0.1
    links: list[str] | None = None  # None: every geom on a moving body

    def check(self, ctx: AvoidanceContext) -> None:
        if not self.enabled:
            return
        if not ctx.obstacles:
            raise SpecProblem((), "obstacle avoidance is enabled but the scenario has no "
                              "obstacles (add some or set enabled: false)")
        if self.links is not None:
            m = ctx.model
            geoms = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in range(m.ngeom)]
            moving = {geoms[g] for g in range(m.ngeom) if _moves(m, int(m.geom_bodyid[g]))}
            for k, name in enumerate(self.links):
                if name not in geoms or name in ctx.obstacles:
                    arm = [g for g in geoms if g in moving]
                    raise SpecProblem(("links", k), unknown("arm geom", name, arm))
                if name not in moving:
                    raise SpecProblem(("links", k), f"geom {name!r} is not on a moving body")
            if not self.links:
                raise SpecProblem(("links",), "must not be empty (null: every arm geom)")

    def make(self, ctx: AvoidanceContext) -> list[ObstacleAvoidance]:
        if not ctx.obstacles:
            return []
        if not self.enabled:
            return self.make_absent(ctx)
        return [ObstacleAvoidance(ctx.robot, list(ctx.obstacles), links=self.links, d_ref=self.d_ref,
                                  alpha=self.alpha, kp=self.kp, kv=self.kv,
                                  hysteresis=self.hysteresis, abrupt=ctx.abrupt)]

    @classmethod
    def make_absent(cls, ctx: AvoidanceContext) -> list[ObstacleAvoidance]:
        """Avoidance off: still measure the distances (the "without avoidance" runs)."""
        return [ObstacleAvoidance(ctx.robot, list(ctx.obstacles), enabled=False)] if ctx.obstacles else []
