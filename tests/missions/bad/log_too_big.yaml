# expect: log_too_big.yaml:2: duration: the log of 50000000 control steps of 10000 robots needs about .* GiB, more than half of this machine's
duration: 1.0e7
robots: {count: 10000, initial: {random: {region: [[0, 0], [1000, 1000]]}}}
tasks:
  - barycenter: {target: [0.5, 0.5]}
