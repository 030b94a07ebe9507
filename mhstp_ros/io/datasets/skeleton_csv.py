"""Reader and writer of the skeleton-csv v1 interchange format.

The contract is ``docs/skeleton-csv.md`` (summarised in ``docs/datasets.md``)::

    <root>/dataset.json                 format, version, units, up_axis, depth_axis, ...
    <root>/labels.csv                   sequence,label,subject,instance,view,start_s,end_s
    <root>/sequences/<sequence_id>.csv  time_s[,body],<joint>.x,<joint>.y,<joint>.z[,.conf]

Reading: the file axes named by ``up_axis``/``depth_axis`` become internal z/x; the third
axis is derived assuming the file's frame is right-handed (internal ``y = z x x``), unless
the extension key ``"handedness": "left"`` says it is mirrored (OpenNI real-world, Unity).
The contract cannot say which from up and depth alone, so when the key is absent and most
bodies face away from the sensor (what a left-handed file read as right-handed looks like:
the person's left and right swapped) a warning says so; nothing is flipped silently. Units
``mm`` are scaled to metres. Empty cells or ``nan`` are missing joints. Rows exactly repeating
the previous row of the same body are dropped, as are rows without a single valid joint;
time going backwards within a body is an error. OpenNI/NiTE joint names (``neck``,
``left_hand``, ...) are accepted as aliases of the canonical names. Columns whose name is not
``time_s``, ``body`` or ``<joint>.<x|y|z|conf>`` are ignored (room for extensions); a
``<name>.x`` column with an unknown joint name is an error.

Writing always produces internal-frame metres (``units m, up_axis +z, depth_axis +x``) with
floats in ``repr`` precision, so reading back gives identical arrays.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import re
import warnings
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from tqdm import tqdm

from mhstp_ros.core.normalization import facing_vectors
from mhstp_ros.core.skeleton import (
    JOINT_INDEX,
    JOINTS,
    N_JOINTS,
    NITE_TO_CANONICAL,
    Dataset,
    Sample,
    SkeletonSequence,
    natural_key,
)
from mhstp_ros.errors import DataError
from mhstp_ros.io.datasets.axes import UNIT_SCALE, source_to_internal, to_internal

log = logging.getLogger('mhstp_ros.io.datasets')

FORMAT = 'skeleton-csv'
VERSION = 1
LABEL_COLUMNS = ('sequence', 'label', 'subject', 'instance', 'view', 'start_s', 'end_s')
#: An action point (``start_s = end_s``) is kept when a tracked frame lies this close (s).
POINT_TOLERANCE_S = 0.1
_AXES = ('x', 'y', 'z')
_EMPTY_FIELD = re.compile(r'(^|,)(?=,|$)', re.MULTILINE)
_SEP_BLANKS = re.compile(r'[ \t]*,[ \t]*')
_CELL_BLANKS = re.compile(r'^[ \t]+|[ \t]+$', re.MULTILINE)


# ---- dataset.json ---------------------------------------------------------------------------

def _read_meta(root: Path) -> dict:
    path = root / 'dataset.json'
    if not path.is_file():
        raise DataError('dataset.json not found: not a skeleton-csv dataset folder (native '
                        'datasets need a prefix: msr3d:, msr3d-all:, utd-mhad:, kard:)', path)
    try:
        meta = json.loads(path.read_text(encoding='utf-8'))
    except json.JSONDecodeError as exc:
        raise DataError(f'invalid JSON ({exc.msg})', path, exc.lineno) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f'cannot read file ({exc})', path) from None
    if not isinstance(meta, dict):
        raise DataError('must hold a JSON object', path)
    if meta.get('format') != FORMAT:
        raise DataError(f'"format" must be {FORMAT!r}, got {meta.get("format")!r}', path)
    if meta.get('version') != VERSION or isinstance(meta.get('version'), bool):
        raise DataError(f'unsupported "version" {meta.get("version")!r} (this reader knows '
                        f'version {VERSION})', path)
    units = meta.get('units', 'm')
    if units not in UNIT_SCALE:
        raise DataError(f'"units" must be one of {", ".join(UNIT_SCALE)}, got {units!r}', path)
    handedness = meta.get('handedness')
    try:
        rotation = source_to_internal(str(meta.get('up_axis', '+z')),
                                      str(meta.get('depth_axis', '+x')),
                                      'right' if handedness is None else handedness)
    except ValueError as exc:
        raise DataError(str(exc), path) from None
    fps = meta.get('nominal_fps', 30.0)
    if not isinstance(fps, (int, float)) or isinstance(fps, bool) or not fps > 0:
        raise DataError(f'"nominal_fps" must be a positive number, got {fps!r}', path)
    return {'name': str(meta.get('name') or root.name), 'scale': UNIT_SCALE[units],
            'rotation': rotation, 'fps': float(fps), 'handedness_given': handedness is not None}


# ---- sequences/<id>.csv -----------------------------------------------------------------------

def _joint_name(name: str) -> str | None:
    name = name.strip().lower()
    if name in JOINT_INDEX:
        return name
    return NITE_TO_CANONICAL.get(name)


def _parse_header(header: list[str], path: Path) -> tuple[int, int | None, dict, dict]:
    """Column index of time_s, body, {joint: (ix, iy, iz)}, {joint: iconf}."""
    seen: dict[str, int] = {}
    parts: dict[str, dict[str, int]] = {}
    time_col = body_col = None
    for i, raw in enumerate(header):
        col = raw.strip()
        if col in seen:
            raise DataError(f'column {col!r} appears twice', path, 1)
        seen[col] = i
        if col == 'time_s':
            time_col = i
            continue
        if col == 'body':
            body_col = i
            continue
        stem, dot, comp = col.rpartition('.')
        comp = comp.lower()   # 'Head.X' exports: a joint column, never a silent extension
        if not dot or comp not in ('x', 'y', 'z', 'conf'):
            continue  # an extension column, not ours to interpret
        joint = _joint_name(stem)
        if joint is None:
            raise DataError(f'unknown joint name {stem!r} in column {col!r} (expected one of '
                            f'{", ".join(JOINTS)} or an OpenNI/NiTE alias)', path, 1)
        if comp in parts.setdefault(joint, {}):
            raise DataError(f'joint {joint!r} given twice (column {col!r})', path, 1)
        parts[joint][comp] = i
    if time_col is None:
        raise DataError('required column time_s missing from the header', path, 1)
    xyz: dict[str, tuple[int, int, int]] = {}
    conf: dict[str, int] = {}
    for joint, comps in parts.items():
        missing = [c for c in _AXES if c not in comps]
        if missing:
            raise DataError(f'joint {joint!r} lacks column(s) '
                            f'{", ".join(joint + "." + c for c in missing)}', path, 1)
        xyz[joint] = (comps['x'], comps['y'], comps['z'])
        if 'conf' in comps:
            conf[joint] = comps['conf']
    return time_col, body_col, xyz, conf


def _locate_bad_cell(lines: list[str], linenos: list[int], used: list[int],
                     path: Path) -> DataError:
    """Slow path after the fast parser failed: the first non-numeric cell we read."""
    for text, lineno in zip(lines, linenos, strict=True):
        cells = text.split(',')
        for i in used:
            try:
                float(cells[i])
            except ValueError:
                return DataError(f'not a number: {cells[i][:40]!r}', path, lineno)
    return DataError('cannot be parsed as numbers', path)


def read_sequence_csv(path: str | Path, *, rotation: np.ndarray | None = None,
                      scale: float = 1.0) -> dict[int, SkeletonSequence]:
    """Read one sequence file into ``{body: SkeletonSequence}`` in the internal frame.

    Args:
        path: the ``sequences/<id>.csv`` file.
        rotation: (3, 3) file-to-internal rotation (default: the file is already internal).
        scale: metres per file unit.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8-sig')
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f'cannot read file ({exc})', path) from None
    raw_lines = text.splitlines()
    if not raw_lines or not raw_lines[0].strip():
        raise DataError('empty file: a header row is required', path, 1)
    header = next(csv.reader([raw_lines[0]]))
    if len(header) == 1 and any(sep in header[0] for sep in ('\t', ';')):
        raise DataError('the header has a single column: cells must be separated by commas '
                        '(found tabs or semicolons)', path, 1)
    time_col, body_col, xyz, conf = _parse_header(header, path)
    n_cols = len(header)
    linenos = [i for i, ln in enumerate(raw_lines[1:], start=2) if ln.strip()]
    lines = [raw_lines[i - 1] for i in linenos]
    if not lines:
        return {}
    lineno = np.asarray(linenos)
    # only our columns are parsed: extension columns may hold anything
    used = sorted({time_col, *([] if body_col is None else [body_col]),
                   *(i for t in xyz.values() for i in t), *conf.values()})
    if any('"' in ln for ln in lines):  # quoted cells (extension text): csv module path
        rows = list(csv.reader(lines))
        for row, n in zip(rows, linenos, strict=True):
            if len(row) != n_cols:
                raise DataError(f'expected {n_cols} fields as in the header, found '
                                f'{len(row)}', path, n)
        for row, n in zip(rows, linenos, strict=True):
            bad = [row[i] for i in used if ',' in row[i]]
            if bad:
                raise DataError(f"not a number: {bad[0][:40]!r} (the decimal point is '.')",
                                path, n)
        lines = [','.join(row[i] for i in used) for row in rows]
        col = {c: k for k, c in enumerate(used)}
        n_cols, used = len(used), list(range(len(used)))
        time_col, body_col = col[time_col], None if body_col is None else col[body_col]
        xyz = {j: tuple(col[i] for i in t) for j, t in xyz.items()}
        conf = {j: col[i] for j, i in conf.items()}
    joined = '\n'.join(lines)
    if ' ' in joined or '\t' in joined:  # blanks around cells only: '1 5' stays an error
        joined = _CELL_BLANKS.sub('', _SEP_BLANKS.sub(',', joined))
    filled = _EMPTY_FIELD.sub(r'\1nan', joined).split('\n')
    n_fields = np.char.count(np.array(filled), ',') + 1
    wrong = np.flatnonzero(n_fields != n_cols)
    if wrong.size:
        raise DataError(f'expected {n_cols} fields as in the header, found '
                        f'{n_fields[wrong[0]]}', path, int(lineno[wrong[0]]))
    try:
        table = np.loadtxt(filled, delimiter=',', dtype=np.float64, ndmin=2, comments=None,
                           usecols=used)
    except ValueError:
        raise _locate_bad_cell(filled, linenos, used, path) from None
    col = {c: k for k, c in enumerate(used)}
    time_col = col[time_col]
    body_col = None if body_col is None else col[body_col]
    xyz = {j: tuple(col[i] for i in t) for j, t in xyz.items()}
    conf = {j: col[i] for j, i in conf.items()}

    times = table[:, time_col]
    bad = ~np.isfinite(times)
    if bad.any():
        raise DataError('time_s must be a number in every row', path, int(lineno[bad][0]))
    if body_col is None:
        bodies = np.zeros(len(table), dtype=np.int64)
    else:
        b = table[:, body_col]
        bad = ~np.isfinite(b) | (b != np.round(b))
        if bad.any():
            raise DataError('body must be an integer id in every row', path,
                            int(lineno[bad][0]))
        bodies = b.astype(np.int64)

    joints = sorted(xyz, key=JOINT_INDEX.__getitem__)
    jidx = np.array([JOINT_INDEX[j] for j in joints], dtype=np.intp)
    src = table[:, [xyz[j][k] for j in joints for k in range(3)]].reshape(len(table), -1, 3)
    out: dict[int, SkeletonSequence] = {}
    for body in np.unique(bodies):  # a handful of bodies, vectorised over frames
        rows = np.flatnonzero(bodies == body)
        t = times[rows]
        back = np.flatnonzero(np.diff(t) < 0)
        if back.size:
            i = back[0] + 1
            raise DataError(f'time_s goes backwards for body {int(body)} ({float(t[i - 1])!r} '
                            f'then {float(t[i])!r})', path, int(lineno[rows[i]]))
        block = table[rows]
        same = np.ones(len(rows), dtype=bool)
        same[0] = False
        if len(rows) > 1:
            a, b = block[1:], block[:-1]
            same[1:] = np.all((a == b) | (np.isnan(a) & np.isnan(b)), axis=1)
        pts = src[rows]
        valid = np.isfinite(pts).all(axis=2)
        keep = ~same & valid.any(axis=1)
        pos = np.full((int(keep.sum()), N_JOINTS, 3), np.nan)
        pos[:, jidx] = np.where(valid[keep][..., None],
                                to_internal(pts[keep], rotation if rotation is not None
                                            else np.eye(3), scale), np.nan)
        c = None
        if conf:
            c = np.full((pos.shape[0], N_JOINTS), np.nan)
            for j, ci in conf.items():
                c[:, JOINT_INDEX[j]] = block[keep, ci]
            c[~np.isfinite(pos).all(axis=2)] = np.nan
        out[int(body)] = SkeletonSequence(t[keep], pos, c, body=int(body))
    return out


