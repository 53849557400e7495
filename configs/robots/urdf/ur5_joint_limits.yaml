# MoveIt joint_limits.yaml for the UR5 (CB3): acceleration and jerk, which a URDF cannot hold.
# Universal Robots publishes no joint acceleration or jerk limits for the CB3 UR5 (its data
# sheet gives joint speeds, 180 deg/s, and a tool speed of 1 m/s only).
# ASSUMPTION, chosen conservative: 6 rad/s^2 on the base, shoulder and elbow and 10 rad/s^2 on
# the wrists, jerk 10x the acceleration per second (ramps of 0.1 s). Velocities and efforts
# come from the URDF (cycleopt reads only the acceleration and jerk entries).
joint_limits:
  shoulder_pan_joint:  {has_acceleration_limits: true, max_acceleration: 6.0,  has_jerk_limits: true, max_jerk: 60.0}
  shoulder_lift_joint: {has_acceleration_limits: true, max_acceleration: 6.0,  has_jerk_limits: true, max_jerk: 60.0}
  elbow_joint:         {has_acceleration_limits: true, max_acceleration: 6.0,  has_jerk_limits: true, max_jerk: 60.0}
  wrist_1_joint:       {has_acceleration_limits: true, max_acceleration: 10.0, has_jerk_limits: true, max_jerk: 100.0}
  wrist_2_joint:       {has_acceleration_limits: true, max_acceleration: 10.0, has_jerk_limits: true, max_jerk: 100.0}
  wrist_3_joint:       {has_acceleration_limits: true, max_acceleration: 10.0, has_jerk_limits: true, max_jerk: 100.0}
