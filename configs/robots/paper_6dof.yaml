# The 6-DOF arm of Ivanov, Ivanova, Meleshkova, "Calculation and Optimization of Industrial Robots
# Motion" (shared/paper/), in SI units and in the paper's transition-matrix form
#   A(alpha, beta, a, b) = Tz(a) Rz(alpha) Tx(b) Rx(beta).
# From the paper: the joint types (A01..A56: revolute_z, revolute_x, revolute_x, revolute_z,
# prismatic_z, revolute_x), the lengths a1..a5 (30, 50, 30, 20, 20 cm -> 0.30 .. 0.20 m; the
# printed a6 = 10 cm does not enter A01..A56 or the gripper coordinates x06, y06, z06, so the
# gripper is the origin of frame 6: tool offset 0) and the masses m1..m6 = 200, 100, 30, 20, 10,
# 30 kg, placed at the frame origins as the printed potential energy implies.
#
# ASSUMPTIONS (the paper gives none of these): the inertia tensors (solid cylinders / a compact
# gripper of the stated masses, about the COM = frame origin), every limit below, and no
# armature. They are chosen for an arm of this size; tests/models check that every drive can
# hold the arm against gravity anywhere in the joint range, with margin.
name: paper-6dof
gravity: [0.0, 0.0, -9.81]
joints:
  - name: q1            # base turn about the vertical axis
    type: revolute_z
    a: 0.30
    limits: {position: [-3.1416, 3.1416], velocity: 2.0, acceleration: 10.0, jerk: 100.0, effort: 800.0}
    link: {mass: 200.0, inertia: [3.5, 3.5, 4.0, 0.0, 0.0, 0.0]}       # cylinder r 0.2 m, h 0.3 m
  - name: q2            # shoulder
    type: revolute_x
    a: 0.50
    limits: {position: [0.5, 5.8], velocity: 2.0, acceleration: 10.0, jerk: 100.0, effort: 1200.0}
    link: {mass: 100.0, inertia: [2.65, 2.65, 1.125, 0.0, 0.0, 0.0]}   # cylinder r 0.15 m, h 0.5 m
  - name: q3            # elbow
    type: revolute_x
    a: 0.30
    limits: {position: [1.5, 6.2], velocity: 2.5, acceleration: 12.0, jerk: 120.0, effort: 600.0}
    link: {mass: 30.0, inertia: [0.252, 0.252, 0.054, 0.0, 0.0, 0.0]}  # rod r 0.06 m, l 0.3 m
  - name: q4            # forearm roll about its own axis
    type: revolute_z
    a: 0.20
    limits: {position: [-3.1416, 3.1416], velocity: 3.0, acceleration: 15.0, jerk: 150.0, effort: 60.0}
    link: {mass: 20.0, inertia: [0.079, 0.079, 0.025, 0.0, 0.0, 0.0]}  # rod r 0.05 m, l 0.2 m
  - name: q5            # arm extension (sliding joint), metres
    type: prismatic_z
    limits: {position: [0.0, 0.3], velocity: 0.5, acceleration: 5.0, jerk: 50.0, effort: 1000.0}
    link: {mass: 10.0, inertia: [0.079, 0.079, 0.008, 0.0, 0.0, 0.0]}  # rod r 0.04 m, l 0.3 m
  - name: q6            # wrist / gripper pitch
    type: revolute_x
    a: 0.20
    limits: {position: [0.0, 6.2832], velocity: 4.0, acceleration: 20.0, jerk: 200.0, effort: 60.0}
    link: {mass: 30.0, inertia: [0.12, 0.12, 0.12, 0.0, 0.0, 0.0]}     # compact gripper + part
tool:
  offset: [0.0, 0.0, 0.0]