# ---- labels.csv and the whole dataset ---------------------------------------------------------

def _parse_time(value: str, what: str, path: Path, lineno: int) -> float | None:
    value = (value or '').strip()
    if not value:
        return None
    try:
        t = float(value)
    except ValueError:
        raise DataError(f'{what} must be a number of seconds or empty, got {value!r}',
                        path, lineno) from None
    if not math.isfinite(t):
        raise DataError(f'{what} must be finite, got {value!r}', path, lineno)
    return t


def _read_labels(root: Path) -> list[tuple[int, dict]]:
    path = root / 'labels.csv'
    if not path.is_file():
        raise DataError('labels.csv not found', path)
    try:
        with path.open(newline='', encoding='utf-8-sig') as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise DataError(f'cannot read file ({exc})', path) from None
    if not rows:
        raise DataError('empty file: header ' + ','.join(LABEL_COLUMNS) + ' expected', path, 1)
    header = [h.strip() for h in rows[0]]
    for required in ('sequence', 'label'):
        if required not in header:
            raise DataError(f'required column {required!r} missing from the header', path, 1)
    out = []
    for lineno, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise DataError(f'expected {len(header)} fields as in the header, found {len(row)}',
                            path, lineno)
        rec = {k: v.strip() for k, v in zip(header, row, strict=True)}
        if not rec['sequence'] or not rec['label']:
            raise DataError('sequence and label must not be empty', path, lineno)
        if any(ch in rec['sequence'] for ch in '/\\') or rec['sequence'].startswith('.'):
            raise DataError(f'sequence {rec["sequence"]!r} must be a file stem in sequences/, '
                            'not a path', path, lineno)
        start = _parse_time(rec.get('start_s', ''), 'start_s', path, lineno)
        end = _parse_time(rec.get('end_s', ''), 'end_s', path, lineno)
        if start is not None and end is not None and end < start:
            raise DataError(f'end_s {end!r} is before start_s {start!r}', path, lineno)
        rec['start_s'], rec['end_s'] = start, end
        body = rec.get('body', '')
        try:
            rec['body'] = int(body) if body else None
        except ValueError:
            raise DataError(f'body must be an integer id or empty, got {body!r}', path,
                            lineno) from None
        out.append((lineno, rec))
    return out


