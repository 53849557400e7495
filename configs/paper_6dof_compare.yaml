# The README's main job (configs/paper_6dof.yaml: the paper's arm, straight accelerate-decelerate
# move) with every comparison strategy: a conventional joint-space Ruckig point-to-point move
# (ptp), the straight gripper line with free timing (path), the paper's constant-acceleration law
# (law) and the free-path optimum (free). summary.json -> compare, plots/compare.png.
name: paper-move-compare
robot: robots/paper_6dof.yaml
start: {joints: [0.0, 3.14, 4.71, 0.0, 0.0, 3.14]}
target: {position: [0.35, -0.25, 0.75]}
law:
  type: accel_decel
limits:
  torque_scale: 1.0
transcription: {intervals: 50, scheme: hermite_simpson}
postprocess: {cycle: 0.004}
compare: [ptp, path, law, free]
