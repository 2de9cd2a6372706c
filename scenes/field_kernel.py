"""Compiled inner loops of the field model: terrain heights, resting a rigid vehicle on
three supports, and the cart's articulation along the distance travelled.

This module holds only the numeric kernels; :mod:`scenes.field` owns the specs, the
seeded draws and the poses. Rotations are ``Rz(yaw) · Ry(pitch) · Rx(roll)`` of a vehicle
frame (x forward, y left, z up): positive pitch turns the nose down, positive roll lifts
the left (+y) side.
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: Newton iterations allowed when resting a vehicle; each converges quadratically, so a
#: handful suffices for any slope the terrain bounds allow (checked: ``converged``).
_MAX_NEWTON = 30
#: Newton stops when every support is within this of its target height, m.
_NEWTON_TOL_M = 1e-10


@numba.njit(cache=True)
def terrain_height(kx, ky, phase, amp, x, y):  # type: ignore[no-untyped-def]
    """Height of the terrain at (x, y): amp · Σ cos(kx·x + ky·y + phase) over the modes,
    plus the plane kx[-1]·x + ky[-1]·y (the last entry holds the slope; its phase is
    ignored)."""
    s = 0.0
    n = kx.size - 1
    for i in range(n):
        s += math.cos(kx[i] * x + ky[i] * y + phase[i])
    return amp * s + kx[n] * x + ky[n] * y


@numba.njit(cache=True)
def terrain_heights(kx, ky, phase, amp, x, y):  # type: ignore[no-untyped-def]
    """:func:`terrain_height` at every point of the flat arrays ``x``, ``y``."""
    out = np.empty(x.size)
    for n in range(x.size):
        out[n] = terrain_height(kx, ky, phase, amp, x[n], y[n])
    return out


@numba.njit(cache=True)
def _rotation_into(R, yaw, pitch, roll):  # type: ignore[no-untyped-def]
    # Rz(yaw) · Ry(pitch) · Rx(roll) written into the (3, 3) ``R``.
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    R[0, 0] = cy * cp
    R[0, 1] = cy * sp * sr - sy * cr
    R[0, 2] = cy * sp * cr + sy * sr
    R[1, 0] = sy * cp
    R[1, 1] = sy * sp * sr + cy * cr
    R[1, 2] = sy * sp * cr - cy * sr
    R[2, 0] = -sp
    R[2, 1] = cp * sr
    R[2, 2] = cp * cr


@numba.njit(cache=True)
def rotation(yaw, pitch, roll):  # type: ignore[no-untyped-def]
    """(3, 3) Rz(yaw) · Ry(pitch) · Rx(roll)."""
    R = np.empty((3, 3))
    _rotation_into(R, yaw, pitch, roll)
    return R


@numba.njit(cache=True)
def terrain_height_grad(kx, ky, phase, amp, x, y):  # type: ignore[no-untyped-def]
    """(h, ∂h/∂x, ∂h/∂y) of the terrain at (x, y)."""
    h = 0.0
    gx = 0.0
    gy = 0.0
    n = kx.size - 1
    for i in range(n):
        a = kx[i] * x + ky[i] * y + phase[i]
        h += math.cos(a)
        s = math.sin(a)
        gx -= kx[i] * s
        gy -= ky[i] * s
    return amp * h + kx[n] * x + ky[n] * y, amp * gx + kx[n], amp * gy + ky[n]


@numba.njit(cache=True, inline="always")
def _mv(M, c0, c1, c2):  # type: ignore[no-untyped-def]
    return (
        M[0, 0] * c0 + M[0, 1] * c1 + M[0, 2] * c2,
        M[1, 0] * c0 + M[1, 1] * c1 + M[1, 2] * c2,
        M[2, 0] * c0 + M[2, 1] * c1 + M[2, 2] * c2,
    )


@numba.njit(cache=True)
def _det3(J):  # type: ignore[no-untyped-def]
    return (
        J[0, 0] * (J[1, 1] * J[2, 2] - J[1, 2] * J[2, 1])
        - J[0, 1] * (J[1, 0] * J[2, 2] - J[1, 2] * J[2, 0])
        + J[0, 2] * (J[1, 0] * J[2, 1] - J[1, 1] * J[2, 0])
    )


@numba.njit(cache=True)
def _solve3_into(out, M, J, r):  # type: ignore[no-untyped-def]
    # Cramer's rule into ``out`` (3,), ``M`` (3, 3) the scratch: a 3 × 3 solve without
    # LAPACK's call overhead or an allocation.
    d = _det3(J)
    for k in range(3):
        M[:, :] = J
        M[:, k] = r
        out[k] = _det3(M) / d


@numba.njit(cache=True)
def _rotation_derivatives_into(R, dp, dr, yaw, pitch, roll):  # type: ignore[no-untyped-def]
    # R = Rz(yaw)·Ry(pitch)·Rx(roll) and its derivatives along pitch and roll, closed
    # form, written into the (3, 3) ``R``, ``dp``, ``dr``.
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    _rotation_into(R, yaw, pitch, roll)
    dp[0, 0] = -cy * sp
    dp[0, 1] = cy * cp * sr
    dp[0, 2] = cy * cp * cr
    dp[1, 0] = -sy * sp
    dp[1, 1] = sy * cp * sr
    dp[1, 2] = sy * cp * cr
    dp[2, 0] = -cp
    dp[2, 1] = -sp * sr
    dp[2, 2] = -sp * cr
    dr[0, 0] = 0.0
    dr[0, 1] = cy * sp * cr + sy * sr
    dr[0, 2] = -cy * sp * sr + sy * cr
    dr[1, 0] = 0.0
    dr[1, 1] = sy * sp * cr - cy * sr
    dr[1, 2] = -sy * sp * sr - cy * cr
    dr[2, 0] = 0.0
    dr[2, 1] = cp * cr
    dr[2, 2] = -cp * sr


@numba.njit(cache=True)
def _all_within(r, tol):  # type: ignore[no-untyped-def]
    # True when every |r[i]| < tol (False when any is NaN), without an allocation.
    within = True
    for i in range(r.size):
        within &= abs(r[i]) < tol
    return within


@numba.njit(cache=True)
def rest_ground(kx, ky, phase, amp, contacts, yaw, ox, oy):  # type: ignore[no-untyped-def]
    """(pitch, roll, oz, converged) of a body at heading ``yaw`` with its origin's (x, y)
    at (``ox``, ``oy``) whose three ``contacts`` (3, 3) (body frame) touch the terrain:
    Newton's method on the three heights, with the terrain's exact gradient."""
    pitch = 0.0
    roll = 0.0
    oz = terrain_height(kx, ky, phase, amp, ox, oy)
    J = np.empty((3, 3))
    r = np.empty(3)
    R = np.empty((3, 3))
    dp = np.empty((3, 3))
    dr = np.empty((3, 3))
    M = np.empty((3, 3))
    step = np.empty(3)
    for _ in range(_MAX_NEWTON):
        _rotation_derivatives_into(R, dp, dr, yaw, pitch, roll)
        for i in range(3):
            c0, c1, c2 = contacts[i, 0], contacts[i, 1], contacts[i, 2]
            w0, w1, w2 = _mv(R, c0, c1, c2)
            h, gx, gy = terrain_height_grad(kx, ky, phase, amp, w0 + ox, w1 + oy)
            r[i] = w2 + oz - h
            a0, a1, a2 = _mv(dp, c0, c1, c2)
            b0, b1, b2 = _mv(dr, c0, c1, c2)
            J[i, 0] = a2 - gx * a0 - gy * a1
            J[i, 1] = b2 - gx * b0 - gy * b1
            J[i, 2] = 1.0
        if _all_within(r, _NEWTON_TOL_M):
            return pitch, roll, oz, True
        _solve3_into(step, M, J, r)
        pitch -= step[0]
        roll -= step[1]
        oz -= step[2]
    return pitch, roll, oz, False


@numba.njit(cache=True)
def rest_hitched(kx, ky, phase, amp, wheels, eye, drawbar, yaw):  # type: ignore[no-untyped-def]
    """(pitch, roll, converged) of a trailer at heading ``yaw`` whose hitch ``eye`` (3,)
    (body frame) sits on ``drawbar`` (3,) (world) and whose two ``wheels`` (2, 3) contacts
    touch the terrain; its origin is then ``drawbar − R · eye``."""
    pitch = 0.0
    roll = 0.0
    J = np.empty((2, 2))
    r = np.empty(2)
    R = np.empty((3, 3))
    dp = np.empty((3, 3))
    dr = np.empty((3, 3))
    e0, e1, e2 = eye[0], eye[1], eye[2]
    for _ in range(_MAX_NEWTON):
        _rotation_derivatives_into(R, dp, dr, yaw, pitch, roll)
        q0, q1, q2 = _mv(R, e0, e1, e2)
        o0, o1, o2 = drawbar[0] - q0, drawbar[1] - q1, drawbar[2] - q2
        p0, p1, p2 = _mv(dp, e0, e1, e2)
        s0, s1, s2 = _mv(dr, e0, e1, e2)
        for i in range(2):
            c0, c1, c2 = wheels[i, 0], wheels[i, 1], wheels[i, 2]
            w0, w1, w2 = _mv(R, c0, c1, c2)
            h, gx, gy = terrain_height_grad(kx, ky, phase, amp, w0 + o0, w1 + o1)
            r[i] = w2 + o2 - h
            a0, a1, a2 = _mv(dp, c0, c1, c2)
            b0, b1, b2 = _mv(dr, c0, c1, c2)
            a0, a1, a2 = a0 - p0, a1 - p1, a2 - p2
            b0, b1, b2 = b0 - s0, b1 - s1, b2 - s2
            J[i, 0] = a2 - gx * a0 - gy * a1
            J[i, 1] = b2 - gx * b0 - gy * b1
        if _all_within(r, _NEWTON_TOL_M):
            return pitch, roll, True
        d = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
        pitch -= (r[0] * J[1, 1] - J[0, 1] * r[1]) / d
        roll -= (J[0, 0] * r[1] - r[0] * J[1, 0]) / d
    return pitch, roll, False


@numba.njit(cache=True)
def weave_offset(amps, wavelengths, phases, s):  # type: ignore[no-untyped-def]
    """(y, dy/ds) of the tractor's lateral weave Σ a·sin(2π s/λ + φ) at distance ``s``."""
    y = 0.0
    dy = 0.0
    for j in range(amps.size):
        w = 2.0 * math.pi / wavelengths[j]
        y += amps[j] * math.sin(w * s + phases[j])
        dy += amps[j] * w * math.cos(w * s + phases[j])
    return y, dy