#: Bodies tracked in at least this share of the best-tracked body's frames compete for a row.
_TRACKED_SHARE = 0.5
#: Bodies moving at least this share of the most-moving candidate's motion count as tied.
_MOTION_TIE = 0.9


def _body_motion(positions: np.ndarray) -> float:
    """How much a body moves (m).

    The largest, over joints, 90th percentile distance of a joint from its median position:
    sensor jitter gives about 1 cm, an arm action tens of cm.
    """
    with np.errstate(all='ignore'), warnings.catch_warnings():
        warnings.simplefilter('ignore', RuntimeWarning)   # all-NaN joints
        med = np.nanmedian(positions, axis=0)
        dist = np.linalg.norm(positions - med, axis=2)     # (F, 20), NaN where missing
        ext = np.nanpercentile(dist, 90, axis=0)
    ext = ext[np.isfinite(ext)]
    return float(ext.max()) if ext.size else 0.0


def _acting_body(bodies: dict[int, SkeletonSequence], start: float | None,
                 end: float | None) -> tuple[int | None, int]:
    """The body performing the action in [start, end] and its number of valid frames there.

    Among the bodies tracked in at least half as many frames as the best-tracked one, the one
    that moves most (:func:`_body_motion`); bodies within 10 % of that motion tie, and ties
    go to the most frames, then the lowest id. A bystander standing still in every frame
    therefore does not win over the actor whose tracking dropped some frames.
    """
    stats = []
    for body in sorted(bodies):
        seq = bodies[body]
        inside = np.ones(len(seq), dtype=bool)
        if start is not None:
            inside &= seq.times >= start
        if end is not None:
            inside &= seq.times <= end
        rows = inside & np.isfinite(seq.positions).all(axis=2).any(axis=1)
        n = int(np.count_nonzero(rows))
        if n:
            stats.append((body, n, seq.positions[rows]))
    if not stats:
        return None, 0
    if len(stats) == 1:
        return stats[0][0], stats[0][1]
    best_n = max(n for _, n, _ in stats)
    cands = [(b, n, _body_motion(p)) for b, n, p in stats if n >= _TRACKED_SHARE * best_n]
    top = max(m for _, _, m in cands)
    tied = [(b, n) for b, n, m in cands if m >= _MOTION_TIE * top]
    body, n = min(tied, key=lambda bn: (-bn[1], bn[0]))
    return body, n


