"""Two-stage online action recognition (thesis 4.3-4.4, Chapter 6): the composed model.

An :class:`OnlineRecognizer` is three collaborators cut along the pipeline, each with its own
fitted state, all saved in the one model file:

1. ``windows_`` (:class:`~mhstp_ros.online.windows.WindowStage`): short MH-STP windows per
   body (one every 5 frames or ``seconds``) and their vectors;
2. ``segmenter_`` (:class:`~mhstp_ros.online.segmentation.Segmenter`): the neutral-pose SVM
   and the run rules that cut a body's windows into runs (a run ends at ``confirm_windows``
   neutral windows, the stream end, a forgotten body or ``max_run_windows``);
3. ``classifier_`` (:class:`~mhstp_ros.online.classification.RunClassifier`): stage 1 (the
   action graph), routing, stage 2 and novelty rejection of one run.

The danger policy (:mod:`mhstp_ros.online.danger`) reads the decisions and is no part of the
model. A node can wrap exactly one collaborator of a loaded model. Unknown is reported as
the label ``'unknown'``, never mapped to a class.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from mhstp_ros.core.skeleton import Dataset, Sample
from mhstp_ros.core.streaming import ShortWindow
from mhstp_ros.errors import ConfigError, ModelError
from mhstp_ros.io.model_files import load_model, save_model
from mhstp_ros.online.action_points import repetition_samples
from mhstp_ros.online.calibration import calibrate_segmentation, segmentation_steps
from mhstp_ros.online.classification import PreparedOutcome, RunClassifier
from mhstp_ros.online.confidence import uncalibrated
from mhstp_ros.online.config import (
    DEFAULT_CELLS,
    MODES,
    ROUTINGS,
    STAGE2_CLASSIFIERS,
    STAGE2_FEATURES,
    OnlineConfig,
)
from mhstp_ros.online.decision import UNKNOWN, Decision
from mhstp_ros.online.fitting import fit_stages
from mhstp_ros.online.point_detector import detector_of, detector_parts, fit_detector
from mhstp_ros.online.progress import PhaseTimer, ProgressCallback
from mhstp_ros.online.runs import RunTracker
from mhstp_ros.online.segmentation import Segmenter
from mhstp_ros.online.session import RecognitionSession
from mhstp_ros.online.training import (
    TrainingClip,
    share_frame_features,
    training_clips,
    training_sequences,
    unshare_frame_features,
)
from mhstp_ros.online.windows import WindowStage, window_frames

__all__ = ['DEFAULT_CELLS', 'MODEL_KIND', 'MODES', 'ROUTINGS', 'STAGE2_CLASSIFIERS',
           'STAGE2_FEATURES', 'UNKNOWN', 'Decision', 'OnlineConfig', 'OnlineRecognizer',
           'RecognitionSession']

MODEL_KIND = 'mhstp-online'


class OnlineRecognizer:
    """Trainable two-stage online recognizer (see the module docstring).

    Args:
        config: :class:`~mhstp_ros.online.config.OnlineConfig` (default: the ``'default'``
            preset).
        mhstp_config: the short windows' :class:`~mhstp_ros.core.mhstp.MHSTPConfig`
            (``None``: its defaults with ``config.windows.cells``).
    """

    def __init__(self, config: OnlineConfig | None = None, mhstp_config=None):
        self.config = config if config is not None else OnlineConfig()
        self.mhstp_config = mhstp_config

    # ----------------------------------------------------------------- collaborators
    def _new_stages(self) -> None:
        c = self.config
        batch = c.stage2.features == 'batch'
        arm = c.stage2.arm_grid
        self.windows_ = WindowStage(c.windows, self.mhstp_config,
                                    arm_grid=arm.enabled and not batch, arm_cells=arm.cells,
                                    keep_frames=batch or c.detector.enabled)
        self.segmenter_ = Segmenter(c.segmentation, random_state=c.random_state)
        self.classifier_, self.detector_ = RunClassifier(c), detector_of(c)

    def _parts(self) -> list[tuple[str, object]]:
        """Every object with fitted state, by its name in the model file."""
        cl = self.classifier_
        return [('windows', self.windows_), ('segmentation', self.segmenter_),
                ('routing', cl), ('stage1', cl.stage1), ('stage2', cl.stage2),
                ('novelty', cl.novelty)] + detector_parts(self.detector_)

    def inner_model(self, config: OnlineConfig) -> OnlineRecognizer:
        """An unfitted model with ``config`` sharing this one's fitted window stage.

        The inner calibrations refit segmentation and classification on subsets of the
        training windows, which are computed once.
        """
        inner = OnlineRecognizer(config, self.mhstp_config)
        inner._new_stages()
        inner.windows_ = self.windows_
        inner.segmenter_.set_rules(inner.segmenter_.configured_rules(), None)
        return inner

    @property
    def classes_(self) -> list[str]:
        """Action labels, sorted."""
        return self.classifier_.classes_

    # ------------------------------------------------------------------------- fit
    def fit(self, data: Dataset | Iterable[Sample], *, verbose: bool = False,
            progress: ProgressCallback | None = None, jobs: int = 1) -> OnlineRecognizer:
        """Train every stage on ``data`` (a :class:`Dataset` or its samples).

        Samples with ``start_s``/``end_s`` (continuous streams) contribute their interval
        plus up to 1 s of context each side (not reaching into another instance); action
        points (``start_s = end_s``) their estimated repetition (``config.points``,
        :func:`~mhstp_ros.online.action_points.repetition_samples`). Training runs on one
        BLAS thread: the calibrations' many small eigendecompositions are slower with
        threads that fight over shared cores.

        Args:
            data: the training samples.
            verbose: print the training report when done.
            progress: called as each phase of :data:`mhstp_ros.online.progress.PHASES`
                starts, advances and ends (``None``: nothing shown); each phase's wall time
                is in ``train_info_['phase_seconds']`` either way.
            jobs: forked processes of the inner-fold calibration; above 1 also threads
                beside the main one where it works alone (:mod:`.overlap`; the same model).
        """
        with threadpool_limits(1):
            return self._fit(data, verbose=verbose, timer=PhaseTimer(progress), jobs=jobs)

    def _fit(self, data, *, verbose: bool, timer: PhaseTimer, jobs: int) -> OnlineRecognizer:
        c = self.config.validate()
        samples = list(data.samples if isinstance(data, Dataset) else data)
        if not samples:
            raise ConfigError('no training samples')
        samples = repetition_samples(samples, c.points.lead_s, c.points.tail_s)
        t0 = time.perf_counter()
        self._new_stages()
        grid = self.windows_.grid()
        if c.stage2.features == 'superposed' and any(n % int(c.stage2.pool) for n in grid.shape):
            raise ConfigError(f'stage2.pool {c.stage2.pool} does not divide the grid '
                              f'{grid.shape}')
        seqs = training_sequences(samples)
        with timer.phase('features', len(samples)) as step:
            self.windows_.fit([q.positions for q, _ in seqs])
            clips, n_rejected = training_clips(
                self.windows_, samples, seqs,
                need_intervals=c.segmentation.labels == 'ground-truth', step=step)
        seg = self.segmenter_
        rules, report = seg.configured_rules(), None
        # window vectors and stage-2 rows of the calibration's refits serve the final fit
        cache: dict = {}
        if seg.needs_calibration():
            with timer.phase('calibration', segmentation_steps(self, clips)) as step:
                rules, report = calibrate_segmentation(self, clips, cache, step=step, jobs=jobs)
            cache = {k: v for k, v in cache.items() if k[0] != 's2model'}   # inner models
        else:
            timer.skip('calibration')
        seg.set_rules(rules[:3], report, split_level=rules[3] if len(rules) > 3 else None)
        stage2 = self.classifier_.stage2
        share_frame_features(stage2, cache)
        try:
            info = self.fit_stages(clips, seg.n_edge_, cache, final=True, threads=jobs > 1,
                                   timer=timer)
        finally:
            unshare_frame_features(stage2)
        fit_detector(self.detector_, samples, self.windows_, c.inner_folds, timer)
        self.train_info_ = {
            'n_samples': len(samples), 'n_used': len(clips), **info,
            'rejected_frames': int(n_rejected), 'neutral_cv_accuracy': seg.neutral_.cv_accuracy_,
            'neutral_params': seg.neutral_.best_params_, 'n_edge': seg.n_edge_,
            'confirm_windows': seg.confirm_windows_, 'min_run_windows': seg.min_run_windows_,
            'split_level': None if math.isnan(seg.split_level_) else seg.split_level_,
            'train_seconds': round(time.perf_counter() - t0, 3),
            'phase_seconds': dict(timer.seconds),
        }
        if verbose:
            print(f'trained online model: {self.train_info_}')
        return self

    def fit_stages(self, clips: Sequence[TrainingClip], n_edge: int, cache: dict,
                   **options) -> dict:
        """Fit every stage but the windows on windowed clips (:func:`.fitting.fit_stages`)."""
        return fit_stages(self, clips, n_edge, cache, **options)

    # ---------------------------------------------------------------------- decide
    def _check_fitted(self) -> None:
        if not hasattr(self, 'classifier_') or not hasattr(self.classifier_,
                                                           'relative_threshold_'):
            raise ModelError('the online recognizer is not trained (fit or load it first)')

    def sample_windows(self, times: np.ndarray, positions: np.ndarray
                       ) -> tuple[list[ShortWindow], np.ndarray, int]:
        """Short windows of one recorded sequence (:meth:`WindowStage.sample_windows`)."""
        return self.windows_.sample_windows(times, positions)

    def window_vector(self, raw: np.ndarray) -> np.ndarray:
        """Stage-1 vector (neutral SVM and graph) of one raw short window."""
        return self.windows_.vector(raw)

    def neutral_windows(self, vecs: np.ndarray) -> np.ndarray:
        """(n,) bool neutral decision of window vectors."""
        return self.segmenter_.neutral_windows(vecs)

    def neutral_scores(self, vecs: np.ndarray) -> np.ndarray:
        """(n,) neutral SVM scores of window vectors (> 0: neutral)."""
        return self.segmenter_.neutral_.decision_function(vecs)

    def decide(self, vecs: np.ndarray, raws: Sequence[np.ndarray], n_frames: Sequence[int], *,
               body: int = 0, t_start: float = math.nan, t_end: float = math.nan,
               t_decided: float = math.nan, reason: str = '',
               extras: Sequence[tuple] = (), positions: np.ndarray | None = None,
               prepared: PreparedOutcome | None = None) -> Decision:
        """Classify one run (stage 1, then stage 2 if the mode says so).

        Args:
            vecs: (T, D) window vectors of the run's non-neutral windows (stage 1).
            raws: raw grids of all the run's windows from its first to its last non-neutral
                one (the superposed stage 2 superposes them).
            n_frames: frames of each of those windows.
            body: body id, copied into the decision.
            t_start: start of the run (s).
            t_end: end of the run (s).
            t_decided: stream time of the decision (s).
            reason: why the run ended (copied into the decision).
            extras: the extra-grid windows of ``raws`` (``ShortWindow.extra``), needed by
                the superposed stage 2 with its arm grid.
            positions: (F, 20, 3) frames of the run with its context windows, needed by the
                batch stage 2.
            prepared: the run's outcome decided ahead (``classifier_.prepare``, see
                :class:`~mhstp_ros.online.classification.RunClassifier`); used only when its
                inputs equal these, so the decision is the same either way.
        """
        self._check_fitted()
        return self.classifier_.decide(vecs, raws, n_frames, body=body, t_start=t_start,
                                       t_end=t_end, t_decided=t_decided, reason=reason,
                                       extras=extras, positions=positions, prepared=prepared)

    def classify_sequence(self, times: np.ndarray, positions: np.ndarray) -> Decision:
        """Segmented evaluation (thesis 6.3): one decision for a whole pre-segmented sample.

        The run is every window from the first to the last window the SVM calls non-neutral
        (neutral windows inside are dropped, as in a live run); if the SVM finds none, all
        windows are used and ``reason`` says ``'no_motion'``.
        """
        self._check_fitted()
        wins, _, _ = self.sample_windows(times, positions)
        return self.classify_windows(wins)

    def classify_windows(self, wins: Sequence[ShortWindow],
                         vecs: np.ndarray | None = None) -> Decision:
        """:meth:`classify_sequence` on the short windows of a sequence.

        ``vecs``: their :meth:`window_vector` if already computed.
        """
        if not wins:
            return Decision(0, UNKNOWN, 0.0, 1, math.nan, math.nan, math.nan, math.nan, 0,
                            reason='no_window')
        if vecs is None:
            vecs = np.stack([self.window_vector(w.raw) for w in wins])
        keep = np.flatnonzero(~self.neutral_windows(vecs))
        reason = 'segment'
        if keep.size == 0:
            keep, reason = np.arange(len(wins)), 'no_motion'
        span = wins[keep[0]:keep[-1] + 1]
        positions = None
        if self.config.stage2.features == 'batch':
            # as a live session: context before, after at most the confirming windows
            ctx = int(self.config.stage2.context)
            after = min(ctx, int(self.segmenter_.confirm_windows_))
            positions = window_frames(wins[max(keep[0] - ctx, 0):keep[-1] + after + 1])
        return self.decide(vecs[keep], [w.raw for w in span], [w.n_frames for w in span],
                           extras=[w.extra for w in span], positions=positions,
                           t_start=wins[keep[0]].t_start, t_end=wins[keep[-1]].t_end,
                           t_decided=wins[-1].t_end, reason=reason)

    def new_tracker(self, **overrides) -> RunTracker:
        """Live per-body run state with this model's rules (``overrides`` as in a session)."""
        self._check_fitted()
        c = self.config.stage2
        return self.segmenter_.new_tracker(context=int(c.context),
                                           keep_frames=c.features == 'batch', **overrides)

    def new_session(self, **overrides) -> RecognitionSession:
        """A live session (one per stream); ``overrides`` go to :class:`RecognitionSession`."""
        self._check_fitted()
        return RecognitionSession(self, **overrides)

    def set_novelty(self, enabled: bool | None = None, quantile: float | None = None) -> None:
        """Switch novelty rejection on / off and / or set its quantile (e.g. a node option)."""
        cfg = replace(self.config.novelty,
                      enabled=self.config.novelty.enabled if enabled is None else bool(enabled),
                      quantile=self.config.novelty.quantile if quantile is None
                      else float(quantile))
        self.config = replace(self.config, novelty=cfg).validate()
        self.classifier_.set_novelty(cfg.enabled, cfg.quantile)

    # ------------------------------------------------------------------ persistence
    def save(self, path: str | Path) -> Path:
        """Write the whole model (npz arrays + JSON metadata, no pickle)."""
        self._check_fitted()
        arrays: dict[str, np.ndarray] = {}
        meta: dict = {'kind': MODEL_KIND, 'config': self.config.to_dict(),
                      'train_info': self.train_info_}
        for name, part in self._parts():
            part_arrays, meta[name] = part.state(f'{name}__')
            arrays.update(part_arrays)
        return save_model(path, arrays, meta)

    @classmethod
    def load(cls, path: str | Path) -> OnlineRecognizer:
        """Read a model written by :meth:`save` (refuses pickle, other kinds, bad schema).

        A file that lacks a stage, a field of the config or a fitted attribute is refused
        with a :class:`ModelError` naming the file: it was written by other code. A
        schema-3 file (no confidence calibration) loads with its training-fit temperatures
        and says so in ``classifier_.confidence_['report']``; a file written before runs
        were split (no ``segmentation.split`` in its config) loads with the split off, as
        it was trained.
        """
        arrays, meta = load_model(path, MODEL_KIND)
        version = meta['schema_version']
        if version < 4 and isinstance(meta.get('routing'), dict):
            meta['routing'].setdefault('confidence_', None)
        _without_split(meta, arrays)
        try:
            for key in ('config', 'train_info'):
                if key not in meta:
                    raise ModelError(f'{path}: model metadata lacks {key!r}')
            try:
                config = OnlineConfig.from_dict(meta['config'])
            except ConfigError as exc:
                raise ModelError(f'{path}: {exc}') from None
            self = cls(config)
            self._new_stages()
            for name, part in self._parts():
                if name not in meta:
                    raise ModelError(f'{path}: model metadata lacks the {name!r} stage')
                part.restore(arrays, meta[name], f'{name}__', path=path)
            cl = self.classifier_
            if not cl.relative_threshold_ >= 1.0:
                raise ModelError(f'{path}: relative_threshold {cl.relative_threshold_} < 1')
            state = cl.confidence_
            if state is None and version < 4:
                state = uncalibrated(cl.stage1.temperature_, cl.stage2.temperature,
                                     f'schema {version} model file: no confidence '
                                     'calibration (retrain with `mhstp train` for one)')
            cl.set_confidence(state, f'{path}: routing__confidence_')
            self.mhstp_config = self.windows_.mhstp_config
            self.train_info_ = meta['train_info']
        except ModelError:
            raise
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelError(f'{path}: online model is incomplete or inconsistent '
                             f'({type(exc).__name__}: {exc})') from None
        return self


def _without_split(meta: dict, arrays: dict[str, np.ndarray]) -> None:
    """A model file from before the run split (or the motion split): add its settings.

    In place; a file without the split gets it switched off, one without ``split_on`` the
    neutral-score split it was trained with.
    """
    config = meta.get('config')
    seg = config.get('segmentation') if isinstance(config, dict) else None
    if not isinstance(seg, dict):
        return
    if 'split' in seg and 'split_on' not in seg:
        # written before the motion split: its runs were cut at neutral-score dips
        seg.update(split_on='neutral', split_speed=0.15, split_speed_candidates=[])
    if 'split' in seg:
        return
    seg.update(split=False, split_level=0.0, split_level_candidates=[], split_on='neutral',
               split_speed=0.15, split_speed_candidates=[])
    arrays.setdefault('segmentation__split_level_', np.array(math.nan))
