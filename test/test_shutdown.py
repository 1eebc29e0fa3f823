"""Ctrl-C and SIGTERM stop every node cleanly at any moment, start-up included."""

import os
from pathlib import Path
import signal
import time

from conftest import CONFIG
import pytest


NODES = ('sim_node', 'planner_node', 'pid_node')
READY = {
    'sim_node': 'real-time factor',
    'planner_node': 'service auv/plan_surfacing and action auv/surface ready',
    'pid_node': 'Hz',
}


def children(pid):
    """Direct child processes of ``pid`` (from /proc)."""
    found = set()
    for task in Path(f'/proc/{pid}/task').glob('*'):
        try:
            found |= {int(c) for c in (task / 'children').read_text().split()}
        except OSError:
            pass
    return found


def alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    state = Path(f'/proc/{pid}/stat')
    return state.exists() and state.read_text().split()[2] != 'Z'


@pytest.mark.parametrize('node', NODES)
@pytest.mark.parametrize(
    'moment, sig',
    [
        (0.4, signal.SIGINT),
        (1.5, signal.SIGINT),
        ('ready', signal.SIGINT),
        ('ready', signal.SIGTERM),
    ],
)
def test_signal_stops_the_node_cleanly(launch, node, moment, sig):
    proc = launch(node, params_files=(CONFIG,))
    if moment == 'ready':
        deadline = time.monotonic() + 60
        while READY[node] not in proc.log() and time.monotonic() < deadline and proc.running:
            time.sleep(0.05)
        assert READY[node] in proc.log(), proc.log()
        time.sleep(0.3)
    else:
        time.sleep(moment)
    helpers = children(proc.process.pid)
    if sig == signal.SIGINT:
        os.killpg(proc.process.pid, sig)  # Ctrl-C reaches the whole process group
    else:
        proc.process.send_signal(sig)  # a supervisor stops the node itself
    code = proc.process.wait(20)
    log = proc.log()
    assert code == 0, log
    assert 'Traceback' not in log and 'RCLError' not in log, log
    deadline = time.monotonic() + 5
    while any(alive(p) for p in helpers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(alive(p) for p in helpers), f'left behind: {helpers}'
