"""
Fossen's REMUS 100 in the vertical plane: a second model family, ``fossen_remus100``.

Fossen (2021), *Handbook of Marine Craft Hydrodynamics and Motion Control*, 2nd ed., Section
8.4.2, as the MSS toolbox's ``remus100`` and the Python Vehicle Simulator implement it: a
spheroid's rigid-body and added mass (Lamb's k-factors), the centre of gravity 2 cm below the
centre of origin, lift and drag of the hull as a wing (Beard and McLain), linear damping in
surge (fading with speed), heave and pitch, the stern planes' lift and drag, and a propeller
whose thrust follows its advance number.  Restricted to the vertical plane: rudder, sway, roll
and yaw at zero, so the 6-DOF equations reduce to surge, heave and pitch exactly (the cross-flow
drag acts in sway and yaw only, and the model sets the added-mass Coriolis terms of pitch to
zero).

Where Prestero's REMUS (``remus100``) pitches up to 51 deg with -7 deg of fin, this vehicle is
pitch-stable: its metacentric height and damping hold it at +10.5 deg, so its fastest climb is
a different schedule, three times slower.

Conventions as the package's (SI, radians): state [u, w, q, theta, x, z], u and w relative to
the water, a positive fin (Fossen's stern-plane angle) pitches the nose down.  The propeller's
speed (rpm) is the vehicle's speed setting: 923 rpm cruises at 1.5449 m/s.
"""

from __future__ import annotations

import math

import numpy as np

from .dynamics import HOLD_CODE, hold_fin, HOLD_THRESHOLD
from ..solver.integrate import CompiledDynamics


__all__ = ['FOSSEN_REMUS100', 'FOSSEN_NOT_HYDRODYNAMIC', 'lamb_k_factors']

#: Sea-water density (kg/m^3) and gravity (m/s^2) of the model.
RHO, GRAVITY = 1026.0, 9.81


def lamb_k_factors(length: float, diameter: float) -> tuple:
    """Return Lamb's added-mass factors (k1 surge, k2 heave, k' pitch) of a prolate spheroid."""
    a, b = length / 2.0, diameter / 2.0
    e = math.sqrt(1.0 - (b / a) ** 2)
    log = math.log((1.0 + e) / (1.0 - e))
    alpha0 = 2.0 * (1.0 - e * e) / e**3 * (0.5 * log - e)
    beta0 = 1.0 / e**2 - (1.0 - e * e) / (2.0 * e**3) * log
    k1 = alpha0 / (2.0 - alpha0)
    k2 = beta0 / (2.0 - beta0)
    k_prime = e**4 * (beta0 - alpha0) / (
        (2.0 - e * e) * (2.0 * e * e - (2.0 - e * e) * (beta0 - alpha0))
    )
    return k1, k2, k_prime


_K1, _K2, _K_PRIME = lamb_k_factors(1.6, 0.19)

#: The model's constants.  Geometry and mass properties: ``L`` (m), ``diam`` (m), ``zg`` (m,
#: the centre of gravity below the centre of origin), ``S_fin`` (m^2, one stern plane);
#: propeller: ``D_prop`` (m), ``Ja_max`` (the advance number of its linear thrust law) and
#: ``rpm`` (its speed, the vehicle's speed setting).  Hydrodynamic coefficients (what a vehicle
#: of the family may differ in): ``Cd`` (the hull's drag on its frontal area), ``oswald``
#: (efficiency of the hull's induced drag), ``CL_delta_s`` (stern-plane lift slope, 1/rad),
#: ``T_surge`` and ``T_heave`` (s, linear damping time constants), ``zeta_pitch`` (relative
#: damping in pitch), ``k1``, ``k2``, ``k_prime`` (added mass), ``KT_0`` and ``KT_max`` (thrust
#: coefficients at advance numbers 0 and ``Ja_max``), ``wake`` (advance over vehicle speed),
#: ``t_prop`` (thrust deduction).
FOSSEN_REMUS100 = {
    'L': 1.6,
    'diam': 0.19,
    'zg': 0.02,
    'S_fin': 0.00665,
    'D_prop': 0.14,
    'Ja_max': 0.6632,
    'rpm': 923.0,
    'Cd': 0.42,
    'oswald': 0.7,
    'CL_delta_s': 0.7,
    'T_surge': 20.0,
    'T_heave': 20.0,
    'zeta_pitch': 0.8,
    'k1': _K1,
    'k2': _K2,
    'k_prime': _K_PRIME,
    'KT_0': 0.4566,
    'KT_max': 0.1798,
    'wake': 0.944,
    't_prop': 0.1,
}

#: The constants of :data:`FOSSEN_REMUS100` that are not hydrodynamic coefficients.
FOSSEN_NOT_HYDRODYNAMIC = ('L', 'diam', 'zg', 'S_fin', 'D_prop', 'Ja_max', 'rpm')


