"""
A flown mission's figures and data: the plan in force along the flight, the summary table, files.

:class:`MissionSummary` is built from what a mission recorded over topics; it writes
``summary.json``, ``run.csv``, ``plan.csv`` and the mission figure.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path as FilePath

import numpy as np


__all__ = ['MissionSummary', 'action_values', 'plan_in_force']


def plan_in_force(paths, t0: float):
    """
    Return the plan in force along a mission, as one profile.

    ``paths`` are the published plans (nav_msgs/Path, in order); each is in force from its
    stamp to the next one's.  Returns (times s from ``t0``, pitch rad, depth m, x m).
    """
    from ..ros.convert import path_profile, seconds

    pieces = []
    for i, path in enumerate(paths):
        start = seconds(path.header.stamp) - t0
        end = seconds(paths[i + 1].header.stamp) - t0 if i + 1 < len(paths) else math.inf
        times, pitch, depth = path_profile(path)
        xs = np.array([p.pose.position.x for p in path.poses])
        keep = times + start < end - 1e-9 if i + 1 < len(paths) else np.ones(times.size, bool)
        pieces.append(np.column_stack([times + start, pitch, depth, xs])[keep])
    profile = np.concatenate(pieces)
    return profile[:, 0], profile[:, 1], profile[:, 2], profile[:, 3]


def action_values(status: int, result, feedback: int) -> dict:
    """Return a Surface action's result as plain data (``feedback``: messages received)."""
    from action_msgs.msg import GoalStatus

    names = {
        GoalStatus.STATUS_SUCCEEDED: 'succeeded',
        GoalStatus.STATUS_ABORTED: 'aborted',
        GoalStatus.STATUS_CANCELED: 'canceled',
    }

    def number(x):
        return None if not math.isfinite(x) else float(x)

    return {
        'status': names.get(status, f'status {status}'),
        'reason': result.reason_text,
        'surfaced': bool(result.surfaced),
        'surfacing_time': number(result.surfacing_time),
        'pitch_at_surface_deg': number(result.surface_pitch_deg),
        'planned_time': number(result.planned_time),
        'final_planned_time': number(result.final_planned_time),
        'replans': int(result.replans),
        'failed_replans': int(result.failed_replans),
        'feedback_messages': int(feedback),
    }


