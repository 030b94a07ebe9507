"""Dataset samples -> MH-STP feature matrix, with bone lengths learned on training data only.

Size normalisation rescales every bone to a reference length (thesis 5.2.4.1). The thesis
averaged limb lengths over *all* samples of both datasets, which lets test subjects shape
the features of the training set; here the reference lengths are a fitted parameter:
:meth:`MHSTPFeaturizer.fit` learns them from the training fold only
(:func:`mhstp_ros.core.normalization.learn_bone_lengths`) and :meth:`transform` applies them to
any samples, so in every evaluation fold the test samples are featurised with lengths that
never saw them.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mhstp_ros.core.mhstp import MHSTPConfig, mhstp_features, normalized_sequence
from mhstp_ros.core.normalization import learn_bone_lengths
from mhstp_ros.core.skeleton import Sample
from mhstp_ros.errors import ConfigError
from mhstp_ros.features.augmentation import augment_sequence
from mhstp_ros.features.frame_matching import frame_vector, n_frame_features
from mhstp_ros.features.kinematics import N_KINEMATICS_FEATURES, kinematics_vector
from mhstp_ros.features.trajectory import (
    MOTION_TRIM,
    n_trajectory_features,
    normalized_sequences,
    trajectory_vector,
    view_rows,
)

__all__ = ['MHSTPFeaturizer', 'sample_positions', 'VIEWS']

#: The column blocks of a feature row, in order (each but the first optional).
VIEWS: tuple[str, ...] = ('mhstp', 'trajectory', 'kinematics', 'frames')


def sample_positions(samples: Sequence[Sample]) -> list[np.ndarray]:
    """The (F, 20, 3) joint positions of each sample's action interval."""
    return [s.segment().positions for s in samples]


