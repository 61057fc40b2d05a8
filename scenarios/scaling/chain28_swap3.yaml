# Scaling benchmark (issue 18): the three-task priority swaps of scenarios/swap3.yaml on the
# generated 28-DoF chain (models/chain28.xml), with shorter transitions (2-4 s instead of
# 5-10 s) so that the run stays short. T1 posture (28-D), T2 EE +10 cm in x (6-D), T3 joints
# 1 and 2 (2-D; Panda swap3: joints 1 and 4, which on the 7-DoF chain drives the EE task into a
# rank loss inside T3's null space in the second swap: a 23 Nm jump with and without transitions).
# The joint-space gains (kp 25, Panda 100) shrink as the chain's inertia grows,
# so that the joint tasks' demands stay within the chain's sized torque limits.
# Run it with and without transitions: hqp-bench run chain28_swap3 [--abrupt].
name: chain28_swap3
description: >
  28-DoF chain: T1 posture, T2 EE +10 cm x, T3 joints 1 and 2; [T1<T3<T2 -> T2<T3<T1] 0-2 s,
  [-> T3<T2<T1] 3-7 s, [-> T1<T3<T2] 8-12 s
model: ../../models/chain28.xml
duration: 13.0
initial: {keyframe: ready}
controller: {backend: proxsuite, torque_limits: true, strategy: continuous}
tasks:
  - name: T1
    type: posture
    kp: 25
  - name: T2
    type: frame
    site: ee
    kp: 400
    trajectory: {type: quintic, offset: [0.10, 0.0, 0.0], start: 0.0, duration: 2.0}
  - name: T3
    type: joints
    joints: [joint1, joint2]
    kp: 25
    trajectory: {type: quintic, offset_deg: [15, 20], start: 0.0, duration: 2.0}
stack: [T1, T3, T2]
events:
  - {t: 0.0, duration: 2.0, stack: [T2, T3, T1], profile: smoothstep}
  - {t: 3.0, duration: 4.0, stack: [T3, T2, T1], profile: smoothstep}
  - {t: 8.0, duration: 4.0, stack: [T1, T3, T2], profile: smoothstep}
