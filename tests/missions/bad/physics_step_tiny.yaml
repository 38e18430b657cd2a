# expect: physics_step_tiny.yaml:3: timing.physics_step: 1e-300 s makes 2e\+299 physics steps per control period; at most 100000
duration: 10
timing: {physics_step: 1.0e-300, measurement_period: 0.06, control_period: 0.2}
robots: {count: 3, initial: {random: {region: [[0, 0], [1, 1]]}}}
tasks:
  - barycenter: {target: [0.5, 0.5]}
