# Five Khepera II robots drive a figure eight in single file: the barycenter task tracks a
# lemniscate (2 m by 1 m, one lap in 150 s) with its exact rate as feed-forward, and the rigid
# formation is a column whose axis the path turns (align_with_path: the offsets' x axis points where
# the target goes, the path's turn rate the feed-forward of σ_f,d). The robots start scattered
# beside the path and avoid each other (the safe law) while they fall into line.
name: convoy
description: A column of five robots follows a figure eight, its axis along the path.
duration: 150.0
seed: 2
robots:
  model: khepera2
  count: 5
  overrides: {heading_controller: point_ahead, look_ahead: 0.04}
  initial: {random: {region: [[-0.5, -0.9], [0.5, -0.5]], min_spacing: 0.2}}
tasks:
  - obstacle_avoidance: {safety_distance: 0.15, gain: 0.5, avoid_robots: true}
  - barycenter:
      trajectory: {lemniscate: {center: [0.0, 0.0], size: 1.0, period: 150.0, t0: 10.0}}
      gain: 0.6
  - rigid_formation:
      shape: {line: {spacing: 0.2, angle_deg: 0.0}}
      gain: 0.6
      align_with_path: true
