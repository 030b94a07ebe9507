"""``mhstp monitor``: print the actions and alerts of a running graph, one line each.

Subscribes to actions (reliable) and alerts (reliable, transient-local: the last 100
alerts published before the monitor started are printed first) in the namespace --ns,
with this shell's ROS settings unless --isolated. Each line: receive time, ALERT or
action, decision time on the stream clock, body, label, confidence, stage, run span and
why the run ended; an alert adds its sequence number, severity, state, event, re-sends and
id. Stops after --count messages, after --timeout seconds (exit code 1 if --count was not
reached) or at Ctrl-C.

As the reference dashboard client: --ack-all acknowledges every open alert as it arrives
(alerts and the latched open_alerts); --ack acknowledges those whose sequence number (or a
unique id prefix, or "all") you type and Enter. --by names who acknowledges (default user@host).
"""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``monitor`` verb."""
    p = subparsers.add_parser(
        'monitor', help='print the actions and alerts of a running graph',
        description=__doc__.split('\n\n', 1)[1], formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument('--ns', metavar='NS', help='namespace of the graph (e.g. /robot1)')
    p.add_argument('--isolated', action='store_true',
                   help='loopback-only discovery and the private domain of an isolated '
                        'bringup (MHSTP_ISOLATED_DOMAIN, else ROS_DOMAIN_ID)')
    p.add_argument('--count', type=int, metavar='N', help='exit after N messages')
    p.add_argument('--timeout', type=float, metavar='S', help='exit after S seconds')
    acks = p.add_mutually_exclusive_group()
    acks.add_argument('--ack', action='store_const', const='ask', dest='ack',
                      help='acknowledge the open alerts whose sequence number, unique id prefix '
                           'or "all" is typed on stdin')
    acks.add_argument('--ack-all', action='store_const', const='all', dest='ack',
                      help='acknowledge every open alert as it arrives')
    p.add_argument('--by', metavar='NAME', default='',
                   help='who acknowledges (default user@host)')
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Validate the options, subscribe, print."""
    import os

    from mhstp_ros.errors import ConfigError
    from mhstp_ros.ros import discovery
    from mhstp_ros.ros.graph import check_namespace

    if args.count is not None and args.count < 1:
        raise ConfigError(f'--count must be >= 1, got {args.count}')
    if args.by and not args.ack:
        raise ConfigError('--by names who acknowledges: give it with --ack or --ack-all')
    if args.timeout is not None and not args.timeout > 0:
        raise ConfigError(f'--timeout must be > 0 s, got {args.timeout}')
    ns = check_namespace(args.ns)
    if args.isolated:
        domain = os.environ.get('MHSTP_ISOLATED_DOMAIN', os.environ.get('ROS_DOMAIN_ID'))
        if domain is None or not domain.strip().isdigit():
            raise ConfigError('--isolated needs the domain of the isolated graph: set '
                              'ROS_DOMAIN_ID to the one mhstp bringup --isolated printed')
        discovery.isolate(domain_id=int(domain))
    from mhstp_ros.ros.monitor import run_monitor  # rclpy: after isolating discovery

    return run_monitor(namespace=ns, count=args.count, timeout=args.timeout, ack=args.ack,
                       by=args.by.strip())
