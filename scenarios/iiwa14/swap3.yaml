# The swap3 experiment on the KUKA LBR iiwa 14-like arm (models/iiwa14.xml,
# hqp_bench/robots/iiwa14.py); the Panda's version and its notes: scenarios/swap3.yaml.
name: iiwa14_swap3
description: >
  iiwa14: T1 posture, T2 EE +10 cm x, T3 joints 1 and 4; [T1<T3<T2 -> T2<T3<T1] 0-5 s,
  [-> T3<T2<T1] 6-16 s, [-> T1<T3<T2] 18-28 s
model: iiwa14
duration: 30.0                      # s (paper: the last transition ends at 28 s)
initial: {keyframe: ready}          # the iiwa's ready pose (models/iiwa14.xml: not its
                                    # home pose, where axes 5 and 7 are in line)
controller: {backend: proxsuite, torque_limits: true, strategy: continuous}
tasks:
  - name: T1                        # posture, 7-D (paper)
    type: posture
    kp: 100                         # not given by the paper
  - name: T2                        # end-effector pose, 6-D (paper)
    type: frame
    site: ee
    kp: 400                         # not given by the paper
    trajectory:
      type: quintic
      offset: [0.10, 0.0, 0.0]      # m: +10 cm in x (paper)
      start: 0.0                    # s (not given by the paper)
      duration: 2.0                 # s (not given by the paper)
  - name: T3                        # joints 1 and 4 fold the elbow, 2-D (paper)
    type: joints
    joints: [joint1, joint4]
    kp: 100                         # not given by the paper
    trajectory:
      type: quintic
      offset_deg: [20, -30]         # deg: joint 4 more negative folds the elbow (the paper's
                                    # "fold"; the amounts are not given by the paper)
      start: 0.0                    # s (not given by the paper)
      duration: 2.0                 # s (not given by the paper)
stack: [T1, T3, T2]                 # paper: T1 < T3 < T2 (highest priority first)
events:                             # times and durations: paper
  - {t: 0.0, duration: 5.0, stack: [T2, T3, T1], profile: smoothstep}
  - {t: 6.0, duration: 10.0, stack: [T3, T2, T1], profile: smoothstep}
  - {t: 18.0, duration: 10.0, stack: [T1, T3, T2], profile: smoothstep}
