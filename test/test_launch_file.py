"""launch/mhstp.launch.py: ``launch`` is not on PyPI, so it is checked as source, not run.

It must parse, declare the arguments ``mhstp bringup`` has (model, driver, params_file,
namespace), start exactly the executables setup.py installs for the graph, and be installed
to share/mhstp_ros/launch with launch and launch_ros in package.xml.
"""

from __future__ import annotations

import ast
from pathlib import Path

from mhstp_ros.ros.graph import COMPOSED, STAGES

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / 'launch' / 'mhstp.launch.py'


def _console_scripts() -> set[str]:
    tree = ast.parse((ROOT / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            for kw in node.keywords:
                if kw.arg == 'entry_points':
                    scripts = ast.literal_eval(kw.value)['console_scripts']
                    return {s.split('=')[0].strip() for s in scripts}
    raise AssertionError('setup.py has no console_scripts')


def test_launch_file_names_the_graph_executables():
    tree = ast.parse(LAUNCH.read_text(), filename=str(LAUNCH))
    consts = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Name):
            try:
                consts[node.targets[0].id] = ast.literal_eval(node.value)
            except ValueError:
                pass
    stages = [name for name, _ in consts['STAGES']]
    assert stages == [s.executable for s in STAGES]                 # graph order
    assert [m for _, m in consts['STAGES']] == [s.uses_model for s in STAGES]
    assert consts['COMPOSED'] == COMPOSED.executable
    assert {*stages, consts['COMPOSED']} <= _console_scripts()
    declared = {node.args[0].value for node in ast.walk(tree)
                if isinstance(node, ast.Call) and getattr(node.func, 'id', '') ==
                'DeclareLaunchArgument'}
    assert {'model', 'driver', 'params_file', 'namespace'} <= declared
    assert any(isinstance(n, ast.FunctionDef) and n.name == 'generate_launch_description'
               for n in tree.body)


def test_launch_file_is_installed():
    setup = (ROOT / 'setup.py').read_text()
    assert "(f'share/{PACKAGE}/launch', glob('launch/*.launch.py'))" in setup
    xml = (ROOT / 'package.xml').read_text()
    assert '<exec_depend>launch</exec_depend>' in xml
    assert '<exec_depend>launch_ros</exec_depend>' in xml
