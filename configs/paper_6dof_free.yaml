# Example job: the paper move with the free law (see README, 'Job file').
name: paper-free
robot: robots/paper_6dof.yaml
start: {joints: [0.0, 3.14, 4.71, 0.0, 0.0, 3.14]}
target: {position: [0.35, -0.25, 0.75]}
law:
  type: free
limits:
  torque_scale: 1.0
transcription: {intervals: 50, scheme: hermite_simpson}
postprocess: {cycle: 0.004}
