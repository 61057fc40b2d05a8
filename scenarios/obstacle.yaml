# Obstacle avoidance (Kim et al. 2019, Sec. IV-C, eqs. 23-24).
# The end-effector moves 20 cm in +y; the forearm and wrist sweep towards +y, towards a ball
# and a vertical rod. One row per close (link geom, obstacle) pair is blended in at the top
# of the stack as the distance falls below d_ref + alpha (paper: link 3 stays > 16 cm away).
name: obstacle
description: >
  T1 EE +20 cm in y over 3 s, T2 posture; a ball and a rod in the forearm's path
  (d_ref 15 cm, alpha 5 cm)
model: panda
duration: 5.0                       # s (not given by the paper)
initial: {keyframe: ready}          # not given by the paper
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
  # Positions and sizes are not given by the paper. Chosen so that without avoidance the wrist
  # (link5/6 geoms) touches the ball near the end of the move (min distance <= 0), while at the
  # start every link is 15.5 cm or more away (inside the 20 cm activation band, above d_ref);
  # the rod stands beside the hand's path and comes within the band too.
  - {name: ball, type: sphere, pos: [0.22, 0.345, 0.70], radius: 0.05}
  - {name: rod, type: capsule, from: [0.36, 0.40, 0.30], to: [0.36, 0.40, 0.60], radius: 0.02}
avoidance:
  obstacles:
    enabled: true
    d_ref: 0.15                     # m (paper)
    alpha: 0.05                     # m (paper, alpha_c)
    kp: 400                         # not given by the paper
    kv: 40                          # not given by the paper (authors' code: kv 20-40)
    hysteresis: 0.1                 # fraction of the band; not in the paper
    links: null                     # every arm geom
