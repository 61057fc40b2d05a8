# A swap of two levels while an inequality task is active: joint_limit's reach (joint 1 kept
# inside its soft limit by the joint-limit row, eq. 19, blended in at the top from ~1.8 s), with
# a wrist task swapped above the EE task while that row is in use. The paper claims its method
# handles inequality tasks in a transition where [8] and [9] cannot (Sec. I-A). Not an
# experiment of the paper: every value beyond joint_limit's is chosen, none is given by it.
name: swap_limits
description: >
  joint_limit's EE -20 cm in y (position only) with joint 1 soft-limited to [-10, 10] deg; wrist (joint 7,
  +20 deg) swapped above the EE task 2.5-4 s while the joint-limit row is active
model: panda
duration: 5.0                       # s
initial:
  q: [0.0, 0.3, 0.0, -1.2, 0.0, 1.5, 0.785]   # joint_limit's start
controller: {backend: proxsuite, torque_limits: true, strategy: continuous}
tasks:
  - name: ee                        # joint_limit's T1, position only (3-D): with the limit row
    type: position                  # and the wrist above it, it keeps its 3 rows
    site: ee
    kp: 400
    trajectory: {type: quintic, offset: [0.0, -0.20, 0.0], start: 0.5, duration: 3.0}
  - name: wrist                     # joint 7 +20 deg, below the EE task until the swap
    type: joints
    joints: [joint7]
    kp: 25
    trajectory: {type: quintic, offset_deg: [20], start: 0.0, duration: 1.0}
  - name: posture                   # kept below the swap
    type: posture
    kp: 100
stack: [ee, wrist, posture]
avoidance:
  joint_limits:                     # joint_limit's row
    enabled: true
    buffer_deg: 5
    kp: 400
    kv: 20
    default_accel: 2000
    hysteresis: 0.1
    soft_limits_deg:
      joint1: [-10, 10]
events:
  - {t: 2.5, duration: 1.5, swap: [ee, wrist], profile: smoothstep}
