"""The C floor of one tick of the arm (:mod:`hqp_bench.kernels.floor`), timed: what the
project's own loop tick is measured against in ``hqp-bench bench`` (``floor_tick_s``)."""

from __future__ import annotations

import time

import numpy as np

FLOOR_BLOCK_TICKS = 400  # ticks per timed block (0.2 s of simulated time)
FLOOR_BLOCKS = 7  # blocks timed; the median block is reported


def floor_tick_s(model_file: str = "panda.xml", site: str = "ee",
                 ticks: int = FLOOR_BLOCK_TICKS, blocks: int = FLOOR_BLOCKS) -> dict:
    """Seconds per floor tick of the arm of ``model_file`` (its EE ``site``): the median over
    ``blocks`` blocks of ``ticks`` ticks, the plant holding the gravity torque of its start
    pose (its ``home`` keyframe if it has one); beside it ``mj_step`` alone called from Python,
    timed the same way: ``{"floor_tick_s", "mj_step_python_s", "blocks", "ticks", "model"}``."""
    import mujoco

    from hqp_bench.kernels import build
    from hqp_bench.kernels.mujoco_c import handles
    from hqp_bench.resources import models_dir

    F = build.floor_kernel()
    path = str(models_dir() / model_file)
    plant_model, model = mujoco.MjModel.from_xml_path(path), mujoco.MjModel.from_xml_path(path)
    plant, data = mujoco.MjData(plant_model), mujoco.MjData(model)
    key = mujoco.mj_name2id(plant_model, mujoco.mjtObj.mjOBJ_KEY, "home")
    if key >= 0:
        mujoco.mj_resetDataKeyframe(plant_model, plant, key)
    mujoco.mj_forward(plant_model, plant)
    lo, hi = plant_model.actuator_ctrlrange[:, 0], plant_model.actuator_ctrlrange[:, 1]
    plant.ctrl[:] = np.clip(plant.qfrc_bias[:plant_model.nu], lo, hi)
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
    if sid < 0:
        raise ValueError(f"{model_file}: no site {site!r}")
    n = model.nv
    bufs = (np.zeros((n, n)), np.zeros((n, n)), np.zeros((6, n)), np.zeros((6, n)),
            np.zeros((6, 6)), np.zeros((6, 6)), np.full(6, 0.1), np.zeros(6), np.zeros(n))
    hp, hm = handles(plant_model, plant), handles(model, data)

    def run(k: int) -> bool:
        return F.floor_ticks(build.mujoco_at, hp, hm, plant.qpos, plant.qvel, data.qpos,
                             data.qvel, sid, int(model.site_bodyid[sid]), data.site_xpos[sid],
                             *bufs, k)

    if not run(ticks):  # warm-up block
        raise RuntimeError(f"{model_file}: the floor's factorisations failed (M or J Jᵀ)")
    times = []
    for _ in range(blocks):
        t0 = time.perf_counter()
        run(ticks)
        times.append((time.perf_counter() - t0) / ticks)
    steps = []
    for _ in range(blocks):
        t0 = time.perf_counter()
        for _ in range(ticks):
            mujoco.mj_step(plant_model, plant)
        steps.append((time.perf_counter() - t0) / ticks)
    return {"floor_tick_s": float(np.median(times)), "mj_step_python_s": float(np.median(steps)),
            "blocks": blocks, "ticks": ticks, "model": model_file}


__all__ = ["floor_tick_s"]
