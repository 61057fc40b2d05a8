# Over 50 random pushes and noise seeds, how far does the end effector deviate and how often does
# the controller fall back? joint_limit (EE -20 cm in y over 3 s, joint 1 soft-limited to
# +-10 deg) with measurement noise and one push of random direction, strength and time on the
# hand (link7); --seeds gives every run its own noise seed and its own draws.
# Run: hqp-bench sweep scenarios/sweeps/push_robustness.yaml --out logs/sweeps/push_robustness
scenario: joint_limit
description: >
  joint_limit under a random 0.1 s push on link7 (|F_i| <= 40 N per axis, t in 1..3 s) and
  1e-4 rad joint-position noise, 50 seeds: peak EE deviation and fallback ticks
set:
  duration: 3.5          # s, shortened from 5 s: the reach ends at 3.5 s
  plant.noise_std: 1.0e-4   # rad
  # The drives only saturate: this noise alone trips the Panda's torque-rate reflex (1,197 Nm/s
  # on joint 2 at 8.5 ms, seed 0; the damping term turns the velocity noise into ~0.6 Nm per
  # tick) and brakes the arm, and the sweep measures the deviation under a push.
  drives.reflexes: false
  plant.pushes: [{t: 2.0, duration: 0.1, body: link7, force: [0, 0, 0]}]   # drawn below
random:
  plant.pushes[0].t: uniform(1.0, 3.0)          # s
  plant.pushes[0].force[0]: uniform(-40, 40)    # N, world frame
  plant.pushes[0].force[1]: uniform(-40, 40)
  plant.pushes[0].force[2]: uniform(-40, 40)
seeds: 50
plot:
  metric: [max_ee_deviation, solver_failures]
record: failed
