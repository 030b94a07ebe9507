"""Skeleton normalisation: location, rotation about the vertical axis, and size (thesis 5.2.4.1).

All functions take joint positions of shape (F, 20, 3) in the internal frame (x forward away
from the sensor, y left, z up, metres, ``NaN`` = missing joint; see :mod:`mhstp_ros.core.skeleton`)
and return a new array of the same shape. Missing joints stay ``NaN``: nothing is zero-filled.

* Gaps (first, :func:`bridge_gaps`): a joint missing for at most ``bridge`` consecutive
  frames (15 by default, 0.5 s at 30 fps) between two frames where it is tracked is
  interpolated linearly between them. Trackers drop single joints for a few frames all the
  time (occlusion, a leg behind furniture); without this each dropout removes the joint and
  the bones below it from the size-normalised skeleton for those frames, and the motion
  history sees points vanish and reappear, which the classifiers read as motion. The
  skeleton-csv contract audit (``scripts/contract_audit/run.py``, docs/datasets.md) checks
  this on real data with joints dropped at random. Longer gaps and joints never tracked
  stay missing.

* Location: subtract the hip centre, i.e. the ``hip_center`` joint or, where it is missing
  (OpenNI/NiTE 15-joint data), the midpoint of ``hip_left``/``hip_right``. Per-frame centring is
  the default; ``'first_frame'`` and ``'mean'`` centre on one point for the whole sequence.
  Frames without any hip information borrow the centre of the nearest frame that has one.
* Rotation: rotate about the vertical axis so that the body faces :data:`TARGET_YAW` (``-x``,
  towards the sensor). The facing direction per frame is one of the three methods of thesis
  5.2.4.1 (``facing_method`` 1, 2, 3, see :func:`facing_vectors`); the yaw applied is a robust
  average over the sequence (default), the first valid frame's yaw, or none.
* Size: rescale every bone to a reference length walking the kinematic tree from the root,
  keeping each bone's direction (:func:`normalize_size`). Reference lengths are learned from
  training data (:func:`learn_bone_lengths`) or the thesis' Table 7
  (:data:`THESIS_BONE_LENGTHS`).

Layouts with missing joints (15-joint NiTE data lacks ``hip_center``, wrists and ankles):
a joint whose parent is missing hangs off its *nearest present ancestor* (the ``hand`` of
NiTE data off the ``elbow``); the ancestor of ``hip_center``'s children when ``hip_center``
itself is missing is the hip midpoint (the walk's anchor). A joint with no present ancestor
and no anchor is left unchanged.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mhstp_ros.core.skeleton import BONES, JOINT_INDEX, N_JOINTS, PARENT
from mhstp_ros.errors import ConfigError

#: Yaw (radians, atan2(y, x)) of the direction every normalised body faces: ``-x``.
TARGET_YAW = np.pi

_HC = JOINT_INDEX['hip_center']
_SC = JOINT_INDEX['shoulder_center']
_HL, _HR = JOINT_INDEX['hip_left'], JOINT_INDEX['hip_right']
_SL, _SR = JOINT_INDEX['shoulder_left'], JOINT_INDEX['shoulder_right']

#: Average limb lengths in metres of thesis Table 7, in :data:`~mhstp_ros.core.skeleton.BONES`
#: order. Note they do not match where MSR Action 3D / UTD-MHAD put their joints (e.g. the thesis'
#: 0.08 m lower back vs ~0.05-0.25 m in the data), hence the learned default.
THESIS_BONE_LENGTHS = np.array([
    0.08,  # lower back  hip_center-spine
    0.36,  # high back   spine-shoulder_center
    0.20,  # neck        shoulder_center-head
    0.21, 0.27, 0.25, 0.09,  # left shoulder, upper arm, lower arm, hand
    0.21, 0.26, 0.25, 0.09,  # right shoulder, upper arm, lower arm, hand
    0.11, 0.49, 0.36, 0.09,  # left hip, upper leg, lower leg, foot
    0.11, 0.49, 0.36, 0.09,  # right hip, upper leg, lower leg, foot
])
assert THESIS_BONE_LENGTHS.shape == (len(BONES),)

#: Index of the bone that ends at each joint (-1 for the root).
BONE_OF_CHILD = np.full(N_JOINTS, -1, dtype=np.intp)
for _i, (_a, _b) in enumerate(BONES):
    BONE_OF_CHILD[JOINT_INDEX[_b]] = _i

#: Default longest run of frames over which a missing joint is interpolated.
BRIDGE_FRAMES = 15

LOCATION_MODES = ('per_frame', 'first_frame', 'mean', 'none')
YAW_MODES = ('robust', 'first', 'none')
SIZE_MODES = ('learned', 'thesis', 'none')
FACING_METHODS = (1, 2, 3)


@dataclass(frozen=True)
class Normalization:
    """Which normalisations to apply (each switchable).

    The defaults make the features independent of where the person stands, which way they
    face and how tall they are (a care robot sees people from any side); docs/mhstp.md
    says what each choice costs or gains on the datasets.

    Attributes:
        location: ``'per_frame'`` | ``'first_frame'`` | ``'mean'`` | ``'none'``.
        yaw: ``'robust'`` (robust average over the sequence) | ``'first'`` | ``'none'``.
        facing_method: 1, 2 or 3 (thesis 5.2.4.1, see :func:`facing_vectors`).
        size: ``'learned'`` (needs ``bone_lengths``; falls back to the thesis lengths when
            none are given) | ``'thesis'`` | ``'none'``.
        bridge: longest run of frames a missing joint is interpolated over
            (:func:`bridge_gaps`; 0 = off). The streaming MH-STP holds the joint's last
            position for as many frames instead (it cannot see the frame after the gap).
    """

    location: str = 'per_frame'
    yaw: str = 'robust'
    facing_method: int = 1
    size: str = 'learned'
    bridge: int = BRIDGE_FRAMES

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first invalid field."""
        for name, allowed in (('location', LOCATION_MODES), ('yaw', YAW_MODES),
                              ('facing_method', FACING_METHODS), ('size', SIZE_MODES)):
            if getattr(self, name) not in allowed:
                raise ConfigError(
                    f'normalization {name}={getattr(self, name)!r} is not one of {allowed}')
        if isinstance(self.bridge, bool) or not isinstance(self.bridge, (int, np.integer)) \
                or self.bridge < 0:
            raise ConfigError(f'normalization bridge={self.bridge!r} must be an integer >= 0')


