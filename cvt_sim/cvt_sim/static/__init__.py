"""Static chain models of the pulley entrance (thesis "Static models of an involute CVT chain").

:mod:`.continuous` derives the involute contact surface from the law of
conjugate action; :mod:`.discrete` solves the six-element entrance model
(16 equations) over one pitch of pulley rotation and evaluates dh, the angle of
incidence and the element-5 amplitude; :mod:`.figures` draws thesis Figs. 9 and
11-15; :mod:`.cli` is the ``cvt-sim static`` subcommand.
"""
from .continuous import (conjugate_action_residuals, involute_arc_length, involute_profile,  # noqa: F401
                         line_of_action_point, profile_from_conjugate_action)
from .discrete import (CONVERGED_RESIDUAL_M, ElementGeometry, EntranceSolve, EntranceSweep,  # noqa: F401
                       SpanSolve, StaticArgumentError, WrapPose, check_base_radius, check_radii,
                       design_sweep, element_geometry, entrance_residuals, entrance_sweep,
                       incidence_angle, initial_guess, max_wrap_radius_m, pin_path,
                       pinned_static_geometry, radius_range, solve_entrance, solve_free_span,
                       wrap_pose)

__all__ = [
    "involute_profile", "conjugate_action_residuals", "profile_from_conjugate_action",
    "involute_arc_length", "line_of_action_point",
    "ElementGeometry", "WrapPose", "EntranceSolve", "EntranceSweep", "SpanSolve", "StaticArgumentError",
    "CONVERGED_RESIDUAL_M", "pinned_static_geometry", "element_geometry", "check_base_radius",
    "check_radii", "max_wrap_radius_m", "radius_range", "wrap_pose", "initial_guess",
    "entrance_residuals", "solve_entrance", "solve_free_span", "incidence_angle", "entrance_sweep",
    "design_sweep", "pin_path",
]
