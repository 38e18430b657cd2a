# expect: overlapping_poses.yaml:3: robots.initial.poses: robots 0 and 1 start overlapping \(0.010 m apart; bodies need 0.08 m\)
duration: 10
robots: {count: 2, initial: {poses: [[0.0, 0.0], [0.01, 0.0]]}}
tasks:
  - barycenter: {target: [0.5, 0.5]}
