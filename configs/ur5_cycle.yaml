# A pick-and-place work cycle on the UR5 (robot file from its URDF), optimised as one problem:
# fly by above the pick, straight down to it (stop, the gripper closes for 0.3 s), up and across
# with a 2 kg part (fly by within 2 cm), down to the place (stop, loaded, the gripper opens for
# 0.2 s), back home empty. 125 Hz controller (the CB3's 8 ms cycle). compare: what flying by
# buys against stopping at every point, and against chained point-to-point moves.
name: ur5-cycle
robot: robots/ur5.yaml
start: {joints: [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]}
moves:
  - name: approach
    target: {position: [0.30, 0.40, 0.35]}
    via: true
  - name: pick
    target: {position: [0.30, 0.40, 0.25]}
    law: {type: path}
    dwell: 0.3
  - name: carry
    target: {position: [0.40, -0.10, 0.40]}
    via: true
    tolerance: 0.02
    payload: {mass: 2.0, com: [0.0, 0.0, 0.05]}
  - name: place
    target: {position: [0.40, -0.30, 0.25]}
    payload: {mass: 2.0, com: [0.0, 0.0, 0.05]}
    dwell: 0.2
  - name: home
    target: start
transcription: {intervals: 16}
postprocess: {cycle: 0.008}
compare: [stops]
