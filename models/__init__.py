"""cycleopt robot models: the paper's transition matrices, chains and matrix-Lagrange dynamics."""

from .errors import ConfigError, CycleoptError, ModelError, SolveError, VerificationError
from .loader import load_robot, robot_from_dict
from .robot import JointLimits, Link, Robot
from .transition import JOINT_TYPES, transition_matrix, transition_matrix_np

__all__ = [
    "ConfigError", "CycleoptError", "ModelError", "SolveError", "VerificationError",
    "load_robot", "robot_from_dict", "Robot", "JointLimits", "Link",
    "JOINT_TYPES", "transition_matrix", "transition_matrix_np",
]