class MissionSummary:
    """The mission's figures and data (SI; degrees where the key says so)."""

    def __init__(self, values: dict, run: np.ndarray, plan: np.ndarray):
        self.values, self.run, self.plan = values, run, plan

    @classmethod
    def from_mission(cls, mission, target_pitch_deg: float) -> 'MissionSummary':
        """Return the summary of a flown :class:`~auv_bangbang.tools.mission.Mission`."""
        from ..ros.convert import path_profile, seconds

        t0 = mission.plan_stamp
        plans = [p for p in mission.paths if seconds(p.header.stamp) >= t0 - 1e-9]
        times, pitch, depth, xs = plan_in_force(plans or [mission.plan_path], t0)
        first_t_f = float(path_profile(mission.plan_path)[0][-1])
        t_f = float(times[-1])  # the end of the last plan in force, from the first plan's start
        data = np.array([m.data for m in mission.states])
        data = data[data[:, 0] >= t0 - 1e-9]
        rel = data[:, 0] - t0
        surfaced = mission.sim_status('surfaced')
        event = {kv.key: kv.value for kv in surfaced[0].values} if surfaced else {}
        t_surf = float(event['event_time']) - t0 if surfaced else None
        end = t_surf if t_surf is not None else t_f
        reference = np.interp(rel, times, pitch)
        error = reference - data[:, 4]
        window = rel <= min(end, t_f) + 1e-9
        err_deg = np.degrees(error[window])
        depth_at_tf = float(np.interp(t_f, rel, data[:, 6]))
        flown = data[rel <= end + 1e-9]
        commanded = flown[:, 8] if data.shape[1] > 8 else flown[:, 7]  # (sim_node's fin_cmd)
        pv = mission.planner_values
        values = {
            'model': mission.model,
            'guidance': mission.guidance,
            'depth': mission.depth,
            'real_time_factor': mission.rtf,
            'pid_mode': mission.mode,
            'surfaced': bool(surfaced),
            'planned_t_f': t_f,
            'first_planned_t_f': first_t_f,
            'plans_in_force': max(len(plans), 1),
            'planned_switch_times': mission.planned_switch_times(),
            'surfacing_time': t_surf,
            'surfacing_time_error': None if t_surf is None else t_surf - t_f,
            'pitch_at_surface_deg': float(event['pitch_deg']) if surfaced else None,
            'target_pitch_deg': target_pitch_deg,
            'max_abs_pitch_error_deg': float(np.max(np.abs(err_deg))) if err_deg.size else None,
            'rms_pitch_error_deg': float(np.sqrt(np.mean(err_deg**2))) if err_deg.size else None,
            'terminal_depth_error': abs(depth_at_tf),
            # the actual fin's total travel to the surface, and the commanded fin's (20 Hz)
            'fin_travel_deg': float(np.degrees(np.sum(np.abs(np.diff(flown[:, 7]))))),
            'fin_command_travel_deg': float(np.degrees(np.sum(np.abs(np.diff(commanded))))),
            'solve_time': float(pv['solve_time']) if 'solve_time' in pv else None,
            'seed': int(pv['seed']) if 'seed' in pv else None,
            'pid_mode_used': mission.active_mode,
            'gains': mission.gains,
            'simulated_vehicle': mission.extra['sim_node'],
        }
        optimum = mission.vehicle_optimum(target_pitch_deg)
        own = None if optimum is None else optimum['t_f']
        learned = getattr(mission, 'learned_t_f', None)
        values.update(
            vehicle_t_f=own,  # the vehicle's own optimum from the mission's start
            vehicle_t_f_pitch_deg=None if optimum is None else optimum['pitch_deg'],
            surfacing_time_ratio=None if own is None or t_surf is None else t_surf / own,
            learned_t_f=learned,  # the learned model's optimum from the same start
            learned_error=None if own is None or learned is None else learned / own - 1.0,
        )
        values['within_tolerance'] = bool(
            surfaced
            and abs(values['pitch_at_surface_deg'] - target_pitch_deg) <= 2.0
            and abs(t_surf - t_f) <= 0.05 * t_f
        )
        if mission.action_result is not None:  # flown through the Surface action
            values['action'] = action_values(*mission.action_result, len(mission.feedback))
            values['within_tolerance'] &= values['action']['status'] == 'succeeded'
        fin_cmd = data[:, 8] if data.shape[1] > 8 else data[:, 7]
        run = np.column_stack([rel, data[:, 1:8], reference, error, fin_cmd])
        plan = np.column_stack([times, pitch, depth, xs])
        return cls(values, run, plan)

    def table(self) -> str:
        v = self.values

        def num(x, fmt):
            return '-' if x is None else format(x, fmt)

        rows = [
            (
                'planned t_f (s)',
                num(v['planned_t_f'], '.3f')
                + (
                    f' (last plan in force; first plan {v["first_planned_t_f"]:.3f}, '
                    f'{v["plans_in_force"] - 1} replans adopted'
                    + (
                        f', {v["action"]["failed_replans"]} failed'
                        if v.get('action', {}).get('failed_replans')
                        else ''
                    )
                    + ')'
                    if v.get('plans_in_force', 1) > 1
                    else ''
                ),
            ),
            (
                'planned switch times (s)',
                ', '.join(f'{t:.3f}' for t in v['planned_switch_times']) or '-',
            ),
            ('achieved surfacing time (s)', num(v['surfacing_time'], '.3f')),
            (
                "vehicle's own t* (s)",
                num(v.get('vehicle_t_f'), '.3f')
                + (
                    f' at {v["vehicle_t_f_pitch_deg"]:.2f} deg (the target out of its reach)'
                    if v.get('vehicle_t_f') is not None
                    and v['vehicle_t_f_pitch_deg'] != v['target_pitch_deg']
                    else ''
                )
                + (
                    f' (surfaced in {v["surfacing_time_ratio"]:.3f} times it)'
                    if v.get('surfacing_time_ratio') is not None
                    else ''
                ),
            ),
            *(
                [
                    (
                        "learned model's t* (s)",
                        num(v['learned_t_f'], '.3f')
                        + (
                            f' ({100 * v["learned_error"]:+.1f} % of the vehicle\'s)'
                            if v.get('learned_error') is not None
                            else ''
                        ),
                    )
                ]
                if v.get('learned_t_f') is not None
                else []
            ),
            (
                'pitch at the surface (deg)',
                f'{num(v["pitch_at_surface_deg"], ".2f")} (target {v["target_pitch_deg"]:g})',
            ),
            ('max |pitch error| (deg)', num(v['max_abs_pitch_error_deg'], '.3f')),
            ('RMS pitch error (deg)', num(v['rms_pitch_error_deg'], '.3f')),
            ('fin travel (deg)', num(v['fin_travel_deg'], '.1f')),
            ('depth at planned t_f (m)', num(v['terminal_depth_error'], '.3f')),
            ('plan solve time (s)', num(v['solve_time'], '.2f')),
            *(
                [('Surface action', f'{v["action"]["status"]}: {v["action"]["reason"]}')]
                if 'action' in v
                else []
            ),
            ('surfaced within tolerance', 'yes' if v['within_tolerance'] else 'NO'),
        ]
        width = max(len(r[0]) for r in rows)
        return '\n'.join(f'  {name:<{width}}  {value}' for name, value in rows)

    def write(self, out: FilePath) -> None:
        out.mkdir(parents=True, exist_ok=True)
        (out / 'summary.json').write_text(json.dumps(self.values, indent=2) + '\n')
        with open(out / 'run.csv', 'w', newline='') as handle:
            writer = csv.writer(handle)
            writer.writerow(
                [
                    't_s',
                    'u_mps',
                    'w_mps',
                    'q_radps',
                    'theta_rad',
                    'x_m',
                    'z_m',
                    'fin_rad',
                    'theta_ref_rad',
                    'pitch_error_rad',
                    'fin_cmd_rad',
                ]
            )
            writer.writerows(np.round(self.run, 9).tolist())
        with open(out / 'plan.csv', 'w', newline='') as handle:
            writer = csv.writer(handle)
            writer.writerow(['t_s', 'theta_rad', 'z_m', 'x_m'])
            writer.writerows(np.round(self.plan, 9).tolist())
        self.plot(out / 'mission.png')

    def plot(self, path: FilePath) -> None:
        """Draw the mission figure (:func:`auv_bangbang.tools.plots.mission_plot`)."""
        from .plots import mission_plot

        mission_plot(self.values, self.run, self.plan, path)
