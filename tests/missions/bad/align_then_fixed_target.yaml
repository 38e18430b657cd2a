# expect: align_then_fixed_target.yaml:\d+: events\[0\]\.barycenter\.target: a fixed target; the formation faces along the barycenter's path
duration: 10.0
robots: {model: point, count: 3, initial: {poses: [[0, 0], [0.3, 0], [0, 0.3]]}}
tasks:
  - barycenter: {trajectory: {line: {start: [0, 0], velocity: [0.05, 0]}}}
  - rigid_formation: {shape: {line: {spacing: 0.2}}, align_with_path: true}
events:
  - {at: 5.0, barycenter: {target: [1, 1]}}
