# expect: align_without_path.yaml:\d+: tasks\[1\]\.rigid_formation\.align_with_path: the formation faces along the barycenter's path: give the barycenter a trajectory or waypoints
duration: 10.0
robots: {model: point, count: 3, initial: {poses: [[0, 0], [0.3, 0], [0, 0.3]]}}
tasks:
  - barycenter: {target: [1, 0]}
  - rigid_formation: {shape: {line: {spacing: 0.2}}, align_with_path: true}
