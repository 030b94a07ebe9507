"""A skeleton-csv writer of its own, independent of ``mhstp_ros.io.datasets.skeleton_csv``.

The audit checks the project's reader against files the project did not write itself, so
this module builds the text by hand (column order, separators, BOM, line endings, number
formatting, empty cells) from the contract (``docs/skeleton-csv.md``).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mhstp_ros.core.skeleton import JOINTS

LABEL_HEADER = ('sequence', 'label', 'subject', 'instance', 'view', 'start_s', 'end_s')


@dataclass
class Body:
    """One tracked body of a sequence file.

    ``times`` (F,) s, ``pos`` (F, 20, 3) in file axes and units (canonical joint order,
    NaN = missing).
    """

    body: int
    times: np.ndarray
    pos: np.ndarray


@dataclass
class Style:
    """How the text is spelled (all legal per the contract).

    ``ndig`` decimals (``None`` = ``repr``, exact round trip), ``empty`` the spelling of a
    missing cell ('' or 'nan'), ``names`` file names of joints (e.g. NiTE aliases),
    ``conf`` joints that get a ``.conf`` column, ``extra`` adds ignored vendor columns,
    ``shuffle`` permutes the columns (seeded), ``crlf``/``bom``/``trailing_blank`` are
    Windows-style file details.
    """

    ndig: int | None = None
    empty: str = ''
    joints: Sequence[str] = tuple(JOINTS)
    names: dict[str, str] = field(default_factory=dict)
    conf: Sequence[str] = ()
    extra: bool = False
    shuffle: bool = False
    crlf: bool = False
    bom: bool = False
    trailing_blank: bool = False


def dataset_json(name: str, units: str = 'm', up: str = '+z', depth: str = '+x',
                 fps: int = 30, **extra: str) -> dict:
    """The ``dataset.json`` content; ``extra`` holds extension keys (``handedness``)."""
    return {'format': 'skeleton-csv', 'version': 1, 'name': name, 'units': units,
            'up_axis': up, 'depth_axis': depth, 'nominal_fps': fps, **extra}


def _num(v: float, style: Style) -> str:
    if not np.isfinite(v):
        return style.empty
    return repr(float(v)) if style.ndig is None else f'{v:.{style.ndig}f}'


def sequence_text(bodies: Sequence[Body], style: Style, rng: np.random.Generator) -> bytes:
    """One ``sequences/<id>.csv`` file: rows of all bodies interleaved by time."""
    jidx = [JOINTS.index(j) for j in style.joints]
    cols = ['time_s', 'body']
    for j in style.joints:
        nm = style.names.get(j, j)
        cols += [f'{nm}.x', f'{nm}.y', f'{nm}.z'] + ([f'{nm}.conf'] if j in style.conf else [])
    if style.extra:
        cols += ['frame_idx', 'vendor.flag', 'comment']
    order = rng.permutation(len(cols)) if style.shuffle else np.arange(len(cols))
    rows = []
    for b in bodies:
        for f in range(len(b.times)):
            cells = [repr(float(b.times[f])), str(b.body)]
            for k, j in zip(jidx, style.joints, strict=True):
                xyz = b.pos[f, k]
                cells += [_num(x, style) for x in xyz]
                if j in style.conf:
                    cells.append('1.000' if np.isfinite(xyz).all() else '')
            if style.extra:
                cells += [str(f), 'A.B', 'ok']
            rows.append((float(b.times[f]), b.body, f, cells))
    rows.sort(key=lambda r: r[:3])
    nl = '\r\n' if style.crlf else '\n'
    lines = [','.join(cols[i] for i in order)] + [','.join(r[3][i] for i in order) for r in rows]
    text = nl.join(lines) + nl + (nl if style.trailing_blank else '')
    return (b'\xef\xbb\xbf' if style.bom else b'') + text.encode('utf-8')


def write_root(root: Path, meta: dict, sequences: dict[str, list[Body]],
               labels: list[list[str]], style: Style, seed: int) -> None:
    """Write ``dataset.json``, ``labels.csv`` and ``sequences/`` of one root.

    ``labels`` rows are in ``LABEL_HEADER`` order; ``seed`` drives the column shuffle only.
    """
    rng = np.random.default_rng(seed)
    (root / 'sequences').mkdir(parents=True, exist_ok=True)
    (root / 'dataset.json').write_text(json.dumps(meta), encoding='utf-8')
    for seq_id, bodies in sequences.items():
        (root / 'sequences' / f'{seq_id}.csv').write_bytes(sequence_text(bodies, style, rng))
    nl = '\r\n' if style.crlf else '\n'
    text = nl.join([','.join(LABEL_HEADER)] + [','.join(r) for r in labels]) + nl
    (root / 'labels.csv').write_bytes((b'\xef\xbb\xbf' if style.bom else b'')
                                      + text.encode('utf-8'))
