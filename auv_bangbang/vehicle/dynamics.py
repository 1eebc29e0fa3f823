"""
The models' right-hand sides, compiled: the ``paper`` (Eq. 19) and ``remus100`` families.

Each family is one numba-compiled pointwise function ``rhs(x, fin, out, p)`` of the state
[u, w, q, theta, x, z] and the fin, its constants an array ``p`` (so a vehicle with other
constants, a Monte-Carlo draw, compiles nothing), wrapped as a
:class:`~auv_bangbang.solver.integrate.CompiledDynamics`.  A control above ``HOLD_THRESHOLD``
is a hold arc: the fin is then the law of :func:`hold_fin`, which rides a pitch bound.
Units: SI, radians; a positive fin pitches the nose down.
"""

from __future__ import annotations

import numba
import numpy as np

from ..solver.integrate import CompiledDynamics


__all__ = [
    'STATE_NAMES',
    'ABSURD_SPEED',
    'ABSURD_RATE',
    'HOLD_FIN_STEP',
    'HOLD_BANDWIDTH',
    'hold_control',
    'hold_pitch',
    'is_hold',
    'applied_fin',
]


STATE_NAMES = ('surge u', 'heave w', 'pitch rate q', 'pitch theta', 'x', 'depth z')


#: Validity box: beyond these speeds (m/s) or pitch rate (rad/s) the state counts as diverged.
ABSURD_SPEED = 50.0


ABSURD_RATE = 10.0


#: A control value at or above ``HOLD_THRESHOLD`` is not a fin angle (any fin limit is below
#: pi/2) but a boundary ("hold") arc: ``HOLD_CODE + theta_b`` holds the pitch at ``theta_b``.
HOLD_CODE = 4.0


HOLD_THRESHOLD = 2.0


#: Bandwidth (rad/s) of the hold arc's pitch law (see :func:`_hold_fin`); a model's own
#: (``AUVModel.hold_bandwidth``) may differ: replans enter the hold more gently.
HOLD_BANDWIDTH = 2.0


#: Share of the fin's deceleration authority the hold arc's braking curve plans to use.
HOLD_BRAKING = 0.9


#: Longest step (s) of a hold arc's fins in a fin schedule (:func:`fin_schedule`).
HOLD_FIN_STEP = 0.02


def hold_control(theta_b: float) -> float:
    """Return the control value of a hold arc that keeps the pitch at ``theta_b`` (rad)."""
    theta_b = float(theta_b)
    if not (np.isfinite(theta_b) and abs(theta_b) < np.pi / 2):
        raise ValueError(f'hold pitch must be finite and within +-90 deg, got {theta_b} rad')
    return HOLD_CODE + theta_b


def is_hold(control) -> np.ndarray:
    """Return True where a control value codes a hold arc, not a fin angle."""
    return np.asarray(control, dtype=float) >= HOLD_THRESHOLD


def hold_pitch(control) -> np.ndarray:
    """Return the pitch (rad) a hold-arc control value holds."""
    return np.asarray(control, dtype=float) - HOLD_CODE


def _hold_fin(theta_b, theta, q, qdot_free, qdot_per_fin, limit, omega):
    """
    Return the fin (rad) of a hold arc: the boundary control, with feedback on the pitch.

    The pitch acceleration is affine in the fin, ``q' = qdot_free + qdot_per_fin * fin``.
    The law brings the pitch to ``theta_b`` along a braking curve and holds it there: it asks
    for the pitch rate ``q_d = s (sqrt(c^2 + 2 a |e|) - c)`` (``e = theta - theta_b``, ``s``
    towards the bound, ``a`` = ``HOLD_BRAKING`` of the deceleration the fin can give here,
    ``c = a / omega``: ``-omega e`` near the bound, the braking curve far from it) and for
    ``q' = 4 omega (q_d - q)``; clamped to the fin limit.  Far from the bound it is the bang
    towards it; on the bound (e = 0, q = 0) exactly the fin that keeps the pitch there.
    """
    if qdot_per_fin == 0.0:
        return 0.0
    e = theta - theta_b
    towards = -1.0 if e > 0.0 else 1.0
    brake = max(HOLD_BRAKING * (towards * qdot_free + abs(qdot_per_fin) * limit), 1e-6)
    c = brake / omega
    q_wanted = towards * (np.sqrt(c * c + 2.0 * brake * abs(e)) - c)
    fin = (4.0 * omega * (q_wanted - q) - qdot_free) / qdot_per_fin
    return min(max(fin, -limit), limit)


hold_fin = numba.njit(inline='always')(_hold_fin)


# Constants arrays of the compiled right-hand sides (one compiled function per model family:
# vehicles that differ only in their constants or the water current share the compiled code).
# paper: the 33 table entries row by row, thrust, current north, current down, the three
# disturbance accelerations (u', w', q'), the fin limit, the hold arc's bandwidth.
# remus100: M^-1 row by row (9), W, B, zg, m, the 14 force/moment coefficients, current north,
# current down, the three disturbance accelerations, the fin limit, the hold arc's bandwidth.
_REMUS_FORCES = (
    'X_uu',
    'X_wq',
    'X_qq',
    'X_prop',
    'Z_ww',
    'Z_qq',
    'Z_uw',
    'Z_uq',
    'Z_uud',
    'M_ww',
    'M_qq',
    'M_uw',
    'M_uq',
    'M_uud',
)