def _check_positions(positions: np.ndarray) -> np.ndarray:
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[1:] != (N_JOINTS, 3):
        raise ValueError(f'positions must have shape (frames, {N_JOINTS}, 3), got {pos.shape}')
    return pos


def hip_centers(positions: np.ndarray) -> np.ndarray:
    """(F, 3) hip centre per frame: ``hip_center``, else the hip midpoint, else ``NaN``."""
    pos = _check_positions(positions)
    centre = pos[:, _HC].copy()
    mid = 0.5 * (pos[:, _HL] + pos[:, _HR])
    missing = ~np.isfinite(centre).all(axis=1)
    centre[missing] = mid[missing]
    return centre


def _fill_nearest(values: np.ndarray) -> np.ndarray:
    """Fill rows that are not finite with the nearest finite row (earlier one on ties)."""
    ok = np.isfinite(values).all(axis=1)
    if ok.all() or not ok.any():
        return values
    idx = np.flatnonzero(ok)
    frames = np.arange(values.shape[0])
    pos = np.clip(np.searchsorted(idx, frames), 1, idx.size - 1) if idx.size > 1 else None
    if pos is None:
        return np.broadcast_to(values[idx[0]], values.shape).copy()
    left, right = idx[pos - 1], idx[pos]
    nearest = np.where(np.abs(frames - left) <= np.abs(right - frames), left, right)
    nearest = np.where(frames <= idx[0], idx[0], np.where(frames >= idx[-1], idx[-1], nearest))
    return values[nearest]


