# The paper's team in an open field with a large disc (0.3-0.45 m radius, drawn per seed) between it
# and its goal: the line formation has room round the disc, so guidance leads it past whole, on one
# side, instead of the robots splitting round both.
name: boulder
description: The paper's team past a large disc drawn per seed, in an open field, its line formation led whole.
duration: 100.0
seed: 1
timing: {physics_step: 0.005, measurement_period: 0.06, control_period: 0.2}
robots:
  model: khepera2
  count: 5
  overrides: {heading_controller: point_ahead, look_ahead: 0.04}
  initial:
    random:
      region:
      - [0.2, 0.2]
      - [1.4, 0.7]
      min_spacing: 0.2
sensing:
  noise: {kind: uniform, position: 0.005, heading_deg: 1.0}
layout:
- discs:
    region:
    - [0.5, 1.6]
    - [1.1, 1.9]
    count: 1
    radius: [0.3, 0.45]
    gap: 0.33
tasks:
- obstacle_avoidance: {safety_distance: 0.16, gain: 0.5, avoid_robots: true}
- barycenter:
    target: [0.8, 3.4]
    gain: 1.0
- rigid_formation:
    shape:
      line: {spacing: 0.3, angle_deg: -25}
    gain: 1.0
events:
- at: 50.0
  formation: {permute: reverse}
metrics:
  success:
    phase_time_limits: [45.0, 30.0]
