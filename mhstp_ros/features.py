"""Dataset samples -> MH-STP feature matrix, with bone lengths learned on training data only.

Size normalisation rescales every bone to a reference length (thesis 5.2.4.1). The thesis
averaged limb lengths over *all* samples of both datasets, which lets test subjects shape
the features of the training set; here the reference lengths are a fitted parameter:
:meth:`MHSTPFeaturizer.fit` learns them from the training fold only
(:func:`mhstp_ros.normalization.learn_bone_lengths`) and :meth:`transform` applies them to
any samples, so in every evaluation fold the test samples are featurised with lengths that
never saw them.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mhstp_ros.skeleton import Sample

__all__ = ['MHSTPFeaturizer', 'sample_positions']


def sample_positions(samples: Sequence[Sample]) -> list[np.ndarray]:
    """The (F, 20, 3) joint positions of each sample's action interval."""
    return [s.segment().positions for s in samples]


class MHSTPFeaturizer:
    """Turns samples into flattened, [0, 1]-scaled full MH-STPs (thesis 2.9: one vector each).

    Args:
        config: :class:`mhstp_ros.mhstp.MHSTPConfig` (default: the thesis' 10x10x10x3,
            delay 100).
        learn_sizes: learn bone lengths in :meth:`fit` (else the config's own size mode,
            e.g. the thesis' Table 7 lengths, is used unchanged).

    Attributes:
        bone_lengths_: (n_bones,) reference lengths learned from the training samples, or
            ``None`` when ``learn_sizes`` is off.
    """

    def __init__(self, config=None, *, learn_sizes: bool = True):
        self.config = config
        self.learn_sizes = learn_sizes

    def _config(self):
        from mhstp_ros.mhstp import MHSTPConfig
        return self.config if self.config is not None else MHSTPConfig()

    def fit(self, samples: Sequence[Sample]) -> MHSTPFeaturizer:
        """Learn the reference bone lengths from the training ``samples``."""
        from mhstp_ros.normalization import learn_bone_lengths
        self.bone_lengths_ = (learn_bone_lengths(sample_positions(samples))
                              if self.learn_sizes else None)
        self.fitted_ = True
        return self

    def transform(self, samples: Sequence[Sample]) -> np.ndarray:
        """(n_samples, n_cells) float32 features in [0, 1]."""
        from mhstp_ros.mhstp import mhstp_features
        if not getattr(self, 'fitted_', False):
            raise RuntimeError('MHSTPFeaturizer.transform called before fit')
        return np.asarray(mhstp_features(sample_positions(samples), self._config(),
                                         bone_lengths=self.bone_lengths_), dtype=np.float32)

    def fit_transform(self, samples: Sequence[Sample]) -> np.ndarray:
        """:meth:`fit` then :meth:`transform` on the same samples."""
        return self.fit(samples).transform(samples)
