"""The planar base's joint names: the composite root joint PX∘PY∘RZ as Pinocchio builds it, and
the three single-DOF joints it is expanded into (their ABA derivatives are right; the composite's
are not in yaw)."""

BASE_JOINT = "root_joint"
BASE_DOFS = ("base_x", "base_y", "base_yaw")
