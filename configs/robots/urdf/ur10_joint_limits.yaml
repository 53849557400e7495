# MoveIt joint_limits.yaml for the UR10 (CB3): acceleration and jerk, which a URDF cannot hold.
# Universal Robots publishes no joint acceleration or jerk limits for the CB3 UR10 (its data
# sheet gives joint speeds, 120 deg/s on base and shoulder and 180 deg/s on the others, and a
# tool speed of 1 m/s only).
# ASSUMPTION, chosen conservative (a heavier arm than the UR5): 4 rad/s^2 on the base and
# shoulder, 6 rad/s^2 on the elbow, 10 rad/s^2 on the wrists, jerk 10x the acceleration per
# second. Velocities and efforts come from the URDF.
joint_limits:
  shoulder_pan_joint:  {has_acceleration_limits: true, max_acceleration: 4.0,  has_jerk_limits: true, max_jerk: 40.0}
  shoulder_lift_joint: {has_acceleration_limits: true, max_acceleration: 4.0,  has_jerk_limits: true, max_jerk: 40.0}
  elbow_joint:         {has_acceleration_limits: true, max_acceleration: 6.0,  has_jerk_limits: true, max_jerk: 60.0}
  wrist_1_joint:       {has_acceleration_limits: true, max_acceleration: 10.0, has_jerk_limits: true, max_jerk: 100.0}
  wrist_2_joint:       {has_acceleration_limits: true, max_acceleration: 10.0, has_jerk_limits: true, max_jerk: 100.0}
  wrist_3_joint:       {has_acceleration_limits: true, max_acceleration: 10.0, has_jerk_limits: true, max_jerk: 100.0}
