"""The ``mhstp`` command line: one entry point, one sub-command per verb.

Each verb lives in ``mhstp_ros/cli/<verb>.py`` and exposes ``register(subparsers)``,
which adds its parser and sets ``func`` to a callable taking the parsed arguments and
returning an exit code. Errors derived from :class:`~mhstp_ros.errors.MhstpError` are
printed as one line (``mhstp: error: ...``) with exit code 2.

Imports: :func:`build_parser` imports every verb module on each call, so whatever a verb
module imports at module level is paid by ``mhstp --help`` and by every other verb. A verb
module therefore imports at module level only what building its parser and its light
helpers need (the standard library, numpy, :mod:`mhstp_ros.errors`,
:mod:`mhstp_ros.configuration`, the core, the dataset readers, the configuration classes
whose presets its options list) and imports the heavy layers (scikit-learn models, the
rosbags bag reader and writer, matplotlib plots, rclpy and the nodes) in one block at the top
of ``run()`` or of the helper of ``run()`` that needs them. rclpy thus loads only for the
verbs that start nodes (``mhstp eval`` works without it), and those verbs isolate DDS
discovery first when asked to, before the block.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from mhstp_ros.errors import MhstpError

#: Verb modules, in the order ``mhstp --help`` lists them.
COMMANDS: tuple[str, ...] = (
    'mhstp_ros.cli.convert',
    'mhstp_ros.cli.bench',
    'mhstp_ros.cli.eval',
    'mhstp_ros.cli.render',
    'mhstp_ros.cli.train',
    'mhstp_ros.cli.replay',
    'mhstp_ros.cli.demo',
    'mhstp_ros.cli.bringup',
    'mhstp_ros.cli.monitor',
)


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every registered verb."""
    parser = argparse.ArgumentParser(
        prog='mhstp', description='MH-STP action recognition tools for ROS 2 Jazzy.')
    sub = parser.add_subparsers(dest='command', metavar='VERB', required=True)
    for name in COMMANDS:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``mhstp``; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code = args.func(args)
    except MhstpError as exc:
        print(f'mhstp: error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('mhstp: interrupted', file=sys.stderr)
        return 130
    return int(code or 0)


if __name__ == '__main__':
    sys.exit(main())
