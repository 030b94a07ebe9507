"""Canonical skeleton model: joint names, kinematic tree and the sequence type.

Every source (dataset loader, skeleton-csv reader, ROS driver adapter) converts its data
into this one representation, so the rest of the pipeline never sees a source-specific
joint order, unit or axis convention.

Coordinate convention (internal frame, REP-103-like, right-handed, metres):

* ``x`` forward: away from the sensor along its optical axis (the Kinect ``+z`` depth axis);
* ``y`` left: to the sensor's left as seen from behind the sensor (Kinect ``+x``);
* ``z`` up (Kinect ``+y``).

A person facing the sensor therefore faces ``-x``; their own left side is at ``-y``.
Missing joints are ``NaN`` (never zero).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

#: Kinect v1 joint names in the order of the skeleton-csv contract (Kinect SDK order).
JOINTS: tuple[str, ...] = (
    'hip_center', 'spine', 'shoulder_center', 'head',
    'shoulder_left', 'elbow_left', 'wrist_left', 'hand_left',
    'shoulder_right', 'elbow_right', 'wrist_right', 'hand_right',
    'hip_left', 'knee_left', 'ankle_left', 'foot_left',
    'hip_right', 'knee_right', 'ankle_right', 'foot_right',
)
N_JOINTS = len(JOINTS)
JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(JOINTS)}

#: OpenNI / NiTE 15-joint names mapped onto canonical names (skeleton-csv contract).
NITE_TO_CANONICAL: dict[str, str] = {
    'head': 'head', 'neck': 'shoulder_center', 'torso': 'spine',
    'left_shoulder': 'shoulder_left', 'left_elbow': 'elbow_left', 'left_hand': 'hand_left',
    'right_shoulder': 'shoulder_right', 'right_elbow': 'elbow_right',
    'right_hand': 'hand_right',
    'left_hip': 'hip_left', 'left_knee': 'knee_left', 'left_foot': 'foot_left',
    'right_hip': 'hip_right', 'right_knee': 'knee_right', 'right_foot': 'foot_right',
}

#: Bones as (parent, child) pairs of the kinematic tree rooted at ``hip_center``,
#: listed parents-first so a single pass can walk the tree from the root.
BONES: tuple[tuple[str, str], ...] = (
    ('hip_center', 'spine'),            # lower back
    ('spine', 'shoulder_center'),       # high back
    ('shoulder_center', 'head'),        # neck
    ('shoulder_center', 'shoulder_left'),
    ('shoulder_left', 'elbow_left'),
    ('elbow_left', 'wrist_left'),
    ('wrist_left', 'hand_left'),
    ('shoulder_center', 'shoulder_right'),
    ('shoulder_right', 'elbow_right'),
    ('elbow_right', 'wrist_right'),
    ('wrist_right', 'hand_right'),
    ('hip_center', 'hip_left'),
    ('hip_left', 'knee_left'),
    ('knee_left', 'ankle_left'),
    ('ankle_left', 'foot_left'),
    ('hip_center', 'hip_right'),
    ('hip_right', 'knee_right'),
    ('knee_right', 'ankle_right'),
    ('ankle_right', 'foot_right'),
)
#: Bones as index pairs into :data:`JOINTS`, shape (n_bones, 2).
BONE_INDEX = np.array([[JOINT_INDEX[a], JOINT_INDEX[b]] for a, b in BONES], dtype=np.intp)
#: Parent joint index of every joint (-1 for the root).
PARENT = np.full(N_JOINTS, -1, dtype=np.intp)
for _a, _b in BONE_INDEX:
    PARENT[_b] = _a


def natural_key(text: str) -> tuple:
    """Sort key ordering embedded integers numerically: ``'s2'`` before ``'s10'``."""
    return tuple((0, int(p), '') if p.isdigit() else (1, 0, p.lower())
                 for p in re.split(r'(\d+)', str(text)) if p)


@dataclass
class SkeletonSequence:
    """The joint positions of one tracked body over time.

    Attributes:
        times: (F,) timestamps in seconds, non-decreasing.
        positions: (F, 20, 3) joint positions in metres in the internal frame (see the module
            docstring), in :data:`JOINTS` order; ``NaN`` where a joint is missing.
        confidence: optional (F, 20) tracking confidence in [0, 1]; ``NaN`` if unknown.
        body: integer id of the tracked person within its recording.
    """

    times: np.ndarray
    positions: np.ndarray
    confidence: np.ndarray | None = None
    body: int = 0

    def __post_init__(self) -> None:
        self.times = np.asarray(self.times, dtype=np.float64)
        self.positions = np.asarray(self.positions, dtype=np.float64)
        if self.positions.ndim != 3 or self.positions.shape[1:] != (N_JOINTS, 3):
            raise ValueError(
                f'positions must have shape (frames, {N_JOINTS}, 3), got {self.positions.shape}')
        if self.times.shape != (self.positions.shape[0],):
            raise ValueError(
                f'times must have shape ({self.positions.shape[0]},), got {self.times.shape}')
        if self.times.size > 1 and np.any(np.diff(self.times) < 0):
            raise ValueError('times must be non-decreasing')
        if self.confidence is not None:
            self.confidence = np.asarray(self.confidence, dtype=np.float64)
            if self.confidence.shape != self.positions.shape[:2]:
                raise ValueError(
                    f'confidence must have shape {self.positions.shape[:2]}, '
                    f'got {self.confidence.shape}')

    def __len__(self) -> int:
        return int(self.times.shape[0])

    @property
    def joint_mask(self) -> np.ndarray:
        """(20,) bool: joints observed in at least one frame (the source's joint layout)."""
        return np.any(np.isfinite(self.positions).all(axis=2), axis=0)

    def crop(self, start_s: float | None = None, end_s: float | None = None) -> SkeletonSequence:
        """Frames with ``start_s <= time <= end_s`` (open ends when ``None``)."""
        keep = np.ones(len(self), dtype=bool)
        if start_s is not None:
            keep &= self.times >= start_s
        if end_s is not None:
            keep &= self.times <= end_s
        conf = None if self.confidence is None else self.confidence[keep]
        return SkeletonSequence(self.times[keep], self.positions[keep], conf, self.body)


@dataclass
class Sample:
    """One labelled action instance, the unit of training and offline evaluation.

    ``skeleton`` is the whole recorded sequence of the acting body; for a continuous
    stream (several actions in one recording) ``start_s``/``end_s`` give the action's
    interval and :meth:`segment` crops it. For a pre-segmented dataset both are ``None``.
    An action point (skeleton-csv ``start_s = end_s``) has equal ``start_s`` and ``end_s``;
    a repetition whose extent was estimated from its point
    (:func:`mhstp_ros.online.action_points.repetition_samples`) keeps the point in
    ``point_s`` and has the estimated extent as ``start_s``/``end_s``.
    """

    sequence_id: str
    label: str
    skeleton: SkeletonSequence
    subject: str = ''
    instance: str = ''
    view: str = ''
    start_s: float | None = None
    end_s: float | None = None
    point_s: float | None = None

    def segment(self) -> SkeletonSequence:
        """The frames of the action itself."""
        if self.start_s is None and self.end_s is None:
            return self.skeleton
        return self.skeleton.crop(self.start_s, self.end_s)


@dataclass
class Dataset:
    """A named collection of samples, as returned by every loader.

    ``recordings`` maps a sequence id to all bodies of that recording (for continuous
    stream evaluation and bag conversion); ``samples`` are the labelled action instances.
    ``excluded`` maps the id of every sequence a loader left out to the reason (for example
    a recording without a single valid frame), so nothing is dropped silently.
    """

    name: str
    samples: list[Sample]
    recordings: dict[str, dict[int, SkeletonSequence]] = field(default_factory=dict)
    nominal_fps: float = 30.0
    excluded: dict[str, str] = field(default_factory=dict)

    @property
    def labels(self) -> list[str]:
        """Sorted distinct action labels."""
        return sorted({s.label for s in self.samples})

    @property
    def subjects(self) -> list[str]:
        """Distinct subject ids in natural order ('2' before '10')."""
        return sorted({s.subject for s in self.samples}, key=natural_key)
