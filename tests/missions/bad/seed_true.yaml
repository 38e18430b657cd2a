# expect: seed_true.yaml:3: seed: Input should be a valid integer \(got True\)
duration: 10
seed: true
robots: {count: 3, initial: {random: {region: [[0, 0], [1, 1]]}}}
tasks:
  - barycenter: {target: [0.5, 0.5]}
