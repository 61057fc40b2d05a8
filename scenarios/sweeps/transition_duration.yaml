# How short can a transition be before the torque rate crosses the robot's limit?
# swap3's second priority change (-> T3<T2<T1, paper: 10 s from t = 6 s), the first one that
# reorders conflicting tasks (joints 1 and 4 against the EE pose after both have moved), with
# durations from 1 ms (2 ticks) to 5 s, against the largest per-tick torque change (max_dtau,
# Nm per 0.5 ms tick; the right axis) and the torque rate it is (Nm/s = max_dtau / dt). The
# Franka Panda's joint torque-rate limit, 1,000 Nm/s, is drawn on the figure.
# (The first change, at t = 0, swaps tasks that are all satisfied at rest: it stays near
# 10 Nm/s even at 0.05 s, so it is shortened to 2 s here to save time.)
# Run: hqp-bench sweep scenarios/sweeps/transition_duration.yaml --out logs/sweeps/transition_duration
scenario: swap3
description: >
  swap3's change to T3<T2<T1 (at t = 3 s) from 1 ms to 5 s: max torque change per tick and
  torque rate against the Panda's 1,000 Nm/s limit
set:
  duration: 8.5          # s, shortened from 30 s: the longest change (5 s) ends at 8 s
  events[0].duration: 2.0   # s (paper 5 s): the benign first swap, shortened to save time
  events[1].t: 3.0       # s (paper 6 s): right after T2's and T3's 2 s motions and the first swap
  # The drives only saturate, so that a change that crosses the limit is measured whole
  # rather than ended by the Panda's torque-rate reflex (torque_rate_fraction > 1 in
  # results.csv: that change would power the robot off).
  drives.reflexes: false
grid:
  events[1].duration: [0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0]   # s
plot:
  metric: max_torque_rate
  log_x: true
  log_y: true
  reference: 1000        # Nm/s, Franka Panda joint torque-rate limit
  reference_label: "Panda torque-rate limit 1000 Nm/s"
record: none
