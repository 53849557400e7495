"""The paper's data (section III) in its own units: cm, kg, s. Shared by the Cauchy-problem
reproduction (``paper``) and the closed-form gripper law (``paper_law``)."""

import numpy as np

# ----- the paper's data (section III), paper units: cm, kg, s ------------------------------------
G_CM = 981.0                                                   # cm/s^2
LENGTHS_CM = {"a1": 30.0, "a2": 50.0, "a3": 30.0, "a4": 20.0, "a5": 20.0, "a6": 10.0}
MASSES = np.array([200.0, 100.0, 30.0, 20.0, 10.0, 30.0])     # kg, m1..m6
Q_PAPER = np.array([100.0, 10.0, 10000.0, 0.1, 0.1, 0.01])     # kg cm^2/s^2 (q5: kg cm/s^2)
Q0 = np.array([0.0, 3.14, 4.71, 0.0, 0.0, 3.14])              # rad (q5: cm)
QD0 = np.zeros(6)
T_END = 1.0                                                    # s
JOINT_TYPES = ("revolute_z", "revolute_x", "revolute_x", "revolute_z", "prismatic_z", "revolute_x")
# the driven-parameter offsets of A01..A56: A45 = Tz(q5) has no fixed shift, A56 = Tz(a5) Rx(q6)
A_CM = (LENGTHS_CM["a1"], LENGTHS_CM["a2"], LENGTHS_CM["a3"], LENGTHS_CM["a4"], 0.0,
        LENGTHS_CM["a5"])
NAMES = ("q1", "q2", "q3", "q4", "q5", "q6")
UNITS = ("rad", "rad", "rad", "rad", "cm", "rad")

# printed solution q_k(t) = c0 + c1 t + c2 t^2
PRINTED = np.array([
    [-0.005, -0.003, 0.007],
    [3.1, 0.128, -0.011],
    [4.507, 0.588, -0.049],
    [0.0, 0.0, 0.167],
    [2.298, -10.948, 8.342],
    [0.0, 0.0, 0.239],
])
# rotor-like inertias of joints 4 and 6 inferred from the printed coefficients 0.167 and 0.239
J4 = Q_PAPER[3] / (2.0 * PRINTED[3, 2])                        # = 0.5 (i4^2 m4 + i5^2 m5 + i6^2 m6)
J6 = Q_PAPER[5] / (2.0 * PRINTED[5, 2])                        # = 0.5 i6^2 m6   [kg cm^2]
