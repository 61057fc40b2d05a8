"""Checks of models/panda.xml against the published Panda data (Gaz et al., RA-L 2019).

Kinematics are compared with an independent modified-DH (Craig) implementation written
here from the DH table; dynamics with the Gaz et al. (RA-L 2019) identified parameters.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

MODEL_PATH = Path(__file__).resolve().parents[2] / "models" / "panda.xml"

# Modified DH (Craig): (a_{i-1}, d_i, alpha_{i-1}) for joints 1..7, then the flange.
DH = [
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -np.pi / 2),
    (0.0, 0.316, np.pi / 2),
    (0.0825, 0.0, np.pi / 2),
    (-0.0825, 0.384, -np.pi / 2),
    (0.0, 0.0, np.pi / 2),
    (0.088, 0.0, np.pi / 2),
]
FLANGE = (0.0, 0.107, 0.0)

Q_MIN = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
Q_MAX = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
TAU_MAX = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
READY = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])

# Gaz et al. 2019: mass (kg), CoM (m, DH link frame), inertia about the CoM in link axes
# (Ixx, Iyy, Izz, Ixy, Ixz, Iyz).
GAZ = {
    "link1": (4.970684, (3.875e-3, 2.081e-3, -0.04762),
              (0.70337, 0.70661, 9.117e-3, -1.39e-4, 6.772e-3, 1.9169e-2)),
    "link2": (0.646926, (-3.141e-3, -2.872e-2, 3.495e-3),
              (7.962e-3, 2.811e-2, 2.5995e-2, -3.925e-3, 1.0254e-2, 7.04e-4)),
    "link3": (3.228604, (2.7518e-2, 3.9252e-2, -6.6502e-2),
              (3.7242e-2, 3.6155e-2, 1.083e-2, -4.761e-3, -1.1396e-2, -1.2805e-2)),
    "link4": (3.587895, (-5.317e-2, 1.04419e-1, 2.7454e-2),
              (2.5853e-2, 1.9552e-2, 2.8323e-2, 7.796e-3, -1.332e-3, 8.641e-3)),
    "link5": (1.225946, (-1.1953e-2, 4.1065e-2, -3.8437e-2),
              (3.5549e-2, 2.9474e-2, 8.627e-3, -2.117e-3, -4.037e-3, 2.29e-4)),
    "link6": (1.666555, (6.0149e-2, -1.4117e-2, -1.0517e-2),
              (1.964e-3, 4.354e-3, 5.433e-3, 1.09e-4, -1.158e-3, 3.41e-4)),
    "link7": (0.735522, (1.0517e-2, -4.252e-3, 6.1597e-2),
              (1.2516e-2, 1.0027e-2, 4.815e-3, -4.28e-4, -1.196e-3, -7.41e-4)),
}
HAND_MASS = 0.73
HAND_COM = (-0.01, 0.0, 0.03)

BODY_CHAIN = ["link0", "link1", "link2", "link3", "link4", "link5", "link6", "link7", "hand"]


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(MODEL_PATH))


@pytest.fixture()
def data(model) -> mujoco.MjData:
    return mujoco.MjData(model)


# ----------------------------------------------------------------- helpers
def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    T = np.eye(4)
    T[1:3, 1:3] = [[c, -s], [s, c]]
    return T


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    T = np.eye(4)
    T[0:2, 0:2] = [[c, -s], [s, c]]
    return T


def _trans(x: float, y: float, z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def dh_flange(q: np.ndarray) -> np.ndarray:
    """Flange pose from the modified-DH table: T_i = Rx(alpha) Tx(a) Rz(theta) Tz(d)."""
    T = np.eye(4)
    for (a, d, alpha), theta in zip(DH + [FLANGE], list(q) + [0.0]):
        T = T @ _rx(alpha) @ _trans(a, 0, 0) @ _rz(theta) @ _trans(0, 0, d)
    return T


def body_id(model, name: str) -> int:
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    assert bid >= 0, f"body {name} missing"
    return bid


def full_inertia(model, bid: int) -> np.ndarray:
    """Inertia about the CoM in body axes, rebuilt from body_inertia and body_iquat."""
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, model.body_iquat[bid])
    R = R.reshape(3, 3)
    return R @ np.diag(model.body_inertia[bid]) @ R.T


def sym(I6) -> np.ndarray:
    xx, yy, zz, xy, xz, yz = I6
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def contact_body_pairs(model, data) -> set[tuple[str, str]]:
    pairs = set()
    for c in data.contact[: data.ncon]:
        b1 = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, model.geom_bodyid[c.geom1])
        b2 = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, model.geom_bodyid[c.geom2])
        pairs.add(tuple(sorted((b1, b2))))
    return pairs


def excluded_body_pairs(model) -> set[tuple[str, str]]:
    out = set()
    for sig in model.exclude_signature:
        b1, b2 = int(sig) >> 16, int(sig) & 0xFFFF
        n1 = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b1)
        n2 = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b2)
        out.add(tuple(sorted((n1, n2))))
    return out


# ----------------------------------------------------------------- options, names, limits
def test_options(model):
    assert model.opt.timestep == pytest.approx(0.0005, abs=1e-15)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    np.testing.assert_allclose(model.opt.gravity, [0.0, 0.0, -9.81], atol=1e-12)


def test_structure(model):
    assert model.nq == 7 and model.nv == 7 and model.nu == 7
    for name in BODY_CHAIN:
        body_id(model, name)
    # link0 is static (no joint); each link i carries exactly hinge joint i about local z.
    assert model.body_jntnum[body_id(model, "link0")] == 0
    assert model.body_jntnum[body_id(model, "hand")] == 0
    for i in range(1, 8):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"joint{i}")
        assert jid == i - 1
        assert model.jnt_type[jid] == mujoco.mjtJoint.mjJNT_HINGE
        assert model.jnt_bodyid[jid] == body_id(model, f"link{i}")
        np.testing.assert_allclose(model.jnt_axis[jid], [0, 0, 1], atol=1e-12)
        np.testing.assert_allclose(model.jnt_pos[jid], [0, 0, 0], atol=1e-12)
    # chain: every body's parent is the previous one
    for parent, child in zip(BODY_CHAIN[:-1], BODY_CHAIN[1:]):
        assert model.body_parentid[body_id(model, child)] == body_id(model, parent)


def test_joint_ranges(model):
    assert all(model.jnt_limited)
    np.testing.assert_allclose(model.jnt_range[:, 0], Q_MIN, atol=1e-12)
    np.testing.assert_allclose(model.jnt_range[:, 1], Q_MAX, atol=1e-12)


def test_joint_passive_parameters(model):
    assert np.all(model.dof_frictionloss == 0.0), "friction belongs to the plant, not the model"
    assert np.all((model.dof_damping >= 0.1) & (model.dof_damping <= 0.5))
    assert np.all((model.dof_armature >= 0.01) & (model.dof_armature <= 0.1))


def test_actuators(model):
    for i in range(7):
        aid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"actuator{i + 1}")
        assert aid == i
        assert model.actuator_trntype[aid] == mujoco.mjtTrn.mjTRN_JOINT
        assert model.actuator_trnid[aid, 0] == i
        assert model.actuator_gear[aid, 0] == 1.0
        assert model.actuator_ctrllimited[aid]
        # plain motor: force = ctrl
        assert model.actuator_gaintype[aid] == mujoco.mjtGain.mjGAIN_FIXED
        assert model.actuator_gainprm[aid, 0] == 1.0
        assert model.actuator_biastype[aid] == mujoco.mjtBias.mjBIAS_NONE
    np.testing.assert_allclose(model.actuator_ctrlrange[:, 0], -TAU_MAX, atol=1e-12)
    np.testing.assert_allclose(model.actuator_ctrlrange[:, 1], TAU_MAX, atol=1e-12)


def test_ready_keyframe(model):
    kid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "ready")
    assert kid >= 0
    np.testing.assert_allclose(model.key_qpos[kid], READY, atol=1e-8)
    assert np.all(READY >= Q_MIN) and np.all(READY <= Q_MAX)


def test_ee_site(model):
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "ee")
    assert sid >= 0
    assert model.site_bodyid[sid] == body_id(model, "hand")
    np.testing.assert_allclose(model.site_pos[sid], 0.0, atol=1e-12)
    np.testing.assert_allclose(model.site_quat[sid], [1, 0, 0, 0], atol=1e-12)
    hid = body_id(model, "hand")
    np.testing.assert_allclose(model.body_pos[hid], [0, 0, 0.107], atol=1e-12)
    np.testing.assert_allclose(model.body_quat[hid], [1, 0, 0, 0], atol=1e-12)


# ----------------------------------------------------------------- kinematics
def _check_fk(model, data, q):
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "ee")
    T = dh_flange(q)
    pos_err = np.linalg.norm(data.site_xpos[sid] - T[:3, 3])
    rot_err = np.abs(data.site_xmat[sid].reshape(3, 3) - T[:3, :3]).max()
    assert pos_err <= 1e-6, f"q={q}: position error {pos_err:.3g} m"
    assert rot_err <= 1e-6, f"q={q}: rotation error {rot_err:.3g}"


def test_fk_matches_modified_dh_random(model, data):
    rng = np.random.default_rng(20190701)
    for _ in range(50):
        _check_fk(model, data, rng.uniform(Q_MIN, Q_MAX))


def test_fk_matches_modified_dh_at_limits(model, data):
    _check_fk(model, data, READY)
    _check_fk(model, data, Q_MIN)
    _check_fk(model, data, Q_MAX)
    _check_fk(model, data, np.zeros(7))  # outside joint-4 range, still a kinematic check


def test_each_link_frame_matches_dh(model, data):
    """Every body linkI is DH frame I (not only the end of the chain)."""
    rng = np.random.default_rng(7)
    q = rng.uniform(Q_MIN, Q_MAX)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    T = np.eye(4)
    for i, ((a, d, alpha), theta) in enumerate(zip(DH, q), start=1):
        T = T @ _rx(alpha) @ _trans(a, 0, 0) @ _rz(theta) @ _trans(0, 0, d)
        bid = body_id(model, f"link{i}")
        np.testing.assert_allclose(data.xpos[bid], T[:3, 3], atol=1e-9)
        np.testing.assert_allclose(data.xmat[bid].reshape(3, 3), T[:3, :3], atol=1e-9)


def test_ready_flange_known_value(model, data):
    """Guards against the same transcription error in both model and test DH table:
    the Panda flange in the ready pose is at about (0.3069, 0, 0.5903), pointing down."""
    data.qpos[:] = READY
    mujoco.mj_kinematics(model, data)
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "ee")
    np.testing.assert_allclose(data.site_xpos[sid], [0.30689, 0.0, 0.59028], atol=1e-4)
    R = data.site_xmat[sid].reshape(3, 3)
    np.testing.assert_allclose(R[:, 2], [0, 0, -1], atol=1e-9)


# ----------------------------------------------------------------- dynamics parameters
@pytest.mark.parametrize("link", sorted(GAZ))
def test_link_inertials(model, link):
    mass, com, I6 = GAZ[link]
    bid = body_id(model, link)
    assert model.body_mass[bid] == pytest.approx(mass, abs=1e-6)
    np.testing.assert_allclose(model.body_ipos[bid], com, atol=1e-6)
    np.testing.assert_allclose(full_inertia(model, bid), sym(I6), atol=1e-6)


@pytest.mark.parametrize("link", sorted(GAZ))
def test_table_inertias_are_physical(link):
    """The published tensors are positive definite and satisfy the triangle inequality
    (so no correction was needed; see the XML header comment)."""
    w = np.linalg.eigvalsh(sym(GAZ[link][2]))
    assert w[0] > 0
    assert w[0] + w[1] >= w[2]


def test_hand_inertial(model):
    bid = body_id(model, "hand")
    assert model.body_mass[bid] == pytest.approx(HAND_MASS, abs=1e-9)
    np.testing.assert_allclose(model.body_ipos[bid], HAND_COM, atol=1e-9)
    I = full_inertia(model, bid)
    w = np.linalg.eigvalsh(I)
    assert w[0] > 0 and w[0] + w[1] >= w[2]
    assert np.all(w < 0.01), "hand inertia should be small"


def test_total_moving_mass(model):
    moving = [body_id(model, n) for n in BODY_CHAIN[1:]]
    expected = sum(v[0] for v in GAZ.values()) + HAND_MASS
    assert model.body_mass[moving].sum() == pytest.approx(expected, abs=1e-6)


# ----------------------------------------------------------------- collision geometry
EXPECTED_GEOMS = {
    "link0": 2, "link1": 2, "link2": 1, "link3": 2, "link4": 2,
    "link5": 3, "link6": 2, "link7": 1, "hand": 2,
}


def test_collision_capsules(model):
    for body, n in EXPECTED_GEOMS.items():
        bid = body_id(model, body)
        for k in range(n):
            gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{body}_c{k}")
            assert gid >= 0, f"{body}_c{k} missing"
            assert model.geom_bodyid[gid] == bid
            assert model.geom_type[gid] == mujoco.mjtGeom.mjGEOM_CAPSULE
            r = model.geom_size[gid, 0]
            lo, hi = (0.055, 0.09) if body in ("link0", "link1", "link2", "link3", "link4") else (0.02, 0.06)
            assert lo <= r <= hi, f"{body}_c{k} radius {r}"
        assert model.body_geomnum[bid] == n


def test_contact_bits(model):
    """Robot geoms collide with each other and with a contype=1/conaffinity=1 obstacle;
    the floor collides with the moving links but not with the base."""
    def collides(t1, a1, t2, a2):
        return bool((t1 & a2) or (t2 & a1))

    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    base = body_id(model, "link0")
    for g in range(model.ngeom):
        if g == floor:
            continue
        t, a = int(model.geom_contype[g]), int(model.geom_conaffinity[g])
        assert collides(t, a, 1, 1), "robot geom must collide with obstacles"
        if floor >= 0:
            tf, af = int(model.geom_contype[floor]), int(model.geom_conaffinity[floor])
            assert collides(t, a, tf, af) == (model.geom_bodyid[g] != base)


def test_adjacent_pairs_excluded(model):
    excl = excluded_body_pairs(model)
    for a, b in zip(BODY_CHAIN[:-1], BODY_CHAIN[1:]):
        assert tuple(sorted((a, b))) in excl, f"{a}-{b} not excluded"
    # the only extra exclusion: link5-link7 overlap for every q6 (see XML comment)
    assert excl - {tuple(sorted(p)) for p in zip(BODY_CHAIN[:-1], BODY_CHAIN[1:])} == {("link5", "link7")}


def test_every_exclusion_is_needed(model, data):
    """Each excluded pair does overlap in the ready pose (so the exclusion is not decoration)."""
    data.qpos[:] = READY
    mujoco.mj_forward(model, data)
    fromto = np.zeros(6)
    for b1, b2 in excluded_body_pairs(model):
        i1, i2 = body_id(model, b1), body_id(model, b2)
        g1s = range(model.body_geomadr[i1], model.body_geomadr[i1] + model.body_geomnum[i1])
        g2s = range(model.body_geomadr[i2], model.body_geomadr[i2] + model.body_geomnum[i2])
        dmin = min(mujoco.mj_geomDistance(model, data, g1, g2, 1.0, fromto) for g1 in g1s for g2 in g2s)
        assert dmin < 0, f"{b1}-{b2} do not overlap (min distance {dmin:.4f})"


def test_ready_pose_has_no_contacts(model, data):
    mujoco.mj_resetDataKeyframe(model, data, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "ready"))
    mujoco.mj_forward(model, data)
    assert data.ncon == 0, contact_body_pairs(model, data)


def test_folded_arm_self_contacts(model, data):
    """Folding the hand into the shoulder produces contacts, only between non-excluded pairs."""
    data.qpos[:] = [0.0, -0.3, 0.0, -3.0, 0.0, 0.3, 0.785]
    mujoco.mj_forward(model, data)
    pairs = contact_body_pairs(model, data)
    assert ("hand", "link1") in pairs
    assert not pairs & excluded_body_pairs(model)


def test_random_configurations_never_contact_excluded_pairs(model, data):
    rng = np.random.default_rng(3)
    excl = excluded_body_pairs(model)
    seen_self_contact = False
    for _ in range(300):
        data.qpos[:] = rng.uniform(Q_MIN, Q_MAX)
        mujoco.mj_forward(model, data)
        pairs = contact_body_pairs(model, data)
        assert not pairs & excl
        seen_self_contact |= any("world" not in p for p in pairs)
    assert seen_self_contact, "self-collision detection seems disabled"


def test_model_steps_stably(model, data):
    """Zero torque from the ready pose for 0.5 s: falls under gravity without blowing up."""
    mujoco.mj_resetDataKeyframe(model, data, 0)
    for _ in range(1000):
        mujoco.mj_step(model, data)
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))
    assert np.all(data.qpos >= Q_MIN - 0.05) and np.all(data.qpos <= Q_MAX + 0.05)
