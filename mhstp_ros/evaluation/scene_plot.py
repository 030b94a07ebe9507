"""A PNG of what the robot saw, for people without RViz (``mhstp render --bag``).

The RViz scene of ``scene_visualizer`` (:mod:`mhstp_ros.msg_adapters.scene_markers`) drawn
with matplotlib at a few instants of a recording: per instant a top view (looking down,
the sensor at the bottom) and a side view (sensor on the left), every body's bones in its
colour and its last decision above the head, red for a danger. Decisions come from the pure
core run over the same frames (:func:`scene_labels`), so the picture shows what the node
graph would have shown.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mhstp_ros.core.skeleton import JOINT_INDEX
from mhstp_ros.evaluation.plots import pyplot, save_figure
from mhstp_ros.msg_adapters.scene_markers import DANGER_RGB, BodyLabel, body_color, bone_segments

__all__ = ['Snapshot', 'pick_snapshots', 'render_scene', 'scene_labels']

_HEAD = JOINT_INDEX['head']


@dataclass(frozen=True)
class Snapshot:
    """One instant: time (s from the start), ``{body: (20, 3)}`` and the labels shown."""

    t: float
    bodies: Mapping[int, np.ndarray]
    labels: Mapping[int, BodyLabel]


def scene_labels(events: Sequence[tuple[float, int, BodyLabel]], t: float,
                 hold_s: float) -> dict[int, BodyLabel]:
    """The label each body shows at ``t``: its last decision of the past ``hold_s``.

    ``events``: ``(t_decided, body, label)`` in time order.
    """
    out: dict[int, BodyLabel] = {}
    for t_dec, body, label in events:
        if t_dec > t:
            break
        if t - t_dec <= hold_s:
            out[body] = label
    return out


def pick_snapshots(times: np.ndarray, n: int,
                   decided: Sequence[float] = ()) -> list[int]:
    """Frame indices of ``n`` instants: just after each decision, then evenly spaced."""
    times = np.asarray(times, dtype=np.float64)
    picks = []
    for t in decided:
        i = int(np.searchsorted(times, t + 0.2))
        if i < len(times) and i not in picks:
            picks.append(i)
    for i in np.linspace(0, len(times) - 1, n).round().astype(int):
        if len(picks) >= n:
            break
        if int(i) not in picks:
            picks.append(int(i))
    return sorted(picks[:n])


def render_scene(snapshots: Sequence[Snapshot], path: str | Path, title: str = '',
                 *, dpi: int = 100) -> Path:
    """Write the top and side views of every snapshot (one column each) to ``path``."""
    if not snapshots:
        raise ValueError('no snapshot to render')
    plt = pyplot()
    n = len(snapshots)
    fig, axes = plt.subplots(2, n, figsize=(2.6 * n, 5.6), squeeze=False)
    everything = [p for s in snapshots for p in s.bodies.values()]
    pts = np.concatenate([p[np.isfinite(p).all(axis=1)] for p in everything]) \
        if everything else np.zeros((0, 3))
    lo = pts.min(axis=0) - 0.4 if len(pts) else np.array([0.0, -1.5, -1.0])
    hi = pts.max(axis=0) + 0.6 if len(pts) else np.array([4.0, 1.5, 1.0])
    for col, snap in enumerate(snapshots):
        top, side = axes[0, col], axes[1, col]
        for body, pos in sorted(snap.bodies.items()):
            rgb = body_color(body)
            for a, b in bone_segments(pos):
                top.plot([-a[1], -b[1]], [a[0], b[0]], color=rgb, lw=1.5)    # image right = -y
                side.plot([a[0], b[0]], [a[2], b[2]], color=rgb, lw=1.5)
            label = snap.labels.get(body)
            head = pos[_HEAD]
            if label is not None and np.isfinite(head).all():
                color = DANGER_RGB if label.danger else (0.1, 0.1, 0.1)
                side.text(head[0], head[2] + 0.15, label.text, color=color, ha='center',
                          fontsize=8, weight='bold' if label.danger else 'normal')
                top.text(-head[1], head[0] + 0.2, label.text, color=color, ha='center',
                         fontsize=8)
        top.set_xlim(-hi[1], -lo[1])
        top.set_ylim(lo[0], hi[0])
        side.set_xlim(lo[0], hi[0])
        side.set_ylim(lo[2], hi[2])
        for ax in (top, side):
            ax.set_aspect('equal')
            ax.tick_params(labelsize=6)
        top.set_title(f't = {snap.t:.1f} s', fontsize=9)
        if col == 0:
            top.set_ylabel('top: distance x (m)', fontsize=7)
            side.set_ylabel('side: height z (m)', fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path, dpi)
