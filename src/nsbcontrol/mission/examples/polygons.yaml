# Four small convex polygons (3 to 6 sides, 5 to 9 cm to their corners) scattered between the start
# and the formation, no two circumscribed circles closer than 0.33 m (about 2d); some seeds put a
# polygon within d of a slot: those runs are infeasible and counted apart.
name: polygons
description: The paper's team through four small convex polygons scattered in the way, at least 0.33 m apart.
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
- polygons:
    region:
    - [-0.3, 0.78]
    - [1.9, 1.18]
    count: 4
    size: [0.05, 0.09]
    sides: [3, 6]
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