@numba.njit(cache=True)
def cart_yaw_table(amps, wavelengths, phases, length_m, s_end, ds):  # type: ignore[no-untyped-def]
    """Cart yaw (rad) at s = 0, ds, 2·ds, … ≥ ``s_end`` behind a tractor whose yaw is
    atan(dy/ds) of its weave: the one-trailer kinematics dψc/ds = sin(ψt − ψc) / L
    (cart yaw rate = v / L · sin(ψt − ψc) with ds = v·dt), classical RK4, starting
    aligned (ψc(0) = ψt(0))."""
    n = math.ceil(s_end / ds) + 1
    out = np.empty(n)
    _, d0 = weave_offset(amps, wavelengths, phases, 0.0)
    psi = math.atan(d0)
    out[0] = psi
    for i in range(1, n):
        s = (i - 1) * ds
        k1 = math.sin(math.atan(weave_offset(amps, wavelengths, phases, s)[1]) - psi)
        sm = s + 0.5 * ds
        tm = math.atan(weave_offset(amps, wavelengths, phases, sm)[1])
        k2 = math.sin(tm - (psi + 0.5 * ds * k1 / length_m))
        k3 = math.sin(tm - (psi + 0.5 * ds * k2 / length_m))
        te = math.atan(weave_offset(amps, wavelengths, phases, s + ds)[1])
        k4 = math.sin(te - (psi + ds * k3 / length_m))
        psi += ds / length_m * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0
        out[i] = psi
    return out


