# The paper's team, gains, line formation and inversion; instead of its segment, a wall across the
# arena (the arena task closes its ends) with one 0.4 m gap whose place is drawn per seed.
# `nsb study wall_gap --seeds 0:200 --set controller.guidance=geodesic,none` compares guidance.
name: wall_gap
description: The paper's team behind a wall across the arena with one 0.4 m gap, drawn per seed.
duration: 100.0
seed: 7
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
- wall_gap:
    region:
    - [-0.4, -0.2]
    - [2.0, 2.4]
    y: 1.05
    width: 0.4
    at: [0.2, 0.8]
tasks:
- arena:
    min: [-0.4, -0.2]
    max: [2.0, 2.4]
- obstacle_avoidance: {safety_distance: 0.16, gain: 0.5, avoid_robots: true}
- barycenter:
    target: [0.8, 1.5]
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
