"""
AUV depth-plane models: state [u, w, q, theta, x, z], control: stern plane (fin) angle.

Conventions (SI, radians): u surge and w heave speed (m/s, body frame), q pitch rate (rad/s),
theta pitch (rad, nose-up positive), x forward position and z depth (m, positive down).
A positive fin angle pitches the nose DOWN.

* ``paper``: Eq. 19 with Table B.I repaired (c3 = 6.4731e-3, a6 = 3.6413e-4,
  b11 = -6.3966e-8; each printed a power of ten off, see NOTES.md), thrust 797.5.
* ``paper_literal``: Table B.I as printed; it diverges in finite time from any start.
* ``remus100``: Prestero (2001) REMUS 100 longitudinal model.
* ``fossen_remus100``: Fossen (2021) REMUS 100 in the vertical plane, another model family
  (:mod:`.fossen`): pitch-stable where Prestero's model is not.

The compiled right-hand sides are :mod:`.dynamics`, the surfacing problem :mod:`.surfacing`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import re

import numpy as np

from .dynamics import (
    _paper_constants,
    _PAPER_RHS,
    _remus_constants,
    _REMUS_RHS,
    ABSURD_SPEED,
    applied_fin,
    HOLD_BANDWIDTH,
)
from .fossen import fossen_constants, FOSSEN_NOT_HYDRODYNAMIC, FOSSEN_REMUS100, FOSSEN_RHS
from ..solver.integrate import CompiledDynamics


__all__ = [
    'AUVModel',
    'make_model',
    'MODELS',
    'TRUTH_MODELS',
    'REMUS100',
    'TABLE_NAMES',
    'TABLE_B1_PRINTED',
    'TABLE_B1_REPAIRED',
]


# Table B.I as printed: rows a, b, c; columns 1..11.
TABLE_B1_PRINTED = np.array(
    [
        [
            0.0669,
            -4.2233e-4,
            -0.0146,
            0.0011,
            -1.9885,
            3.6413,
            2.7080e-4,
            0.0692,
            -1.1487e-4,
            0.0430,
            6.6859e-4,
        ],
        [
            -9.4496e-4,
            -0.0327,
            1.3998e-6,
            0.4716,
            9.4575e-4,
            -0.0173,
            -0.0089,
            -0.1820,
            -0.7010,
            0.0149,
            -6.3966e-4,
        ],
        [
            -0.0437,
            0.0143,
            6.4731,
            -0.0355,
            0.0044,
            -0.0123,
            -0.0091,
            -2.3354,
            0.0039,
            -9.4575e-4,
            -2.9580e-4,
        ],
    ]
)
TABLE_B1_REPAIRED = TABLE_B1_PRINTED.copy()
TABLE_B1_REPAIRED[2, 2] = 6.4731e-3  # c3
TABLE_B1_REPAIRED[0, 5] = 3.6413e-4  # a6
TABLE_B1_REPAIRED[1, 10] = -6.3966e-8  # b11


REMUS100 = {
    'W': 299.0,
    'B': 299.0,
    'zg': 0.0196,
    'Iyy': 3.45,
    'X_ud': -0.93,
    'X_uu': -1.62,
    'X_wq': -35.5,
    'X_qq': -1.93,
    'X_prop': 3.86,
    'Z_wd': -35.5,
    'Z_qd': -1.93,
    'Z_ww': -131.0,
    'Z_qq': -0.632,
    'Z_uw': -28.6,
    'Z_uq': -5.22,
    'Z_uud': -9.64,
    'M_wd': -1.93,
    'M_qd': -4.88,
    'M_ww': 3.18,
    'M_qq': -188.0,
    'M_uw': 24.0,
    'M_uq': -2.0,
    'M_uud': -6.15,
}


#: Names of the paper table's entries: rows a, b, c (u', w', q'), columns 1..11.
TABLE_NAMES = tuple(f'{row}{col}' for row in 'abc' for col in range(1, 12))
#: Constants that are not hydrodynamic coefficients: REMUS's mass properties (known by weighing)
#: and, in the paper's table, the hydrostatic columns 1-2 (sin, cos theta: weight and buoyancy)
#: and the thrust column 11 (an inverse mass); the paper's thrust itself is uncertain.
NOT_HYDRODYNAMIC = (
    ('W', 'B', 'zg', 'Iyy')
    + tuple(f'{row}{col}' for row in 'abc' for col in (1, 2, 11))
    + FOSSEN_NOT_HYDRODYNAMIC
)

#: Level cruise speed (m/s) of ``fossen_remus100`` at its 923 rpm, fin and pitch at zero.
FOSSEN_CRUISE_SPEED = 1.5449059333

_CONSTANT_ENTRY = re.compile(r'^\s*(\*|[A-Za-z_][A-Za-z_0-9]*)\s*(\*=|\*|=)\s*(\S+)\s*$')


@dataclass(frozen=True)
class AUVModel:
    """
    A depth-plane vehicle model with its fin limit, default start and water current.

    ``params``: the model's constants (``table`` and ``thrust`` for the paper models, the
    Prestero coefficients for REMUS); ``fin_limit`` (rad); ``start`` the default initial
    state [u, w, q, theta, x, z]; ``current`` the constant water current [north, down] (m/s)
    added to the kinematics (u, w and q are relative to the water); ``disturbance`` constant
    accelerations [u' m/s^2, w' m/s^2, q' rad/s^2] added to the dynamics (what a disturbance
    observer estimates the model misses); ``hold_bandwidth`` (rad/s) the pitch law of its hold
    arcs (:data:`~auv_bangbang.vehicle.dynamics.HOLD_BANDWIDTH` unless changed).  ``dynamics``
    is batched ``f(X, fin)``.
    """

    name: str
    params: dict
    fin_limit: float
    start: np.ndarray
    description: str = ''
    current: tuple = (0.0, 0.0)
    disturbance: tuple = (0.0, 0.0, 0.0)
    hold_bandwidth: float = HOLD_BANDWIDTH
    dynamics: CompiledDynamics = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        if not (np.isfinite(self.fin_limit) and 0 < self.fin_limit < np.pi / 2):
            raise ValueError(
                f'{self.name}: fin_limit must be in (0, pi/2) rad, got {self.fin_limit}'
            )
        start = np.asarray(self.start, dtype=float).reshape(-1)
        if start.size != 6 or not np.all(np.isfinite(start)):
            raise ValueError(f'{self.name}: start must be 6 finite numbers [u, w, q, theta, x, z]')
        object.__setattr__(self, 'start', start)
        current = tuple(float(v) for v in self.current)
        if len(current) != 2 or not all(np.isfinite(current)):
            raise ValueError(f'{self.name}: current must be two finite numbers [north, down] m/s')
        object.__setattr__(self, 'current', current)
        disturbance = tuple(float(v) for v in self.disturbance)
        if len(disturbance) != 3 or not all(np.isfinite(disturbance)):
            raise ValueError(f"{self.name}: disturbance must be three finite numbers [u', w', q']")
        object.__setattr__(self, 'disturbance', disturbance)
        if not (np.isfinite(self.hold_bandwidth) and 0.0 < self.hold_bandwidth <= 100.0):
            raise ValueError(
                f'{self.name}: hold_bandwidth must be in (0, 100] rad/s, got {self.hold_bandwidth}'
            )
        if self.dynamics is None:
            if self.name.startswith('paper'):
                constants = _paper_constants(
                    self.params, current, disturbance, self.fin_limit, self.hold_bandwidth
                )
                dynamics = _PAPER_RHS.with_params(constants)
            elif self.is_fossen:
                constants = fossen_constants(
                    self.params, current, disturbance, self.fin_limit, self.hold_bandwidth
                )
                dynamics = FOSSEN_RHS.with_params(constants)
            else:
                constants = _remus_constants(
                    self.params, current, disturbance, self.fin_limit, self.hold_bandwidth
                )
                dynamics = _REMUS_RHS.with_params(constants)
            object.__setattr__(self, 'dynamics', dynamics)

    @property
    def is_paper(self) -> bool:
        return self.name.startswith('paper')

    @property
    def is_fossen(self) -> bool:
        return self.name.startswith('fossen')

    def constants(self) -> dict:
        """
        Return every named scalar constant.

        Every named scalar constant: ``a1`` .. ``c11`` and ``thrust`` (paper), Prestero's names
        (REMUS 100), Fossen's (:data:`~auv_bangbang.vehicle.fossen.FOSSEN_REMUS100`).
        """
        if self.is_paper:
            return {
                **dict(
                    zip(
                        TABLE_NAMES, np.asarray(self.params['table'], dtype=float).ravel().tolist()
                    )
                ),
                'thrust': float(self.params['thrust']),
            }
        return {k: float(v) for k, v in self.params.items()}

    def uncertain_constants(self) -> tuple:
        """
        Return the constants that model mismatch perturbs.

        Return the hydrodynamic coefficients and the thrust: what model mismatch perturbs (paper:
        table columns 3-10 and ``thrust``; REMUS: all but the mass properties W, B, zg, Iyy;
        Fossen's: all but the geometry, mass properties and the propeller's size and speed).
        """
        return tuple(k for k in self.constants() if k not in NOT_HYDRODYNAMIC)

    def with_params(self, **changes) -> 'AUVModel':
        """Return a copy with some constants changed (``thrust=800``, ``c3=6.5e-3``, ``B=306``)."""
        known = self.constants()
        unknown = set(changes) - set(known) - {'table'}
        if unknown:
            raise ValueError(
                f'{self.name}: unknown parameter(s) {sorted(unknown)}; known: {", ".join(known)}'
            )
        params = dict(self.params)
        if self.is_paper:
            table = np.array(changes.pop('table', params['table']), dtype=float)
            for key in [k for k in changes if k in TABLE_NAMES]:
                table.flat[TABLE_NAMES.index(key)] = float(changes.pop(key))
            params['table'] = table
        params.update({k: float(v) for k, v in changes.items()})
        return replace(self, params=params, dynamics=None)

    def with_constants(self, entries) -> 'AUVModel':
        """
        Return a copy with constants set or scaled by text entries.

        Return a copy with constants set or scaled by text entries: ``name=value`` sets,
        ``name*factor``
        (or ``name*=factor``) scales, ``*=factor`` (or ``*factor``) scales every uncertain
        constant (:meth:`uncertain_constants`).  Entries apply in order; blanks are skipped.
        """
        values = self.constants()
        changes = {}
        for entry in entries:
            if not str(entry).strip():
                continue
            match = _CONSTANT_ENTRY.match(str(entry))
            try:
                if match is None:
                    raise ValueError
                name, op, number = match.groups()
                number = float(number)
            except ValueError:
                raise ValueError(
                    f"constant entry {entry!r} is not 'name=value', 'name*factor' or '*=factor'"
                ) from None
            if not np.isfinite(number):
                raise ValueError(f'constant entry {entry!r} is not finite')
            if name == '*':
                for key in self.uncertain_constants():
                    changes[key] = changes.get(key, values[key]) * number
            elif name not in values:
                raise ValueError(
                    f'{self.name}: unknown constant {name!r} in {entry!r}; known: '
                    f'{", ".join(values)}'
                )
            elif op == '=':
                changes[name] = number
            else:
                changes[name] = changes.get(name, values[name]) * number
        return self.with_params(**changes) if changes else self

    def with_current(self, north: float = 0.0, down: float = 0.0) -> 'AUVModel':
        """Return a copy in a constant water current (m/s, north and down)."""
        return replace(self, current=(north, down), dynamics=None)

    def with_disturbance(self, du: float = 0.0, dw: float = 0.0, dq: float = 0.0) -> 'AUVModel':
        """Return a copy with constant disturbance accelerations (m/s^2, m/s^2, rad/s^2)."""
        return replace(self, disturbance=(du, dw, dq), dynamics=None)

    def applied_fin(self, states, control) -> np.ndarray:
        """Return the fin (rad) ``control`` applies at each of ``states`` (:func:`applied_fin`)."""
        return applied_fin(self.dynamics, states, control)

    def cruise_speed(self) -> float:
        """Level-flight surge speed (m/s) with w = q = theta = fin = 0."""
        from scipy.optimize import brentq

        def du(u):
            return self.dynamics(np.array([[u, 0, 0, 0, 0, 0.0]]), 0.0)[0, 0]

        return float(brentq(du, 1e-3, ABSURD_SPEED))


def make_model(name: str = 'paper', **overrides) -> AUVModel:
    """Return a model by name (:data:`MODELS`), with overrides (constants, fin_limit, start)."""
    deg7 = np.deg2rad(7.0)
    if name in ('paper', 'paper_literal'):
        table = TABLE_B1_REPAIRED if name == 'paper' else TABLE_B1_PRINTED
        params = {'table': table.copy(), 'thrust': 797.5}
        start = [6.901, 0, 0, 0, 0, 50.0]
        desc = (
            'Eq. 19, Table B.I repaired (c3, a6, b11)'
            if name == 'paper'
            else 'Eq. 19, Table B.I as printed (diverges)'
        )
    elif name == 'remus100':
        params = dict(REMUS100)
        start = [1.544, 0, 0, 0, 0, 50.0]
        desc = 'REMUS 100, Prestero (2001) longitudinal model'
    elif name == 'fossen_remus100':
        params = dict(FOSSEN_REMUS100)
        start = [FOSSEN_CRUISE_SPEED, 0, 0, 0, 0, 50.0]
        desc = 'REMUS 100, Fossen (2021) 6-DOF model in the vertical plane'
    else:
        raise ValueError(f'unknown model {name!r}; choose one of {sorted(MODELS)}')
    fin = overrides.pop('fin_limit', deg7)
    start = overrides.pop('start', start)
    model = AUVModel(name=name, params=params, fin_limit=float(fin), start=start, description=desc)
    return model.with_params(**overrides) if overrides else model


MODELS = ('paper', 'paper_literal', 'remus100', 'fossen_remus100')
#: The model families a vehicle may fly as (``sim_node`` ``truth_model``): all but the
#: printed table, which diverges.
TRUTH_MODELS = tuple(m for m in MODELS if m != 'paper_literal')
