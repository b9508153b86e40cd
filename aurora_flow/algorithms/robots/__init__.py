"""Nonlinear robot benchmarks: flexible-link arms on Pinocchio, a cord-carrying quadrotor, MuJoCo.

One job per module; none imports ``pinocchio`` or ``mujoco`` at import time (they load when a
model is built), so the plugins that use them are cheap to discover.

- :mod:`.urdf` — locate example-robot-data's files; strip geometry, lock joints, repair inertias.
- :mod:`.base` — the planar base's joint names.
- :mod:`.rigid` — rigid Pinocchio models: locked joints, planar base, actuated joints.
- :mod:`.flexible` — split links at their mass centres by two elastic bending joints; stiffness.
- :mod:`.arm` — ẋ = f(x, u) on ABA with joint/structural damping, analytical Jacobians, statics.
- :mod:`.integrators` — RK4, Rosenbrock ROS2 and SDIRK2 (simplified Newton) one-step maps.
- :mod:`.spectrum` — time scales and the explicit-RK4 step limit of a linearization.
- :mod:`.mujoco_sim` — MuJoCo models of the arms (the URDF cross-check, the flexible plant) and their stepper.
- :mod:`.rotations` — rotation-vector attitude kinematics and derivatives.
- :mod:`.quadrotor` — quadrotor rigid body plus a lumped elastic cord and payload.
"""
