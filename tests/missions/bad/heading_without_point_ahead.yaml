# expect: heading_without_point_ahead.yaml:\d+: tasks\[0\]\.heading_sector: a heading is steered through the point ahead of the axle: needs robots with heading_controller: point_ahead \(got 'heading'\)
duration: 10.0
robots: {model: khepera2, count: 2, initial: {poses: [[0, 0, 0], [0.3, 0, 0]]}}
tasks:
  - heading_sector: {half_width_deg: 45}
  - barycenter: {target: [0, 0]}