def _outside(bodies: dict[int, SkeletonSequence], start: float | None,
             end: float | None) -> str:
    """Why an interval or point misses the recording's time span entirely ('' if it does not)."""
    spans = [(float(s.times[0]), float(s.times[-1])) for s in bodies.values() if len(s)]
    if not spans:
        return ''   # an empty recording: excluded below like any interval without frames
    lo, hi = min(a for a, _ in spans), max(b for _, b in spans)
    if (start is not None and start > hi) or (end is not None and end < lo):
        what = 'point' if start is not None and start == end else 'interval'
        return f'{what} {start!r}..{end!r} s lies outside the sequence (its time_s spans ' \
               f'{lo!r}..{hi!r} s)'
    return ''


def _search_span(start: float | None, end: float | None) -> tuple[float | None, float | None]:
    """Where tracked frames of a row are looked for: the interval, or around a point."""
    if start is not None and start == end:
        return start - POINT_TOLERANCE_S, end + POINT_TOLERANCE_S
    return start, end


def _facing_away_fraction(samples: list[Sample]) -> tuple[float, int]:
    """Fraction of the samples whose body faces away from the sensor in most frames.

    Facing is :func:`mhstp_ros.core.normalization.facing_vectors` method 2 (normal of lower back
    and shoulders, towards the person's front; it works for the 15-joint layout too): facing
    the sensor is internal ``-x``. Frames more side-on than 60 degrees are not counted.
    Returns ``(fraction, n_samples_judged)``.
    """
    away = judged = 0
    for s in samples:
        f = facing_vectors(s.skeleton.positions, 2)
        with np.errstate(invalid='ignore'):
            fx = f[:, 0] / np.linalg.norm(f, axis=1)
        ok = np.abs(fx) > 0.5                     # NaN (unknown facing) compares False
        if ok.sum() < 3:
            continue
        judged += 1
        away += int(np.count_nonzero(fx[ok] > 0) * 2 > ok.sum())
    return (away / judged if judged else 0.0), judged


