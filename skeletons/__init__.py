"""URDF skeletons, SE(3) Lie-group maps and forward kinematics (paper section 3)."""

from skeletons.skeleton import BUILTINS, Skeleton, load
from skeletons.urdf import URDFError

__all__ = ["BUILTINS", "Skeleton", "URDFError", "load"]