def normalize_location(positions: np.ndarray, mode: str = 'per_frame') -> np.ndarray:
    """Translate so the hip centre is at the origin (``mode`` in :data:`LOCATION_MODES`)."""
    pos = _check_positions(positions)
    if mode == 'none' or pos.shape[0] == 0:
        return pos.copy()
    centre = hip_centers(pos)
    if not np.isfinite(centre).any():
        return pos.copy()
    if mode == 'per_frame':
        offset = _fill_nearest(centre)
    elif mode == 'first_frame':
        offset = centre[np.flatnonzero(np.isfinite(centre).all(axis=1))[0]][None]
    elif mode == 'mean':
        offset = np.nanmean(centre, axis=0)[None]
    else:
        raise ConfigError(f'location mode {mode!r} is not one of {LOCATION_MODES}')
    return pos - offset[:, None, :]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (np.cross has a large per-call overhead)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def facing_vectors(positions: np.ndarray, method: int = 1) -> np.ndarray:
    """(F, 3) direction the body faces per frame (not unit length; ``NaN`` where unknown).

    Methods of thesis 5.2.4.1:
    1. normal of the plane neck (``shoulder_center``) / left hip / right hip (default);
    2. normal of the plane lower back (``hip_center``, or the hip midpoint) / left shoulder /
       right shoulder;
    3. normal of the least-squares plane through both hips and both shoulders.
    The sign is chosen so the normal points to the body's front (left x up).
    """
    pos = _check_positions(positions)
    if method == 1:
        a = pos[:, _HL] - pos[:, _SC]
        b = pos[:, _HR] - pos[:, _SC]
        return _cross(b, a)
    if method == 2:
        root = hip_centers(pos)
        a = pos[:, _SL] - root
        b = pos[:, _SR] - root
        return _cross(a, b)
    if method == 3:
        quad = pos[:, [_HL, _HR, _SL, _SR]]
        out = np.full((pos.shape[0], 3), np.nan)
        ok = np.isfinite(quad).all(axis=(1, 2))
        if ok.any():
            q = quad[ok] - quad[ok].mean(axis=1, keepdims=True)
            normal = np.linalg.svd(q)[2][:, 2]  # right singular vector of the smallest value
            left = (quad[ok, 0] - quad[ok, 1]) + (quad[ok, 2] - quad[ok, 3])
            front = _cross(left, np.array([0.0, 0.0, 1.0]))
            sign = np.where(np.einsum('ij,ij->i', normal, front) < 0, -1.0, 1.0)
            out[ok] = normal * sign[:, None]
        return out
    raise ConfigError(f'facing_method {method!r} is not one of {FACING_METHODS}')


def frame_yaws(positions: np.ndarray, method: int = 1) -> np.ndarray:
    """(F,) facing yaw per frame, radians ``atan2(y, x)``; ``NaN`` where unknown or vertical."""
    f = facing_vectors(positions, method)
    horiz = np.hypot(f[:, 0], f[:, 1])
    yaw = np.arctan2(f[:, 1], f[:, 0])
    yaw[~(horiz > 1e-9)] = np.nan
    return yaw


#: Width of the histogram bins of :func:`robust_yaw` and the trimming half-width.
YAW_BINS = 36
YAW_TRIM = np.deg2rad(45.0)
_SMOOTH = (np.arange(YAW_BINS)[:, None] + np.arange(-1, 2)) % YAW_BINS
_W = int(round(YAW_TRIM / (2 * np.pi) * YAW_BINS))
_TRIM = (np.arange(YAW_BINS)[:, None] + np.arange(-_W, _W + 1)) % YAW_BINS


def yaw_histogram(yaws: np.ndarray) -> np.ndarray:
    """(YAW_BINS, 3) per-bin [count, sum cos, sum sin] of the finite yaws (mergeable state)."""
    yaws = np.asarray(yaws, dtype=np.float64)
    yaws = yaws[np.isfinite(yaws)]
    b = np.floor((yaws + np.pi) / (2 * np.pi) * YAW_BINS).astype(np.intp) % YAW_BINS
    hist = np.zeros((YAW_BINS, 3))
    hist[:, 0] = np.bincount(b, minlength=YAW_BINS)
    hist[:, 1] = np.bincount(b, weights=np.cos(yaws), minlength=YAW_BINS)
    hist[:, 2] = np.bincount(b, weights=np.sin(yaws), minlength=YAW_BINS)
    return hist


def yaw_from_histogram(hist: np.ndarray) -> float:
    """Robust average yaw: circular mean of the bins within 45 deg of the (smoothed) mode bin.

    The mode is found on counts smoothed over +-1 bin, so garbage first frames and a minority
    of flipped frames do not move the estimate. ``NaN`` when the histogram is empty.
    """
    counts = hist[:, 0]
    smooth = counts[_SMOOTH].sum(axis=1)
    mode = int(np.argmax(smooth))
    if smooth[mode] <= 0:
        return float('nan')
    sel = _TRIM[mode]
    c, s = hist[sel, 1].sum(), hist[sel, 2].sum()
    return float(np.arctan2(s, c))


