# The joint_limit experiment on the KUKA LBR iiwa 14-like arm (models/iiwa14.xml,
# hqp_bench/robots/iiwa14.py); the Panda's version and its notes: scenarios/joint_limit.yaml.
name: iiwa14_joint_limit
description: >
  iiwa14: T1 EE -20 cm in y over 3 s, T2 posture; joint 1 soft-limited to [-10, 10] deg
  (buffer 5 deg, kp 400, kv 20)
model: iiwa14
duration: 5.0                       # s (not given by the paper)
initial:
  # not given by the paper: chosen so that without the limit task joint 1 reaches ~14.6 deg
  q: [0.0, 0.3, 0.0, -1.2, 0.0, 1.5, 0.785]
controller:
  backend: proxsuite
  torque_limits: true
  strategy: continuous
tasks:
  - name: ee                        # T1: end-effector pose (6-D)
    type: frame
    site: ee
    kp: 400                         # not given by the paper (authors' code: 460-3000)
    kd: null                        # 2 sqrt(kp)
    trajectory:
      type: quintic
      offset: [0.0, -0.20, 0.0]     # m, world frame: -20 cm in y (paper)
      start: 0.5                    # s (not given by the paper)
      duration: 3.0                 # s (not given by the paper)
  - name: posture                   # T2: joint posture (7-D), holds the start configuration
    type: posture
    kp: 100                         # not given by the paper
stack: [ee, posture]
avoidance:
  joint_limits:
    enabled: true
    buffer_deg: 5                   # paper: alpha = 5 deg
    kp: 400                         # authors' code for the +-10 deg joint-1 test
    kv: 20                          # authors' code
    default_accel: 2000             # rad/s^2 outside the buffer (authors' code)
    hysteresis: 0.1                 # buffers; not in the paper (keeps a row from flickering)
    soft_limits_deg:
      joint1: [-10, 10]             # paper
