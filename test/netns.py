"""Two network namespaces joined by one veth pair, for the across-hosts ROS tests.

The namespaces hold nothing but loopback and their end of the pair, so DDS traffic between
processes started in them can only cross that link; both are deleted when the context ends
(also after a failure). Creating them needs root and ``ip`` (iproute2), as CI has;
:func:`unavailable` says why not otherwise, for a ``pytest.skip``.

Fast DDS would use shared memory between processes of one machine (the namespaces share
``/dev/shm``), which would bypass the link: :func:`node_env` restricts it to UDPv4, limits
discovery to the peer with ``ROS_STATIC_PEERS`` and keeps automatic discovery on loopback.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass


@dataclass(frozen=True)
class VethPair:
    """The two namespaces, their devices and addresses (a /30 of their own)."""

    ns_a: str
    ns_b: str
    dev_a: str
    dev_b: str
    ip_a: str
    ip_b: str

    def exec(self, ns: str) -> list[str]:
        """Command prefix that runs a program inside namespace ``ns``."""
        return ['ip', 'netns', 'exec', ns]

    def link_bytes(self) -> int:
        """Bytes sent plus received on the pair (as seen from ``ns_a``)."""
        out = subprocess.run(['ip', '-n', self.ns_a, '-s', '-j', 'link', 'show', self.dev_a],
                             check=True, capture_output=True, text=True).stdout
        stats = json.loads(out)[0]['stats64']
        return int(stats['rx']['bytes']) + int(stats['tx']['bytes'])


def unavailable() -> str | None:
    """Why namespaces cannot be made here (for ``pytest.skip``), or ``None`` if they can."""
    if not hasattr(os, 'geteuid') or os.geteuid() != 0:
        return 'needs root to create network namespaces (CI runs as root)'
    if shutil.which('ip') is None:
        return 'needs iproute2 (`ip`) to create network namespaces'
    probe = f'mhstp_probe_{os.getpid()}'
    made = subprocess.run(['ip', 'netns', 'add', probe], capture_output=True, text=True)
    if made.returncode != 0:
        return f'cannot create a network namespace: {made.stderr.strip()}'
    subprocess.run(['ip', 'netns', 'del', probe], capture_output=True)
    return None


def _ip(*args: str) -> None:
    subprocess.run(['ip', *args], check=True, capture_output=True, text=True)


@contextmanager
def veth_pair(tag: str | None = None) -> Iterator[VethPair]:
    """Create two namespaces joined by a veth pair; delete both on exit."""
    tag = tag or str(os.getpid() % 100000)
    subnet = 16 + os.getpid() % 200
    pair = VethPair(ns_a=f'mhstp_a{tag}', ns_b=f'mhstp_b{tag}', dev_a=f'mhva{tag}',
                    dev_b=f'mhvb{tag}', ip_a=f'10.231.{subnet}.1', ip_b=f'10.231.{subnet}.2')
    try:
        _ip('netns', 'add', pair.ns_a)
        _ip('netns', 'add', pair.ns_b)
        _ip('link', 'add', pair.dev_a, 'type', 'veth', 'peer', 'name', pair.dev_b)
        _ip('link', 'set', pair.dev_a, 'netns', pair.ns_a)
        _ip('link', 'set', pair.dev_b, 'netns', pair.ns_b)
        for ns, dev, ip in ((pair.ns_a, pair.dev_a, pair.ip_a),
                            (pair.ns_b, pair.dev_b, pair.ip_b)):
            _ip('-n', ns, 'addr', 'add', f'{ip}/30', 'dev', dev)
            _ip('-n', ns, 'link', 'set', 'lo', 'up')
            _ip('-n', ns, 'link', 'set', dev, 'up')
        yield pair
    finally:
        # deleting a namespace deletes its end of the pair, and with it the other end
        for ns in (pair.ns_a, pair.ns_b):
            subprocess.run(['ip', 'netns', 'del', ns], capture_output=True)


def node_env(base: dict[str, str], peer_ip: str, domain_id: int) -> dict[str, str]:
    """Environment of a ROS process in one namespace that talks only to ``peer_ip``."""
    env = dict(base)
    env.pop('ROS_LOCALHOST_ONLY', None)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['MHSTP_ISOLATED_DOMAIN'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_STATIC_PEERS'] = peer_ip
    env['FASTDDS_BUILTIN_TRANSPORTS'] = 'UDPv4'
    return env
