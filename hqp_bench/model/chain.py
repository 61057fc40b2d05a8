"""Serial n-DoF torque-controlled chains as MJCF, for the scaling benchmark (issue 18).

``chain_mjcf(n)`` writes a fixed-base chain of ``n`` hinge joints with Panda-like links: the
Panda's alternation of joint axes (odd joints twist about the link's own axis like Panda
joints 1, 3, 5, 7; even joints bend about a perpendicular axis like joints 2, 4, 6), its joint
ranges, damping and armature classes, Panda-sized links (0.15 m, 3 kg at the base tapering to
1.2 kg at the tip), the Panda's 0.73 kg hand with an ``ee`` site at the flange, joints
``joint1 .. jointN`` with one motor each and a ``ready`` keyframe. For n = 7 it is a 7-DoF arm
of the Panda's size and mass (≈ 1.25 m long, 15.4 kg), not the Panda's exact kinematics.

Design choices (see ``docs/performance.md``, "Bigger arms"):

* **Torque limits** are sized from the chain itself: 2 × the largest static gravity torque
  the joint can ever see (the outboard chain stretched horizontally) plus 12 Nm (the Panda's
  wrist limit) for the dynamics, rounded up to 1 Nm. For n = 7 that gives 155 Nm at joint 1
  and 17 Nm at joint 7 (Panda: 87 and 12). With 1.5 × gravity and no reserve the distal
  joints of the 28-DoF chain saturated in the swap scenario's offset cascades.
* **No self-collision.** Links collide with the floor and with scenario obstacles (contype 1,
  conaffinity 2; the floor contype 2, conaffinity 1; obstacles 1/1) but not with each other:
  a long chain's curled poses would need a per-pair exclusion list, and none of the scaling
  scenarios relies on self-contact.
* **ready** curls the chain forward: every bend joint turns by the same angle (0.85 π in
  total), every twist joint by ±0.25 rad (alternating), so that the chain is not planar and
  the end effector is away from singular configurations.

The generated files ``models/chain7.xml``, ``chain14.xml``, ``chain28.xml`` are committed (the
scenarios in ``scenarios/scaling/`` name them by path, and the viewer loads them like any
model); ``python -m hqp_bench.model.chain`` regenerates them, and a test checks that the committed
files are exactly what this module writes.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from hqp_bench.resources import models_dir

MODELS_DIR = models_dir()
SHIPPED = (7, 14, 28)

LINK_LENGTH = 0.15  # m, every link (Panda: 0.08-0.38 m between joint axes)
BASE_HEIGHT = 0.2  # m, the first joint above the floor (Panda: 0.333)
MASS_BASE, MASS_TIP = 3.0, 1.2  # kg, linear taper along the chain (Panda: 0.6-5 kg)
RADIUS_BASE, RADIUS_TIP = 0.06, 0.04  # m, capsule radius (Panda: 0.045-0.075)
HAND_MASS = 0.73  # kg, the Panda's hand, CoM 0.03 m beyond the flange
HAND_COM = 0.03
TORQUE_MARGIN = 2.0  # limit = margin × worst static gravity torque + reserve
TORQUE_RESERVE = 12.0  # Nm, the Panda's wrist limit, for the dynamics
TWIST_RANGE = 2.8973  # rad, Panda joints 1, 3, 5, 7
BEND_RANGE = 1.7628  # rad, Panda joint 2
READY_CURL = 1.2 * math.pi  # rad, total turn of the bend joints in the ready pose
READY_TILT = 0.25 * math.pi  # rad, taken off the first bend: the chain leans back, then curls
READY_TWIST = 0.25  # rad, alternating sign
GRAVITY = 9.81


def _taper(k: int, n: int, base: float, tip: float) -> float:
    """Value at link k (1-based) of a linear taper from ``base`` (link 1) to ``tip`` (link n)."""
    return base if n == 1 else base + (tip - base) * (k - 1) / (n - 1)


def link_masses(n: int) -> np.ndarray:
    """Mass (kg) of links 1..n."""
    return np.array([_taper(k, n, MASS_BASE, MASS_TIP) for k in range(1, n + 1)])


def torque_limits(n: int) -> np.ndarray:
    """Per-joint limit (Nm): :data:`TORQUE_MARGIN` × the static gravity torque of the outboard
    chain stretched horizontally (every link's CoM at the middle of the link, the hand's CoM
    beyond the flange) plus :data:`TORQUE_RESERVE`, rounded up to 1 Nm."""
    m = link_masses(n)
    out = np.empty(n)
    for k in range(n):  # joint k+1 sits at the start of link k+1
        arms = (np.arange(k, n) - k + 0.5) * LINK_LENGTH
        tau = GRAVITY * (m[k:] @ arms + HAND_MASS * ((n - k) * LINK_LENGTH + HAND_COM))
        out[k] = math.ceil(TORQUE_MARGIN * tau + TORQUE_RESERVE)
    return out


def ready_pose(n: int) -> np.ndarray:
    """The ``ready`` keyframe (rad): the bends share :data:`READY_CURL` (the first one less
    :data:`READY_TILT`), the twists after joint 1 alternate ±:data:`READY_TWIST`."""
    q = np.zeros(n)
    bends = [k for k in range(n) if k % 2 == 1]
    for k in range(n):
        if k % 2 == 1:
            q[k] = READY_CURL / len(bends) - (READY_TILT if k == bends[0] else 0.0)
        elif k > 0:
            q[k] = READY_TWIST * (1 if (k // 2) % 2 else -1)
    return q


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def chain_mjcf(n: int) -> str:
    """The MJCF text of the n-DoF chain (deterministic: the same n gives the same bytes)."""
    if isinstance(n, bool) or int(n) != n or n < 2:
        raise ValueError(f"chain: n must be an integer >= 2, got {n!r}")
    n = int(n)
    masses = link_masses(n)
    tau = torque_limits(n)
    big = math.ceil(4 * n / 7)  # the Panda's first four of seven joints are the big drives
    ell = LINK_LENGTH
    lines = [
        f"<!-- Generated by hqp_bench/model/chain.py (python -m hqp_bench.model.chain): a serial {n}-DoF",
        "     torque-controlled chain with Panda-like links for the scaling benchmark. Do not edit;",
        "     change the generator and regenerate. Odd joints twist about the link axis (z), even",
        "     joints bend about y; torque limits = 2 x the worst static gravity torque + 12 Nm. -->",
        f'<mujoco model="chain{n}">',
        '  <compiler angle="radian" autolimits="true"/>',
        '  <option timestep="0.0005" integrator="implicitfast" gravity="0 0 -9.81"/>',
        "  <default>",
        '    <joint type="hinge" limited="true" frictionloss="0"/>',
        '    <geom type="capsule" contype="1" conaffinity="2" condim="3" rgba="0.92 0.92 0.95 1"/>',
        '    <motor gear="1" ctrllimited="true"/>',
        '    <default class="big"><joint damping="0.2" armature="0.1"/></default>',
        '    <default class="small"><joint damping="0.1" armature="0.05"/></default>',
        "  </default>",
        "  <worldbody>",
        '    <light name="top" pos="0 0 4" dir="0 0 -1" directional="true"/>',
        '    <geom name="floor" type="plane" size="6 6 0.05" contype="2" conaffinity="1" '
        'rgba="0.35 0.38 0.42 1"/>',
        '    <body name="link0">',
        f'      <geom name="link0_c0" fromto="0 0 0.02 0 0 {_fmt(BASE_HEIGHT - 0.04)}" size="0.08" '
        'contype="1" conaffinity="1" rgba="0.3 0.3 0.32 1"/>',
    ]
    indent = "      "
    for k in range(1, n + 1):
        r = _taper(k, n, RADIUS_BASE, RADIUS_TIP)
        m = masses[k - 1]
        # solid cylinder about its CoM; CoM slightly off the axis (as on every real link)
        ixx = m * (3 * r * r + ell * ell) / 12.0
        izz = m * r * r / 2.0
        sign = 1 if k % 2 else -1
        com = (0.004 * sign, 0.003, ell / 2)
        pos = f"0 0 {_fmt(BASE_HEIGHT)}" if k == 1 else f"0 0 {_fmt(ell)}"
        axis = "0 0 1" if k % 2 else "0 1 0"
        rng = TWIST_RANGE if k % 2 else BEND_RANGE
        cls = "big" if k <= big else "small"
        lines += [
            f'{indent}<body name="link{k}" pos="{pos}">',
            f'{indent}  <joint name="joint{k}" class="{cls}" axis="{axis}" '
            f'range="{_fmt(-rng)} {_fmt(rng)}"/>',
            f'{indent}  <inertial pos="{_fmt(com[0])} {_fmt(com[1])} {_fmt(com[2])}" mass="{_fmt(m)}" '
            f'diaginertia="{_fmt(ixx)} {_fmt(ixx)} {_fmt(izz)}"/>',
            f'{indent}  <geom name="link{k}_c0" fromto="0 0 {_fmt(0.3 * r)} 0 0 {_fmt(ell - 0.3 * r)}" '
            f'size="{_fmt(r)}"/>',
        ]
        indent += "  "
    lines += [
        f'{indent}<body name="hand" pos="0 0 {_fmt(ell)}">',
        f'{indent}  <inertial pos="0 0 {_fmt(HAND_COM)}" mass="{_fmt(HAND_MASS)}" '
        'diaginertia="0.0017 0.0017 0.0027"/>',
        f'{indent}  <site name="ee" pos="0 0 0" size="0.01" rgba="1 0.2 0.2 1"/>',
        f'{indent}  <geom name="hand_c0" fromto="0 0 0.02 0 0 0.08" size="0.035"/>',
        f"{indent}</body>",
    ]
    for k in range(n, -1, -1):
        indent = indent[:-2]
        lines.append(f"{indent}</body>")
    lines += ["  </worldbody>", "  <contact>", '    <exclude body1="link0" body2="link1"/>',
              "  </contact>", "  <actuator>"]
    for k in range(1, n + 1):
        lines.append(f'    <motor name="actuator{k}" joint="joint{k}" '
                     f'ctrlrange="{_fmt(-tau[k - 1])} {_fmt(tau[k - 1])}"/>')
    q = " ".join(_fmt(v) for v in ready_pose(n))
    lines += ["  </actuator>", "  <keyframe>", f'    <key name="ready" qpos="{q}"/>',
              "  </keyframe>", "</mujoco>", ""]
    return "\n".join(lines)


def chain_path(n: int, directory: Path = MODELS_DIR) -> Path:
    return Path(directory) / f"chain{n}.xml"


def load_chain(n: int):
    """The compiled MjModel of the n-DoF chain (from the text, no file needed)."""
    import mujoco

    return mujoco.MjModel.from_xml_string(chain_mjcf(n))


def write_chains(sizes: tuple[int, ...] = SHIPPED, directory: Path = MODELS_DIR) -> list[Path]:
    """(Re)write ``chain<n>.xml`` for every size; returns the paths."""
    out = []
    for n in sizes:
        p = chain_path(n, directory)
        p.write_text(chain_mjcf(n), encoding="utf-8")
        out.append(p)
    return out


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    try:
        sizes = tuple(int(a) for a in args) or SHIPPED
    except ValueError:
        print(f"hqp_bench.model.chain: sizes must be integers, got {' '.join(args)}", file=sys.stderr)
        return 2
    for p in write_chains(sizes):
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
