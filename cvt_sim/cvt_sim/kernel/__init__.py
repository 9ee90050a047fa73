"""Compiled stages of the chain model (numba): joints, contact, friction, assembly, integrators.

Nothing here imports rclpy, rerun, yaml or logging: physics is a pure function of
(model arrays, state arrays, inputs).
"""