def _paper_pointwise(x, fin, out, p):
    """Eq. 19: [u', w', q'] = Table B.I times the 11 terms; kinematics with the water current."""
    u, w, q, th = x[0], x[1], x[2], x[3]
    s, c = np.sin(th), np.cos(th)
    thrust = p[33]
    t0, t1, t2, t3, t4 = s, c, u * np.abs(u) ** 0.86, q * u, q * w
    t5, t7, t8, t9 = u * w, q * np.abs(q), w * np.abs(w), q * q
    for row in range(3):  # the fin-free part first: a hold arc's fin depends on it
        b = 11 * row
        out[row] = (
            p[b] * t0
            + p[b + 1] * t1
            + p[b + 2] * t2
            + p[b + 3] * t3
            + p[b + 4] * t4
            + p[b + 5] * t5
            + p[b + 7] * t7
            + p[b + 8] * t8
            + p[b + 9] * t9
            + p[b + 10] * thrust
            + p[36 + row]
        )
    if fin >= HOLD_THRESHOLD:
        fin = hold_fin(fin - HOLD_CODE, th, q, out[2], p[28] * u * u, p[39], p[40])
    for row in range(3):
        out[row] += p[11 * row + 6] * fin * u * u
    out[3] = q
    out[4] = u * c + w * s + p[34]
    out[5] = -u * s + w * c + p[35]


def _remus_pointwise(x, fin, out, p):
    """Evaluate Prestero's model M [u', w', q'] = [X, Z, M] and the kinematics in the current."""
    u, w, q, th = x[0], x[1], x[2], x[3]
    s, c = np.sin(th), np.cos(th)
    W, B, zg, m = p[9], p[10], p[11], p[12]
    X_uu, X_wq, X_qq, X_prop = p[13], p[14], p[15], p[16]
    Z_ww, Z_qq, Z_uw, Z_uq, Z_uud = p[17], p[18], p[19], p[20], p[21]
    M_ww, M_qq, M_uw, M_uq, M_uud = p[22], p[23], p[24], p[25], p[26]
    fx = -(W - B) * s + X_uu * u * abs(u) + (X_wq - m) * w * q + X_qq * q * q + X_prop
    fz = (
        (W - B) * c
        + Z_ww * w * abs(w)
        + Z_qq * q * abs(q)
        + Z_uw * u * w
        + (Z_uq + m) * u * q
        + m * zg * q * q
    )
    fm = (
        -zg * W * s
        + M_ww * w * abs(w)
        + M_qq * q * abs(q)
        + M_uw * u * w
        + M_uq * u * q
        - m * zg * w * q
    )
    if fin >= HOLD_THRESHOLD:
        qdot_free = p[6] * fx + p[7] * fz + p[8] * fm + p[31]
        qdot_per_fin = (p[7] * Z_uud + p[8] * M_uud) * u * u
        fin = hold_fin(fin - HOLD_CODE, th, q, qdot_free, qdot_per_fin, p[32], p[33])
    fz += Z_uud * u * u * fin
    fm += M_uud * u * u * fin
    for row in range(3):
        out[row] = p[3 * row] * fx + p[3 * row + 1] * fz + p[3 * row + 2] * fm + p[29 + row]
    out[3] = q
    out[4] = u * c + w * s + p[27]
    out[5] = -u * s + w * c + p[28]


_PAPER_RHS = CompiledDynamics(_paper_pointwise)


_REMUS_RHS = CompiledDynamics(_remus_pointwise)


def _paper_constants(
    params: dict, current, disturbance, fin_limit, hold_bandwidth=HOLD_BANDWIDTH
) -> np.ndarray:
    return np.concatenate(
        [
            np.asarray(params['table'], dtype=float).ravel(),
            [float(params['thrust'])],
            np.asarray(current, dtype=float),
            np.asarray(disturbance, dtype=float),
            [float(fin_limit), float(hold_bandwidth)],
        ]
    )


def _remus_constants(
    p: dict, current, disturbance, fin_limit, hold_bandwidth=HOLD_BANDWIDTH
) -> np.ndarray:
    m = p['W'] / 9.81
    zg, Iyy = p['zg'], p['Iyy']
    mass = np.array(
        [
            [m - p['X_ud'], 0.0, m * zg],
            [0.0, m - p['Z_wd'], -p['Z_qd']],
            [m * zg, -p['M_wd'], Iyy - p['M_qd']],
        ]
    )
    return np.concatenate(
        [
            np.linalg.inv(mass).ravel(),
            [p['W'], p['B'], zg, m],
            [p[name] for name in _REMUS_FORCES],
            np.asarray(current, dtype=float),
            np.asarray(disturbance, dtype=float),
            [float(fin_limit), float(hold_bandwidth)],
        ]
    )


def applied_fin(dynamics, states, control) -> np.ndarray:
    """
    Return the fin (rad) a control value applies at each of ``states`` (shape (B, 6)).

    A fin angle applies itself; a hold arc (:func:`hold_control`) applies its pitch law, read
    back from ``dynamics`` (an ``AUVModel.dynamics``: the pitch acceleration is affine in the
    fin).
    """
    states = np.atleast_2d(np.asarray(states, dtype=float))
    if not is_hold(control):
        return np.full(states.shape[0], float(control))
    q_law = dynamics(states, float(control))[:, 2]
    q_zero = dynamics(states, 0.0)[:, 2]
    per_fin = dynamics(states, 1.0)[:, 2] - q_zero
    safe = np.where(per_fin == 0.0, 1.0, per_fin)
    return np.where(per_fin == 0.0, 0.0, (q_law - q_zero) / safe)
