# expect: pose_far_away.yaml:3: robots.initial.poses\[1\]\[0\]: expected a number within ±1e\+09
duration: 10
robots: {count: 2, initial: {poses: [[0.0, 0.0], [1.0e300, 0.0]]}}
tasks:
  - barycenter: {target: [0.5, 0.5]}
