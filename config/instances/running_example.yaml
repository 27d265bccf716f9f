# The paper's running example (Fig. 2): nine objects whose dependency graph has
# the cycle 0 -> 1 -> 2 -> 3 -> 0, the chain 6 -> 5 -> 4 (4 is its free end) and
# the independent objects 7 and 8.
format: sdar-instance/1
name: running_example
category: custom
objects:
  - {id: 0, shape: box,      size: [0.045, 0.035, 0.05], start: [-0.15, 0.15, 0.0], goal: [-0.05, 0.15, 0.3]}
  - {id: 1, shape: box,      size: [0.045, 0.035, 0.05], start: [-0.05, 0.15, 0.0], goal: [-0.05, 0.05, -0.3]}
  - {id: 2, shape: cylinder, size: [0.040, 0.040, 0.06], start: [-0.05, 0.05, 0.0], goal: [-0.15, 0.05, 0.0]}
  - {id: 3, shape: box,      size: [0.040, 0.040, 0.05], start: [-0.15, 0.05, 0.0], goal: [-0.15, 0.15, 0.785]}
  - {id: 4, shape: box,      size: [0.045, 0.035, 0.05], start: [0.05, 0.15, 0.0],  goal: [0.05, 0.05, 1.2]}
  - {id: 5, shape: box,      size: [0.045, 0.035, 0.05], start: [0.15, 0.15, 0.0],  goal: [0.05, 0.15, 1.57]}
  - {id: 6, shape: box,      size: [0.045, 0.035, 0.05], start: [0.15, 0.05, 0.0],  goal: [0.15, 0.15, 0.5]}
  - {id: 7, shape: cylinder, size: [0.040, 0.040, 0.06], start: [-0.15, -0.15, 0.0], goal: [-0.05, -0.15, 0.0]}
  - {id: 8, shape: box,      size: [0.040, 0.040, 0.05], start: [0.15, -0.15, 0.0], goal: [0.05, -0.15, 0.4]}