class MHSTPFeaturizer:
    """Turns samples into flattened, [0, 1]-scaled full MH-STPs (thesis 2.9: one vector each).

    Args:
        config: :class:`mhstp_ros.core.mhstp.MHSTPConfig` (default: the thesis' 10x10x10x3,
            delay 100).
        learn_sizes: learn bone lengths in :meth:`fit` (else the config's own size mode,
            e.g. the thesis' Table 7 lengths, is used unchanged).
        extra_grids: further MH-STP configs (e.g. :func:`mhstp_ros.core.mhstp.arm_grid`) whose
            flattened MH-STPs are appended. With any extra grid every block is scaled to
            unit L2 norm per sample, so each grid weighs the same whatever its cell count
            (without one, the single block keeps its [0, 1] values, as in the thesis).
        augment: :meth:`fit_transform_train` adds the variants of
            :func:`mhstp_ros.features.augmentation.augment_sequence` of every training sample.
        trajectory_steps: when > 0, the joint-trajectory vector of
            :mod:`mhstp_ros.features.trajectory` (that many resampling steps, the main config's
            normalisation) is appended after the MH-STP blocks, unscaled; the first
            :attr:`n_mhstp_features` columns are exactly the features without it.
        trajectory_trim: fraction of the motion left out at each end of the trajectory
            (:func:`mhstp_ros.features.trajectory.motion_span`).
        kinematics: append the arm-kinematics vector of :mod:`mhstp_ros.features.kinematics` after
            the trajectory part, unscaled.
        frame_steps: when > 0, append the frame-view row of
            :mod:`mhstp_ros.features.frame_matching` (the normalised joints at that many instants)
            after the kinematics part.

    Attributes:
        bone_lengths_: (n_bones,) reference lengths learned from the training samples, or
            ``None`` when ``learn_sizes`` is off.
    """

    def __init__(self, config=None, *, learn_sizes: bool = True, extra_grids: tuple = (),
                 augment: bool = False, trajectory_steps: int = 0,
                 trajectory_trim: float = MOTION_TRIM, kinematics: bool = False,
                 frame_steps: int = 0):
        self.config = config
        self.learn_sizes = learn_sizes
        self.extra_grids = extra_grids
        self.augment = augment
        self.trajectory_steps = trajectory_steps
        self.trajectory_trim = trajectory_trim
        self.kinematics = kinematics
        self.frame_steps = frame_steps

    def _config(self):
        return self.config if self.config is not None else MHSTPConfig()

    @property
    def grids(self) -> list:
        """Every MH-STP config, the main one first."""
        return [self._config(), *self.extra_grids]

    @property
    def n_mhstp_features(self) -> int:
        """Length of the MH-STP part (every grid) of one feature vector."""
        return int(sum(g.n_features for g in self.grids))

    @property
    def n_trajectory_features(self) -> int:
        """Length of the trajectory part (0 without ``trajectory_steps``)."""
        steps = int(self.trajectory_steps)
        return n_trajectory_features(steps) if steps > 0 else 0

    @property
    def n_kinematics_features(self) -> int:
        """Length of the kinematics part (0 without ``kinematics``)."""
        return N_KINEMATICS_FEATURES if self.kinematics else 0

    @property
    def n_frame_features(self) -> int:
        """Length of the frame-view part (0 without ``frame_steps``)."""
        steps = int(self.frame_steps)
        return n_frame_features(steps) if steps > 0 else 0

    @property
    def n_features(self) -> int:
        """Length of one feature vector."""
        return (self.n_mhstp_features + self.n_trajectory_features
                + self.n_kinematics_features + self.n_frame_features)

    def columns(self, view: str) -> slice:
        """Columns of ``view`` in a feature row: the blocks are in the order of :data:`VIEWS`."""
        widths = (self.n_mhstp_features, self.n_trajectory_features,
                  self.n_kinematics_features, self.n_frame_features)
        if view not in VIEWS:
            raise ConfigError(f'unknown view {view!r}; the views are {", ".join(VIEWS)}')
        i = VIEWS.index(view)
        start = int(sum(widths[:i]))
        return slice(start, start + int(widths[i]))

    def fit(self, samples: Sequence[Sample]) -> MHSTPFeaturizer:
        """Learn the reference bone lengths from the training ``samples``."""
        for g in self.grids:
            g.validate()
        self.bone_lengths_ = (learn_bone_lengths(sample_positions(samples))
                              if self.learn_sizes else None)
        self.fitted_ = True
        return self

    def transform(self, samples: Sequence[Sample]) -> np.ndarray:
        """(n_samples, n_features) float32 features."""
        if not getattr(self, 'fitted_', False):
            raise RuntimeError('MHSTPFeaturizer.transform called before fit')
        return self.transform_positions(sample_positions(samples))

    def transform_positions(self, positions: Sequence[np.ndarray]) -> np.ndarray:
        """Features of (F, 20, 3) position arrays (see :meth:`transform`).

        Every sequence is normalised once per distinct normalisation of the grids (they
        usually share one), and the views reuse the main grid's.
        """
        cache: dict = {}

        def normalized(grid) -> list[np.ndarray]:
            if grid.normalization not in cache:
                cache[grid.normalization] = [
                    normalized_sequence(p, grid, self.bone_lengths_) for p in positions]
            return cache[grid.normalization]

        # every block is written into its columns of one matrix (no copy to join them)
        x = np.empty((len(positions), self.n_features), dtype=np.float32)
        start = 0
        blocks = []
        for g in self.grids:
            block = x[:, start:start + g.n_features]
            mhstp_features(positions, g, bone_lengths=self.bone_lengths_,
                           normalized=normalized(g), out=block)
            blocks.append(block)
            start += g.n_features
        if len(blocks) > 1:
            for b in blocks:
                b /= np.maximum(np.linalg.norm(b, axis=1, keepdims=True), 1e-12)
        n_traj, n_kin = self.n_trajectory_features, self.n_kinematics_features
        n_frames = self.n_frame_features
        if n_traj or n_kin or n_frames:
            # these views start from the same normalised, gap-filled joints: normalise once
            steps = int(self.trajectory_steps)
            if n_traj and steps < 2:
                raise ConfigError(f'trajectory steps must be >= 2, got {steps}')
            if n_frames and int(self.frame_steps) < 2:
                raise ConfigError(f'frame steps must be >= 2, got {self.frame_steps}')
            norms = list(normalized_sequences(positions, self._config().normalization,
                                              self.bone_lengths_,
                                              normalized=normalized(self._config())))
            views = []
            if n_traj:
                trim = float(self.trajectory_trim)
                views.append(view_rows(norms, lambda n: trajectory_vector(n, steps, trim),
                                       n_traj))
            if n_kin:
                views.append(view_rows(norms, kinematics_vector, n_kin))
            if n_frames:
                fs = int(self.frame_steps)
                views.append(view_rows(norms, lambda n: frame_vector(n, fs), n_frames))
            for v in views:
                x[:, start:start + v.shape[1]] = v
                start += v.shape[1]
        return x

    def fit_transform(self, samples: Sequence[Sample]) -> np.ndarray:
        """:meth:`fit` then :meth:`transform` on the same samples."""
        return self.fit(samples).transform(samples)

    def transform_train(self, samples: Sequence[Sample]) -> tuple[np.ndarray, np.ndarray]:
        """Training features, with augmented copies when ``augment`` is on.

        Returns:
            ``(x, source)``: features (n_out, n_features) and, for each row, the index of
            the sample it comes from (``arange(n)`` without augmentation; the originals
            come first, in order).
        """
        positions = sample_positions(samples)
        x = self.transform_positions(positions)
        source = np.arange(len(positions))
        if not self.augment:
            return x, source
        extra, extra_src = [], []
        for i, p in enumerate(positions):
            variants = augment_sequence(p)
            extra += variants
            extra_src += [i] * len(variants)
        if not extra:
            return x, source
        return (np.vstack([x, self.transform_positions(extra)]),
                np.concatenate([source, np.asarray(extra_src, dtype=np.intp)]))