@numba.njit(cache=True)
def _rotate_about(v, axis, angle):  # type: ignore[no-untyped-def]
    # ``v`` turned by ``angle`` about the unit ``axis`` (Rodrigues).
    c, s = math.cos(angle), math.sin(angle)
    return v * c + np.cross(axis, v) * s + axis * (axis @ v) * (1.0 - c)


@numba.njit(cache=True)
def swing(pivot, boot, up, vertical, lateral):  # type: ignore[no-untyped-def]
    """``boot`` (3,) swung about ``pivot`` (3,): ``vertical`` rad about the horizontal
    axis across the tube (arm × ``up``), then ``lateral`` rad about ``up`` (3,, unit)."""
    arm = boot - pivot
    across = np.cross(arm, up)
    norm = math.sqrt(across @ across)
    if norm > 0.0:
        arm = _rotate_about(arm, across / norm, vertical)
    return pivot + _rotate_about(arm, up, lateral)


@numba.njit(cache=True)
def _pose(yaw, pitch, roll, ox, oy, oz):  # type: ignore[no-untyped-def]
    T = np.zeros((4, 4))
    T[:3, :3] = rotation(yaw, pitch, roll)
    T[0, 3] = ox
    T[1, 3] = oy
    T[2, 3] = oz
    T[3, 3] = 1.0
    return T


