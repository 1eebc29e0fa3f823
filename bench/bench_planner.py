"""
Service call -> response wall time of planner_node for the default plan (paper model, 50 m).

    .venv/bin/python bench/bench_planner.py [--calls 10] [--model paper]

Starts planner_node as a separate process on a private ROS domain, waits for its service,
then times ``--calls`` GetPlan requests from a given start pose (each a full IPSO-SQP search
with the configured options and seed) and prints median / min / max.
"""

import argparse
import math
import statistics
import sys
import tempfile
import time

from auv_bangbang.launcher import clean_shared_memory, NodeProcess, share_dir
from auv_bangbang.ros_convert import path_profile, pose_of
from auv_bangbang.ros_probe import RosProbe
from domain_coordinator import domain_id
from nav_msgs.srv import GetPlan


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--calls', type=int, default=10)
    parser.add_argument('--model', default='paper')
    parser.add_argument('--depth', type=float, default=50.0)
    args = parser.parse_args(argv)
    config = share_dir() / 'config' / 'auv_bangbang.yaml'
    with domain_id() as domain, tempfile.TemporaryDirectory() as logs:
        planner = NodeProcess(
            'planner_node', domain, [config], {'model': args.model}, log_dir=logs
        ).start()
        try:
            with RosProbe(domain) as probe:
                request = GetPlan.Request()
                request.start.header.frame_id = 'odom_ned'
                request.start.pose = pose_of(0.0, args.depth, 0.0)
                if not probe.wait_for_service(GetPlan, '/auv/plan_surfacing', 120):
                    raise SystemExit(f'planner_node did not start:\n{planner.log()}')
                walls, t_f = [], None
                for _ in range(args.calls):
                    started = time.perf_counter()
                    path = probe.call(
                        GetPlan, '/auv/plan_surfacing', request, timeout=600, wait_service=120
                    ).plan
                    walls.append(time.perf_counter() - started)
                    t_f = path_profile(path)[0][-1] if path.poses else math.nan
        finally:
            planner.stop()
            clean_shared_memory()
    print(
        f'planner_node, model {args.model}, {args.depth:g} m, {args.calls} calls: t_f {t_f:.6f} s'
    )
    print(
        f'service call -> response wall time: median {statistics.median(walls):.3f} s, '
        f'min {min(walls):.3f} s, max {max(walls):.3f} s'
    )
    return 0


if __name__ == '__main__':
    sys.exit(main())
