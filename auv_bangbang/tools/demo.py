"""
``auv-bangbang demo``: the surfacing mission end to end, a summary table, plots, CSV and MCAP.

:func:`run_demo` flies a :class:`~auv_bangbang.tools.mission.Mission` (the three nodes, a
Surface goal, the controller of the guidance, tuned or fixed) and writes its outputs; the
summary carries the goal's result.
"""

from __future__ import annotations

from pathlib import Path as FilePath
import threading
from typing import Optional

from .mission import Mission, MissionError
from ..guidance.presets import controller_preset, DEFAULT_GUIDANCE


__all__ = ['run_demo']


def _load_tuning(model: str) -> None:
    """Import the PID tuner and load ``model``'s compiled closed loop (run in the background)."""
    try:
        from ..control.tracking_loop import load_kernels
        from ..vehicle.models import make_model

        load_kernels(make_model(model))
    except Exception:  # the tuning itself loads them again, and reports what fails
        pass


def run_demo(
    model: str = 'paper',
    depth: float = 50.0,
    rtf: float = 10.0,
    out: str = 'out/demo',
    mode: Optional[str] = None,
    tune: Optional[bool] = None,
    seed: int = 0,
    print_fn=print,
    sim_parameters: Optional[dict] = None,
    planner_parameters: Optional[dict] = None,
    pid_parameters: Optional[dict] = None,
    guidance: str = DEFAULT_GUIDANCE,
) -> int:
    """
    Run the ``auv-bangbang demo`` command.

    Run the ``auv-bangbang demo`` command; return the exit status (0: surfaced within tolerance,
    the Surface goal succeeded).
    ``mode`` and ``tune`` default to the guidance's controller (a tuned one: ``auto``, tuned).
    ``guidance``: the planner's and the controller's preset; ``sim_parameters``: the simulated
    vehicle's differences (truth_constants, current, noise); ``planner_parameters``: e.g.
    research options (``replan_period``); ``pid_parameters``: e.g. fixed gains (with ``tune``
    False).
    """
    own = controller_preset(guidance)
    tune = own.tuned if tune is None else tune
    mode = ('auto' if tune else own.mode) if mode is None else mode
    out_dir = FilePath(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    if tune and mode != 'feedforward':
        # the tuner's imports and the model's compiled closed loop load while the nodes start
        threading.Thread(target=_load_tuning, args=(model,), daemon=True).start()
    try:
        with Mission(
            model,
            depth,
            rtf,
            mode,
            log_dir=str(out_dir / 'logs'),
            progress=print_fn,
            sim_parameters=sim_parameters,
            planner_parameters=planner_parameters,
            pid_parameters=pid_parameters,
            record=str(out_dir / 'mission.mcap'),
            guidance=guidance,
        ) as mission:
            mission.surface()  # the Surface goal: plans from the live state, then flies
            if tune and mode != 'feedforward':
                mission.tune(seed)
            mission.go()
            mission.wait_result(sim_timeout=2.0 * mission.planned_t_f + 10.0)
            summary = mission.summary()
    except MissionError as exc:
        print_fn(f'auv-bangbang demo: {exc}')
        return 1
    summary.write(out_dir)
    print_fn('\nmission summary')
    print_fn(summary.table())
    print_fn(
        f'\nwritten: {out_dir / "summary.json"}, {out_dir / "run.csv"}, {out_dir / "plan.csv"}, '
        f'{out_dir / "mission.png"}, {out_dir / "mission.mcap"}, logs in {out_dir / "logs"}'
    )
    return 0 if summary.values['within_tolerance'] else 1
