"""Joint-trajectory features: the normalised skeleton resampled to a fixed number of steps.

An MH-STP records *where* and (coarsely, by its segments) *when* a limb moved through the
grid; within a 10-20 cm cell it cannot tell a small wave from a small push, and its time
axis is three or five segments. The trajectory view keeps what the grid throws away: every
joint's position at ``steps`` instants spread evenly over the action, and its velocity
between them. It is classified by its own reducer and classifier and the class scores of
both views are added (late fusion, :class:`mhstp_ros.offline.recognizer.OfflineRecognizer`), so
each view keeps its own reduced space. This view is not in the thesis; docs/offline.md has the
measurements behind it and the inner folds its settings were chosen on.

The instants span the part of the sequence where the motion happens, not its first to
last frame: the frames where the cumulative joint motion reaches ``trim`` and ``1 - trim``
of its total (:func:`motion_span`). The online stage 2 sees a run as the neutral-pose SVM
cut it (shorter, its rest poses removed) while it is trained on whole clips; spread over
first-to-last frame, the same action lands on different instants in the clip and in the
run (docs/offline.md). Anchoring the instants on the motion makes clip and run agree.

Layout of one feature vector (``2 * steps * 20 * 3`` values): positions ``(steps, 20, 3)``
in metres, then velocities ``(steps, 20, 3)`` in metres per motion span times
:data:`VELOCITY_WEIGHT`. Both are taken after the same normalisation as the MH-STP
(location, yaw, size), so they are invariant to where the person stands and which way
they face. The weight puts both halves on a similar spread: across clips a position coordinate
varies by centimetres (most joints hardly move), a velocity by tenths of a metre per span,
so without it the positions would hardly count.

Missing joints: the normalisation first interpolates gaps of up to
``Normalization.bridge`` frames; a joint still missing in some frames takes the nearest
earlier (else later) observed position; a joint the sequence never has (a 15-joint
layout) is 0 everywhere, the same constant for every sequence of that layout.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mhstp_ros.core.normalization import Normalization, normalize
from mhstp_ros.core.skeleton import N_JOINTS
from mhstp_ros.errors import ConfigError

__all__ = ['VELOCITY_WEIGHT', 'MOTION_TRIM', 'fill_gaps', 'resample', 'sample_at',
           'motion_span', 'trajectory_vector', 'n_trajectory_features',
           'normalized_sequences', 'view_rows']

#: Weight of the velocity half of the vector (see the module docstring).
VELOCITY_WEIGHT = 0.1
#: Default fraction of the cumulative motion left out at each end (:func:`motion_span`).
MOTION_TRIM = 0.15


def n_trajectory_features(steps: int) -> int:
    """Length of one trajectory vector for ``steps`` resampling steps."""
    return 2 * int(steps) * N_JOINTS * 3


def fill_gaps(positions: np.ndarray) -> np.ndarray:
    """(F, J, 3) copy with every missing joint position filled along time.

    A frame where a joint is missing (any ``NaN`` coordinate) takes the joint's last
    observed position, or the first one for frames before it; a joint never observed is 0.
    """
    pos = np.array(positions, dtype=np.float64)
    n_frames = pos.shape[0]
    ok = np.isfinite(pos).all(axis=2)                       # (F, J)
    idx = np.where(ok, np.arange(n_frames)[:, None], -1)
    last = np.maximum.accumulate(idx, axis=0)               # last observed frame, -1 if none
    first = np.where(ok.any(axis=0), np.argmax(ok, axis=0), 0)
    src = np.where(last >= 0, last, first[None, :])         # (F, J)
    out = np.take_along_axis(pos, src[..., None], axis=0)
    out[:, ~ok.any(axis=0)] = 0.0
    return out


def sample_at(positions: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(len(t), J, 3) linear interpolation of (F, J, 3) frames at fractional frame indices."""
    pos = np.asarray(positions, dtype=np.float64)
    n_frames = pos.shape[0]
    if n_frames == 1:
        return np.repeat(pos, len(t), axis=0)
    t = np.clip(np.asarray(t, dtype=np.float64), 0.0, n_frames - 1)
    i0 = np.minimum(np.floor(t).astype(np.intp), n_frames - 2)
    w = (t - i0)[:, None, None]
    return pos[i0] * (1.0 - w) + pos[i0 + 1] * w


