# expect: duration_huge.yaml:2: duration: 1e\+08 s is 2e\+10 physics steps of 0.005 s; at most 2e\+09
duration: 1.0e8
robots: {count: 3, initial: {random: {region: [[0, 0], [1, 1]]}}}
tasks:
  - barycenter: {target: [0.5, 0.5]}
