"""Skeleton points for the MH-STP: joints, points along the bones, inter-frame interpolation.

Thesis 4.1.2 fills the grid with the joints plus points interpolated along every limb, and
thesis 5.2.2 adds interpolation of the moving skeleton between consecutive frames so that a
fast limb sweeps every cell it crosses instead of leaving gaps. Everything is vectorised over
frames and points; the only Python loops are over the (<= 19) bones when building the
:class:`PointLayout`, once per sequence.

A *layout* is fixed for a whole sequence (or stream) so that point ``k`` is the same body
point in every frame, which is what makes the inter-frame interpolation meaningful: the
sub-step points between frames ``f-1`` and ``f`` are ``(1-s) * P[f-1] + s * P[f]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mhstp_ros.core.normalization import effective_length, nearest_present_ancestors
from mhstp_ros.core.skeleton import BONES, JOINT_INDEX, N_JOINTS


@dataclass(frozen=True)
class PointLayout:
    """Which body points are generated per frame.

    Attributes:
        joints: (J,) indices of the joints used as points themselves.
        start: (B,) joint index each interior bone point starts from (nearest present
            ancestor of the bone's child).
        end: (B,) joint index each interior bone point goes to.
        t: (B,) fraction along the bone, strictly between 0 and 1.
        weights: (P, 20) interpolation matrix, ``points = weights @ joints`` (filled in by
            ``__post_init__``).
    """

    joints: np.ndarray
    start: np.ndarray
    end: np.ndarray
    t: np.ndarray
    weights: np.ndarray | None = field(default=None, repr=False, compare=False)
    support: np.ndarray | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        w = np.zeros((self.joints.size + self.t.size, N_JOINTS))
        w[np.arange(self.joints.size), self.joints] = 1.0
        rows = self.joints.size + np.arange(self.t.size)
        np.add.at(w, (rows, self.start), 1.0 - self.t)
        np.add.at(w, (rows, self.end), self.t)
        object.__setattr__(self, 'weights', w)
        object.__setattr__(self, 'support', (w != 0).T.astype(np.float64))

    @property
    def n_points(self) -> int:
        """Points per frame (joints plus interior bone points)."""
        return int(self.joints.size + self.t.size)


def layout_edges(present: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) joint pairs drawn as bones for a layout with the (20,) ``present`` mask.

    Every present joint is connected to its nearest present ancestor (the NiTE ``hand`` to
    the ``elbow``); joints with no present ancestor get no bone (NiTE's hips and torso, whose
    common parent ``hip_center`` is absent, are not connected).
    """
    anc = nearest_present_ancestors(present)
    edges = []
    for _, child in BONES:
        j = JOINT_INDEX[child]
        if present[j] and anc[j] >= 0:
            edges.append((int(anc[j]), j))
    return edges


_LAYOUTS: dict[bytes, PointLayout] = {}


def point_layout(present: np.ndarray, lengths: np.ndarray, spacing: float) -> PointLayout:
    """Build a layout with consecutive points along each bone at most ``spacing`` apart.

    Args:
        present: (20,) bool mask of the joints of the layout.
        lengths: (20,) upper bound in metres of the length of the bone ending at each joint
            (as drawn, i.e. to its nearest present ancestor); ``NaN``/0 = no interior points.
        spacing: maximum distance in metres between consecutive points on a bone.
    """
    if not spacing > 0:
        raise ValueError(f'spacing must be > 0, got {spacing}')
    present = np.asarray(present, dtype=bool)
    lengths = np.asarray(lengths, dtype=np.float64)
    key = present.tobytes() + lengths.tobytes() + np.float64(spacing).tobytes()
    if key not in _LAYOUTS:
        if len(_LAYOUTS) > 256:
            _LAYOUTS.clear()
        _LAYOUTS[key] = _build_layout(present, lengths, spacing)
    return _LAYOUTS[key]


def _build_layout(present: np.ndarray, lengths: np.ndarray, spacing: float) -> PointLayout:
    starts, ends, ts = [], [], []
    for a, j in layout_edges(present):
        length = lengths[j]
        if not np.isfinite(length) or length <= 0:
            continue
        n = int(np.ceil(length / spacing - 1e-9))
        if n <= 1:
            continue
        k = np.arange(1, n)
        starts.append(np.full(k.size, a, dtype=np.intp))
        ends.append(np.full(k.size, j, dtype=np.intp))
        ts.append(k / n)
    return PointLayout(np.flatnonzero(present).astype(np.intp), _cat(starts, np.intp),
                       _cat(ends, np.intp), _cat(ts, np.float64))


def _cat(parts: list[np.ndarray], dtype: type) -> np.ndarray:
    return np.concatenate(parts).astype(dtype) if parts else np.zeros(0, dtype=dtype)


def observed_lengths(positions: np.ndarray, present: np.ndarray) -> np.ndarray:
    """(20,) maximum observed length of the bone ending at each joint, as drawn (``NaN``)."""
    out = np.full(N_JOINTS, np.nan)
    edges = layout_edges(present)
    if not edges or positions.shape[0] == 0:
        return out
    a = np.array([e[0] for e in edges])
    j = np.array([e[1] for e in edges])
    d = np.linalg.norm(positions[:, j] - positions[:, a], axis=2)
    d = np.where(np.isfinite(d), d, -1.0).max(axis=0)
    out[j] = np.where(d >= 0, d, np.nan)
    return out


def skeleton_points(positions: np.ndarray, layout: PointLayout) -> np.ndarray:
    """(F, P, 3) joints followed by the interior bone points of ``layout`` for every frame.

    One ``(P, 20) @ (F, 20, 3)`` product (4x faster than gathering bone ends). Points on a
    bone with a missing end in some frame are ``NaN`` in that frame.
    """
    pos = np.asarray(positions, dtype=np.float64)
    missing = np.isnan(pos).any(axis=2)
    if not missing.any():
        return layout.weights @ pos
    pts = layout.weights @ np.where(missing[..., None], 0.0, pos)
    lost = (missing.astype(np.float64) @ layout.support) > 0
    pts[lost] = np.nan
    return pts


def interpolate_frames(points: np.ndarray, step: float, max_substeps: int = 16,
                       previous: np.ndarray | None = None, *,
                       pair_ok: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Add sub-step positions of the moving skeleton between consecutive frames (thesis 5.2.2).

    Every point that moved more than ``step`` between frame ``f-1`` and ``f`` gets
    ``K - 1`` extra positions ``(1-s) P[f-1] + s P[f]``, ``s = 1/K .. (K-1)/K``, so a
    moving limb sweeps a band with gaps of at most ``step`` (points that barely move cost
    nothing extra, which keeps this cheap).

    Args:
        points: (F, P, 3) skeleton points per frame (:func:`skeleton_points`).
        step: wanted maximum displacement of any point between two sub-steps, metres.
        max_substeps: cap on the intervals per point and frame pair (a tracking glitch that
            teleports a limb by a metre must not cost hundreds of copies).
        previous: optional (P, 3) points of the frame before ``points[0]`` (streaming).
        pair_ok: optional (F - 1,) bool, whether frames ``f`` and ``f + 1`` are swept
            between (without ``previous``): several sequences or stream segments
            concatenated along the frames are interpolated within each one only.

    Returns:
        ``(xyz, frame)``: (N, 3) points and (N,) the frame each belongs to. The frames' own
        points come first (frame-major), then the sub-steps; the sub-steps between ``f-1``
        and ``f`` belong to frame ``f``.
    """
    n_frames, n_points = points.shape[:2]
    own = points.reshape(-1, 3)
    own_frame = np.repeat(np.arange(n_frames, dtype=np.intp), n_points)
    if previous is None:
        before = own[:-n_points] if n_frames > 1 else own[:0]
        first = n_points  # flat index of the first point that has a predecessor
    else:
        before = np.concatenate([previous.reshape(-1, 3), own[:-n_points]])
        first = 0
    d = own[first:] - before
    d2 = np.einsum('pc,pc->p', d, d)
    moving = d2 > step * step  # False for NaN
    if pair_ok is not None:
        if previous is not None or pair_ok.shape != (max(n_frames - 1, 0),):
            raise ValueError(f'pair_ok must be ({max(n_frames - 1, 0)},) bool and '
                             f'come without previous, got {pair_ok.shape}')
        moving &= np.repeat(pair_ok, n_points)
    moving = np.flatnonzero(moving)
    if moving.size == 0:
        return own, own_frame
    k = np.minimum(np.ceil(np.sqrt(d2[moving]) / step - 1e-9), max_substeps).astype(np.intp)
    extra = k - 1
    total = int(extra.sum())
    if total == 0:
        return own, own_frame
    which = np.repeat(np.arange(moving.size), extra)
    offsets = np.arange(total) - np.repeat(np.cumsum(extra) - extra, extra) + 1
    s = (offsets / k[which])[:, None]
    m = moving[which]
    sub = before[m] + s * d[m]
    return np.concatenate([own, sub]), np.concatenate([own_frame, (m + first) // n_points])


def interpolate_pair(previous: np.ndarray, current: np.ndarray, step: float,
                     max_substeps: int = 16) -> np.ndarray:
    """(N, 3) ``current`` points plus the sub-steps from ``previous`` (streaming fast path).

    Same points as :func:`interpolate_frames` gives for the frame after ``previous``.
    """
    d = current - previous
    d2 = np.einsum('pc,pc->p', d, d)
    moving = np.flatnonzero(d2 > step * step)  # False for NaN
    if moving.size == 0:
        return current
    k = np.minimum(np.ceil(np.sqrt(d2[moving]) / step - 1e-9), max_substeps).astype(np.intp)
    extra = k - 1
    total = int(extra.sum())
    if total == 0:
        return current
    which = np.repeat(np.arange(moving.size), extra)
    offsets = np.arange(total) - np.repeat(np.cumsum(extra) - extra, extra) + 1
    s = (offsets / k[which])[:, None]
    p = moving[which]
    return np.concatenate([current, previous[p] + s * d[p]])


def reference_layout_lengths(present: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """(20,) drawn-bone lengths from reference bone lengths (``NaN`` where unknown)."""
    present = np.asarray(present, dtype=bool)
    reference = np.asarray(reference, dtype=np.float64)
    key = present.tobytes() + reference.tobytes()
    if key not in _REF_LENGTHS:
        if len(_REF_LENGTHS) > 64:
            _REF_LENGTHS.clear()
        out = np.full(N_JOINTS, np.nan)
        for a, j in layout_edges(present):
            out[j] = effective_length(reference, a, j)
        _REF_LENGTHS[key] = out
    return _REF_LENGTHS[key].copy()


_REF_LENGTHS: dict[bytes, np.ndarray] = {}
