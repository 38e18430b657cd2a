# expect: duplicate_key.yaml:5: the key 'duration' appears twice \(also on line 2\)
duration: 10
robots: {count: 3, initial: {random: {region: [[0, 0], [1, 1]]}}}
tasks: [{barycenter: {target: [0.5, 0.5]}}]
duration: 20
