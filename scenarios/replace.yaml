# A replacement (Kim et al. 2019, eqs. 13-16) and a removal (eq. 11 with β falling) under a
# task kept above them. The paper gives the equations, not an experiment: every value here is
# chosen, none is given by the paper.
name: replace
description: >
  wrist (joint 7, +20 deg) above ee (6-D pose, +5 cm x), posture below; ee replaced by reach
  (3-D position, +5 cm y, orientation freed) 1-3 s; wrist removed 4-5 s
model: panda
duration: 6.0                       # s
initial: {keyframe: ready}
controller: {backend: proxsuite, torque_limits: true, strategy: continuous}
tasks:
  - name: wrist                     # kept above the replacement, removed afterwards: joint 7
    type: joints                    # then goes back to where posture holds it
    joints: [joint7]
    kp: 25
    trajectory: {type: quintic, offset_deg: [20], start: 0.0, duration: 1.0}
  - name: ee                        # the replaced task, T_k of eq. 13
    type: frame
    site: ee
    kp: 400
    trajectory: {type: quintic, offset: [0.05, 0.0, 0.0], start: 0.0, duration: 1.0}
  - name: reach                     # the replacing task, T_k̂ of eq. 13: position only
    type: position
    site: ee
    kp: 400
    trajectory: {type: quintic, offset: [0.0, 0.05, 0.0], start: 1.0, duration: 2.0}
  - name: posture                   # kept below: it gains 3 DoF when the orientation is freed
    type: posture
    kp: 25
stack: [wrist, ee, posture]
events:
  - {t: 1.0, duration: 2.0, replace: ee, with: reach, profile: smoothstep}
  - {t: 4.0, duration: 1.0, remove: wrist, profile: smoothstep}
