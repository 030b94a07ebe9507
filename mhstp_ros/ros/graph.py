"""The processes of the recognition graph and their command lines (for ``mhstp bringup``).

One table (:data:`STAGES`) names the five stage executables in graph order (upstream
first, the order they are stopped in) with the ``console_scripts`` entry point of each and
whether it loads the model; :data:`COMPOSED` is the one-process pipeline.
:func:`child_specs` turns a bringup request into :class:`~mhstp_ros.ros.supervisor.ChildSpec`
command lines: ``python -c`` calling the entry point, so a child runs with the supervisor's
interpreter and package whether the scripts are on ``PATH`` (pip) or under
``lib/mhstp_ros`` (colcon), followed by ``--ros-args`` with the namespace remap, the
parameter file and the ``-p`` overrides (after the file, so they win).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from mhstp_ros.errors import ConfigError
from mhstp_ros.ros.supervisor import ChildSpec

#: Values of the adapter's ``driver`` parameter (msg_adapters conventions).
DRIVERS: tuple[str, ...] = ('azure', 'kinect2', 'kinect2_poses', 'nite', 'canonical',
                            'pose_array')


@dataclass(frozen=True)
class Stage:
    """One executable of the graph: its name, entry point and whether it loads the model."""

    executable: str
    entry_point: str      # 'module:function'
    uses_model: bool
    uses_driver: bool = False


#: The separate-process graph, upstream first.
STAGES: tuple[Stage, ...] = (
    Stage('skeleton_adapter', 'mhstp_ros.ros.skeleton_adapter:main', False, True),
    Stage('mhstp_features', 'mhstp_ros.ros.features_node:main', True),
    Stage('segmenter', 'mhstp_ros.ros.segmenter_node:main', True),
    Stage('action_classifier', 'mhstp_ros.ros.classifier_node:main', True),
    Stage('danger_alert', 'mhstp_ros.ros.danger_alert_node:main', True),
)
#: All five node classes in one process (one executor).
COMPOSED = Stage('mhstp_pipeline', 'mhstp_ros.ros.pipeline:main', True, True)
#: The optional RViz markers node (``--visualize``), its own process in either way of running.
VISUALIZER = Stage('scene_visualizer', 'mhstp_ros.ros.visualizer_node:main', False)

#: Topics between the stages (relative names): each needs a subscriber before frames flow.
STAGE_TOPICS: tuple[str, ...] = ('skeletons', 'short_mhstp', 'labelled_mhstp')


def stages_connected(node, *, action_listeners: int = 1) -> bool:
    """Whether ``node`` sees every link of the graph, so frames may flow.

    Each stage topic has a subscriber and a publisher, ``actions`` a publisher and
    ``action_listeners`` subscribers, ``alerts`` a publisher. The stage topics are volatile:
    a stage that subscribes late misses what was published before, and a run whose first
    frames are missing may be decided otherwise than the pure core decides it. ``node`` is
    any rclpy node of the graph's domain and namespace (counts are over the discovered graph).
    """
    return (all(node.count_subscribers(t) > 0 and node.count_publishers(t) > 0
                for t in STAGE_TOPICS)
            and node.count_publishers('actions') > 0
            and node.count_subscribers('actions') >= action_listeners
            and node.count_publishers('alerts') > 0)


def python_command(stage: Stage, python: str) -> list[str]:
    """``python -c`` running ``stage``'s entry point as if it were its console script."""
    module, func = stage.entry_point.split(':')
    code = (f'import sys; sys.argv[0] = {stage.executable!r}; '
            f'from {module} import {func}; sys.exit({func}())')
    return [python, '-c', code]


def ros_arguments(stage: Stage, *, model: Path | None, driver: str | None,
                  params_file: Path | None, namespace: str | None,
                  extra: Sequence[str] = ()) -> list[str]:
    """``--ros-args ...`` of one child (namespace remap, parameter file, overrides)."""
    args = ['--ros-args']
    if namespace:
        args += ['-r', f'__ns:={namespace}']
    if params_file is not None:
        args += ['--params-file', str(params_file)]
    if stage.uses_model and model is not None:
        args += ['-p', f'model_path:={model}']
    if stage.uses_driver and driver is not None:
        args += ['-p', f'driver:={driver}']
    return args + list(extra)


def check_namespace(namespace: str | None) -> str | None:
    """``'/robot1'`` for ``robot1`` or ``/robot1``; ``ConfigError`` for a name ROS refuses."""
    if namespace is None or namespace in ('', '/'):
        return None
    ns = namespace if namespace.startswith('/') else f'/{namespace}'
    parts = ns[1:].split('/')
    if not all(p and (p[0].isalpha() or p[0] == '_')
               and all(ch.isalnum() or ch == '_' for ch in p) for p in parts):
        raise ConfigError(f'namespace {namespace!r} is not a valid ROS namespace '
                          '(letters, digits and _ separated by /, not starting with a digit)')
    return ns


def child_specs(*, model: str | Path, driver: str = 'azure', composed: bool = False,
                params_file: str | Path | None = None, namespace: str | None = None,
                python: str, extra_ros_args: Sequence[str] = (),
                visualize: bool = False) -> list[ChildSpec]:
    """The children of one bringup, upstream first.

    Args:
        model: online model file (``model_path`` of every stage that loads it); must exist.
        driver: the adapter's ``driver`` parameter (:data:`DRIVERS`).
        composed: one ``mhstp_pipeline`` process instead of five.
        params_file: ROS parameter file given to every child (``/**:`` keys); must exist.
        namespace: namespace of every node (``-r __ns:=``).
        python: the interpreter the children run with.
        extra_ros_args: more ROS arguments for every child (e.g. ``-p use_sim_time:=true``).
        visualize: also start ``scene_visualizer`` (RViz markers on ``scene_markers``).

    Raises:
        ConfigError: a missing model or parameter file, an unknown driver, a bad namespace.
    """
    model = Path(model).expanduser().resolve()
    if not model.is_file():
        raise ConfigError(f'model file {model} does not exist (train one with mhstp train)')
    if driver not in DRIVERS:
        raise ConfigError(f'driver must be one of {", ".join(DRIVERS)}, got {driver!r}')
    pfile = None
    if params_file is not None:
        pfile = Path(params_file).expanduser().resolve()
        if not pfile.is_file():
            raise ConfigError(f'parameter file {pfile} does not exist')
    ns = check_namespace(namespace)
    stages = ((COMPOSED,) if composed else STAGES) + ((VISUALIZER,) if visualize else ())
    return [ChildSpec(s.executable, tuple(
        python_command(s, python) + ros_arguments(s, model=model, driver=driver,
                                                  params_file=pfile, namespace=ns,
                                                  extra=extra_ros_args)))
            for s in stages]
