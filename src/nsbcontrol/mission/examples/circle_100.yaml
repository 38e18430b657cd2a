# A hundred point robots gather from a random scatter into a circle of 3 m radius: the scale case,
# where robot–robot neighbours come from the compiled cell grid. Each robot takes the slot of least
# total distance (assign: optimal): with robot i on slot i, the ways from a scatter cross and the
# robots jam in the middle (nsb study circle_100 --set tasks.2.rigid_formation.assign=fixed).
name: circle_100
description: 100 robots form a circle (cell-grid neighbours, O(n) closed forms).
duration: 60.0
seed: 1
robots:
  model: point
  count: 100
  overrides: {body_radius: 0.04, max_speed: 0.15}
  initial: {random: {region: [[-3.0, -3.0], [3.0, 3.0]], min_spacing: 0.2}}
tasks:
  - obstacle_avoidance: {safety_distance: 0.2, gain: 0.5, avoid_robots: true}
  - barycenter: {target: [0.0, 0.0], gain: 1.0}
  - rigid_formation: {shape: {polygon: {radius: 3.0}}, gain: 1.0, assign: optimal}