def yaws_from_histograms(hists: np.ndarray) -> np.ndarray:
    """(n,) :func:`yaw_from_histogram` of each of (n, YAW_BINS, 3) histograms, vectorised.

    The same sums in the same order as the one-histogram form, so the values are equal.
    """
    hists = np.asarray(hists, dtype=np.float64)
    smooth = hists[:, _SMOOTH, 0].sum(axis=2)
    mode = np.argmax(smooth, axis=1)
    sel = _TRIM[mode]
    c = np.take_along_axis(hists[:, :, 1], sel, axis=1).sum(axis=1)
    s = np.take_along_axis(hists[:, :, 2], sel, axis=1).sum(axis=1)
    est = np.arctan2(s, c)
    est[~(np.take_along_axis(smooth, mode[:, None], axis=1)[:, 0] > 0)] = np.nan
    return est


def robust_yaw(yaws: np.ndarray) -> float:
    """Robust average of per-frame yaws (see :func:`yaw_from_histogram`); ``NaN`` if none."""
    return yaw_from_histogram(yaw_histogram(yaws))


def rotate_yaw(positions: np.ndarray, angle: float) -> np.ndarray:
    """Rotate all points by ``angle`` radians about the vertical axis through the origin."""
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return positions @ rot.T


def normalize_rotation(positions: np.ndarray, mode: str = 'robust',
                       method: int = 1) -> np.ndarray:
    """Rotate about the vertical axis (through the origin) so the body faces ``-x``.

    ``mode``: ``'robust'`` (robust average of the per-frame yaws, default), ``'first'`` (first
    frame with a known facing direction) or ``'none'``. Call after location normalisation so
    the rotation axis passes through the hip centre. Unknown facing everywhere: unchanged.
    """
    pos = _check_positions(positions)
    if mode == 'none':
        return pos.copy()
    yaws = frame_yaws(pos, method)
    if mode == 'robust':
        yaw = robust_yaw(yaws)
    elif mode == 'first':
        ok = np.flatnonzero(np.isfinite(yaws))
        yaw = float(yaws[ok[0]]) if ok.size else float('nan')
    else:
        raise ConfigError(f'yaw mode {mode!r} is not one of {YAW_MODES}')
    if not np.isfinite(yaw):
        return pos.copy()
    return rotate_yaw(pos, TARGET_YAW - yaw)


def nearest_present_ancestors(present: np.ndarray) -> np.ndarray:
    """(20,) index of each joint's nearest present ancestor (-1 if none) given a (20,) mask."""
    anc = np.full(N_JOINTS, -1, dtype=np.intp)
    for j in range(N_JOINTS):
        p = PARENT[j]
        while p >= 0 and not present[p]:
            p = PARENT[p]
        anc[j] = p
    return anc


def _path_bones(ancestor: int, joint: int) -> list[int]:
    """Bone indices on the tree path from ``ancestor`` (exclusive) down to ``joint``."""
    bones = []
    j = joint
    while j != ancestor and j >= 0:
        bones.append(int(BONE_OF_CHILD[j]))
        j = PARENT[j]
    return bones[::-1]


def effective_length(reference: np.ndarray, ancestor: int, joint: int) -> float:
    """Reference length of the segment ``ancestor -> joint`` (they need not be adjacent).

    The sum of the reference lengths on the path, except when every intermediate bone is
    ``NaN`` in ``reference`` (lengths learned on a layout that lacks the intermediate joints
    store the direct distance at the last bone, see :func:`learn_bone_lengths`). ``NaN`` when
    nothing is known.
    """
    path = _path_bones(ancestor, joint)
    ref = reference[path]
    if len(path) > 1 and np.all(np.isnan(ref[:-1])):
        return float(ref[-1])
    return float(ref.sum())


def _edges(present: np.ndarray) -> list[tuple[int, int]]:
    """(ancestor, joint) pairs walked by the size normalisation, parents first.

    ``ancestor`` is -2 for ``hip_center``'s children when ``hip_center`` is absent (anchor =
    hip midpoint).
    """
    anc = nearest_present_ancestors(present)
    edges = []
    for _, child in BONES:  # parents-first order
        j = JOINT_INDEX[child]
        if not present[j]:
            continue
        a = anc[j]
        if a < 0 and not present[_HC] and j in (JOINT_INDEX['spine'], _HL, _HR):
            a = -2
        if a == -1:
            continue
        edges.append((int(a), j))
    return edges


