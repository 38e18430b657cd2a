# expect: duration_huge.yaml:2: duration: 1e\+12 s is 2e\+14 physics steps of 0.005 s; at most 2e\+09
duration: 1.0e12
robots: {count: 3, initial: {random: {region: [[0, 0], [1, 1]]}}}
tasks:
  - barycenter: {target: [0.5, 0.5]}
