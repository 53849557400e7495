# Unimation PUMA 560, standard Denavit-Hartenberg kinematics and the dynamic parameters of
# B. Armstrong, O. Khatib, J. Burdick, "The explicit dynamic model and inertial parameters of the
# PUMA 560 arm", ICRA 1986, as tabulated in P. Corke's Robotics Toolbox (mdl_puma560: link
# masses m, COM r and principal inertias I in the DH link frames, motor inertia Jm, gear ratio G).
#
# Standard DH  Rz(theta) Tz(d) Tx(a) Rx(alpha)  equals the paper's  A(alpha=theta, beta=alpha_DH,
# a=d, b=a_DH)  exactly (Tz and Rz commute), so every joint is revolute_z with
# beta = alpha_DH, a = d, b = a_DH.
#
# Differences from the source, all without effect on the dynamics:
# - link 1: the toolbox gives m = 0 and I = [0, 0.35, 0]; only the moment about the joint axis
#   (y of DH frame 1) matters for a link whose frame origin lies on the fixed base axis, so we use
#   m = 1 kg at that origin and I = [0.175, 0.35, 0.175] (a physically valid thin disc).
# - link 3: the published principal inertias [0.066, 0.086, 0.0125] break the triangle
#   inequality (0.066 + 0.0125 < 0.086), which no rigid body can; Izz is raised to 0.020 kg m^2,
#   the smallest round value that makes the tensor physically valid.
# - armature = Jm * G^2 (reflected motor inertia), which the toolbox adds to M's diagonal.
# ASSUMPTIONS (not in the source): velocity, acceleration and jerk limits; efforts are the
# commonly quoted PUMA 560 peak joint torques (97.6, 186.4, 89.4, 24.2, 20.1, 21.3 N m);
# position limits are the toolbox's qlim.
name: puma560
gravity: [0.0, 0.0, -9.81]
joints:
  - name: j1
    type: revolute_z
    beta: 1.5707963267948966
    armature: 0.78404
    limits: {position: [-2.7925, 2.7925], velocity: 3.0, acceleration: 15.0, jerk: 150.0, effort: 97.6}
    link: {mass: 1.0, com: [0, 0, 0], inertia: [0.175, 0.35, 0.175, 0, 0, 0]}
  - name: j2
    type: revolute_z
    b: 0.4318
    armature: 2.32482
    limits: {position: [-3.9270, 0.7854], velocity: 3.0, acceleration: 15.0, jerk: 150.0, effort: 186.4}
    link: {mass: 17.4, com: [-0.3638, 0.006, 0.2275], inertia: [0.13, 0.524, 0.539, 0, 0, 0]}
  - name: j3
    type: revolute_z
    beta: -1.5707963267948966
    a: 0.15005
    b: 0.0203
    armature: 0.57685
    limits: {position: [-0.7854, 3.9270], velocity: 3.0, acceleration: 15.0, jerk: 150.0, effort: 89.4}
    link: {mass: 4.8, com: [-0.0203, -0.0141, 0.070], inertia: [0.066, 0.086, 0.020, 0, 0, 0]}   # Izz 0.0125 -> 0.020, see header
  - name: j4
    type: revolute_z
    beta: 1.5707963267948966
    a: 0.4318
    armature: 0.19079
    limits: {position: [-1.9199, 2.9671], velocity: 5.0, acceleration: 25.0, jerk: 250.0, effort: 24.2}
    link: {mass: 0.82, com: [0, 0.019, 0], inertia: [1.8e-3, 1.3e-3, 1.8e-3, 0, 0, 0]}
  - name: j5
    type: revolute_z
    beta: -1.5707963267948966
    armature: 0.17071
    limits: {position: [-1.7453, 1.7453], velocity: 5.0, acceleration: 25.0, jerk: 250.0, effort: 20.1}
    link: {mass: 0.34, com: [0, 0, 0], inertia: [0.3e-3, 0.4e-3, 0.3e-3, 0, 0, 0]}
  - name: j6
    type: revolute_z
    armature: 0.19406
    limits: {position: [-4.6426, 4.6426], velocity: 5.0, acceleration: 25.0, jerk: 250.0, effort: 21.3}
    link: {mass: 0.09, com: [0, 0, 0.032], inertia: [0.15e-3, 0.15e-3, 0.04e-3, 0, 0, 0]}
tool:
  offset: [0.0, 0.0, 0.0]