def learn_bone_lengths(list_of_positions: Sequence[np.ndarray]) -> np.ndarray:
    """(n_bones,) robust (median) reference lengths in metres from training sequences.

    For each bone (parent, child) the median over all frames of all sequences of the distance
    from the child to its nearest present ancestor, for layouts where that ancestor is the
    parent itself. On a layout that lacks the parent (15-joint data: no wrists) the median
    direct distance to the nearest present ancestor is stored at the child's bone and the
    intermediate bones stay ``NaN`` (see :func:`effective_length`). ``NaN`` for bones never
    observed. Zero-length measurements (frozen/duplicated joints) are ignored.

    When the training set mixes layouts (e.g. 20- and 15-joint sequences), a bone measured
    to its real parent somewhere uses only those measurements: the 15-joint elbow-hand
    distance is stored at the hand's bone only when no sequence has wrists, instead of being
    averaged with the wrist-hand lengths it does not measure.
    """
    direct: list[list[np.ndarray]] = [[] for _ in BONES]
    skipping: list[list[np.ndarray]] = [[] for _ in BONES]
    for positions in list_of_positions:
        pos = _check_positions(positions)
        present = np.isfinite(pos).all(axis=2).any(axis=0)
        for a, j in _edges(present):
            start = 0.5 * (pos[:, _HL] + pos[:, _HR]) if a == -2 else pos[:, a]
            d = np.linalg.norm(pos[:, j] - start, axis=1)
            d = d[np.isfinite(d) & (d > 1e-6)]
            (direct if a == PARENT[j] else skipping)[BONE_OF_CHILD[j]].append(d)
    out = np.full(len(BONES), np.nan)
    for i in range(len(BONES)):
        for parts in (direct[i], skipping[i]):
            values = np.concatenate(parts) if parts else np.zeros(0)
            if values.size:
                out[i] = float(np.median(values))
                break
    return out


class SizeNormalizer:
    """Precomputed size normalisation for one joint layout (see :func:`normalize_size`).

    The tree walk ``new[child] = new[anc] + L * unit(old[child] - old[anc])`` is evaluated
    in closed form: every joint is its chain's top (the root, the hip-midpoint anchor, or a
    present joint without present ancestor, which does not move) plus the sum of the rescaled
    edge vectors on its path, i.e. one ``(J, E) @ (F, E, 3)`` product for all frames.

    Args:
        present: (20,) bool mask of the layout's joints.
        reference: (n_bones,) reference lengths in metres (``NaN`` = keep that bone's length).
    """

    def __init__(self, present: np.ndarray, reference: np.ndarray):
        reference = np.asarray(reference, dtype=np.float64)
        if reference.shape != (len(BONES),):
            raise ValueError(f'reference bone lengths must have shape ({len(BONES)},), '
                             f'got {reference.shape}')
        present = np.asarray(present, dtype=bool)
        edges = _edges(present)
        self.start = np.array([a for a, _ in edges], dtype=np.intp)  # -2 = hip midpoint
        self.end = np.array([j for _, j in edges], dtype=np.intp)
        self.length = np.array([effective_length(reference, _HC if a == -2 else a, j)
                                for a, j in edges], dtype=np.float64)
        edge_of = {j: e for e, (_, j) in enumerate(edges)}
        n_edges = len(edges)
        self.paths = np.zeros((N_JOINTS, n_edges))
        self.top = np.arange(N_JOINTS, dtype=np.intp)  # -2 = anchor
        for j in range(N_JOINTS):
            k = j
            while k in edge_of:
                e = edge_of[k]
                self.paths[j, e] = 1.0
                k = int(self.start[e])
            self.top[j] = k
        self.moved = np.flatnonzero(self.paths.any(axis=1))
        # precomputed for __call__: index N_JOINTS of the extended array is the hip midpoint
        self._start = np.where(self.start == -2, N_JOINTS, self.start)
        self._top = np.where(self.top == -2, N_JOINTS, self.top)[self.moved]
        self._paths = self.paths[self.moved]
        self._known = np.isfinite(self.length)
        self._length = np.where(self._known, self.length, 1.0)

    def __call__(self, positions: np.ndarray) -> np.ndarray:
        """(F, 20, 3) size-normalised copy of ``positions`` (same layout)."""
        pos = np.asarray(positions, dtype=np.float64)
        if self.moved.size == 0:
            return pos.copy()
        ext = np.empty((pos.shape[0], N_JOINTS + 1, 3))
        ext[:, :N_JOINTS] = pos
        ext[:, N_JOINTS] = 0.5 * (pos[:, _HL] + pos[:, _HR])
        vec = ext[:, self.end] - ext[:, self._start]
        norm = np.sqrt(np.einsum('fec,fec->fe', vec, vec))
        factor = np.ones_like(norm)
        np.divide(self._length, norm, out=factor, where=(norm > 1e-9) & self._known)
        out = pos.copy()
        out[:, self.moved] = ext[:, self._top] + self._paths @ (vec * factor[..., None])
        return out


