# expect: duration_tiny.yaml:2: duration: 1e-09 s is shorter than one physics step \(0.005 s\)
duration: 1.0e-9
robots: {count: 3, initial: {random: {region: [[0, 0], [1, 1]]}}}
tasks:
  - barycenter: {target: [0.5, 0.5]}
