"""Timeline PNG of one continuous stream: the true actions against the decisions.

Two lanes over stream time, coloured per label: *truth* (an interval as a bar, an action
point as a tick) and *decisions* (the decided run's span as a bar, the decision time as a
triangle; ``unknown`` in grey). A decision that names no true instance's label is hatched.
Only the first ``max_seconds`` of the stream are drawn, so a long concatenated stream stays
readable. matplotlib with the Agg backend (no display needed).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from mhstp_ros.evaluation.plots import pyplot, save_figure
from mhstp_ros.online.decision import UNKNOWN, Decision

__all__ = ['render_timeline']

_GREY = (0.6, 0.6, 0.6, 1.0)


def render_timeline(truth: Sequence[tuple[str, float, float]], decisions: Sequence[Decision],
                    path: str | Path, title: str = '', *, max_seconds: float = 60.0,
                    width_px: int = 1400, height_px: int = 420, dpi: int = 100) -> Path:
    """Write the timeline of one stream as a PNG of ``width_px`` x ``height_px`` pixels.

    Args:
        truth: true instances ``(label, start_s, end_s)`` (``start_s = end_s``: a point).
        decisions: the stream's decisions (stream time).
        path: output PNG (parent folders are created).
        title: figure title.
        max_seconds: draw the stream from its first instance or decision up to this long.
        width_px: width of the picture (pixels).
        height_px: its height (pixels).
        dpi: its resolution.

    Returns:
        The written path.
    """
    plt = pyplot()
    from matplotlib.patches import Patch

    starts = [t[1] for t in truth] + [d.t_start for d in decisions]
    t0 = min(starts) - 1.0 if starts else 0.0
    ends = [t[2] for t in truth] + [d.t_decided for d in decisions]
    t1 = min(t0 + max_seconds, max(ends) + 1.0) if ends else t0 + max_seconds
    truth = [t for t in truth if t[2] >= t0 and t[1] <= t1]
    decisions = [d for d in decisions if d.t_end >= t0 and d.t_start <= t1]
    labels = sorted({t[0] for t in truth} | {d.label for d in decisions if d.label != UNKNOWN})
    names = ('tab10',) if len(labels) <= 10 else ('tab20', 'tab20b', 'tab20c')
    palette = [plt.get_cmap(n)(i) for n in names for i in range(plt.get_cmap(n).N)]
    colour = {lab: palette[i % len(palette)] for i, lab in enumerate(labels)}
    colour[UNKNOWN] = _GREY
    true_labels = {t[0] for t in truth}

    fig, ax = plt.subplots(figsize=(width_px / dpi, height_px / dpi), dpi=dpi)
    for lab, a, b in truth:
        if a == b:
            ax.plot([a, a], [1.55, 2.45], color=colour[lab], linewidth=2.5)
        else:
            ax.barh(2.0, b - a, left=a, height=0.8, color=colour[lab], edgecolor='black',
                    linewidth=0.5)
    for d in decisions:
        hatch = '//' if d.label not in true_labels and d.label != UNKNOWN else None
        ax.barh(1.0, max(d.t_end - d.t_start, 0.05), left=d.t_start, height=0.6,
                color=colour[d.label], edgecolor='black', linewidth=0.5, hatch=hatch)
        ax.plot([d.t_decided], [0.55], marker='^', color=colour[d.label],
                markeredgecolor='black', markersize=7)
    ax.set_xlim(t0, t1)
    ax.set_ylim(0.2, 2.7)
    ax.set_yticks([1.0, 2.0], ['decisions\n(run, ^ decided)', 'truth'])
    ax.set_xlabel('stream time (s)')
    ax.grid(axis='x', alpha=0.3)
    handles = [Patch(facecolor=colour[lab], edgecolor='black', label=lab) for lab in labels]
    if any(d.label == UNKNOWN for d in decisions):
        handles.append(Patch(facecolor=_GREY, edgecolor='black', label=UNKNOWN))
    ax.legend(handles=handles, loc='upper center', bbox_to_anchor=(0.5, -0.28),
              ncol=min(len(handles), 6) or 1, fontsize=8, frameon=False)
    if title:
        ax.set_title(title, fontsize=10)
    fig.subplots_adjust(left=0.1, right=0.99, top=0.9,
                        bottom=0.22 + 0.055 * ((len(handles) + 5) // 6))
    return save_figure(fig, path, dpi)
