# The PUMA 560 example move (configs/puma560_path.yaml: straight gripper line) with drives at
# 45 % of their peak torque, so that effort limits bind, and every comparison strategy (README,
# "What optimal control buys"): ptp then scales its kinematic limits down to s < 1.
name: puma560-compare
robot: robots/puma560.yaml
start: {joints: [0.0, -0.8, 1.2, 0.0, 0.5, 0.0]}
target: {position: [0.30, 0.0, 0.15]}
law: {type: path}
limits: {torque_scale: 0.45}
transcription: {intervals: 30}
postprocess: {cycle: 0.004}
compare: [ptp, path, law, free]
