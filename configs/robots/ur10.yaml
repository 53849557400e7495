# Universal Robots UR10 (CB3) from its URDF: urdf/ur10.urdf (example-robot-data, BSD 2-Clause,
# see urdf/LICENSE.example-robot-data). Effort and velocity limits are the URDF's; acceleration
# and jerk come from urdf/ur10_joint_limits.yaml (assumptions: UR publishes none, see there).
name: ur10
urdf: urdf/ur10.urdf
base_link: base_link
tip_link: tool0
joint_limits: urdf/ur10_joint_limits.yaml
