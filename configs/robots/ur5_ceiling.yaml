# The UR5 of ur5.yaml hung from the ceiling: base_link rotated by pi about the world x axis
# (mount: world <- base_link), so the arm hangs down from the world origin. Gravity stays
# [0, 0, -9.81] in the world frame: at the same joints every gravity torque of the
# floor-mounted arm changes sign (tested in tests/models/test_urdf.py).
name: ur5-ceiling
urdf: urdf/ur5.urdf
base_link: base_link
tip_link: tool0
joint_limits: urdf/ur5_joint_limits.yaml
mount: {xyz: [0.0, 0.0, 0.0], rpy: [3.141592653589793, 0.0, 0.0]}
gravity: [0.0, 0.0, -9.81]
