# Franka Emika Panda from its URDF: urdf/panda.urdf (example-robot-data, BSD 2-Clause, see
# urdf/LICENSE.example-robot-data; originally franka_ros, Apache-2.0). The hand and its
# fingers (a prismatic joint and its mimic) are off the arm's chain: held closed (q = 0) and
# lumped into link 7. Tool frame: panda_hand_tcp (between the fingertips).
# Effort, velocity and position limits are the URDF's. Acceleration and jerk: Franka's
# published joint-space limits for the Panda, "Robot and interface specifications", Limits for
# Panda (https://frankaemika.github.io/docs/control_parameters.html): q_ddot_max =
# [15, 7.5, 10, 12.5, 15, 20, 20] rad/s^2, q_dddot_max = [7500, 3750, 5000, 6250, 7500, 10000,
# 10000] rad/s^3. The shortest jerk ramp is then 2 ms: the Panda runs at 1 kHz (jobs use a
# 1 ms cycle).
name: panda
urdf: urdf/panda.urdf
base_link: panda_link0
tip_link: panda_hand_tcp
joints:
  panda_joint1: {limits: {acceleration: 15.0, jerk: 7500.0}}
  panda_joint2: {limits: {acceleration: 7.5, jerk: 3750.0}}
  panda_joint3: {limits: {acceleration: 10.0, jerk: 5000.0}}
  panda_joint4: {limits: {acceleration: 12.5, jerk: 6250.0}}
  panda_joint5: {limits: {acceleration: 15.0, jerk: 7500.0}}
  panda_joint6: {limits: {acceleration: 20.0, jerk: 10000.0}}
  panda_joint7: {limits: {acceleration: 20.0, jerk: 10000.0}}
