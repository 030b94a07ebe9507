"""``mhstp bringup``: start the recognition graph beside a driver and keep it running.

Starts the five stage nodes (skeleton_adapter, mhstp_features, segmenter,
action_classifier, danger_alert) as separate processes, or all five in one
mhstp_pipeline process with --composed, with this shell's ROS settings (ROS_DOMAIN_ID,
discovery range, static peers), which is what a robot needs. --isolated instead gives
them loopback-only discovery and a private domain (tests, the demo).

Every line a node prints is shown with the node's name in front. A node that exits
unexpectedly is reported and restarted (backoff doubling from 0.5 s; more than
--max-restarts restarts of one node within a minute stops everything, exit code 1). A
node that exits with code 2 (a parameter or configuration error) is not restarted: its
error line is shown and bringup exits 2. Ctrl-C or SIGTERM stops the nodes one at a time,
upstream first, so pending actions are decided and their alerts published before the
nodes downstream stop; a node still running after --stop-timeout is killed.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from mhstp_ros.ros.graph import DRIVERS

#: Packaged parameter file name (``config/`` in the source tree, ``share/mhstp_ros/config``
#: when installed).
PARAMS_NAME = 'mhstp.yaml'


def default_params_file() -> Path | None:
    """The packaged ``mhstp.yaml``: the install's share folder, else the source tree's."""
    import mhstp_ros

    candidates = [Path(sys.prefix) / 'share' / 'mhstp_ros' / 'config' / PARAMS_NAME,
                  Path(mhstp_ros.__file__).resolve().parents[1] / 'config' / PARAMS_NAME]
    try:  # a sourced ROS 2 workspace
        from ament_index_python.packages import get_package_share_directory

        candidates.insert(0, Path(get_package_share_directory('mhstp_ros')) / 'config'
                          / PARAMS_NAME)
    except Exception:  # noqa: BLE001 - not installed, or the package is not in the index
        pass
    return next((p for p in candidates if p.is_file()), None)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``bringup`` verb."""
    p = subparsers.add_parser(
        'bringup', help='start and supervise the recognition graph (separate or composed)',
        description=__doc__.split('\n\n', 1)[1], formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument('--model', required=True, metavar='FILE',
                   help='online model file (mhstp train --online)')
    p.add_argument('--driver', choices=DRIVERS, default='azure',
                   help='skeleton driver the adapter reads (default: %(default)s)')
    p.add_argument('--composed', action='store_true',
                   help='run the five nodes in one mhstp_pipeline process')
    p.add_argument('--params-file', metavar='F',
                   help='ROS parameter file for every node (default: the packaged '
                        f'config/{PARAMS_NAME} when installed)')
    p.add_argument('--visualize', action='store_true',
                   help='also start scene_visualizer: skeletons and decisions as RViz markers '
                        'on scene_markers')
    p.add_argument('--isolated', action='store_true',
                   help='loopback-only discovery and a private ROS_DOMAIN_ID')
    p.add_argument('--ns', metavar='NS', help='namespace of every node (e.g. /robot1)')
    p.add_argument('--max-restarts', type=int, default=5, metavar='N',
                   help='restarts of one node allowed per minute (default: %(default)s)')
    p.add_argument('--stop-timeout', type=float, default=10.0, metavar='S',
                   help='time each node gets to stop before SIGKILL (default: %(default)s s)')
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Build the children's command lines, supervise them until Ctrl-C / SIGTERM."""
    from mhstp_ros.errors import ConfigError
    from mhstp_ros.ros import discovery
    from mhstp_ros.ros.graph import child_specs
    from mhstp_ros.ros.supervisor import Supervisor

    if args.max_restarts < 0:
        raise ConfigError(f'--max-restarts must be >= 0, got {args.max_restarts}')
    if not args.stop_timeout > 0:
        raise ConfigError(f'--stop-timeout must be > 0 s, got {args.stop_timeout}')
    params = args.params_file if args.params_file is not None else default_params_file()
    specs = child_specs(model=args.model, driver=args.driver, composed=args.composed,
                        params_file=params, namespace=args.ns, python=sys.executable,
                        visualize=args.visualize)
    env = dict(os.environ)
    if args.isolated:
        discovery.isolate(env)
    where = (f'ROS_DOMAIN_ID={env.get("ROS_DOMAIN_ID", "0")}, discovery '
             f'{env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET (default)")}'
             + (' (isolated)' if args.isolated else ''))
    print(f'bringup: {len(specs)} process(es), {where}, parameters '
          f'{params if params is not None else "(none)"}', file=sys.stderr, flush=True)
    sup = Supervisor(specs, env=env, max_restarts=args.max_restarts,
                     stop_timeout_s=args.stop_timeout)
    sup.install_signal_handlers()
    return sup.run()