def resample(positions: np.ndarray, steps: int) -> np.ndarray:
    """(steps, J, 3) frames at evenly spaced instants from the first to the last frame."""
    n_frames = np.asarray(positions).shape[0]
    return sample_at(positions, np.linspace(0.0, n_frames - 1, int(steps)))


def motion_span(normalized: np.ndarray, trim: float = MOTION_TRIM) -> tuple[float, float]:
    """Fractional frame indices where the cumulative motion reaches ``trim`` and ``1 - trim``.

    Motion of frame ``f`` = sum over joints of the distance each moved since frame
    ``f - 1``; its running sum is interpolated linearly between frames. A sequence
    without motion (or ``trim = 0``) spans its first to last frame.
    """
    pos = np.asarray(normalized, dtype=np.float64)
    n_frames = pos.shape[0]
    if not 0.0 <= trim < 0.5:
        raise ConfigError(f'motion trim must be in [0, 0.5), got {trim}')
    if n_frames < 2 or trim == 0.0:
        return 0.0, float(max(n_frames - 1, 0))
    step = np.linalg.norm(np.diff(pos, axis=0), axis=2).sum(axis=1)
    total = float(step.sum())
    if not total > 0.0:
        return 0.0, float(n_frames - 1)
    cum = np.concatenate([[0.0], np.cumsum(step)]) / total
    frames = np.arange(n_frames, dtype=np.float64)
    return float(np.interp(trim, cum, frames)), float(np.interp(1.0 - trim, cum, frames))


def trajectory_vector(normalized: np.ndarray, steps: int,
                      trim: float = MOTION_TRIM) -> np.ndarray:
    """Trajectory vector of one already-normalised, gap-free (F, J, 3) sequence."""
    steps = int(steps)
    a, b = motion_span(normalized, trim)
    pos = sample_at(normalized, np.linspace(a, b, steps))
    vel = np.diff(sample_at(normalized, np.linspace(a, b, steps + 1)), axis=0) * steps
    return np.concatenate([pos.ravel(), VELOCITY_WEIGHT * vel.ravel()])


def view_rows(normalized: Sequence[np.ndarray], vector, width: int) -> np.ndarray:
    """(len(normalized), width) float32 rows ``vector(n)`` of normalised sequences.

    The one loop behind every per-sequence view (trajectory, kinematics, frame matching)
    and the featurizer, which normalises once and hands the same sequences to each view.
    """
    out = np.zeros((len(normalized), int(width)), dtype=np.float32)
    for i, n in enumerate(normalized):
        out[i] = vector(n)
    return out


def normalized_sequences(list_of_positions: Sequence[np.ndarray],
                         normalization: Normalization | None = None,
                         bone_lengths: np.ndarray | None = None, *,
                         normalized: Sequence[np.ndarray] | None = None):
    """Each (F, 20, 3) sequence normalised as the MH-STP and gap-filled (:func:`fill_gaps`).

    ``normalized``: the sequences already normalised with ``normalization`` and
    ``bone_lengths`` (:func:`mhstp_ros.core.mhstp.normalized_sequence`), if the caller has
    them; they are only gap-filled (into copies).

    Raises:
        ValueError: a sequence of the wrong shape or without frames, naming its index.
    """
    for i, positions in enumerate(list_of_positions):
        pos = np.asarray(positions, dtype=np.float64)
        if pos.ndim != 3 or pos.shape[0] == 0 or pos.shape[1:] != (N_JOINTS, 3):
            raise ValueError(f'sequence {i}: positions must have shape (frames >= 1, '
                             f'{N_JOINTS}, 3), got {pos.shape}')
        yield fill_gaps(normalize(pos, normalization, bone_lengths) if normalized is None
                        else normalized[i])
