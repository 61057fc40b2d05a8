# The singularity experiment on the KUKA LBR iiwa 14-like arm (models/iiwa14.xml,
# hqp_bench/robots/iiwa14.py); the Panda's version and its notes: scenarios/singularity.yaml.
name: iiwa14_singularity
description: >
  iiwa14: T1 EE ellipse in the horizontal plane (a 0.22 m outwards, b 0.2 m, 16 s), T2
  posture; singular direction removed continuously for w in (0.016, 0.08)
model: iiwa14
duration: 18.0                      # s: ramp 1 s + one 16 s lap, from t = 0.5 (not given by the paper)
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
      period: 16.0                  # s (not given by the paper; the Panda's 8 s lap drives the
                                    # iiwa's joint 4 past its 75 deg/s at w = 0.106, before the
                                    # handling starts: velocity reflex at 2.47 s, measured)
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
    w_low: 0.016                    # the Panda's 0.01 scaled by the ready poses' w (0.131 / 0.08)
    w_high: 0.08                    # the Panda's 0.05 likewise (ready pose w = 0.131); with 0.05
                                    # joint 4 reached its velocity limit at w = 0.059 (measured)
    directions: 1                   # 1 singular row of the 6-D task (authors' code: 5 + 1)
    hysteresis: 0.1                 # only used by the abrupt variant; not in the paper
    filter_time: 0                  # s, no low-pass on β (a 20 ms one lets the arm into the singularity)
    rate_limit: 0                   # 1/s, no rate limit on β (not in the paper)
