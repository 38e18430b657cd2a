# Five Khepera II robots sweep a field in a line abreast with forward-looking cameras, which should
# not look more than 45° off the sweep direction (+x): the heading_sector task, set-based, above
# the avoidance. The line drives at 3 cm/s (a barycenter trajectory) and at t = 45 s it inverts on
# the move (the paper's inversion): the robots cross each other with their headings held, so the
# crossing takes longer than a free one, and only the safe law's barrier on top may turn a robot
# further, to keep two apart. The headings are steered through the point 4 cm ahead of the axle
# (point_ahead), the only way a heading is steerable.
name: sweep
description: A line abreast sweeps forwards and inverts on the move, headings held within ±45°.
duration: 110.0
seed: 1
robots:
  model: khepera2
  count: 5
  overrides: {heading_controller: point_ahead, look_ahead: 0.04}
  initial: {random: {region: [[-0.4, -0.6], [0.2, 0.6]], min_spacing: 0.2, heading_deg: 0.0}}
tasks:
  - heading_sector: {center_deg: 0.0, half_width_deg: 45.0, gain: 2.0}
  - obstacle_avoidance: {safety_distance: 0.15, gain: 0.5, avoid_robots: true}
  - barycenter:
      trajectory: {line: {start: [0.3, 0.0], velocity: [0.03, 0.0]}}
      gain: 0.6
  - rigid_formation: {shape: {line: {spacing: 0.25, angle_deg: 90.0}}, gain: 0.6}
events:
  - {at: 45.0, formation: {permute: reverse}}
