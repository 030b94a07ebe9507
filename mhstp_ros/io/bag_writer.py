"""Write a dataset as a rosbag2 bag: the skeleton stream plus its ground truth.

Pure ``rosbags`` (no rclpy), so conversion runs without a ROS installation. Every recorded
sequence is shifted by a whole number of nanoseconds so the sequences follow one another
with a neutral gap in between (and before the first, after the last); what the bag holds
is described in :mod:`mhstp_ros.io.bag_format`.

Layout on the bag clock (all integers in ns): the bag starts at
:data:`~mhstp_ros.io.bag_format.BAG_START_NS`. Between two neighbouring real frames ``L``
(last of one sequence, or the bag start) and ``F`` (first of the next) there are
``period + gap`` ns, ``period = 1 / nominal_fps``. With ``gap_fill='hold'`` that interval
gets synthesised filler frames every ``period``: the first half repeats the bodies of the
frame before it, the second half those of the frame after it (the rest poses the datasets
start and end with). Filler frames are marked (marker namespace ``mhstp_gap_fill``) and
never returned as data of a sequence. With ``gap_fill='none'`` the gap is empty. After the
last sequence a trailing gap of the same length is added.
"""

from __future__ import annotations

import fnmatch
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from tqdm import tqdm

from mhstp_ros.core.skeleton import Dataset, SkeletonSequence
from mhstp_ros.errors import ConfigError, DataError
from mhstp_ros.io.bag_format import (
    BAG_START_NS,
    GAP_FILLS,
    GROUND_TRUTH_TOPIC,
    MARKER_ARRAY,
    MAX_BODY_ID,
    SKELETON_DEPTH,
    SKELETON_TOPIC,
    STORAGES,
    STRING,
    ConversionSummary,
    GroundTruth,
    QosSpec,
    jazzy_typestore,
)
from mhstp_ros.io.marker_conventions import (
    CANONICAL,
    CONVENTION_KEY,
    DEFAULT_FRAME_IDS,
    check_convention,
    relabel_ids,
    to_source_bodies,
)
from mhstp_ros.msg_adapters.body_markers import MarkerArrayBuilder

__all__ = ['check_conversion_options', 'write_skeleton_bag']


def _rosbags_qos(spec: QosSpec) -> Any:
    zero = QosTime(sec=0, nsec=0)
    return Qos(
        history=QosHistory.KEEP_LAST, depth=spec.depth,
        reliability=QosReliability.RELIABLE if spec.reliable else QosReliability.BEST_EFFORT,
        durability=(QosDurability.TRANSIENT_LOCAL if spec.transient_local
                    else QosDurability.VOLATILE),
        deadline=zero, lifespan=zero, liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=zero, avoid_ros_namespace_conventions=False)


def _select_recordings(dataset: Dataset, patterns: Sequence[str] | None,
                       limit: int | None) -> dict[str, dict[int, SkeletonSequence]]:
    """Recordings of ``dataset`` (from ``recordings``, completed from ``samples``)."""
    recs: dict[str, dict[int, SkeletonSequence]] = {
        k: dict(v) for k, v in dataset.recordings.items()}
    for s in dataset.samples:
        recs.setdefault(s.sequence_id, {}).setdefault(s.skeleton.body, s.skeleton)
    if patterns:
        chosen = {k: v for k, v in recs.items()
                  if any(fnmatch.fnmatchcase(k, p) for p in patterns)}
        if not chosen:
            raise ConfigError(f'no sequence of dataset {dataset.name!r} matches '
                              f'{list(patterns)} (e.g. {list(recs)[:3]})')
        recs = chosen
    if limit is not None:
        if limit < 1:
            raise ConfigError(f'limit must be >= 1, got {limit}')
        recs = dict(list(recs.items())[:limit])
    return recs


def _recording_frames(bodies: dict[int, SkeletonSequence]
                      ) -> tuple[np.ndarray, list[dict[int, np.ndarray]]]:
    """Merge the bodies of one recording into frames: (F,) int64 ns and per-frame bodies.

    Frames are keyed by (stamp, occurrence) so repeated stamps of one body stay separate.
    """
    keys_ns, keys_rank, owners, rows = [], [], [], []
    for body, seq in bodies.items():
        ns = np.rint(seq.times * 1e9).astype(np.int64)
        if ns.size == 0:
            continue
        # occurrence index among equal stamps (times are non-decreasing)
        start = np.r_[0, np.flatnonzero(np.diff(ns)) + 1]
        run = np.repeat(start, np.diff(np.r_[start, ns.size]))
        keys_ns.append(ns)
        keys_rank.append(np.arange(ns.size) - run)
        owners.append(np.full(ns.size, body))
        rows.append(np.arange(ns.size))
    if not keys_ns:
        return np.zeros(0, dtype=np.int64), []
    ns = np.concatenate(keys_ns)
    rank = np.concatenate(keys_rank)
    owner = np.concatenate(owners)
    row = np.concatenate(rows)
    order = np.lexsort((owner, rank, ns))
    ns, rank, owner, row = ns[order], rank[order], owner[order], row[order]
    new = np.r_[True, (np.diff(ns) != 0) | (np.diff(rank) != 0)]
    frame_of = np.cumsum(new) - 1
    frames: list[dict[int, np.ndarray]] = [{} for _ in range(int(frame_of[-1]) + 1)]
    for f, b, r in zip(frame_of.tolist(), owner.tolist(), row.tolist(), strict=True):
        frames[f][b] = bodies[b].positions[r]
    return ns[new], frames


