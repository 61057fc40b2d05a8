# Obstacle avoidance (Kim et al. 2019, Sec. IV-C, eqs. 23-24; Fig. 9).
# The end-effector moves 20 cm in +y while the posture task holds the rest of the arm; from
# this start the move swings the elbow (link 3) into a ball. One row per close (link geom,
# obstacle) pair is blended in at the top of the stack as the distance falls below
# d_ref + alpha; the arm's redundancy (its elbow self-motion) takes the elbow out of the way
# while the EE completes its move (paper: link 3 stays > 16 cm from the obstacle).
name: obstacle
description: >
  T1 EE +20 cm in y over 3 s, T2 posture; a ball in the elbow's (link 3's) path and a rod
  beside the arm, both outside the activation band at the start (d_ref 15 cm, alpha 5 cm)
model: panda
duration: 5.0                       # s (not given by the paper)
# Not given by the paper: the arm reaches out towards -y with the elbow raised, so the +20 cm
# EE move (towards the base) sweeps the elbow 20 cm into the ball when nothing avoids it.
initial: {q_deg: [-103.9, 35.0, 59.5, -97.6, 11.3, 90.7, 45.0]}
controller: {backend: proxsuite, torque_limits: true, strategy: continuous}
tasks:
  - name: ee                        # T1: end-effector pose (6-D)
    type: frame
    kp: 400                         # not given by the paper
    trajectory:
      type: quintic
      offset: [0.0, 0.20, 0.0]      # m: +20 cm in y (paper)
      start: 0.5                    # s (not given by the paper)
      duration: 3.0                 # s (not given by the paper)
  - name: posture                   # T2: joint posture (7-D)
    type: posture
    kp: 100                         # not given by the paper
stack: [ee, posture]
obstacles:
  # Positions and sizes are not given by the paper. At the start every (link, obstacle) pair
  # is outside the 20 cm activation band: the ball is 21.6 cm from link3_c1 (the elbow end of
  # link 3, its closest geom), the rod 21.5 cm from link1_c1. Without avoidance link 3 hits the
  # ball at the end of the move (min distance <= 0); the rod is not in the avoided path.
  - {name: ball, type: sphere, pos: [0.126, 0.099, 0.709], radius: 0.048}
  - {name: rod, type: capsule, from: [0.30, 0.18, 0.0], to: [0.30, 0.18, 0.8], radius: 0.02}
avoidance:
  obstacles:
    enabled: true
    d_ref: 0.15                     # m (paper)
    alpha: 0.05                     # m (paper, alpha_c)
    kp: 400                         # not given by the paper
    kv: 40                          # not given by the paper (authors' code: kv 20-40)
    hysteresis: 0.1                 # fraction of the band; not in the paper
    links: null                     # every arm geom
