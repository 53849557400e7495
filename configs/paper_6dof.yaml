# The README's main job: the paper's arm, from the paper's initial pose (q = [0, 3.14, 4.71, 0,
# 0, 3.14]) to a gripper target, along a straight line with a constant-acceleration phase and a
# constant-deceleration phase (the paper's uniformly variable motion, rest to rest).
name: paper-move
robot: robots/paper_6dof.yaml
start: {joints: [0.0, 3.14, 4.71, 0.0, 0.0, 3.14]}
target: {position: [0.35, -0.25, 0.75]}
law:
  type: accel_decel
limits:
  torque_scale: 1.0
transcription: {intervals: 50, scheme: hermite_simpson}
postprocess: {cycle: 0.004}