@numba.njit(cache=True)
def field_poses(  # type: ignore[no-untyped-def]
    kx,
    ky,
    phase,
    amp,
    combine_contacts,
    tractor_contacts,
    cart_wheels,
    cart_eye,
    drawbar_tractor,
    combine_xy,
    tractor_xy,
    tractor_yaw,
    cart_yaw,
    boot_combine,
    pivot_combine,
):
    """Every pose of one instant in one call: the combine (heading 0) over ``combine_xy``
    and the tractor over ``tractor_xy`` at ``tractor_yaw`` resting on the terrain, the
    cart at ``cart_yaw`` with its ``cart_eye`` on the tractor's ``drawbar_tractor`` (tractor
    frame) and its wheels on the terrain. Returns (poses (3, 4, 4): combine, tractor, cart;
    the boot and pivot in the world and the boot in the cart frame, (3, 3); converged)."""
    poses = np.empty((3, 4, 4))
    points = np.empty((3, 3))
    p, r, oz, ok_c = rest_ground(
        kx, ky, phase, amp, combine_contacts, 0.0, combine_xy[0], combine_xy[1]
    )
    poses[0] = _pose(0.0, p, r, combine_xy[0], combine_xy[1], oz)
    p, r, oz, ok_t = rest_ground(
        kx, ky, phase, amp, tractor_contacts, tractor_yaw, tractor_xy[0], tractor_xy[1]
    )
    poses[1] = _pose(tractor_yaw, p, r, tractor_xy[0], tractor_xy[1], oz)
    Tt = poses[1]
    drawbar = np.empty(3)
    d0, d1, d2 = _mv(Tt, drawbar_tractor[0], drawbar_tractor[1], drawbar_tractor[2])
    drawbar[0], drawbar[1], drawbar[2] = d0 + Tt[0, 3], d1 + Tt[1, 3], d2 + Tt[2, 3]
    p, r, ok_k = rest_hitched(kx, ky, phase, amp, cart_wheels, cart_eye, drawbar, cart_yaw)
    R = rotation(cart_yaw, p, r)
    e0, e1, e2 = _mv(R, cart_eye[0], cart_eye[1], cart_eye[2])
    o0, o1, o2 = drawbar[0] - e0, drawbar[1] - e1, drawbar[2] - e2
    poses[2] = _pose(cart_yaw, p, r, o0, o1, o2)
    Tc = poses[0]
    for row, v in ((0, boot_combine), (1, pivot_combine)):
        w0, w1, w2 = _mv(Tc, v[0], v[1], v[2])
        points[row, 0], points[row, 1], points[row, 2] = w0 + Tc[0, 3], w1 + Tc[1, 3], w2 + Tc[2, 3]
    b0, b1, b2 = points[0, 0] - o0, points[0, 1] - o1, points[0, 2] - o2
    # The boot in the cart frame: Rᵀ · (boot − origin).
    points[2, 0] = R[0, 0] * b0 + R[1, 0] * b1 + R[2, 0] * b2
    points[2, 1] = R[0, 1] * b0 + R[1, 1] * b1 + R[2, 1] * b2
    points[2, 2] = R[0, 2] * b0 + R[1, 2] * b1 + R[2, 2] * b2
    return poses, points, ok_c and ok_t and ok_k


