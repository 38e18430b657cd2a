# The paper's team in front of a cup (0.6 m wide, 0.4 m deep) that opens towards the robots, on
# the way to the formation; its centre is drawn per seed.
name: cup
description: The paper's team in front of a 0.6 m cup that opens towards it, drawn per seed.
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
- pocket:
    shape: cup
    center:
    - [0.6, 1.0]
    - [0.75, 0.85]
    width: 0.6
    depth: 0.4
    facing_deg: -90.0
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
