"""Negative cases: one defect each, in a copy of a real audit root (tiny_stream or rh_mm).

Every case must make ``mhstp eval offline`` exit 2 with ONE line on stderr that names the
file (and line, where the defect has one): the contract's "clear error, no traceback, no
silent skip". The defects are hand-made edits of real files (labelled synthetic defects).
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path


@dataclass
class Case:
    """A defect: ``make(root)`` breaks the copied root; ``where`` must appear in stderr."""

    name: str
    source: str
    where: str
    make: Callable[[Path], None]
    doc: str


def _edit_line(path: Path, lineno: int, fn: Callable[[str], str]) -> None:
    """Replace 1-based line ``lineno`` of ``path`` (keeps CRLF and BOM as they are)."""
    data = path.read_bytes()
    nl = b'\r\n' if b'\r\n' in data else b'\n'
    lines = data.split(nl)
    lines[lineno - 1] = fn(lines[lineno - 1].decode('utf-8')).encode('utf-8')
    path.write_bytes(nl.join(lines))


def _set_cell(path: Path, lineno: int, column: str, value: str) -> None:
    header = path.read_text(encoding='utf-8-sig').splitlines()[0].split(',')
    k = header.index(column)

    def edit(line: str) -> str:
        cells = line.split(',')
        cells[k] = value
        return ','.join(cells)
    _edit_line(path, lineno, edit)


def _seq(root: Path, sid: str) -> Path:
    return root / 'sequences' / f'{sid}.csv'


def _labels_ms(root: Path) -> None:
    lines = (root / 'labels.csv').read_text().splitlines()
    out = [lines[0]]
    for ln in lines[1:]:
        c = ln.split(',')
        c[5], c[6] = str(float(c[5]) * 1000), str(float(c[6]) * 1000)
        out.append(','.join(c))
    (root / 'labels.csv').write_text('\n'.join(out) + '\n')


def _append_label(root: Path) -> None:
    with (root / 'labels.csv').open('a') as fh:
        fh.write('subj-9.stream,wave,9,1,,1.0,2.0\n')


def _json_replace(old: str, new: str) -> Callable[[Path], None]:
    def make(root: Path) -> None:
        f = root / 'dataset.json'
        f.write_text(f.read_text().replace(old, new))
    return make


CASES = [
    Case('time_backwards', 'tiny_stream', 'subj-1.stream.csv:50',
         lambda r: _edit_line(_seq(r, 'subj-1.stream'), 50,
                              lambda ln: '0.5' + ln[ln.index(','):]),
         'a time_s cell earlier than the previous row of the same body'),
    Case('non_numeric', 'rh_mm', 'a1.s2-t3.csv:7',
         lambda r: _set_cell(_seq(r, 'a1.s2-t3'), 7, 'head.y', '12;5'),
         'a coordinate cell that is not a number'),
    Case('joint_typo', 'tiny_stream', 'subj-2.stream.csv:1',
         lambda r: _edit_line(_seq(r, 'subj-2.stream'), 1,
                              lambda ln: ln.replace('elbow_left.', 'elbow_lfet.')),
         'an unknown joint name in the header'),
    Case('missing_time', 'tiny_stream', 'subj-3.stream.csv:1',
         lambda r: _edit_line(_seq(r, 'subj-3.stream'), 1,
                              lambda ln: ln.replace('time_s', 'time')),
         'no time_s column'),
    Case('empty_time_cell', 'tiny_stream', 'subj-3.stream.csv:20',
         lambda r: _edit_line(_seq(r, 'subj-3.stream'), 20, lambda ln: ln[ln.index(','):]),
         'an empty time_s cell'),
    Case('short_row', 'rh_mm', 'a2.s1-t1.csv:4',
         lambda r: _edit_line(_seq(r, 'a2.s1-t1'), 4, lambda ln: ','.join(ln.split(',')[:-3])),
         'a row with three cells too few'),
    Case('interval_outside', 'tiny_stream', 'labels.csv:3',
         lambda r: _edit_line(r / 'labels.csv', 3,
                              lambda ln: ','.join(ln.split(',')[:5] + ['5000.0', '5002.0'])),
         'an interval beyond the end of its sequence'),
    Case('interval_ms', 'tiny_stream', 'labels.csv:2', _labels_ms,
         'every interval written in milliseconds instead of seconds'),
    Case('labels_bad_time', 'tiny_stream', 'labels.csv:4',
         lambda r: _edit_line(r / 'labels.csv', 4,
                              lambda ln: ','.join(ln.split(',')[:5] + ['15s', '9'])),
         "a start_s cell '15s'"),
    Case('missing_file', 'tiny_stream', 'labels.csv:38', _append_label,
         'a labels row naming a sequence without a file'),
    Case('bad_axes', 'tiny_stream', 'dataset.json', _json_replace('"-z"', '"-y"'),
         'up_axis and depth_axis on the same file axis'),
    Case('bad_handedness', 'tiny_stream', 'dataset.json',
         _json_replace('"nominal_fps"', '"handedness": "mirror", "nominal_fps"'),
         'an unknown handedness value'),
    Case('tab_separated', 'tiny_stream', 'subj-1.stream.csv:1',
         lambda r: _seq(r, 'subj-1.stream').write_text(
             _seq(r, 'subj-1.stream').read_text().replace(',', '\t')),
         'a tab-separated sequence file'),
]


def make_case(case: Case, roots_dir: Path, neg_dir: Path) -> Path:
    """Copy ``roots_dir/case.source`` to ``neg_dir/case.name`` and apply the defect."""
    dst = neg_dir / case.name
    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(roots_dir / case.source, dst)
    case.make(dst)
    return dst
