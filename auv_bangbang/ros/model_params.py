"""The vehicle-model parameters that ``sim_node`` and ``planner_node`` share (one YAML block)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .common import Param
from ..vehicle.models import AUVModel, make_model, MODELS


__all__ = ['MODEL_PARAMS', 'model_from_parameters']


#: The vehicle model parameters shared by sim_node and planner_node (one YAML block for both).
MODEL_PARAMS = (
    Param('model', 'paper', 'Vehicle model.', choices=MODELS, read_only=True),
    Param(
        'model_constants',
        [''],
        "Overrides of the model's constants: 'name=value' sets, 'name*factor' "
        "scales, '*=factor' scales every hydrodynamic coefficient and the thrust, e.g. "
        "['thrust=800'] for "
        "the paper model (table entries a1..c11) or ['B=306', 'M_uud*0.9'] for remus100.",
        read_only=True,
    ),
    Param('fin_limit_deg', 7.0, 'Stern plane (fin) limit, degrees.', 0.5, 45.0, read_only=True),
    Param('start_depth', 50.0, 'Initial depth (m, positive down).', 0.01, 10000.0, read_only=True),
    Param(
        'start_speed',
        0.0,
        "Initial surge speed (m/s); 0 means the model's default start "
        '(paper 6.901, remus100 1.544, fossen_remus100 1.5449).',
        0.0,
        20.0,
        read_only=True,
    ),
    Param(
        'start_pitch_deg',
        0.0,
        'Initial pitch (degrees, nose-up positive).',
        -60.0,
        60.0,
        read_only=True,
    ),
)


def model_from_parameters(
    values: dict, constants_key: str = 'model_constants', family: str = ''
) -> AUVModel:
    """
    Return the configured model and its start state; raises ValueError with a reason.

    ``constants_key`` names the list of constant entries applied on top of the named model
    (see :meth:`AUVModel.with_constants`).  ``family`` (a name of :data:`MODELS`; '' the
    shared ``model``): another family is built at its own default start speed (unless
    ``start_speed`` is given) and without those entries, which name the shared model's
    constants.
    """
    name = family or values['model']
    if name not in MODELS:
        raise ValueError(f'unknown model family {name!r}; choose one of {list(MODELS)}')
    model = make_model(name, fin_limit=np.deg2rad(values['fin_limit_deg']))
    if name == values['model']:
        model = model.with_constants(values[constants_key])
    start = model.start.copy()
    if values['start_speed'] > 0:
        start[0] = values['start_speed']
    start[3] = np.deg2rad(values['start_pitch_deg'])
    start[5] = values['start_depth']
    return replace(model, start=start)
