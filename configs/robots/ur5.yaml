# Universal Robots UR5 (CB3) from its URDF: urdf/ur5.urdf (example-robot-data, BSD 2-Clause,
# see urdf/LICENSE.example-robot-data). Effort and velocity limits are the URDF's; acceleration
# and jerk come from urdf/ur5_joint_limits.yaml (assumptions: UR publishes none, see there).
# `cycleopt convert urdf/ur5.urdf` shows the same chain in the paper's form (the UR5's DH
# parameters).
name: ur5
urdf: urdf/ur5.urdf
base_link: base_link
tip_link: tool0                      # UR's tool flange frame (z out of the flange)
joint_limits: urdf/ur5_joint_limits.yaml
