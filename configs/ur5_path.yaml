# Example job: Universal Robots UR5 (robot file from its URDF), a straight gripper line (law
# 'path': segment fixed, timing free) from UR's usual home pose (tool pointing down) to a point
# 0.5 m away, with a 2 kg part in the gripper 5 cm out along the tool axis. 125 Hz controller
# (the CB3's 8 ms cycle).
name: ur5-path
robot: robots/ur5.yaml
start: {joints: [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]}
target: {position: [0.30, 0.40, 0.30]}
law: {type: path}
payload: {mass: 2.0, com: [0.0, 0.0, 0.05], inertia: [0.002, 0.002, 0.001, 0.0, 0.0, 0.0]}
transcription: {intervals: 30}
postprocess: {cycle: 0.008}