def check_conversion_options(out: str | Path, *, storage: str = 'sqlite3',
                             gap_s: float = 1.0, gap_fill: str = 'hold',
                             topic: str = SKELETON_TOPIC,
                             ground_truth_topic: str = GROUND_TRUTH_TOPIC,
                             convention: str = CANONICAL, frame_id: str | None = None) -> None:
    """Raise ``ConfigError`` for options :func:`write_skeleton_bag` would reject."""
    check_convention(convention, DEFAULT_FRAME_IDS.get(convention, '') if frame_id is None
                     else frame_id)
    if storage not in STORAGES:
        raise ConfigError(f'storage must be one of {STORAGES}, got {storage!r}')
    if gap_fill not in GAP_FILLS:
        raise ConfigError(f'gap_fill must be one of {GAP_FILLS}, got {gap_fill!r}')
    if not np.isfinite(gap_s) or gap_s < 0:
        raise ConfigError(f'gap must be a finite number of seconds >= 0, got {gap_s}')
    for name in (topic, ground_truth_topic):
        if not name.startswith('/') or ' ' in name:
            raise ConfigError(f'topic names must be absolute without spaces, got {name!r}')
    if topic == ground_truth_topic:
        raise ConfigError('the skeleton and ground-truth topics must differ')
    if Path(out).exists():
        raise ConfigError(f'{out} exists already; choose another --out or remove it')


