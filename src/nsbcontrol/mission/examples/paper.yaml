# The paper's experiment (section IV): 5 Khepera II robots, a linear formation rotated -25 deg,
# 30 cm spacing, barycenter at (0.80, 1.50) m, and at t = 50 s the symmetric inversion of the line.
#
# From the paper: count, model (Khepera II: 8 cm, 20 cm/s, 180 deg/s, 8 mm/s wheel units), timing
# (measurements every 60 ms, control every 200 ms), noise bounds (0.5 cm, 1 deg), the task stack and
# its priorities, gains (Lambda_b = I2, Lambda_f = I10, lambda_o = 0.5), sigma_o,d = 16 cm,
# sigma_b,d, the formation, the inversion at t = 50 s.
# Ours (not given by the paper): the initial region and seed, the segment's coordinates, the
# physics step, the heading controller (the paper derives one from its ref. [15], not given: we steer
# the point 4 cm ahead of the axle, the front of the body), the duration of 100 s.
name: paper
description: The paper's Khepera II mission - reach a line formation avoiding a segment, then invert it.
duration: 100.0
seed: 7
timing: {physics_step: 0.005, measurement_period: 0.060, control_period: 0.200}
robots:
  model: khepera2
  count: 5
  overrides: {heading_controller: point_ahead, look_ahead: 0.04}
  initial: {random: {region: [[0.2, 0.2], [1.4, 0.7]], min_spacing: 0.2}}
sensing:
  noise: {kind: uniform, position: 0.005, heading_deg: 1.0}
obstacles:
  - segment: [[0.45, 1.0], [0.75, 1.0]]
tasks:                                  # highest priority first
  - obstacle_avoidance: {safety_distance: 0.16, gain: 0.5, avoid_robots: true}
  - barycenter: {target: [0.80, 1.50], gain: 1.0}
  - rigid_formation: {shape: {line: {spacing: 0.30, angle_deg: -25}}, gain: 1.0}
events:
  - {at: 50.0, formation: {permute: reverse}}
# Success in a study: both formations in time (the paper reaches the first in about 20 s), no contact.
metrics: {success: {phase_time_limits: [25.0, 30.0]}}
# The control law. `safe` (the default) is the paper's stack with every parameter above unchanged,
# plus a barrier on the bodies, a check of the commands and the trap escape (docs/safety.md).
# The paper's own law: `law: paper` (with the advancing activation above); its literal reading:
# `law: paper` and `activation: distance` in the obstacle task.
controller: {law: safe}
