# Singularity avoidance (Kim et al. 2019, Sec. IV-B, eqs. 20-22) -- DRAFT: to be tuned.
# The end-effector follows an ellipse in the horizontal plane whose far point (0.44 m beyond
# the start in x) is past the arm's reach: the 6-D EE task loses rank near the workspace
# boundary. As the manipulability w = sqrt(det(J J^T)) falls from w_high to w_low the singular
# direction of the task is removed continuously and comes back as w rises again.
name: singularity
description: >
  DRAFT: T1 EE ellipse in the horizontal plane (a 0.22 m outwards, b 0.2 m, 8 s), T2 posture;
  singular direction removed for w in (0.005, 0.02)
model: panda
duration: 10.0                      # s: ramp 1 s + one 8 s lap, from t = 0.5 (not given by the paper)
initial: {keyframe: ready}          # not given by the paper
controller: {backend: proxsuite, torque_limits: true, strategy: continuous}
tasks:
  - name: ee                        # T1: end-effector pose (6-D, equality: eqs. 20-22 split it)
    type: frame
    kp: 400                         # not given by the paper
    trajectory:
      type: ellipse                 # shape and size not given by the paper (draft)
      a: 0.22                       # m, along u: the far point is 2a = 0.44 m out (w drops to ~0.004)
      b: 0.20                       # m, along v
      u: [-1, 0, 0]                 # offset = a (cos th - 1) u + b sin th v: starts at the origin, goes +x
      v: [0, 1, 0]                  # horizontal plane
      period: 8.0                   # s (draft)
      start: 0.5                    # s
      ramp: 1.0                     # s, phase speed ramps up from rest
  - name: posture                   # T2: joint posture (7-D)
    type: posture
    kp: 100                         # not given by the paper
stack: [ee, posture]
avoidance:
  singularity:
    enabled: true
    task: ee
    w_low: 0.005                    # authors' code on a Panda (the paper gives no numbers)
    w_high: 0.02                    # authors' code on a Panda
    directions: 1                   # 1 singular row of the 6-D task (authors' code: 5 + 1)
    hysteresis: 0.1                 # only used by the abrupt variant; not in the paper
