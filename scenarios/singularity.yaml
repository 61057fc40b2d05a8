# Singularity avoidance (Kim et al. 2019, Sec. IV-B, eqs. 20-22; Fig. 8).
# The end-effector follows an ellipse in the horizontal plane whose far point (0.44 m beyond
# the start in x) is past the arm's reach: the 6-D EE task loses rank near the workspace
# boundary. As the manipulability w = sqrt(det(J J^T)) falls from w_high to w_low the singular
# direction of the task is removed continuously (eq. 11) and comes back as w rises again.
# The band [w_low, w_high] is wide and starts early, so β settles smoothly on the partial
# value at which the arm and the ramp agree (docs/avoidance.md, "Singularity": with the
# authors' band 0.005-0.02, or with any lag on β, the activation chatters or the arm runs into
# the singularity).
name: singularity
description: >
  T1 EE ellipse in the horizontal plane (a 0.22 m outwards, b 0.2 m, 8 s), T2 posture;
  singular direction removed continuously for w in (0.01, 0.05)
model: panda
duration: 10.0                      # s: ramp 1 s + one 8 s lap, from t = 0.5 (not given by the paper)
initial: {keyframe: ready}          # not given by the paper
controller: {backend: proxsuite, torque_limits: true, strategy: continuous}
tasks:
  - name: ee                        # T1: end-effector pose (6-D, equality: eqs. 20-22 split it)
    type: frame
    kp: 400                         # not given by the paper
    trajectory:
      type: ellipse                 # in the xy-plane (paper); its size is not given by the paper
      a: 0.22                       # m, along u: the far point is 2a = 0.44 m out, past the reach
      b: 0.20                       # m, along v (not given by the paper)
      u: [-1, 0, 0]                 # offset = a (cos th - 1) u + b sin th v: starts at the origin, goes +x
      v: [0, 1, 0]                  # horizontal plane (paper: xy-plane)
      period: 8.0                   # s (not given by the paper)
      start: 0.5                    # s (not given by the paper)
      ramp: 1.0                     # s, phase speed ramps up from rest (not given by the paper)
  - name: posture                   # T2: joint posture (7-D)
    type: posture
    kp: 100                         # not given by the paper
stack: [ee, posture]
avoidance:
  singularity:
    enabled: true
    task: ee
    w_low: 0.01                     # not given by the paper (authors' code on a Panda: 0.005)
    w_high: 0.05                    # not given by the paper (authors' code: 0.02); ready pose w = 0.08
    directions: 1                   # 1 singular row of the 6-D task (authors' code: 5 + 1)
    hysteresis: 0.1                 # only used by the abrupt variant; not in the paper
    filter_time: 0                  # s, no low-pass on β (a 20 ms one lets the arm into the singularity)
    rate_limit: 0                   # 1/s, no rate limit on β (not in the paper)
