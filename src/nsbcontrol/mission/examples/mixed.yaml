# A mixture of families: an L-shaped pocket on the way, opening towards the robots, and three
# small discs beside it, all drawn per seed; the paper's team, gains, line formation and inversion.
# Seeds that put a disc within d of a slot, or cut a slot off, are infeasible and counted apart.
name: mixed
description: The paper's team past an L-shaped pocket and three discs, drawn per seed.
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
- pocket:
    shape: L
    center:
    - [0.5, 1.1]
    - [0.8, 0.95]
    width: 0.6
    depth: 0.4
    facing_deg: [-120.0, -60.0]
- discs:
    region:
    - [-0.3, 0.8]
    - [1.9, 1.15]
    count: 3
    radius: [0.03, 0.05]
    gap: 0.33
tasks:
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
