# Scaling benchmark (issue 18): the foundation's 2-task reach on the generated 7-DoF chain
# (models/chain7.xml, hqp_bench/model/chain.py). Only the model and the scenario differ from the
# Panda runs; the 2 kHz loop, the controller and the tasks are the same code.
name: chain7_reach
description: >
  7-DoF chain: EE +10 cm in x (6-D) over posture (7-D), 4 s
model: ../../models/chain7.xml
duration: 4.0
initial: {keyframe: ready}
controller: {backend: proxsuite, torque_limits: true, strategy: continuous}
tasks:
  - name: ee
    type: frame
    site: ee
    kp: 400
    trajectory: {type: quintic, offset: [0.10, 0.0, 0.0], start: 0.0, duration: 2.0}
  - name: posture
    type: posture
    kp: 100
stack: [ee, posture]
