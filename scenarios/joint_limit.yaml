# Joint-limit avoidance (Kim et al. 2019, Sec. IV-A, eq. 19, Fig. 5).
# The end-effector moves 20 cm in -y; joint 1 would leave its soft limit of +-10 deg, so the
# joint-limit row of joint 1 is blended in at the top of the stack (eq. 11) as it enters the
# 5 deg buffer. Run with --abrupt for the paper's "without transition" comparison.
name: joint_limit
description: >
  T1 EE -20 cm in y over 3 s, T2 posture; joint 1 soft-limited to [-10, 10] deg
  (buffer 5 deg, kp 400, kv 20)
model: panda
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
