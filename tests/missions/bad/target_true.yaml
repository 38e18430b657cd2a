# expect: target_true.yaml:5: tasks\[0\].barycenter.target\[0\]: Input should be a valid number
duration: 10
robots: {count: 3, initial: {random: {region: [[0, 0], [1, 1]]}}}
tasks:
  - barycenter: {target: [true, 0.5]}
