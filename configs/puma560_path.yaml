# Example job: PUMA 560, a straight gripper line (law 'path': the segment is fixed, the timing
# free), from a joint pose to a gripper point.
name: puma560-path
robot: robots/puma560.yaml
start: {joints: [0.0, -0.8, 1.2, 0.0, 0.5, 0.0]}
target: {position: [0.30, 0.0, 0.15]}
law: {type: path}
transcription: {intervals: 30}
postprocess: {cycle: 0.004}
