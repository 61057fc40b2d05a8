# Obstacle avoidance (Kim et al. 2019, Sec. IV-C, eqs. 23-24; Fig. 9) on the KUKA LBR iiwa
# 14-like arm (models/iiwa14.xml); the Panda's version and its notes: scenarios/obstacle.yaml.
name: iiwa14_obstacle
description: >
  iiwa14: T1 EE +25 cm in y over 3 s, T2 posture; a ball in the elbow's (link 3's) path
  and a rod beside the arm, both outside the activation band at the start (d_ref 15 cm,
  alpha 5 cm)
model: iiwa14
duration: 5.0                       # s (not given by the paper)
# Not given by the paper: the Panda's start (scenarios/obstacle.yaml) with the elbow 22.6 deg
# less folded. From the Panda's own start this arm folds joint 4 into its -120 deg limit and
# ends 20.4 mm off its target (measured); from this one the move raises the elbow into the
# ball when nothing avoids it.
initial: {q_deg: [-103.9, 35.0, 59.5, -75.0, 11.3, 90.7, 45.0]}
controller: {backend: proxsuite, torque_limits: true, strategy: continuous}
tasks:
  - name: ee                        # T1: end-effector pose (6-D)
    type: frame
    kp: 400                         # not given by the paper
    trajectory:
      type: quintic
      offset: [0.0, 0.25, 0.0]      # m: +25 cm in y (paper: 20 cm; on this arm no point of the
                                    # path is both outside the band at the start and reached by
                                    # the 20 cm move: at most 19.8 cm from the arm, measured)
      start: 0.5                    # s (not given by the paper)
      duration: 3.0                 # s (not given by the paper)
  - name: posture                   # T2: joint posture (7-D)
    type: posture
    kp: 100                         # not given by the paper
stack: [ee, posture]
obstacles:
  # Positions and sizes: our own (the paper's are for its Panda). At the start every (link,
  # obstacle) pair is outside the 20 cm activation band: the ball is 21.2 cm from the
  # arm, the rod further. Without avoidance link 3 hits the ball (min distance -0.1 cm, measured).
  - {name: ball, type: sphere, pos: [0.04, 0.08, 0.81], radius: 0.048}
  - {name: rod, type: capsule, from: [-0.30, 0.30, 0.0], to: [-0.30, 0.30, 0.8], radius: 0.02}
avoidance:
  obstacles:
    enabled: true
    d_ref: 0.15                     # m (paper)
    alpha: 0.05                     # m (paper, alpha_c)
    kp: 400                         # not given by the paper
    kv: 40                          # not given by the paper (authors' code: kv 20-40)
    hysteresis: 0.1                 # fraction of the band; not in the paper
    links: null                     # every arm geom
