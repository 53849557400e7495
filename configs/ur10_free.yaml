# Example job: Universal Robots UR10 (robot file from its URDF), the free-path minimum-time move
# (law 'free': only the end points at rest) from UR's home pose to a gripper point, carrying a
# 5 kg part. 125 Hz controller (the CB3's 8 ms cycle).
name: ur10-free
robot: robots/ur10.yaml
start: {joints: [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]}
target: {position: [0.40, 0.60, 0.40]}
law: {type: free}
payload: {mass: 5.0, com: [0.0, 0.0, 0.08]}
transcription: {intervals: 30}
postprocess: {cycle: 0.008}
