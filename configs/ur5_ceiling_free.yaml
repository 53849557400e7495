# Example job: the UR5 mounted on the ceiling (robots/ur5_ceiling.yaml: base_link rotated by pi
# about the world x axis; gravity [0, 0, -9.81] in the world, so the arm hangs down from the
# world origin). The free-path minimum-time move from the home pose (mirrored: the tool points
# up) to a point below the base.
name: ur5-ceiling-free
robot: robots/ur5_ceiling.yaml
start: {joints: [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]}
target: {position: [0.30, 0.40, -0.30]}
law: {type: free}
transcription: {intervals: 30}
postprocess: {cycle: 0.008}