def fossen_constants(
    p: dict, current, disturbance, fin_limit: float, hold_bandwidth: float
) -> np.ndarray:
    """
    Return the compiled right-hand side's constants array of a ``fossen_remus100`` vehicle.

    [M^-1 row by row (9), m, zg W, zg, CL_alpha, CD_0, 1/(pi e AR), rho S / 2, propeller rps,
    rho D^4, KT_0, (KT_max - KT_0) / (Ja_max D), wake, 1 - t_prop, surge, heave and pitch
    damping, rho A_s CL_delta_s / 2, stern-plane arm, current north and down, the three
    disturbance accelerations, fin limit, hold bandwidth].
    """
    length, diam, zg = p['L'], p['diam'], p['zg']
    a, b = length / 2.0, diam / 2.0
    area = 0.7 * length * diam  # the hull as a wing: 70 % of its side rectangle
    m = 4.0 / 3.0 * math.pi * RHO * a * b * b  # neutrally buoyant spheroid
    iyy = 0.2 * m * (a * a + b * b)
    mass = np.array(
        [
            [m * (1.0 + p['k1']), 0.0, m * zg],
            [0.0, m * (1.0 + p['k2']), 0.0],
            [m * zg, 0.0, iyy * (1.0 + p['k_prime']) + m * zg * zg],
        ]
    )
    weight = m * GRAVITY
    w_pitch = math.sqrt(weight * zg / mass[2, 2])
    aspect = diam * diam / area
    cl_alpha = math.pi * aspect / (1.0 + math.sqrt(1.0 + (aspect / 2.0) ** 2))
    cd_0 = p['Cd'] * math.pi * b * b / area
    d_prop = p['D_prop']
    return np.concatenate(
        [
            np.linalg.inv(mass).ravel(),
            [m, zg * weight, zg, cl_alpha, cd_0, 1.0 / (math.pi * p['oswald'] * aspect)],
            [0.5 * RHO * area, p['rpm'] / 60.0, RHO * d_prop**4, p['KT_0']],
            [(p['KT_max'] - p['KT_0']) / (p['Ja_max'] * d_prop), p['wake'], 1.0 - p['t_prop']],
            [mass[0, 0] / p['T_surge'], mass[1, 1] / p['T_heave']],
            [mass[2, 2] * 2.0 * p['zeta_pitch'] * w_pitch],
            [0.5 * RHO * 2.0 * p['S_fin'] * p['CL_delta_s'], a],
            np.asarray(current, dtype=float),
            np.asarray(disturbance, dtype=float),
            [float(fin_limit), float(hold_bandwidth)],
        ]
    )


def _fossen_pointwise(x, fin, out, p):
    """Evaluate M [u', w', q'] = tau - C(nu) nu - D(nu) nu - g(eta) and the kinematics."""
    u, w, q, th = x[0], x[1], x[2], x[3]
    s, c = np.sin(th), np.cos(th)
    m, zg_weight, zg = p[9], p[10], p[11]
    speed2 = u * u + w * w
    speed = np.sqrt(speed2)
    alpha = np.arctan2(w, u)
    lift = p[12] * alpha
    drag = p[13] + lift * lift * p[14]
    pressure = p[15] * speed2  # rho S U^2 / 2
    ca, sa = np.cos(alpha), np.sin(alpha)
    n = p[16]
    if n > 0.0:
        thrust = p[17] * (p[18] * n * n + p[19] * p[20] * speed * n)
    else:
        thrust = p[17] * p[18] * abs(n) * n
    fx = (
        p[21] * thrust
        + pressure * (-ca * drag + sa * lift)
        - m * w * q
        - p[22] * np.exp(-3.0 * speed) * u
    )
    fz = pressure * (-sa * drag - ca * lift) + m * u * q + m * zg * q * q - p[23] * w
    fm = -zg_weight * s - m * zg * w * q - p[24] * q
    plane = p[25] * speed2  # the stern planes' lift per rad of fin
    if fin >= HOLD_THRESHOLD:
        qdot_free = p[6] * fx + p[7] * fz + p[8] * fm + p[31]
        qdot_per_fin = -(p[7] + p[8] * p[26]) * plane
        fin = hold_fin(fin - HOLD_CODE, th, q, qdot_free, qdot_per_fin, p[32], p[33])
    fx -= plane * fin * fin
    fz -= plane * fin
    fm -= p[26] * plane * fin
    for row in range(3):
        out[row] = p[3 * row] * fx + p[3 * row + 1] * fz + p[3 * row + 2] * fm + p[29 + row]
    out[3] = q
    out[4] = u * c + w * s + p[27]
    out[5] = -u * s + w * c + p[28]


FOSSEN_RHS = CompiledDynamics(_fossen_pointwise)
