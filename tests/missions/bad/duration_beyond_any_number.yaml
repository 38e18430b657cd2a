# expect: duration_beyond_any_number.yaml:2: duration: expected a number within ±1e\+09
duration: 1.0e12
robots: {count: 3, initial: {random: {region: [[0, 0], [1, 1]]}}}
tasks:
  - barycenter: {target: [0.5, 0.5]}