def normalize_size(positions: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Rescale every bone to its reference length, keeping bone directions (thesis 5.2.4.1).

    Walks the tree from the root: ``new[child] = new[anc] + L * unit(old[child] - old[anc])``
    where ``anc`` is the nearest present ancestor (of the sequence's layout) and ``L`` its
    :func:`effective_length`. The root (``hip_center``, or the hip midpoint when it is absent)
    does not move. Joints whose segment has no reference length or zero length keep their
    offset from ``anc``. A joint missing in one frame makes its descendants ``NaN`` in that
    frame (their position relative to the rescaled parent is unknown).
    """
    pos = _check_positions(positions)
    present = np.isfinite(pos).all(axis=2).any(axis=0)
    return size_normalizer(present, reference)(pos)


_SIZERS: dict[bytes, SizeNormalizer] = {}


def size_normalizer(present: np.ndarray, reference: np.ndarray) -> SizeNormalizer:
    """Cached :class:`SizeNormalizer` for a layout mask and reference lengths."""
    present = np.asarray(present, dtype=bool)
    reference = np.asarray(reference, dtype=np.float64)
    key = present.tobytes() + reference.tobytes()
    if key not in _SIZERS:
        if len(_SIZERS) > 64:
            _SIZERS.clear()
        _SIZERS[key] = SizeNormalizer(present, reference)
    return _SIZERS[key]


def reference_lengths(norm: Normalization, bone_lengths: np.ndarray | None) -> np.ndarray | None:
    """The reference lengths ``norm.size`` asks for (``None`` = no size normalisation)."""
    if norm.size == 'none':
        return None
    if norm.size == 'thesis' or bone_lengths is None:
        return THESIS_BONE_LENGTHS
    ref = np.asarray(bone_lengths, dtype=np.float64)
    if ref.shape != (len(BONES),):
        raise ConfigError(f'bone_lengths must have shape ({len(BONES)},), got {ref.shape}')
    return ref


def bridge_gaps(positions: np.ndarray, max_frames: int = BRIDGE_FRAMES) -> np.ndarray:
    """(F, J, 3) copy with each joint's short gaps interpolated linearly (by frame index).

    A joint missing (any ``NaN`` coordinate) in at most ``max_frames`` consecutive frames,
    tracked in the frame before and the frame after, gets positions on the straight line
    between those two. Longer gaps, gaps at the start or end and joints never tracked stay
    ``NaN``. ``max_frames`` 0 returns an unchanged copy.
    """
    pos = np.array(positions, dtype=np.float64)
    if max_frames < 1 or pos.shape[0] < 3:
        return pos
    ok = np.isfinite(pos).all(axis=2)                          # (F, J)
    holes = ~ok & ok.any(axis=0)
    if not holes.any():
        return pos
    for j in np.flatnonzero(holes.any(axis=0)):
        seen = np.flatnonzero(ok[:, j])
        miss = np.flatnonzero(~ok[:, j])
        miss = miss[(miss > seen[0]) & (miss < seen[-1])]      # interior gaps only
        if miss.size == 0:
            continue
        k = np.searchsorted(seen, miss)
        fill = miss[seen[k] - seen[k - 1] - 1 <= max_frames]
        for d in range(3):
            pos[fill, j, d] = np.interp(fill, seen, pos[seen, j, d])
    return pos


def normalize(positions: np.ndarray, norm: Normalization | None = None,
              bone_lengths: np.ndarray | None = None) -> np.ndarray:
    """Bridge short joint gaps, then apply size, location and rotation normalisation."""
    norm = norm or Normalization()
    norm.validate()
    pos = _check_positions(positions)
    if norm.bridge:
        pos = bridge_gaps(pos, norm.bridge)
    ref = reference_lengths(norm, bone_lengths)
    if ref is not None:
        pos = normalize_size(pos, ref)
    pos = normalize_location(pos, norm.location)
    return normalize_rotation(pos, norm.yaw, norm.facing_method)
