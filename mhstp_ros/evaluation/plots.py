"""PNG pictures of MH-STPs for humans (matplotlib, Agg backend: no display needed).

Each time segment is shown as three orthogonal max-projections of the grid, as seen by the
sensor looking at a person who faces it (the normalised body faces ``-x``):

* front: along ``x``, as the sensor sees the person: image right = the body's own left
  (``-y``), image up = ``z``;
* side: along ``y``; image right = ``+x`` (from the body's front towards its back), up = ``z``;
* top: along ``z``; image right = the body's own left, image up = ``+x`` (away from the sensor).

Brighter = more recent motion (MHI value); black = never touched.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from pathlib import Path

import numpy as np


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (imported lazily: only pictures need it)."""
    import matplotlib

    matplotlib.use('Agg', force=True)
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: str | Path, dpi: int) -> Path:
    """Write ``fig`` as a PNG at ``path`` (parent folders made), close it, return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)
    return path


def projections(segment: np.ndarray) -> dict[str, np.ndarray]:
    """Front, side and top max-projections of one ``(nx, ny, nz)`` segment, image-ready.

    Each image is indexed ``[row, column]`` with row 0 at the bottom (``origin='lower'``).
    The internal ``y`` axis points to the *sensor's* left, i.e. to the right of an image
    seen from the sensor, so the front and top views flip ``y``.
    """
    seg = np.asarray(segment)
    front = seg.max(axis=0)[::-1].T       # (nz, ny) with y flipped: columns = -y ... +y
    side = seg.max(axis=1).T              # (nz, nx)
    top = seg.max(axis=2)[:, ::-1]        # (nx, ny) with y flipped
    return {'front': front, 'side': side, 'top': top}


def render_mhstp(mhstp: np.ndarray, path: str | Path, title: str = '',
                 *, dpi: int = 110) -> Path:
    """Write a PNG of an MH-STP: one row per time segment, front/side/top projections.

    Args:
        mhstp: (segments, nx, ny, nz) or (nx, ny, nz) values (scaled or raw).
        path: output PNG path (parent folders are created).
        title: figure title.
        dpi: resolution.

    Returns:
        The written path.
    """
    grid = np.asarray(mhstp, dtype=np.float64)
    if grid.ndim == 3:
        grid = grid[None]
    if grid.ndim != 4:
        raise ValueError(f'mhstp must have shape (segments, nx, ny, nz), got {grid.shape}')
    plt = pyplot()
    n_seg = grid.shape[0]
    vmax = float(grid.max()) if grid.max() > 0 else 1.0
    fig, axes = plt.subplots(n_seg, 3, figsize=(8.4, 2.8 * n_seg + 0.6), squeeze=False)
    labels = {'front': ("body's right  <->  body's left", 'up'),
              'side': ('front  <->  back', 'up'),
              'top': ("body's right  <->  body's left", 'front  <->  back')}
    image = None
    for s in range(n_seg):
        for c, (name, img) in enumerate(projections(grid[s]).items()):
            ax = axes[s, c]
            image = ax.imshow(img, origin='lower', cmap='inferno', vmin=0, vmax=vmax,
                              interpolation='nearest')
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_xlabel(labels[name][0], fontsize=7)
            ax.set_ylabel(labels[name][1], fontsize=7)
            if s == 0:
                ax.set_title(name, fontsize=10)
        axes[s, 0].annotate(f'segment {s + 1}', xy=(-0.32, 0.5), xycoords='axes fraction',
                            rotation=90, va='center', fontsize=9)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.colorbar(image, ax=axes, shrink=0.8, label='motion history (recent = bright)')
    return save_figure(fig, path, dpi)


def save_confusion_plots(cells: Sequence, folder: str | Path,
                         prefix: str = '') -> list[Path]:
    """One confusion-matrix PNG per (subset, test), counts summed over splits.

    ``cells``: offline results (:class:`~mhstp_ros.evaluation.offline.CellResult`); a
    cell without a confusion matrix or labels is skipped. Returns the written paths.
    """
    plt = pyplot()
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for c in cells:
        if c.confusion is None or not c.labels:
            continue
        cm = c.confusion.astype(np.float64)
        rows = cm.sum(axis=1, keepdims=True)
        frac = np.divide(cm, rows, out=np.zeros_like(cm), where=rows > 0)
        n = len(c.labels)
        fig, ax = plt.subplots(figsize=(0.45 * n + 3, 0.45 * n + 2.5))
        ax.imshow(frac, cmap='Blues', vmin=0, vmax=1)
        ax.set_xticks(range(n), c.labels, rotation=90, fontsize=7)
        ax.set_yticks(range(n), c.labels, fontsize=7)
        for i, j in itertools.product(range(n), range(n)):
            if cm[i, j]:
                ax.text(j, i, int(cm[i, j]), ha='center', va='center', fontsize=6,
                        color='white' if frac[i, j] > 0.5 else 'black')
        ax.set_xlabel('predicted')
        ax.set_ylabel('true')
        ax.set_title(f'{c.subset} {c.test}: {c.mean:.1f}% over {len(c.accuracies)} split(s)',
                     fontsize=9)
        fig.tight_layout()
        name = f'{prefix}{c.subset}_{c.test}'.replace(' ', '_').lower() + '.png'
        paths.append(save_figure(fig, folder / name, 110))
    return paths
