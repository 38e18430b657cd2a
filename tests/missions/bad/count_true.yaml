# expect: count_true.yaml:3: robots.count: Input should be a valid integer \(got True\)
duration: 10
robots: {count: true, initial: {random: {region: [[0, 0], [1, 1]]}}}
tasks:
  - barycenter: {target: [0.5, 0.5]}
