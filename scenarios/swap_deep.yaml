# A swap of two levels inside a deeper stack while a higher task must stay strict: the claim of
# Kim et al. 2019 (Sec. I-B) against the methods of Sec. I-A, that the tasks not being changed
# keep their strict priorities during the transition. Not an experiment of the paper: every
# value here is chosen, none is given by the paper.
name: swap_deep
description: >
  ee holds its pose (6-D) above a swap of shoulder (joint 1, +10 deg) and wrist (joint 7,
  +20 deg), which compete for the arm's one self-motion; posture below;
  [ee<shoulder<wrist<posture -> ee<wrist<shoulder<posture] 1-4 s
model: panda
duration: 5.0                       # s
initial: {keyframe: ready}
controller: {backend: proxsuite, torque_limits: true, strategy: continuous}
tasks:
  - name: ee                        # kept above the swap: must stay strict
    type: frame
    site: ee
    kp: 400
  - name: shoulder                  # with the EE held, joint 1 moves only along the self-motion
    type: joints
    joints: [joint1]
    kp: 25
    trajectory: {type: quintic, offset_deg: [10], start: 0.0, duration: 1.0}
  - name: wrist                     # ... and so does joint 7: the two compete for it
    type: joints
    joints: [joint7]
    kp: 25
    trajectory: {type: quintic, offset_deg: [20], start: 0.0, duration: 1.0}
  - name: posture                   # kept below the swap (no freedom left to it here)
    type: posture
    kp: 25
stack: [ee, shoulder, wrist, posture]
events:
  - {t: 1.0, duration: 3.0, swap: [shoulder, wrist], profile: smoothstep}