def read_skeleton_csv(root: str | Path, *, progress: bool = False) -> Dataset:
    """Read a skeleton-csv v1 dataset folder into a :class:`Dataset`.

    ``recordings`` holds every file in ``sequences/`` (labelled or not); each labels.csv row
    becomes one :class:`Sample` whose skeleton is the acting body's whole sequence (the
    row's ``body`` cell if labels.csv has that extension column, else :func:`_acting_body`)
    and whose ``start_s``/``end_s`` are the row's
    interval (``None`` for a pre-segmented sequence; equal for an action point). A row whose
    interval holds no valid frame of any body (a point: none within
    :data:`POINT_TOLERANCE_S`), or that lies outside its sequence's time span, is left out
    with a warning naming the row and listed in ``Dataset.excluded`` under
    ``'<sequence>@<start_s>-<end_s>'`` (or the sequence id) with the reason, as the contract
    says. When more than half of the rows lie outside their sequences, the labels are in
    another unit or time origin than ``time_s``: that is a :class:`DataError`.
    """
    root = Path(root)
    if not root.is_dir():
        raise DataError('skeleton-csv dataset folder not found', root)
    meta = _read_meta(root)
    labels = _read_labels(root)
    seq_dir = root / 'sequences'
    labels_path = root / 'labels.csv'
    for lineno, rec in labels:
        f = seq_dir / f'{rec["sequence"]}.csv'
        if not f.is_file():
            raise DataError(f'sequence {rec["sequence"]!r} has no file {f}', labels_path,
                            lineno)
    files = sorted(seq_dir.glob('*.csv'), key=lambda p: natural_key(p.stem))
    it: Iterable[Path] = files
    if progress:
        it = tqdm(files, desc=f'loading {meta["name"]}', unit='file')
    recordings = {f.stem: read_sequence_csv(f, rotation=meta['rotation'], scale=meta['scale'])
                  for f in it}
    samples: list[Sample] = []
    excluded: dict[str, str] = {}
    outside = 0
    for lineno, rec in labels:
        seq_id, start, end = rec['sequence'], rec['start_s'], rec['end_s']
        key = seq_id if start is None and end is None else f'{seq_id}@{start}-{end}'
        bodies = recordings[seq_id]
        why = _outside(bodies, start, end)
        if why:
            outside += 1
            excluded[key] = f'labels.csv:{lineno}: {why}'
            log.warning('%s: excluded %s (%s)', meta['name'], key, excluded[key])
            continue
        lo, hi = _search_span(start, end)
        if rec['body'] is None:
            body, n = _acting_body(bodies, lo, hi)
        else:   # the labels row names the acting body (extension column)
            if rec['body'] not in bodies:
                raise DataError(f'body {rec["body"]} is not in sequence {seq_id!r} (it has '
                                f'{", ".join(map(str, sorted(bodies))) or "no rows"})',
                                labels_path, lineno)
            body, n = _acting_body({rec['body']: bodies[rec['body']]}, lo, hi)
        if body is None:
            what = 'point' if start is not None and start == end else 'interval'
            reason = f'labels.csv:{lineno}: no frame with a valid joint in the {what}' + (
                f' (+-{POINT_TOLERANCE_S} s)' if what == 'point' else '')
            excluded[key] = reason
            log.warning('%s: excluded %s (%s)', meta['name'], key, reason)
            continue
        samples.append(Sample(sequence_id=seq_id, label=rec['label'],
                              skeleton=recordings[seq_id][body],
                              subject=rec.get('subject', ''), instance=rec.get('instance', ''),
                              view=rec.get('view', ''), start_s=start, end_s=end))
    if labels and outside * 2 > len(labels):
        raise DataError(f'{outside} of {len(labels)} labels.csv rows lie outside their '
                        "sequences' time span: start_s/end_s are probably in another unit "
                        f'(ms?) or time origin than time_s; first: '
                        f'{next(v for v in excluded.values() if "outside" in v)}', labels_path)
    no_subject = sum(1 for s in samples if not s.subject)
    if 0 < no_subject < len(samples):
        # cross-subject splits group them as one subject '': say so, it is rarely meant
        log.warning('%s: %d of %d samples have an empty subject cell in labels.csv; '
                    'cross-subject splits treat them all as one subject', meta['name'],
                    no_subject, len(samples))
    if not meta['handedness_given']:
        away, judged = _facing_away_fraction(samples)
        if judged and away > 0.5:
            log.warning('%s: the bodies face away from the sensor in %.0f %% of %d samples: '
                        'the file frame is probably left-handed (mirrored), so left and right '
                        'are swapped; add "handedness": "left" to %s (or "handedness": '
                        '"right" if they really face away)', meta['name'], 100 * away, judged,
                        root / 'dataset.json')
    return Dataset(name=meta['name'], samples=samples, recordings=recordings,
                   nominal_fps=meta['fps'], excluded=excluded)


