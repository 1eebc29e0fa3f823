"""
The `ros2 run` layout, built as the README says.

colcon builds the package into an install tree whose node executables start and serve their
topics (ros2 run auv_bangbang <node> runs exactly these files).
"""

import os
from pathlib import Path
import shutil
import subprocess
import sys

from auv_bangbang.ros.launcher import NodeProcess
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from nav_msgs.srv import GetPlan
import pytest
from rclpy.action import get_action_names_and_types


SOURCE = Path(__file__).resolve().parent.parent
NODES = ('sim_node', 'planner_node', 'pid_node')


@pytest.fixture(scope='module')
def install_tree(tmp_path_factory):
    """
    Build the install tree the README's way.

    Clone the repository into ws/src/auv_bangbang, colcon build in ws (the committed tree is
    what gets built, as for a user).
    """
    colcon = shutil.which('colcon', path=str(Path(sys.executable).parent))
    assert colcon, 'colcon is pinned in requirements.txt'
    ws = tmp_path_factory.mktemp('ws')
    (ws / 'src').mkdir()
    if (SOURCE / '.git').exists():
        cloned = subprocess.run(
            ['git', 'clone', '-q', str(SOURCE), str(ws / 'src' / 'auv_bangbang')],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert cloned.returncode == 0, cloned.stderr
    else:  # a source archive: copy it
        shutil.copytree(
            SOURCE, ws / 'src' / 'auv_bangbang', ignore=shutil.ignore_patterns('.venv', 'out')
        )
    # the README's line: the interface package is in a subfolder, where colcon does not look
    source = 'src/auv_bangbang'
    venv = Path(sys.executable).parent.parent
    result = subprocess.run(
        [colcon, 'build', '--base-paths', source, f'{source}/auv_bangbang_interfaces'],
        cwd=ws,
        capture_output=True,
        text=True,
        timeout=600,
        env=dict(  # (on a Jazzy install: source /opt/ros/jazzy/setup.bash)
            os.environ,
            VIRTUAL_ENV=str(venv),
            PATH=os.pathsep.join([str(venv / 'bin'), os.environ.get('PATH', '')]),
            AMENT_PREFIX_PATH=str(venv),
        ),
    )
    assert result.returncode == 0, result.stdout + result.stderr
    return ws / 'install'


def test_install_tree_has_the_ros2_run_layout(install_tree):
    prefix = install_tree / 'auv_bangbang'
    for node in NODES:
        exe = prefix / 'lib' / 'auv_bangbang' / node
        assert exe.is_file() and os.access(exe, os.X_OK), node
    assert (
        prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'auv_bangbang'
    ).is_file()
    assert (prefix / 'share' / 'auv_bangbang' / 'package.xml').is_file()
    assert (prefix / 'share' / 'auv_bangbang' / 'config' / 'auv_bangbang.yaml').is_file()
    assert (prefix / 'share' / 'auv_bangbang' / 'launch' / 'surfacing.launch.xml').is_file()
    site = next((prefix / 'lib').glob('python3*/site-packages'))
    assert (site / 'auv_bangbang' / 'ros' / 'planner_node.py').is_file() and (
        site / 'sim_node' / 'sim_node.py'
    ).is_file()
    interfaces = install_tree / 'auv_bangbang_interfaces'
    assert (
        interfaces / 'share' / 'auv_bangbang_interfaces' / 'action' / 'Surface.action'
    ).is_file()
    assert next((interfaces / 'lib').glob('python3*/site-packages/auv_bangbang_interfaces/action'))


def test_installed_executables_start_and_serve(install_tree, domain, probe, tmp_path):
    prefix = install_tree / 'auv_bangbang'
    interfaces = install_tree / 'auv_bangbang_interfaces'
    sites = [str(next((p / 'lib').glob('python3*/site-packages'))) for p in (interfaces, prefix)]
    env = dict(  # what sourcing install/setup.bash sets
        os.environ,
        PYTHONPATH=os.pathsep.join([*sites, os.environ.get('PYTHONPATH', '')]),
        LD_LIBRARY_PATH=os.pathsep.join(
            [str(interfaces / 'lib'), os.environ.get('LD_LIBRARY_PATH', '')]
        ),
        AMENT_PREFIX_PATH=os.pathsep.join(
            [str(prefix), str(interfaces), os.environ.get('AMENT_PREFIX_PATH', '')]
        ),
    )
    config = prefix / 'share' / 'auv_bangbang' / 'config' / 'auv_bangbang.yaml'
    odom = probe.subscribe('/auv/odom', Odometry)
    diagnostics = probe.subscribe('/diagnostics', DiagnosticArray)
    nodes = [
        NodeProcess(
            name,
            domain,
            [config],
            log_dir=str(tmp_path),
            env=env,
            executable=str(prefix / 'lib' / 'auv_bangbang' / name),
        ).start()
        for name in NODES
    ]
    try:
        assert probe.spin_until(lambda: len(odom) > 3, 60.0), nodes[0].log()
        assert probe.wait_for_service(GetPlan, '/auv/plan_surfacing', 90.0), nodes[1].log()
        assert probe.spin_until(
            lambda: any('pid_node' in s.name for m in diagnostics for s in m.status), 30.0
        ), nodes[2].log()
        # the Surface action, its types from the install tree's interface package
        assert probe.spin_until(
            lambda: (
                ('/auv/surface', ['auv_bangbang_interfaces/action/Surface'])
                in get_action_names_and_types(probe.node)
            ),
            30.0,
        ), nodes[1].log()
        assert all(node.running for node in nodes)
    finally:
        for node in nodes:
            node.stop()
    for node in nodes:
        assert node.returncode == 0, node.log()
