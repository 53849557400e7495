# A pick-and-place work cycle on the paper's arm, optimised as one problem: fly by above the
# pick, down to the pick on a straight line (stop, the gripper closes for 0.3 s), up and across
# with the part (fly by, loaded), down to the place (stop, the gripper opens), back home.
name: paper-cycle
robot: robots/paper_6dof.yaml
start: {joints: [0.0, 3.14, 4.71, 0.0, 0.0, 3.14]}
moves:
  - name: approach
    target: {position: [0.35, -0.25, 0.80]}
    via: true
  - name: pick
    target: {position: [0.35, -0.25, 0.75]}
    law: {type: path}
    dwell: 0.3
  - name: carry
    target: {position: [0.25, -0.40, 0.75]}
    via: true
    tolerance: 0.02
  - name: place
    target: {position: [0.25, -0.45, 0.65]}
    dwell: 0.2
  - name: home
    target: start
transcription: {intervals: 20}
postprocess: {cycle: 0.004}