# ---- writer -----------------------------------------------------------------------------------

def _fmt(values: np.ndarray) -> list[str]:
    """Shortest round-trip text of each float; NaN as an empty cell."""
    return ['' if v != v else repr(v) for v in values.tolist()]


_SAFE_ID = re.compile(r'[A-Za-z0-9_.+-]+')


def write_sequence_csv(bodies: dict[int, SkeletonSequence], path: str | Path) -> None:
    """Write ``{body: sequence}`` (internal frame, metres) as one sequence file."""
    path = Path(path)
    seqs = [bodies[b] for b in sorted(bodies)]
    if seqs:
        mask = np.any([s.joint_mask for s in seqs], axis=0)
    else:
        mask = np.zeros(N_JOINTS, dtype=bool)
    jidx = np.flatnonzero(mask)
    with_conf = any(s.confidence is not None for s in seqs)
    header = ['time_s', 'body']
    for j in jidx:
        header += [f'{JOINTS[j]}.{c}' for c in _AXES]
        if with_conf:
            header.append(f'{JOINTS[j]}.conf')
    blocks = []
    for body, s in zip(sorted(bodies), seqs, strict=True):
        n = len(s)
        cols = [s.times[:, None], np.full((n, 1), float(body))]
        pos = s.positions[:, jidx]
        if with_conf:
            c = s.confidence[:, jidx] if s.confidence is not None else np.full((n, jidx.size),
                                                                                np.nan)
            cols.append(np.concatenate([pos, c[..., None]], axis=2).reshape(n, -1))
        else:
            cols.append(pos.reshape(n, -1))
        blocks.append(np.hstack(cols))
    table = np.vstack(blocks) if blocks else np.zeros((0, len(header)))
    table = table[np.argsort(table[:, 0], kind='stable')]  # interleave bodies by time
    n_cols = len(header)
    cells = _fmt(table.ravel())
    body_cells = [str(int(b)) for b in table[:, 1].tolist()]
    lines = [','.join(header)]
    for i in range(table.shape[0]):
        row = cells[i * n_cols:(i + 1) * n_cols]
        row[1] = body_cells[i]
        lines.append(','.join(row))
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')


