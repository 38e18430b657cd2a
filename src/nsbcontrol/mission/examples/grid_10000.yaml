# Ten thousand point robots head from a scatter for a 100 x 100 grid, carry it towards a field of
# discs and re-form it as a 200 x 50 grid: the scale case of the compiled cell grid, with the safe
# law (barrier and command check) and the safety monitor on. It measures the control step at scale,
# not a formation reached: the slots go by robot index, so robots cross the whole 50 m field at
# 0.3 m/s and in its 40 s the grid is not reached (the median slot error falls from 21.5 m to
# 15.4 m, with no contact).
name: grid_10000
description: 10 000 robots head for a grid through a disc field (a load case of the control step).
duration: 40.0
seed: 3
robots:
  model: point
  count: 10000
  overrides: {body_radius: 0.04, max_speed: 0.3}
  initial: {random: {region: [[-25.0, -25.0], [25.0, 25.0]], min_spacing: 0.2}}
obstacles:
  - circle: {center: [-6.0, 24.0], radius: 1.0}
  - circle: {center: [0.0, 27.0], radius: 1.2}
  - circle: {center: [6.0, 24.0], radius: 1.0}
  - circle: {center: [-3.0, 31.0], radius: 0.8}
  - circle: {center: [3.0, 31.0], radius: 0.8}
tasks:
  - obstacle_avoidance: {safety_distance: 0.2, gain: 0.5, avoid_robots: true}
  - barycenter: {target: [0.0, 0.0], gain: 0.5}
  - rigid_formation: {shape: {grid: {columns: 100, spacing: 0.3}}, gain: 1.0}
events:
  - at: 15.0
    barycenter: {waypoints: [[15.0, 0.0, 0.0], [35.0, 0.0, 6.0]]}
  - at: 25.0
    formation: {shape: {grid: {columns: 200, spacing: 0.3}}}
