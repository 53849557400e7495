# Example job: Franka Emika Panda (robot file from its URDF; Franka's published acceleration and
# jerk limits), a straight gripper line from the Panda's "ready" pose to a point 0.42 m away.
# The Panda's controller runs at 1 kHz: 1 ms cycle (its jerk ramps are 2 ms short).
name: panda-path
robot: robots/panda.yaml
start: {joints: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]}
target: {position: [0.45, 0.30, 0.30]}
law: {type: path}
transcription: {intervals: 20}
postprocess: {cycle: 0.001}
