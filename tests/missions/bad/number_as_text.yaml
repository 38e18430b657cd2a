# expect: number_as_text.yaml:5: tasks\[0\].barycenter.gain: Input should be a valid number
duration: 10
robots: {count: 3, initial: {random: {region: [[0, 0], [1, 1]]}}}
tasks:
  - barycenter: {target: [0.5, 0.5], gain: "1.5"}
