"""Inter-element joint: zero-free-length isotropic spring-damper between contact points (model-spec §3)."""
from __future__ import annotations

from numba import njit

from .util import FASTMATH

from ..geometry import involute_offsets, wrap_angle


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def joint_levers(th_i, c_i, s_i, th_j, c_j, s_j, ax0, ay0, bx0, by0, rb):
    """World-frame lever arms of the joint between element ``i`` (behind) and ``j = i+1`` (ahead).

    Returns ``(bwx, bwy, awx, awy, phi)``: ``R(theta_i) b(phi)`` from the CG of ``i``
    to its front contact and ``R(theta_j) a(phi)`` from the CG of ``j`` to its rear
    contact.  Because ``R(-phi) a'(phi) = b'(phi)`` the separation does not depend on
    ``phi`` at fixed poses, so these plain lever arms give exact, conservative moments.
    """
    phi = wrap_angle(th_i - th_j)
    dax, day, dby = involute_offsets(phi, rb)
    ax = ax0 + dax
    ay = ay0 + day
    bx = bx0
    by = by0 + dby
    bwx = c_i * bx - s_i * by
    bwy = s_i * bx + c_i * by
    awx = c_j * ax - s_j * ay
    awy = s_j * ax + c_j * ay
    return bwx, bwy, awx, awy, phi


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def joint_force(xi, yi, vxi, vyi, omi, xj, yj, vxj, vyj, omj, bwx, bwy, awx, awy, k, c):
    """Spring-damper force ``F = k s + c s'`` of a joint, acting ``+F`` on ``i`` and ``-F`` on ``j``.

    ``s = (r_j + R_j a) - (r_i + R_i b)``; the ``phi``-rate terms of ``s'`` cancel by the
    involute identity, leaving rigid-body point velocities.  Returns ``(Fx, Fy, sx, sy, sdx, sdy)``.
    """
    sx = (xj + awx) - (xi + bwx)
    sy = (yj + awy) - (yi + bwy)
    sdx = (vxj - omj * awy) - (vxi - omi * bwy)
    sdy = (vyj + omj * awx) - (vyi + omi * bwx)
    return k * sx + c * sdx, k * sy + c * sdy, sx, sy, sdx, sdy
