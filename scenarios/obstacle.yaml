# Obstacle avoidance (Kim et al. 2019, Sec. IV-C, eqs. 23-24) -- DRAFT: positions to be tuned.
# The end-effector moves 20 cm in +y; the elbow (links 3 and 4) swings towards +y, towards a
# ball and a vertical rod. One row per close (link geom, obstacle) pair is blended in at the top
# of the stack as the distance falls below d_ref + alpha (paper: link 3 stays > 16 cm away).
name: obstacle
description: >
  DRAFT: T1 EE +20 cm in y over 3 s, T2 posture; a ball and a rod near links 3/4
  (d_ref 15 cm, alpha 5 cm)
model: panda
duration: 5.0                       # s (not given by the paper)
initial:
  # not given by the paper: the joint-limit experiment's start (elbow in front of the base,
  # joint 1 swings by ~15 deg during the move, so the elbow sweeps towards +y)
  q: [0.0, 0.3, 0.0, -1.2, 0.0, 1.5, 0.785]
controller: {backend: proxsuite, torque_limits: true, strategy: continuous}
tasks:
  - name: ee                        # T1: end-effector pose (6-D)
    type: frame
    kp: 400                         # not given by the paper
    trajectory:
      type: quintic
      offset: [0.0, 0.20, 0.0]      # m: +20 cm in y (draft; the paper moves the EE past the obstacles)
      start: 0.5                    # s (not given by the paper)
      duration: 3.0                 # s (not given by the paper)
  - name: posture                   # T2: joint posture (7-D)
    type: posture
    kp: 100                         # not given by the paper
stack: [ee, posture]
obstacles:
  # positions and sizes not given by the paper (draft): ~0.21 m from the elbow (link3_c1) at the
  # start, just outside the 0.20 m activation band; ~0.16 m after the move without avoidance
  # (0.18 m with it)
  - {name: ball, type: sphere, pos: [0.20, 0.38, 0.60], radius: 0.05}
  - {name: rod, type: capsule, from: [0.10, 0.34, 0.50], to: [0.10, 0.34, 0.85], radius: 0.02}
avoidance:
  obstacles:
    enabled: true
    d_ref: 0.15                     # m (paper)
    alpha: 0.05                     # m (paper, alpha_c)
    kp: 400                         # not given by the paper
    kv: 40                          # not given by the paper (authors' code: kv 20-40)
    hysteresis: 0.1                 # fraction of the band; not in the paper
    links: null                     # every arm geom
  joint_limits:
    enabled: true                   # the model's limits, 5 deg buffer (kp/kv: authors' code)
    buffer_deg: 5
    kp: 100
    kv: 20