@numba.njit(cache=True)
def field_state(  # type: ignore[no-untyped-def]
    kx,
    ky,
    phase,
    amp,
    combine_contacts,
    tractor_contacts,
    cart_wheels,
    cart_eye,
    drawbar_tractor,
    weave_amps,
    weave_wavelengths,
    weave_phases,
    yaw_table,
    yaw_step_m,
    hitch_length_m,
    articulated,
    mode_amps,
    mode_omegas,
    mode_phases,
    mode_vertical,
    speed_mps,
    t_s,
    combine_x,
    combine_y,
    tractor_x,
    tractor_y,
    boot_combine,
    pivot_combine,
    auger_on,
):
    """The field at ``t_s`` in one call: the tractor's weave after ``speed_mps`` · ``t_s``
    of travel (:func:`weave_offset`, its heading the path's slope), the cart's yaw from
    its :func:`cart_yaw_table` ``yaw_table`` when ``articulated`` (else the tractor's), the
    poses of :func:`field_poses` (the combine's antenna over (``combine_x``,
    ``combine_y``), the tractor's nominal one over (``tractor_x``, ``tractor_y``), moved
    sideways by the weave), the cart's yaw rate, and while ``auger_on`` the boot swung by
    the vibration modes (amplitudes rad, angular frequencies rad/s, phases rad, whether
    each is ``vertical``; :func:`swing`). Returns (poses (3, 4, 4); the boot (swung) and
    pivot in the world and the boot (unswung) in the cart frame, (3, 3); tractor yaw,
    cart yaw, cart yaw rate; converged)."""
    travelled = speed_mps * t_s
    lateral_m, slope = weave_offset(weave_amps, weave_wavelengths, weave_phases, travelled)
    tractor_yaw = math.atan(slope)
    cart_yaw = tractor_yaw
    if articulated:
        cart_yaw = cart_yaw_at(
            yaw_table,
            yaw_step_m,
            weave_amps,
            weave_wavelengths,
            weave_phases,
            hitch_length_m,
            travelled,
        )
    combine_at = np.empty(2)
    combine_at[0], combine_at[1] = combine_x, combine_y
    tractor_at = np.empty(2)
    tractor_at[0], tractor_at[1] = tractor_x, tractor_y + lateral_m
    poses, points, ok = field_poses(
        kx,
        ky,
        phase,
        amp,
        combine_contacts,
        tractor_contacts,
        cart_wheels,
        cart_eye,
        drawbar_tractor,
        combine_at,
        tractor_at,
        tractor_yaw,
        cart_yaw,
        boot_combine,
        pivot_combine,
    )
    rate = 0.0
    if articulated:
        rate = speed_mps / hitch_length_m * math.sin(tractor_yaw - cart_yaw)
    if auger_on and mode_amps.size > 0:
        vertical = 0.0
        lateral = 0.0
        for j in range(mode_amps.size):
            a = mode_amps[j] * math.sin(mode_omegas[j] * t_s + mode_phases[j])
            if mode_vertical[j]:
                vertical += a
            else:
                lateral += a
        up = np.empty(3)
        up[0], up[1], up[2] = poses[0, 0, 2], poses[0, 1, 2], poses[0, 2, 2]
        points[0, :] = swing(points[1], points[0], up, vertical, lateral)
    return poses, points, tractor_yaw, cart_yaw, rate, ok


@numba.njit(cache=True)
def cart_yaw_at(table, ds, amps, wavelengths, phases, length_m, s):  # type: ignore[no-untyped-def]
    """The cart's yaw at distance ``s`` from a :func:`cart_yaw_table`: cubic Hermite
    interpolation with the kinematics' own slope dψc/ds = sin(ψt − ψc)/L at the nodes
    (error O(ds⁴), like the table's); ``s`` is clamped to the table."""
    u = min(max(s, 0.0), (table.size - 1) * ds) / ds
    i = min(int(u), table.size - 2)
    f = u - i
    y0 = table[i]
    y1 = table[i + 1]
    m0 = math.sin(math.atan(weave_offset(amps, wavelengths, phases, i * ds)[1]) - y0) / length_m
    m1 = (
        math.sin(math.atan(weave_offset(amps, wavelengths, phases, (i + 1) * ds)[1]) - y1)
        / length_m
    )
    f2 = f * f
    f3 = f2 * f
    return (
        (2.0 * f3 - 3.0 * f2 + 1.0) * y0
        + (f3 - 2.0 * f2 + f) * ds * m0
        + (-2.0 * f3 + 3.0 * f2) * y1
        + (f3 - f2) * ds * m1
    )