def write_skeleton_bag(dataset: Dataset, out: str | Path, *, storage: str = 'sqlite3',
                       gap_s: float = 1.0, gap_fill: str = 'hold',
                       topic: str = SKELETON_TOPIC,
                       ground_truth_topic: str = GROUND_TRUTH_TOPIC,
                       frame_id: str | None = None, convention: str = CANONICAL,
                       sequences: Sequence[str] | None = None, limit: int | None = None,
                       progress: bool | None = False) -> ConversionSummary:
    """Write ``dataset`` as a rosbag2 bag (skeleton stream + ground truth).

    Args:
        dataset: recordings and labelled samples (:class:`~mhstp_ros.core.skeleton.Dataset`).
        out: bag directory to create; must not exist.
        storage: ``'sqlite3'`` or ``'mcap'``.
        gap_s: neutral gap between sequences (and before the first, after the last), s.
        gap_fill: ``'hold'`` (synthesised rest frames at the nominal rate) or ``'none'``.
        topic: skeleton topic name.
        ground_truth_topic: ground-truth topic name.
        frame_id: ``header.frame_id`` of the markers (default: the convention's,
            ``camera_link`` or ``depth_camera_link``).
        convention: ``'canonical'`` (the project's markers) or ``'azure'`` (the Azure Kinect
            ROS driver's 32-joint K4ABT markers in ``frame_id``'s axes); see
            :mod:`mhstp_ros.io.marker_conventions`. Stored in the bag metadata.
        sequences: fnmatch patterns of sequence ids to convert (default: all).
        limit: convert at most this many sequences (after ``sequences``).
        progress: tqdm progress bar (``None``: only on a terminal).

    Returns:
        A :class:`ConversionSummary`. Sequences without any frame are not written and
        are listed in ``skipped``.
    """
    out = Path(out)
    check_conversion_options(out, storage=storage, gap_s=gap_s, gap_fill=gap_fill,
                             topic=topic, ground_truth_topic=ground_truth_topic,
                             convention=convention, frame_id=frame_id)
    if frame_id is None:
        frame_id = DEFAULT_FRAME_IDS[convention]
    fps = float(dataset.nominal_fps)
    if not np.isfinite(fps) or fps <= 0:
        raise ConfigError(f'dataset {dataset.name!r} has an invalid nominal_fps {fps}')

    recs = _select_recordings(dataset, sequences, limit)
    samples_of: dict[str, list] = {}
    for s in dataset.samples:
        samples_of.setdefault(s.sequence_id, []).append(s)

    period_ns = max(1, round(1e9 / fps))
    gap_ns = round(gap_s * 1e9)
    hold = gap_fill == 'hold'

    typestore = jazzy_typestore()
    builder = MarkerArrayBuilder.for_rosbags(typestore)
    string_cls = typestore.types[STRING]
    summary = ConversionSummary(out, 0, 0, 0, 0, 0.0)

    merged = {}
    for seq_id, bodies in recs.items():
        bad = [int(b) for b in bodies if not 0 <= int(b) <= MAX_BODY_ID]
        if bad:
            raise DataError(f'sequence {seq_id!r} of dataset {dataset.name!r}: body id {bad[0]} '
                            f'cannot be a marker id (body ids must be 0..{MAX_BODY_ID})')
        stamps, frames = _recording_frames(bodies)
        if stamps.size == 0:
            summary.skipped.append(seq_id)
        else:
            merged[seq_id] = (stamps, frames)
    if not merged:
        raise DataError(f'no sequence with frames to convert in dataset {dataset.name!r}')
    total = sum(len(f) for _, f in merged.values())

    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    try:
        writer = Writer(out, version=9, storage_plugin=plugin)
        writer.set_custom_data('mhstp.dataset', dataset.name)
        writer.set_custom_data('mhstp.gap_s', repr(float(gap_s)))
        writer.set_custom_data('mhstp.gap_fill', gap_fill)
        writer.set_custom_data(CONVENTION_KEY, convention)
        writer.open()
    except (WriterError, OSError) as exc:
        raise DataError(f'cannot create the bag: {exc}', out) from None
    ok = False
    try:
        skel_conn = writer.add_connection(
            topic, MARKER_ARRAY, typestore=typestore,
            offered_qos_profiles=[_rosbags_qos(QosSpec(True, False, SKELETON_DEPTH))])
        n_gt = sum(len(samples_of.get(k, [])) for k in merged)
        gt_conn = writer.add_connection(
            ground_truth_topic, STRING, typestore=typestore,
            offered_qos_profiles=[_rosbags_qos(QosSpec(True, True, max(1, n_gt)))])

        last_ns = [BAG_START_NS]

        def put_frame(stamp: int, bodies: dict[int, np.ndarray], fill: bool) -> None:
            msg = relabel_ids(builder.build(
                stamp, to_source_bodies(bodies, convention, frame_id), frame_id=frame_id,
                fill=fill), convention)
            last_ns[0] = stamp
            writer.write(skel_conn, stamp, typestore.serialize_cdr(msg, MARKER_ARRAY))

        def put_gap(start: int, end: int, before: dict | None, after: dict | None) -> None:
            """Filler frames strictly between ``start`` and ``end``."""
            if not hold:
                return
            mid = start + (end - start) / 2
            for t in range(start + period_ns, end - period_ns // 2, period_ns):
                bodies = before if (t < mid and before is not None) or after is None else after
                if bodies is not None:
                    put_frame(t, bodies, True)
                    summary.n_fill_frames += 1

        bar = tqdm(total=total, unit='frame', desc=f'convert {dataset.name}',
                   disable=(None if progress is None else not progress))
        anchor = BAG_START_NS          # previous real frame (or the bag start)
        previous: dict | None = None   # bodies of the previous real frame
        for seq_id, (stamps, frames) in merged.items():
            first_ns = anchor + period_ns + gap_ns
            offset_ns = int(first_ns - stamps[0])
            put_gap(anchor, first_ns, previous, frames[0])
            bag_ns = stamps + offset_ns
            for sample in samples_of.get(seq_id, []):
                times = sample.skeleton.times
                if sample.start_s is not None:
                    start = round(sample.start_s * 1e9)
                else:
                    start = round(times[0] * 1e9) if len(times) else int(stamps[0])
                if sample.end_s is not None:
                    end = round(sample.end_s * 1e9)
                else:
                    end = round(times[-1] * 1e9) if len(times) else int(stamps[-1])
                gt = GroundTruth(
                    sequence_id=seq_id, label=sample.label, subject=str(sample.subject),
                    instance=str(sample.instance), view=str(sample.view),
                    body=int(sample.skeleton.body),
                    start_s=(start + offset_ns) / 1e9, end_s=(end + offset_ns) / 1e9,
                    sequence_start_s=int(bag_ns[0]) / 1e9,
                    sequence_end_s=int(bag_ns[-1]) / 1e9,
                    time_offset_s=offset_ns / 1e9, offset_ns=offset_ns,
                    dataset=dataset.name)
                writer.write(gt_conn, int(bag_ns[0]) - 1, typestore.serialize_cdr(
                    string_cls(data=gt.to_json()), STRING))
                summary.n_ground_truth += 1
            for stamp, bodies in zip(bag_ns.tolist(), frames, strict=True):
                put_frame(stamp, bodies, False)
            bar.update(len(frames))
            summary.n_sequences += 1
            summary.n_frames += len(frames)
            anchor, previous = int(bag_ns[-1]), frames[-1]
        end_ns = anchor + period_ns + gap_ns
        put_gap(anchor, end_ns, previous, None)
        bar.close()
        summary.duration_s = (last_ns[0] - BAG_START_NS) / 1e9
        writer.close()
        ok = True
    except (WriterError, OSError) as exc:
        raise DataError(f'writing the bag failed: {exc}', out) from None
    finally:
        if not ok:
            try:
                writer.close()
            except Exception:  # noqa: BLE001  (already failing; report the first error)
                pass
            shutil.rmtree(out, ignore_errors=True)
    return summary
