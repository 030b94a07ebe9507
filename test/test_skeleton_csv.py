"""skeleton-csv v1 reader and writer: round trip on real data, contract details, bad input.

Files written by hand in ``tmp_path`` are synthetic edge cases; the round trip uses a real
slice of MSR Action3D and KARD.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mhstp_ros.core.skeleton import JOINT_INDEX as J
from mhstp_ros.core.skeleton import Dataset, Sample, SkeletonSequence
from mhstp_ros.errors import DataError
from mhstp_ros.io.datasets import load_dataset, read_skeleton_csv, write_skeleton_csv
from mhstp_ros.io.datasets.axes import kinect_to_internal

META = {'format': 'skeleton-csv', 'version': 1, 'name': 'synthetic', 'units': 'm',
        'up_axis': '+z', 'depth_axis': '+x', 'nominal_fps': 30}
LABELS_HEADER = 'sequence,label,subject,instance,view,start_s,end_s\n'


def _make(root, sequences: dict[str, str], labels: str, meta: dict | None = None):
    """Write a synthetic skeleton-csv folder."""
    (root / 'sequences').mkdir(parents=True, exist_ok=True)
    (root / 'dataset.json').write_text(json.dumps(META if meta is None else meta))
    (root / 'labels.csv').write_text(LABELS_HEADER + labels)
    for name, text in sequences.items():
        (root / 'sequences' / f'{name}.csv').write_text(text)
    return root


def _same(a: Dataset, b: Dataset):
    assert (a.name, a.nominal_fps) == (b.name, b.nominal_fps)
    assert len(a.samples) == len(b.samples)
    for x, y in zip(a.samples, b.samples, strict=True):
        assert (x.sequence_id, x.label, x.subject, x.instance, x.view, x.start_s, x.end_s) == \
            (y.sequence_id, y.label, y.subject, y.instance, y.view, y.start_s, y.end_s)
        assert np.array_equal(x.skeleton.times, y.skeleton.times)
        assert np.array_equal(x.skeleton.positions, y.skeleton.positions, equal_nan=True)
        if x.skeleton.confidence is None:
            assert y.skeleton.confidence is None
        else:
            assert np.array_equal(x.skeleton.confidence, y.skeleton.confidence, equal_nan=True)
    assert set(a.recordings) == set(b.recordings)


@pytest.mark.dataset
@pytest.mark.parametrize('spec', ['msr3d-all:', 'kard:'])
def test_round_trip_of_real_slice_is_exact(datasets, tmp_path, spec):
    full = load_dataset(spec)
    keep = full.samples[::40]
    part = Dataset(full.name, keep, {s.sequence_id: full.recordings[s.sequence_id]
                                     for s in keep}, full.nominal_fps)
    write_skeleton_csv(part, tmp_path / 'out')
    meta = json.loads((tmp_path / 'out' / 'dataset.json').read_text())
    assert (meta['units'], meta['up_axis'], meta['depth_axis']) == ('m', '+z', '+x')
    back = load_dataset(str(tmp_path / 'out'))
    _same(part, back)
    # writing the re-read dataset again gives the same bytes
    write_skeleton_csv(back, tmp_path / 'again')
    for f in (tmp_path / 'out' / 'sequences').iterdir():
        assert f.read_bytes() == (tmp_path / 'again' / 'sequences' / f.name).read_bytes()


def test_synthetic_kinect_axes_and_mm_are_converted(tmp_path):
    meta = dict(META, units='mm', up_axis='+y', depth_axis='+z')
    seq = 'time_s,head.x,head.y,head.z,hand_left.x,hand_left.y,hand_left.z\n' \
          '0.0,100,1600,2500,-200,1000,2400\n'
    ds = read_skeleton_csv(_make(tmp_path, {'s1': seq}, 's1,wave,1,1,,,\n', meta))
    p = ds.samples[0].skeleton.positions[0]
    assert np.allclose(p[J['head']], kinect_to_internal(np.array([100, 1600, 2500]),
                                                        scale=1e-3))
    assert np.allclose(p[J['head']], [2.5, 0.1, 1.6])
    assert np.allclose(p[J['hand_left']], [2.4, -0.2, 1.0])
    assert np.isnan(p[J['foot_left']]).all()


@pytest.mark.parametrize('up,depth,handedness,point,expected', [
    ('+z', '+x', None, (1, 2, 3), (1, 2, 3)),
    ('-y', '+z', None, (1, 2, 3), (3, -1, -2)),     # image-like frame: y down, x right
    ('+z', '-y', None, (1, 2, 3), (-2, 1, 3)),      # remaining axis derived right-handed
    ('+x', '-z', None, (1, 2, 3), (-3, 2, 1)),
    ('+y', '+z', None, (1, 2, 3), (3, 1, 2)),       # Kinect camera space: x to sensor's left
    ('+y', '+z', 'left', (1, 2, 3), (3, -1, 2)),    # Unity / OpenNI real-world: x to its right
    ('-y', '-z', 'right', (1, 2, 3), (-3, 1, -2)),
    ('-y', '-z', 'left', (1, 2, 3), (-3, -1, -2)),
])
def test_synthetic_axis_conventions(tmp_path, up, depth, handedness, point, expected):
    meta = dict(META, up_axis=up, depth_axis=depth)
    if handedness is not None:
        meta['handedness'] = handedness
    seq = 'time_s,head.x,head.y,head.z\n0,' + ','.join(map(str, point)) + '\n'
    ds = read_skeleton_csv(_make(tmp_path, {'s': seq}, 's,x,,,,,\n', meta))
    assert np.array_equal(ds.samples[0].skeleton.positions[0, J['head']], expected)


def test_synthetic_stream_bodies_repeats_missing_and_aliases(tmp_path):
    seq = ('time_s,body,neck.x,neck.y,neck.z,neck.conf,head.x,head.y,head.z,note\n'
           '0.0,0,2,0,1.5,1,2,0,1.7,a\n'
           '0.0,1,3,1,1.5,,3,1,1.7,b\n'
           '0.0,0,2,0,1.5,1,2,0,1.7,a\n'        # exact repeat of body 0's previous row
           '0.1,1,3,1,1.5,0.5,,,,\n'            # body 1 head missing (empty cells)
           '0.1,0,2,0,1.5,1,nan,nan,nan,c\n'
           '\n'
           '0.2,0,2.1,0,1.5,1,2,0,1.7,d\n'
           '0.3,0,,,,,,,,\n'                    # no valid joint: dropped
           '0.4,1,3,1,1.5,1,3,1,1.7,e\n'
           '0.5,1,3,1,1.6,1,3,1,1.8,f\n')
    labels = ('st,sit_down,7,1,front,0.0,0.25\n'
              'st,stand_up,7,2,front,0.35,0.5\n')
    ds = read_skeleton_csv(_make(tmp_path, {'st': seq}, labels))
    rec = ds.recordings['st']
    assert sorted(rec) == [0, 1]
    assert np.allclose(rec[0].times, [0.0, 0.1, 0.2])
    assert np.allclose(rec[1].times, [0.0, 0.1, 0.4, 0.5])
    assert np.isnan(rec[1].positions[1, J['head']]).all()
    assert np.allclose(rec[1].positions[1, J['shoulder_center']], [3, 1, 1.5])
    assert np.isnan(rec[1].confidence[0, J['shoulder_center']])
    assert rec[1].confidence[1, J['shoulder_center']] == 0.5
    sit, stand = ds.samples
    assert (sit.label, sit.start_s, sit.end_s, sit.skeleton.body) == ('sit_down', 0.0, 0.25, 0)
    assert (stand.label, stand.skeleton.body) == ('stand_up', 1)  # only body 1 in interval
    assert len(stand.segment()) == 2 and len(stand.skeleton) == 4  # whole sequence kept
    assert (sit.subject, sit.instance, sit.view) == ('7', '1', 'front')


def test_synthetic_unlabelled_sequence_and_empty_interval(tmp_path):
    seq = 'time_s,head.x,head.y,head.z\n0,2,0,1.7\n1,2,0,1.7\n'
    ds = read_skeleton_csv(_make(tmp_path, {'a': seq, 'b': seq}, 'a,wave,1,1,,0.4,0.6\n'))
    assert set(ds.recordings) == {'a', 'b'}   # unlabelled recording kept
    assert ds.samples == [] and list(ds.excluded) == ['a@0.4-0.6']
    assert 'labels.csv:2' in ds.excluded['a@0.4-0.6']


@pytest.mark.parametrize('interval', ['5,6', '-3,-2', '5,', ',-1', '1.5,1.5'])
def test_synthetic_row_outside_the_sequence_is_skipped_naming_it(tmp_path, interval, caplog):
    seq = 'time_s,head.x,head.y,head.z\n0,2,0,1.7\n1,2,0,1.7\n'
    root = _make(tmp_path, {'a': seq}, f'a,wave,1,1,,0,1\na,wave,1,2,,{interval}\n'
                                       'a,wave,1,3,,0.5,1\n')
    ds = load_dataset(str(root))
    assert [s.instance for s in ds.samples] == ['1', '3']
    (reason,) = ds.excluded.values()
    assert re.match(r'labels\.csv:3: (interval|point) .* lies outside the sequence \(its '
                    r'time_s spans 0\.0\.\.1\.0 s\)', reason)
    assert 'labels.csv:3' in caplog.text


def test_synthetic_labels_mostly_outside_are_an_error(tmp_path):
    # Regression: labels in ms (or another time origin) missing every recording made the
    # samples vanish from the evaluation with only warnings.
    seq = 'time_s,head.x,head.y,head.z\n0,2,0,1.7\n1,2,0,1.7\n'
    root = _make(tmp_path, {'a': seq}, 'a,wave,1,1,,0,1\na,wave,1,2,,500,900\n'
                                       'a,wave,1,3,,1000,1500\n')
    with pytest.raises(DataError, match=r'2 of 3 labels\.csv rows lie outside their sequences'):
        load_dataset(str(root))


def test_synthetic_action_points_keep_a_tracked_frame_nearby(tmp_path):
    seq = 'time_s,head.x,head.y,head.z\n0,2,0,1.7\n0.5,,,\n1,2,0,1.7\n'
    root = _make(tmp_path, {'a': seq}, 'a,wave,1,1,,0.95,0.95\na,wave,1,2,,0.5,0.5\n')
    ds = load_dataset(str(root))
    (point,) = ds.samples
    assert point.start_s == point.end_s == 0.95 and point.instance == '1'
    assert ds.excluded == {'a@0.5-0.5': 'labels.csv:3: no frame with a valid joint in the '
                                        'point (+-0.1 s)'}


def test_msrc12_action_points_load_and_untracked_ones_are_named(datasets):
    ds = load_dataset(str(datasets / 'MSRC-12'))
    assert len(ds.recordings) == 197 and len(ds.samples) > 1900
    assert all(s.start_s == s.end_s for s in ds.samples)             # action points only
    # the dataset README: some points fall in frames without a skeleton
    assert ds.excluded and all(re.match(r'labels\.csv:\d+: ', v) for v in ds.excluded.values())
    assert any(v.startswith('labels.csv:1134: point') for v in ds.excluded.values())


# ---- bad input (synthetic) --------------------------------------------------------------------

_OK = 'time_s,head.x,head.y,head.z\n0,2,0,1.7\n'


@pytest.mark.parametrize('text,pattern', [
    ('head.x,head.y,head.z\n2,0,1.7\n', r's\.csv:1: required column time_s missing'),
    ('time_s,head.x,head.y,head.z\n0,2,0,1.7\n0.2,2,0,1.7\n0.1,2,0,1.7\n',
     r's\.csv:4: time_s goes backwards for body 0 \(0\.2 then 0\.1\)'),
    ('time_s,nose.x,nose.y,nose.z\n0,2,0,1.7\n', r"s\.csv:1: unknown joint name 'nose'"),
    ('time_s,head.x,head.y\n0,2,0\n', r"s\.csv:1: joint 'head' lacks column\(s\) head\.z"),
    ('time_s,head.x,head.y,head.z\n0,2,0,1.7\n\n0.1,2,zero,1.7\n', r's\.csv:4: not a number'),
    ('time_s,head.x,head.y,head.z\n0,2,0,1.7\n0.1,2,0\n', r's\.csv:3: expected 4 fields'),
    ('time_s,body,head.x,head.y,head.z\n0,1.5,2,0,1.7\n', r's\.csv:2: body must be an int'),
    ('time_s,head.x,head.x,head.y,head.z\n', r"s\.csv:1: column 'head\.x' appears twice"),
    ('', r's\.csv:1: empty file'),
])
def test_synthetic_bad_sequence_files(tmp_path, text, pattern):
    root = _make(tmp_path, {'s': text}, 's,wave,1,1,,,\n')
    with pytest.raises(DataError, match=pattern):
        load_dataset(str(root))


def test_synthetic_quoted_extension_cells(tmp_path):
    seq = 'time_s,comment,head.x,head.y,head.z\n0,"sits, slowly",2,0,1.7\n0.1,,2,0,1.8\n'
    ds = load_dataset(str(_make(tmp_path, {'s': seq}, 's,wave,1,1,,,\n')))
    assert np.allclose(ds.recordings['s'][0].positions[:, J['head'], 2], [1.7, 1.8])



def test_synthetic_blanks_around_cells_only(tmp_path):
    # Regression: every blank used to be deleted before parsing, so a malformed cell
    # '1 5' was silently read as 15 m. Blanks around cells are still allowed.
    seq = 'time_s, head.x ,head.y,head.z\n 0 , 2 ,\t0,1.7 \n0.1,2,0,1.8\n'
    ds = load_dataset(str(_make(tmp_path / 'ok', {'s': seq}, 's,wave,1,1,,,\n')))
    assert np.allclose(ds.recordings['s'][0].positions[:, J['head'], 2], [1.7, 1.8])
    bad = 'time_s,head.x,head.y,head.z\n0,1 5,0,1.7\n'
    with pytest.raises(DataError, match=r"s\.csv:2: not a number: '1 5'"):
        load_dataset(str(_make(tmp_path / 'bad', {'s': bad}, 's,wave,1,1,,,\n')))


def test_synthetic_backwards_time_is_per_body(tmp_path):
    seq = 'time_s,body,head.x,head.y,head.z\n0.5,0,2,0,1.7\n0.1,1,2,0,1.7\n0.6,0,2,0,1.7\n'
    ds = load_dataset(str(_make(tmp_path, {'s': seq}, 's,wave,1,1,,,\n')))
    assert len(ds.recordings['s'][0]) == 2


@pytest.mark.parametrize('meta,pattern', [
    (dict(META, format='csv'), r'dataset\.json: "format" must be'),
    (dict(META, version=2), r'dataset\.json: unsupported "version" 2'),
    (dict(META, units='cm'), r'"units" must be one of m, mm'),
    (dict(META, up_axis='+x', depth_axis='-x'), r'must be different axes'),
    (dict(META, up_axis='up'), r"unknown axis 'up'"),
    (dict(META, handedness='mirrored'), r'handedness must be one of right, left'),
])
def test_synthetic_bad_dataset_json(tmp_path, meta, pattern):
    with pytest.raises(DataError, match=pattern):
        load_dataset(str(_make(tmp_path, {'s': _OK}, 's,wave,1,1,,,\n', meta)))


def test_synthetic_missing_or_invalid_dataset_json(tmp_path):
    root = _make(tmp_path, {'s': _OK}, 's,wave,1,1,,,\n')
    (root / 'dataset.json').write_text('{"format": "skeleton-csv",\n "version": 1,,}')
    with pytest.raises(DataError, match=r'dataset\.json:2: invalid JSON'):
        load_dataset(str(root))
    (root / 'dataset.json').unlink()
    with pytest.raises(DataError, match=r'dataset\.json: dataset\.json not found'):
        load_dataset(str(root))


def test_synthetic_labels_errors(tmp_path):
    root = _make(tmp_path, {'s': _OK}, 's,wave,1,1,,,\nmissing,wave,1,2,,,\n')
    with pytest.raises(DataError, match=r"labels\.csv:3: sequence 'missing' has no file"):
        load_dataset(str(root))
    (root / 'labels.csv').write_text(LABELS_HEADER + '../s,wave,1,1,,,\n')
    with pytest.raises(DataError, match=r"labels\.csv:2: sequence '\.\./s' must be a file stem"):
        load_dataset(str(root))
    (root / 'labels.csv').write_text(LABELS_HEADER + 's,wave,1,1,,2,1\n')
    with pytest.raises(DataError, match=r'labels\.csv:2: end_s 1\.0 is before start_s'):
        load_dataset(str(root))
    (root / 'labels.csv').write_text('sequence,subject\ns,1\n')
    with pytest.raises(DataError, match=r"labels\.csv:1: required column 'label'"):
        load_dataset(str(root))
    (root / 'labels.csv').unlink()
    with pytest.raises(DataError, match=r'labels\.csv: labels\.csv not found'):
        load_dataset(str(root))


@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_synthetic_random_round_trip_is_exact(tmp_path_factory, data):
    """Property: any internal-frame recording (random floats, NaN gaps, several bodies,
    confidences) survives write + read bit for bit."""
    floats = st.floats(-1e6, 1e6, allow_nan=False, allow_subnormal=True, width=64)
    bodies = {}
    for body in data.draw(st.lists(st.integers(0, 5), min_size=1, max_size=3, unique=True)):
        n = data.draw(st.integers(1, 6))
        times = np.cumsum(data.draw(st.lists(st.floats(1e-3, 10.0), min_size=n, max_size=n)))
        pos = np.array(data.draw(st.lists(floats, min_size=n * 60, max_size=n * 60)))
        pos = pos.reshape(n, 20, 3)
        gaps = np.array(data.draw(st.lists(st.booleans(), min_size=n * 20, max_size=n * 20)))
        gaps = gaps.reshape(n, 20)
        gaps[:, 0] = False  # at least one valid joint per frame
        pos[gaps] = np.nan
        conf = np.where(gaps, np.nan, np.linspace(0, 1, n * 20).reshape(n, 20))
        bodies[body] = SkeletonSequence(times, pos, conf, body=body)
    first = min(bodies)
    ds = Dataset('prop', [Sample('rec', 'act', bodies[first], subject='1')], {'rec': bodies})
    root = tmp_path_factory.mktemp('prop')
    write_skeleton_csv(ds, root)
    back = read_skeleton_csv(root)
    assert sorted(back.recordings['rec']) == sorted(bodies)
    for b, seq in bodies.items():
        got = back.recordings['rec'][b]
        assert np.array_equal(got.times, seq.times)
        assert np.array_equal(got.positions, seq.positions, equal_nan=True)
        assert np.array_equal(got.confidence, seq.confidence, equal_nan=True)


def _facing_seq(left_y: float) -> str:
    """Synthetic standing body 2 m in front of the sensor; ``left_y`` is the internal y of
    its left shoulder and hip (negative: it faces the sensor)."""
    rows = []
    for i in range(5):
        rows.append(f'{i / 30!r},2,{left_y},1.4,2,{-left_y},1.4,2,{left_y * 0.6},0.9,'
                    f'2,{-left_y * 0.6},0.9')
    return ('time_s,shoulder_left.x,shoulder_left.y,shoulder_left.z,shoulder_right.x,'
            'shoulder_right.y,shoulder_right.z,hip_left.x,hip_left.y,hip_left.z,hip_right.x,'
            'hip_right.y,hip_right.z\n' + '\n'.join(rows) + '\n')


@pytest.mark.parametrize('left_y,handedness,warns', [
    (-0.2, None, False), (0.2, None, True), (0.2, 'right', False), (0.2, 'left', False)])
def test_synthetic_mirrored_frame_warns_unless_declared(tmp_path, caplog, left_y, handedness,
                                                        warns):
    # Regression: a left-handed file (up/depth alone cannot say so) was read mirrored,
    # the person's left and right swapped, without a word.
    meta = META if handedness is None else dict(META, handedness=handedness)
    root = _make(tmp_path, {'s': _facing_seq(left_y)}, 's,wave,1,1,,,\n', meta)
    with caplog.at_level('WARNING', logger='mhstp_ros.io.datasets'):
        ds = load_dataset(str(root))
    assert len(ds.samples) == 1
    assert ('probably left-handed' in caplog.text) == warns
    if handedness == 'left':   # declared: mirrored back, the body faces the sensor
        p = ds.samples[0].skeleton.positions[0]
        assert p[J['shoulder_left'], 1] == -0.2 and p[J['shoulder_right'], 1] == 0.2


def _write_twisted(samples, root, *, frame, meta):
    """Independent writer of contract-legal twists (not write_skeleton_csv): mm, given axes,
    shuffled columns, extra columns, CRLF, BOM, trailing blank line, a second body at the
    same times, exact repeats of rows, conf on two joints only, dotted/dashed ids."""
    from mhstp_ros.core.skeleton import JOINTS
    rng = np.random.default_rng(3)
    (root / 'sequences').mkdir(parents=True)
    (root / 'dataset.json').write_text(json.dumps(meta))
    cols = ['time_s', 'body', 'vendor.tag', 'frame_no']
    for j in JOINTS:
        cols += [f'{j}.x', f'{j}.y', f'{j}.z'] + ([f'{j}.conf'] if j in ('head', 'hand_right')
                                                  else [])
    order = rng.permutation(len(cols))
    labels = [LABELS_HEADER.strip()]
    for s in samples:
        sid = s.sequence_id.replace('_', '.', 1).replace('_', '-')
        labels.append(f'{sid},{s.label} ✓,{s.subject},,,,')
        rows = []
        for body, shift in ((0, 0.0), (1, 1.0)):
            p = (s.skeleton.positions + [0, shift, 0]) @ frame.T * 1000.0
            for f in range(len(s.skeleton)):
                cell = {'time_s': repr(float(s.skeleton.times[f])), 'body': str(body),
                        'vendor.tag': 'x', 'frame_no': str(f)}
                for k, j in enumerate(JOINTS):
                    for a, v in zip('xyz', p[f, k], strict=True):
                        cell[f'{j}.{a}'] = '' if v != v else repr(float(v))
                    cell[f'{j}.conf'] = '1'
                line = ','.join(cell[cols[i]] for i in order)
                rows.append((f, body, line))
                if body == 0 and f % 7 == 3:
                    rows.append((f, body, line))     # exact repeat: must be dropped
        rows.sort(key=lambda r: (r[0], r[1]))
        text = '\r\n'.join([','.join(cols[i] for i in order)] + [r[2] for r in rows])
        (root / 'sequences' / f'{sid}.csv').write_bytes(
            b'\xef\xbb\xbf' + (text + '\r\n\r\n').encode('utf-8'))
    (root / 'labels.csv').write_bytes(('\r\n'.join(labels) + '\r\n').encode('utf-8'))


@pytest.mark.dataset
@pytest.mark.parametrize('up,depth,handedness,frame', [
    # rows: file axes in internal coordinates (file = internal @ frame.T)
    ('-y', '-z', None, np.array([[0, 1, 0], [0, 0, -1], [-1, 0, 0]])),      # right-handed
    ('+y', '+z', 'left', np.array([[0, -1, 0], [0, 0, 1], [1, 0, 0]])),     # left-handed
])
def test_twisted_real_slice_reads_as_native(datasets, tmp_path, up, depth, handedness, frame):
    """A real UTD-MHAD slice written with every legal twist reads back as the native loader
    gives it (to the mm text precision): axes, handedness, units, bodies, repeats."""
    native = load_dataset('utd-mhad:')
    keep = [s for s in native.samples if s.subject in ('1', '2')
            and s.label in ('swipe_left', 'swipe_right') and s.instance == '1']
    meta = dict(META, units='mm', up_axis=up, depth_axis=depth)
    if handedness:
        meta['handedness'] = handedness
    _write_twisted(keep, tmp_path, frame=frame.astype(float), meta=meta)
    ds = load_dataset(str(tmp_path))
    assert len(ds.samples) == len(keep) == 4 and not ds.excluded
    for got, ref in zip(ds.samples, keep, strict=True):
        assert got.label == ref.label + ' ✓' and got.subject == ref.subject
        assert got.skeleton.body == 0 and sorted(ds.recordings[got.sequence_id]) == [0, 1]
        assert np.array_equal(got.skeleton.times, ref.skeleton.times)
        assert np.allclose(got.skeleton.positions, ref.skeleton.positions, atol=1e-9)
        other = ds.recordings[got.sequence_id][1].positions
        assert np.allclose(other - got.skeleton.positions, [0, 1, 0])  # 1 m to the left
        c = got.skeleton.confidence
        assert set(np.flatnonzero(np.isfinite(c).any(axis=0))) == {J['head'], J['hand_right']}


def _still_and_moving(n_moving: int = 6) -> str:
    """Synthetic: body 0 stands still (1 mm jitter) in 10 frames, body 1 waves its hand
    but is tracked in only ``n_moving`` of them."""
    rows = []
    for i in range(10):
        jit = 0.001 * ((-1) ** i)
        rows.append(f'{i / 10!r},0,2,1,1.7,2,{1.2 + jit},1.0')
        if i < n_moving:
            rows.append(f'{i / 10!r},1,2,0,1.7,2,0.2,{1.0 + 0.08 * i}')
    return 'time_s,body,head.x,head.y,head.z,hand_left.x,hand_left.y,hand_left.z\n' + \
        '\n'.join(rows) + '\n'


def test_synthetic_acting_body_is_the_moving_one(tmp_path):
    # Regression: the body with most valid frames was taken, so a bystander tracked in every
    # frame replaced the actor whose tracking dropped frames (real UTD-MHAD slice with such a
    # bystander: offline cross-subject 10.42 % instead of 83.33 %).
    ds = load_dataset(str(_make(tmp_path / 'a', {'s': _still_and_moving()},
                                's,wave,1,1,,,\n')))
    assert ds.samples[0].skeleton.body == 1
    # tracked in fewer than half of the best-tracked body's frames: not a candidate
    ds = load_dataset(str(_make(tmp_path / 'b', {'s': _still_and_moving(4)},
                                's,wave,1,1,,,\n')))
    assert ds.samples[0].skeleton.body == 0


def test_synthetic_labels_body_column(tmp_path):
    seq = _still_and_moving()
    root = _make(tmp_path, {'s': seq}, '')
    (root / 'labels.csv').write_text('sequence,label,subject,body\ns,stand,1,0\ns,wave,1,\n')
    ds = load_dataset(str(root))
    assert [s.skeleton.body for s in ds.samples] == [0, 1]
    (root / 'labels.csv').write_text('sequence,label,subject,body\ns,stand,1,0\ns,wave,1,3\n')
    with pytest.raises(DataError, match=r"labels\.csv:3: body 3 is not in sequence 's' "
                                        r'\(it has 0, 1\)'):
        load_dataset(str(root))
    (root / 'labels.csv').write_text('sequence,label,subject,body\ns,stand,1,first\n')
    with pytest.raises(DataError, match=r'labels\.csv:2: body must be an integer id or empty'):
        load_dataset(str(root))


def test_synthetic_header_case_separator_and_decimal_comma(tmp_path):
    # Regression: 'Head.X' columns were taken for extension columns and silently ignored.
    seq = 'time_s,Head.X,Head.Y,Head.Z\n0,2,0,1.7\n'
    ds = load_dataset(str(_make(tmp_path / 'a', {'s': seq}, 's,wave,1,1,,,\n')))
    assert np.array_equal(ds.samples[0].skeleton.positions[0, J['head']], [2, 0, 1.7])
    root = _make(tmp_path / 'b', {'s': 'time_s\thead.x\thead.y\thead.z\n0\t2\t0\t1.7\n'},
                 's,wave,1,1,,,\n')
    with pytest.raises(DataError, match=r's\.csv:1: the header has a single column'):
        load_dataset(str(root))
    root = _make(tmp_path / 'c', {'s': 'time_s,head.x,head.y,head.z\n0,"2,5",0,1.7\n'},
                 's,wave,1,1,,,\n')
    with pytest.raises(DataError, match=r"s\.csv:2: not a number: '2,5' \(the decimal point"):
        load_dataset(str(root))


@pytest.mark.dataset
def test_real_slice_with_still_bystander_keeps_the_actor(datasets, tmp_path):
    """Real UTD-MHAD clips: the actor (body 1) lost every 5th frame, a bystander (body 0)
    holds the actor's first pose 1 m aside in every frame; the actor is the sample."""
    from mhstp_ros.core.skeleton import JOINTS
    native = load_dataset('utd-mhad:')
    keep = [s for s in native.samples if s.subject == '1' and s.instance == '1'][:3]
    cols = ['time_s', 'body'] + [f'{j}.{a}' for j in JOINTS for a in 'xyz']
    labels = []
    for s in keep:
        p, t = s.skeleton.positions, s.skeleton.times
        still = np.repeat(p[:1], len(t), axis=0) + [0.5, 1.0, 0.0]
        rows = []
        for f in range(len(t)):
            rows.append(','.join([repr(float(t[f])), '0', *map(repr, still[f].ravel().tolist())]))
            if f % 5:
                rows.append(','.join([repr(float(t[f])), '1', *map(repr, p[f].ravel().tolist())]))
        (tmp_path / 'sequences').mkdir(exist_ok=True)
        (tmp_path / 'sequences' / f'{s.sequence_id}.csv').write_text(
            ','.join(cols) + '\n' + '\n'.join(rows) + '\n')
        labels.append(f'{s.sequence_id},{s.label},1,1,,,\n')
    (tmp_path / 'dataset.json').write_text(json.dumps(META))
    (tmp_path / 'labels.csv').write_text(LABELS_HEADER + ''.join(labels))
    ds = load_dataset(str(tmp_path))
    for got, ref in zip(ds.samples, keep, strict=True):
        assert got.skeleton.body == 1
        kept = np.arange(len(ref.skeleton)) % 5 != 0
        assert np.array_equal(got.skeleton.positions, ref.skeleton.positions[kept])


def test_synthetic_empty_subject_cells_are_named_in_a_warning(tmp_path, caplog):
    # synthetic: 'subject' may be empty (contract), but a mix of empty and filled cells means
    # cross-subject splits treat the empty ones as one person; the reader says so
    seqs = {'a': _facing_seq(-0.2), 'b': _facing_seq(-0.2), 'c': _facing_seq(-0.2)}
    root = _make(tmp_path, seqs, 'a,wave,1,1,,,\nb,wave,,1,,,\nc,wave,2,1,,,\n', META)
    with caplog.at_level('WARNING', logger='mhstp_ros.io.datasets'):
        ds = load_dataset(str(root))
    assert [s.subject for s in ds.samples] == ['1', '', '2']
    assert '1 of 3 samples have an empty subject cell' in caplog.text
    caplog.clear()
    root2 = _make(tmp_path / 'all', seqs, 'a,wave,,1,,,\nb,wave,,1,,,\nc,wave,,1,,,\n', META)
    with caplog.at_level('WARNING', logger='mhstp_ros.io.datasets'):
        load_dataset(str(root2))
    assert 'empty subject cell' not in caplog.text          # none given: nothing to flag
