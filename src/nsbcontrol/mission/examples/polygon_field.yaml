# Twelve robots in a grid formation pass a field of polygonal and round obstacles to a goal beyond
# it (guidance leads the grid round the field whole, where it has room); the distance to a polygon
# is to its boundary, and solids push a robot out.
name: polygon_field
description: 12 robots in a 4x3 grid pass a field of polygons and discs.
duration: 90.0
seed: 1
robots:
  model: khepera2
  count: 12
  overrides: {heading_controller: point_ahead, look_ahead: 0.04}
  initial: {random: {region: [[0.0, 0.0], [2.0, 0.8]], min_spacing: 0.25}}
obstacles:
  - polygon: [[0.3, 1.4], [0.6, 1.3], [0.7, 1.6], [0.4, 1.75]]
  - polygon: [[1.2, 1.2], [1.5, 1.25], [1.35, 1.55]]
  - polygon: [[1.9, 1.5], [2.2, 1.45], [2.25, 1.8], [1.95, 1.85]]
  - circle: {center: [0.95, 1.9], radius: 0.12}
  - circle: {center: [1.6, 2.2], radius: 0.1}
tasks:
  - obstacle_avoidance: {safety_distance: 0.16, gain: 0.5, avoid_robots: true}
  - barycenter: {target: [1.2, 3.0], gain: 0.5}
  - rigid_formation: {shape: {grid: {columns: 4, spacing: 0.3}}, gain: 1.0}
