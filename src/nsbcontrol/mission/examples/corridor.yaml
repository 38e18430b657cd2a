# The paper's team, gains, line formation and inversion; a wall across the arena (the arena task
# closes its ends) whose only opening is a 0.6 m corridor, 0.45 m wide, tilted by a direction
# drawn per seed. The line (1.2 m long) cannot pass it as it stands: each robot goes through.
# `nsb study corridor --seeds 0:200 --set controller.guidance=geodesic,none` compares guidance.
name: corridor
description: The paper's team below a wall whose only opening is a corridor, its tilt drawn per seed.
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
      - [1.4, 0.6]
      min_spacing: 0.2
sensing:
  noise: {kind: uniform, position: 0.005, heading_deg: 1.0}
obstacles:
- segment: [[-0.4, 0.85], [0.575, 0.85]]
- segment: [[1.025, 0.85], [2.0, 0.85]]
layout:
- corridor:
    start: [0.8, 0.85]
    length: 0.6
    width: 0.45
    angle_deg: [75.0, 105.0]
tasks:
- arena:
    min: [-0.4, -0.2]
    max: [2.0, 2.4]
- obstacle_avoidance: {safety_distance: 0.16, gain: 0.5, avoid_robots: true}
- barycenter:
    target: [0.8, 1.95]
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