def write_skeleton_csv(dataset: Dataset, root: str | Path) -> None:
    """Write ``dataset`` as a skeleton-csv v1 folder (internal frame, metres).

    Every recording goes to ``sequences/<id>.csv`` (samples whose sequence is missing from
    ``dataset.recordings`` contribute their own skeleton); labels.csv gets one row per sample.
    Existing files of the same names are overwritten.
    """
    root = Path(root)
    recordings: dict[str, dict[int, SkeletonSequence]] = {
        k: dict(v) for k, v in dataset.recordings.items()}
    for s in dataset.samples:
        recordings.setdefault(s.sequence_id, {}).setdefault(s.skeleton.body, s.skeleton)
    for seq_id in recordings:
        if not _SAFE_ID.fullmatch(seq_id) or seq_id.startswith('.'):
            raise DataError(f'sequence id {seq_id!r} cannot be a file name (use letters, '
                            'digits, _ . + -)')
    seq_dir = root / 'sequences'
    try:
        seq_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DataError(f'cannot create folder ({exc.strerror or exc})', seq_dir) from None
    meta = {'format': FORMAT, 'version': VERSION, 'name': dataset.name, 'units': 'm',
            'up_axis': '+z', 'depth_axis': '+x', 'nominal_fps': dataset.nominal_fps}
    (root / 'dataset.json').write_text(json.dumps(meta, indent=1) + '\n', encoding='utf-8')
    with (root / 'labels.csv').open('w', newline='', encoding='utf-8') as fh:
        w = csv.writer(fh, lineterminator='\n')
        w.writerow(LABEL_COLUMNS)
        for s in dataset.samples:
            w.writerow([s.sequence_id, s.label, s.subject, s.instance, s.view,
                        '' if s.start_s is None else repr(float(s.start_s)),
                        '' if s.end_s is None else repr(float(s.end_s))])
    for seq_id, bodies in recordings.items():
        write_sequence_csv(bodies, seq_dir / f'{seq_id}.csv')
