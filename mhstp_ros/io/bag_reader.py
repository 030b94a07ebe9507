"""Read skeleton bags back: topics and their QoS, raw messages, frames, ground truth.

Pure ``rosbags`` (no rclpy), so evaluation on a bag runs without a ROS installation; the
replay node publishes the raw CDR bytes of :func:`iter_raw_messages` as they are. Every
failure (not a bag, an absent or empty topic, a topic of
another type, a truncated or corrupt bag, a malformed message) is a
:class:`~mhstp_ros.errors.DataError` naming the file.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import apsw  # the sqlite3 storage backend of rosbags: its errors surface when reading
import yaml
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.rosbag2 import Reader, ReaderError
from rosbags.serde import SerdeError

from mhstp_ros.errors import DataError
from mhstp_ros.io.bag_format import (
    GROUND_TRUTH_TOPIC,
    MARKER_ARRAY,
    SKELETON_TOPIC,
    STRING,
    Frame,
    GroundTruth,
    QosSpec,
    SkeletonBag,
    TopicSummary,
    jazzy_typestore,
)
from mhstp_ros.io.marker_conventions import CANONICAL, CONVENTION_KEY, decode_frame
from mhstp_ros.msg_adapters.body_markers import is_fill_frame

__all__ = ['READ_ERRORS', 'bag_convention', 'bag_time_range', 'bag_topics',
           'iter_raw_messages',
           'iter_skeleton_frames', 'read_ground_truth', 'read_skeleton_bag']

#: What opening or reading a damaged bag can raise (rosbags, its sqlite3 backend, the CDR
#: decoder, and the plain errors of a truncated file).
READ_ERRORS: tuple[type[BaseException], ...] = (
    ReaderError, apsw.Error, SerdeError,
    OSError, ValueError, KeyError, IndexError, AssertionError, EOFError, struct.error)


def _open_reader(path: Path) -> Any:
    if not path.exists():
        raise DataError('no such bag', path)
    try:
        reader = Reader(path)
        reader.open()
    except FileNotFoundError:
        raise DataError('not a rosbag2 bag (no metadata.yaml)', path) from None
    except READ_ERRORS as exc:
        raise DataError(f'not a readable rosbag2 bag (damaged or truncated?): {exc}',
                        path) from None
    return reader


def _default_qos(topic: str) -> QosSpec:
    return QosSpec(True, topic == GROUND_TRUTH_TOPIC, 1 if topic == GROUND_TRUTH_TOPIC else 10)


def _qos_of(conn: Any) -> QosSpec:
    profiles = getattr(conn.ext, 'offered_qos_profiles', None) or []
    if not profiles:
        return _default_qos(conn.topic)
    q = profiles[0]
    return QosSpec(reliable=q.reliability != QosReliability.BEST_EFFORT,
                   transient_local=q.durability == QosDurability.TRANSIENT_LOCAL,
                   depth=max(1, int(q.depth or 1)))


def bag_topics(path: str | Path) -> list[TopicSummary]:
    """Topics of a bag with type, message count and recorded QoS (default when absent)."""
    path = Path(path)
    reader = _open_reader(path)
    try:
        out = []
        for name, info in sorted(reader.topics.items()):
            conn = info.connections[0]
            out.append(TopicSummary(name, info.msgtype or conn.msgtype, info.msgcount,
                                    _qos_of(conn)))
        return out
    finally:
        reader.close()


def bag_convention(path: str | Path) -> str:
    """The skeleton convention a bag was written in (``'canonical'`` when not recorded).

    Read from the ``custom_data`` of the bag's ``metadata.yaml`` (rosbags has no public
    accessor for it); see :mod:`mhstp_ros.io.marker_conventions`. Bags of other tools,
    without the key, are read as canonical.
    """
    path = Path(path)
    try:
        info = yaml.safe_load((path / 'metadata.yaml').read_text())
        custom = info['rosbag2_bagfile_information'].get('custom_data') or {}
    except FileNotFoundError:
        raise DataError('not a rosbag2 bag (no metadata.yaml)', path) from None
    except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError) as exc:
        raise DataError(f'unreadable bag metadata: {exc}', path) from None
    return str(custom.get(CONVENTION_KEY, CANONICAL))


def _connections(reader: Any, path: Path, topics: Iterable[str]) -> list:
    wanted = list(topics)
    conns = [c for c in reader.connections if c.topic in wanted]
    absent = sorted(set(wanted) - {c.topic for c in conns})
    if absent:
        available = sorted({c.topic for c in reader.connections})
        raise DataError(f'topic(s) {absent} not in the bag (it has {available})', path)
    return conns


def iter_raw_messages(path: str | Path, topics: Iterable[str], *,
                      start_ns: int | None = None) -> Iterator[tuple[str, int, bytes]]:
    """Yield ``(topic, t_ns, raw_cdr)`` of the given topics in bag time order.

    Raises:
        DataError: not a bag, a topic the bag does not have, or a damaged bag.
    """
    path = Path(path)
    reader = _open_reader(path)
    try:
        conns = _connections(reader, path, topics)
        if not conns:
            raise DataError('no topic selected', path)
        try:
            for conn, t_ns, raw in reader.messages(connections=conns, start=start_ns):
                yield conn.topic, int(t_ns), bytes(raw)
        except READ_ERRORS as exc:
            raise DataError(f'damaged bag (truncated or corrupt): {exc}', path) from None
    finally:
        try:
            reader.close()
        except Exception:  # noqa: BLE001  (closing a damaged bag; the read error matters)
            pass


def bag_time_range(path: str | Path) -> tuple[int, int]:
    """(first, last) message time of a bag in ns."""
    path = Path(path)
    reader = _open_reader(path)
    try:
        if reader.message_count == 0:
            raise DataError('the bag has no messages', path)
        return int(reader.start_time), int(reader.end_time) - 1
    finally:
        reader.close()


def iter_skeleton_frames(path: str | Path, topic: str = SKELETON_TOPIC) -> Iterator[Frame]:
    """Stream the frames of a skeleton topic (see :func:`read_skeleton_bag`)."""
    path = Path(path)
    typestore = jazzy_typestore()
    summaries = {t.name: t for t in bag_topics(path)}
    if topic not in summaries:
        raise DataError(f'topic {topic!r} not in the bag (it has {sorted(summaries)})', path)
    if summaries[topic].msgtype != MARKER_ARRAY:
        raise DataError(f'topic {topic!r} has type {summaries[topic].msgtype}, '
                        f'expected {MARKER_ARRAY}', path)
    if summaries[topic].count == 0:
        raise DataError(f'topic {topic!r} has no messages', path)
    convention = bag_convention(path)
    n = 0
    for _, t_ns, raw in iter_raw_messages(path, [topic]):
        n += 1
        try:
            msg = typestore.deserialize_cdr(raw, MARKER_ARRAY)
        except READ_ERRORS as exc:
            raise DataError(f'{topic} message {n} cannot be decoded: {exc}', path) from None
        try:
            stamp, bodies = decode_frame(msg, convention)
        except DataError as exc:
            raise DataError(f'{topic} message {n}: {exc.reason}', path) from None
        yield Frame(t_ns if stamp is None else stamp, bodies, is_fill_frame(msg))
    if n == 0:
        raise DataError(f'topic {topic!r} has no messages', path)


def read_ground_truth(path: str | Path,
                      topic: str = GROUND_TRUTH_TOPIC) -> list[GroundTruth]:
    """The ground truth of a converted bag (empty list when the bag has no such topic)."""
    path = Path(path)
    summaries = {t.name: t for t in bag_topics(path)}
    if topic not in summaries:
        return []
    if summaries[topic].msgtype != STRING:
        raise DataError(f'topic {topic!r} has type {summaries[topic].msgtype}, '
                        f'expected {STRING}', path)
    typestore = jazzy_typestore()
    out = []
    for n, (_, _, raw) in enumerate(iter_raw_messages(path, [topic]), start=1):
        try:
            text = typestore.deserialize_cdr(raw, STRING).data
        except READ_ERRORS as exc:
            raise DataError(f'{topic} message {n} cannot be decoded: {exc}', path) from None
        try:
            out.append(GroundTruth.from_json(text))
        except ValueError as exc:
            raise DataError(f'{topic} message {n}: {exc}', path) from None
    return out


def read_skeleton_bag(path: str | Path, topic: str = SKELETON_TOPIC, *,
                      ground_truth_topic: str = GROUND_TRUTH_TOPIC) -> SkeletonBag:
    """Read every frame of a skeleton topic and the ground truth of a bag.

    Frames keep the bag's stamps (``header.stamp``; the bag time for an empty message)
    and ``{body: (20, 3)}`` float64 canonical positions, ``NaN`` for missing joints, in
    whichever convention the bag was written (:func:`bag_convention`).

    Raises:
        DataError: naming the file, for a path that is not a bag, an absent or empty topic,
            a topic of another type, a truncated/corrupt bag or a malformed message.
    """
    path = Path(path)
    frames = list(iter_skeleton_frames(path, topic))
    return SkeletonBag(path, topic, frames, read_ground_truth(path, ground_truth_topic))
