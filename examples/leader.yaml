# A mission with a plug-in task (examples/custom_task.py): robot 0 leads the line to x = 1.2 m,
# the others keep 16 cm from each other and the barycenter where it was asked.
#   nsb run examples/leader.yaml   (its `plugins:` entry imports the task)
# The strict scheme protects the barycenter from the formation below the leader (see the plug-in's
# docstring); `composition: nsb` gives the paper's eq. (6).
name: leader
description: A plug-in task (leader_x) between the barycenter and the formation, strict priority.
duration: 20
plugins: [custom_task.py]     # relative to this file
seed: 3
robots:
  model: point
  count: 3
  overrides: {max_speed: 0.2}
  initial: {poses: [[0.0, 0.0], [0.3, 0.0], [0.6, 0.0]]}
sensing: {noise: {kind: none}}
tasks:
  - obstacle_avoidance: {safety_distance: 0.16}
  - barycenter: {target: [0.5, 0.5]}
  - leader_x: {x: 1.2}
  - rigid_formation: {shape: {line: {spacing: 0.3}}}
controller: {composition: strict}
