"""Configuration of the online recogniser: one dataclass per pipeline stage, and presets.

:class:`OnlineConfig` composes :class:`WindowConfig` (short MH-STP windows per body),
:class:`SegmentationConfig` (neutral-pose SVM and run rules), :class:`GraphConfig` (stage 1),
:class:`RoutingConfig` (when stage 2 decides), :class:`Stage2Config`,
:class:`NoveltyConfig` and :class:`PointsConfig` (training extents of action points).
Every field is a bool, int, float, str, ``None`` or a tuple of those, so the tree can be
read from and written to YAML / JSON and overridden by dotted key
(``stage2.reduction.n_components``); the stage-2 sections are the offline recogniser's
dataclasses (:mod:`mhstp_ros.offline.config`). :data:`PRESETS` holds the named
configurations: ``'default'`` (what ``OnlineConfig()`` gives: the best documented
configuration, docs/results.md) and ``'thesis'`` (the thesis' own online settings,
for reproduction).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import numbers
import typing
from dataclasses import dataclass, field, replace

from mhstp_ros.core.mhstp import MHSTPConfig
from mhstp_ros.errors import ConfigError
from mhstp_ros.learn.action_graph import DECODERS
from mhstp_ros.learn.neutral import LABEL_METHODS
from mhstp_ros.offline.config import (
    VIEW_SECTIONS,
    ArmGridConfig,
    AugmentationConfig,
    ClassifierConfig,
    DirectionGridConfig,
    FrameMatchingConfig,
    KinematicsConfig,
    OfflineConfig,
    ReductionConfig,
    TrajectoryConfig,
    validate_views,
)

__all__ = [
    'DEFAULT_CELLS', 'MODES', 'ROUTINGS', 'STAGE2_CLASSIFIERS', 'STAGE2_FEATURES',
    'ROUTING_CANDIDATES', 'SPLIT_ON', 'WindowConfig', 'SegmentationConfig',
    'GraphConfig', 'RoutingConfig', 'Stage2Config', 'NoveltyConfig', 'PointsConfig',
    'DetectorConfig', 'OnlineConfig', 'PRESETS', 'TRAINING_ONLY_SECTIONS',
    'DEFAULTED_SECTIONS', 'preset',
]

#: Thesis modes: 1 graph as counted, 2 smoothed + EM, 3a/3b with stage 2 (docs/online.md).
MODES: tuple[str, ...] = ('1', '2', '3a', '3b')
#: Cells per axis of the short MH-STP grid by default (stage 1 pools it, see ``pool``).
DEFAULT_CELLS = 30
#: Classifier kinds of stage 2 (a subset of :data:`mhstp_ros.learn.classifiers.CLASSIFIERS`).
STAGE2_CLASSIFIERS: tuple[str, ...] = ('cosine', 'svm', 'rbf')
#: Where the stage-2 full MH-STP comes from: the run's frames in batch (the offline
#: recogniser) or its short MH-STPs superposed (thesis Figure 33).
STAGE2_FEATURES: tuple[str, ...] = ('batch', 'superposed')
ROUTINGS: tuple[str, ...] = ('calibrated', 'threshold')
#: Where the run split cuts (``segmentation.split_on``): neutral-score dips, motion minima,
#: or either.
SPLIT_ON: tuple[str, ...] = ('neutral', 'motion', 'both')
#: Relative thresholds ``routing.method='calibrated'`` chooses from; ``inf`` sends every run
#: to stage 2.
ROUTING_CANDIDATES: tuple[float, ...] = (1.0, 10.0, 100.0, 1e3, 1e4, 1e6, math.inf)


@dataclass
class WindowConfig:
    """Short MH-STP windows per body (:mod:`mhstp_ros.online.windows`).

    Attributes:
        frames: accepted frames per window.
        seconds: time-based windows of this many seconds instead (low-rate drivers);
            ``None`` = count ``frames``.
        max_gap_s: a tracking gap longer than this resets the body (s).
        cells: cells per axis of the short MH-STP grid.
        pool: stage 1 (neutral SVM, graph) sees the grid max-pooled by this factor, e.g.
            30^3 pooled by 3 is exactly the 10^3 MH-STP.
    """

    frames: int = 5
    seconds: float | None = None
    max_gap_s: float = 1.0
    cells: int = DEFAULT_CELLS
    pool: int = 3


@dataclass
class SegmentationConfig:
    """Neutral-pose SVM and the rules that cut runs (:mod:`mhstp_ros.online.segmentation`).

    A candidate tuple that is non-empty is searched on inner folds of the training subjects
    (detection F1 of held-out streams); an empty one fixes the single value beside it.

    Attributes:
        labels: how the SVM's training windows are labelled (``auto``: the first and last
            ``n_edge`` windows of a clip are neutral; ``motion``; ``ground-truth``).
        n_edge, n_edge_candidates: neutral windows at each end of a training clip.
        confirm_windows, confirm_candidates: neutral windows that end a run.
        min_run_windows, min_run_candidates: shortest run (windows) that is decided.
        max_run_windows: a run this long is decided at once (bounds memory per body).
        split: also cut a run where two actions follow one another without rest
            (:mod:`mhstp_ros.online.run_split`); the thesis (false) cuts at neutral poses
            only.
        split_on: where a run is cut: ``neutral``, at a dip of the neutral SVM's score
            inside the run; ``motion``, at a motion minimum (the body slows down between two
            repetitions of a gesture; windows need their frames, ``stage2.features``
            ``batch``); ``both``, at either (the level searched, ``split_speed`` fixed).
        split_level, split_level_candidates: ``split_on`` ``neutral`` or ``both``: the
            least neutral score (SVM decision function, > 0 neutral; three-window mean) of a
            dip that cuts a run; with candidates, they and no split are searched.
        split_speed, split_speed_candidates: ``split_on`` ``motion`` (``split_speed`` also
            ``both``): the fastest mean joint speed (m/s, three-window mean) of a minimum
            that cuts a run; with candidates, they and no split are searched.
        neutral_classes: classes whose every window is neutral (e.g. ``stand_still``).
        neutral_dim: PCA dimension before the SVM.
        neutral_max_samples: the SVM is fitted on a stratified sample of at most this many
            windows (its fit time grows with the square of it).
    """

    labels: str = 'auto'
    n_edge: int = 3
    n_edge_candidates: tuple[int, ...] = (3, 2, 1)
    confirm_windows: int = 2
    confirm_candidates: tuple[int, ...] = (2, 3)
    min_run_windows: int = 2
    min_run_candidates: tuple[int, ...] = (2, 3, 4)
    max_run_windows: int = 200
    split: bool = True
    split_level: float = 0.0
    split_level_candidates: tuple[float, ...] = (0.25, 0.0, -0.25)
    split_on: str = 'neutral'
    split_speed: float = 0.1
    split_speed_candidates: tuple[float, ...] = (0.15, 0.1)
    neutral_classes: tuple[str, ...] = ()
    neutral_dim: int = 20
    neutral_max_samples: int = 3000


@dataclass
class GraphConfig:
    """Stage 1: the action graph on PCA-reduced window vectors (:mod:`.stage1`).

    Attributes:
        dim: PCA dimension of the graph features.
        n_poses: salient poses (at most the number of training windows).
        decoder: one of :data:`mhstp_ros.learn.action_graph.DECODERS`.
    """

    dim: int = 15
    n_poses: int = 45
    decoder: str = 'global-viterbi'


@dataclass
class RoutingConfig:
    """When stage 2 decides a run in mode ``3b`` (:mod:`.classification`).

    Attributes:
        method: ``calibrated`` chooses the relative threshold from
            :data:`ROUTING_CANDIDATES` on inner folds of the training subjects;
            ``threshold`` uses ``relative_threshold`` as given.
        relative_threshold: a best action less than this many times as likely as the
            second best goes to stage 2 (``inf``: every run).
    """

    method: str = 'calibrated'
    relative_threshold: float = 100.0


def _stage2_classifier() -> ClassifierConfig:
    return ClassifierConfig(kind='rbf', C=10.0)


def _no_frames() -> FrameMatchingConfig:
    return FrameMatchingConfig(enabled=False)


def _no_augmentation() -> AugmentationConfig:
    return AugmentationConfig(enabled=False)


@dataclass
class Stage2Config:
    """Stage 2: one full MH-STP of the run and its classifier (:mod:`.stage2`).

    The sections other than the flat fields are the offline recogniser's own dataclasses
    (:data:`mhstp_ros.offline.config.VIEW_SECTIONS`), validated by the same code; the
    batch stage 2 maps them onto its recogniser as ``mhstp eval offline`` does
    (:meth:`offline_config`).

    Attributes:
        features: ``batch`` (the offline recogniser on the run's frames, trained on the
            training clips) or ``superposed`` (the run's short MH-STPs superposed).
        cells: batch: cells per axis of the body grid (the superposed grid is the
            windows' pooled by ``pool``).
        context: batch: windows of frames added before the run and, at most the
            confirming neutral windows, after it (no added latency).
        segments: time segments of the full MH-STP.
        soft: vicinity-update weight of the MH-STP (0 = off).
        pool: superposed: max-pool the short-window grid by this factor.
        arm_grid: the finer MH-STP of the arms (superposed: its windows superposed into
            ``arm_grid.segments`` segments).
        direction_grid: batch: the motion-direction MH-STP of the arms.
        reduction: reducer of the MH-STP view (``n_components`` is capped at the
            training rows minus one).
        classifier: its classifier, ``cosine``, ``svm`` or ``rbf`` online (``C`` for the
            SVMs; ``null`` = the classifier's default).
        trajectory, kinematics, frames: batch: the views fused with the MH-STP view.
        augmentation: batch: also train on augmented copies of the clips.
    """

    features: str = 'batch'
    cells: int = 15
    context: int = 2
    segments: int = 3
    soft: float = 0.6
    pool: int = 2
    arm_grid: ArmGridConfig = field(default_factory=ArmGridConfig)
    direction_grid: DirectionGridConfig = field(default_factory=DirectionGridConfig)
    reduction: ReductionConfig = field(default_factory=ReductionConfig)
    classifier: ClassifierConfig = field(default_factory=_stage2_classifier)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    kinematics: KinematicsConfig = field(default_factory=KinematicsConfig)
    frames: FrameMatchingConfig = field(default_factory=_no_frames)
    augmentation: AugmentationConfig = field(default_factory=_no_augmentation)

    def validate(self, where: str = 'stage2.') -> Stage2Config:
        """Raise :class:`ConfigError` naming the first invalid key; returns self."""
        _choice(f'{where}features', self.features, STAGE2_FEATURES)
        _at_least(f'{where}context', self.context, 0)
        for name in ('cells', 'segments', 'pool'):
            _at_least(f'{where}{name}', getattr(self, name), 1)
        if isinstance(self.soft, bool) or not isinstance(self.soft, numbers.Real) \
                or not 0.0 <= self.soft < 1.0:
            raise ConfigError(f'{where}soft must be in [0, 1), got {self.soft!r}')
        validate_views(self, where)
        _choice(f'{where}classifier.kind', self.classifier.kind, STAGE2_CLASSIFIERS)
        return self

    def offline_config(self, grid: MHSTPConfig) -> OfflineConfig:
        """The offline configuration of the batch stage 2 with body grid ``grid``.

        ``grid`` is the short windows' grid (normalisation, cube and delay follow the
        stream) with ``cells``, ``segments`` and ``soft`` of this config.
        """
        body = replace(grid, cells=int(self.cells), segments=int(self.segments),
                       soft=float(self.soft))
        return OfflineConfig(grid=body, **{name: getattr(self, name) for name in VIEW_SECTIONS})


@dataclass
class NoveltyConfig:
    """Rejection of runs unlike every training clip (:mod:`.novelty`).

    Attributes:
        enabled: report such runs as ``unknown`` (the reference rows are always fitted, so
            a trained model can switch it on).
        quantile: share of known actions by people the model never saw that is rejected by
            design (the threshold is this quantile of held-out training familiarities).
    """

    enabled: bool = False
    quantile: float = 0.01


@dataclass
class PointsConfig:
    """Training extents of action-point samples (:mod:`.action_points`, docs/online.md).

    An action point (skeleton-csv ``start_s = end_s``) marks when a repetition is complete
    enough to be recognised; its extent is not annotated. For training, a repetition spans
    ``lead_s`` before its point to ``tail_s`` after it, never reaching back before the
    previous repetition's end; ``lead_s = inf`` starts it at the previous repetition's end
    (the first one at the recording's median point spacing before its point). Time
    between the estimated extents is trained as neutral.

    Attributes:
        lead_s: seconds of the repetition before its point (``inf``: back to the previous one).
        tail_s: seconds of the repetition after its point.
    """

    lead_s: float = 1.25
    tail_s: float = 0.1


@dataclass
class DetectorConfig:
    """Sliding-window action-point detector for repeated gestures (:mod:`.point_detector`).

    Off by default and in the thesis preset. When on, the session's decisions are the
    detector's points, one per repetition, instead of one per neutral-pose run; the model
    must be trained on action points (e.g. MSRC-12). A candidate tuple that is non-empty is
    searched on subject folds of the training subjects (with the others); an empty one fixes
    the single value beside it.

    Attributes:
        enabled: train the detector and decide with it.
        history_s, history_candidates: seconds of motion each window's vector covers.
        threshold, threshold_candidates: least forest score (0..1) of a peak that emits.
        refractory, refractory_candidates: least time between two points, as a fraction
            of the median spacing of the gesture's training points.
        trees: trees of the forest.
        segments: time segments of the superposed MH-STP half of the vector.
        grid_pool: that half's grid is the windows' stage-1 grid max-pooled by this.
        steps: instants of the trajectory half.
    """

    enabled: bool = False
    history_s: float = 2.0
    history_candidates: tuple[float, ...] = (1.5, 2.5)
    threshold: float = 0.3
    threshold_candidates: tuple[float, ...] = (0.1, 0.15, 0.2, 0.25, 0.3, 0.4)
    refractory: float = 0.3
    refractory_candidates: tuple[float, ...] = (0.2, 0.3, 0.5)
    trees: int = 150
    segments: int = 3
    grid_pool: int = 2
    steps: int = 6

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first invalid field."""
        if not isinstance(self.enabled, bool):
            raise ConfigError(f'detector.enabled must be true or false, got {self.enabled!r}')
        for name, low, high in (('history', 0.0, math.inf), ('threshold', 0.0, 1.0),
                                ('refractory', 0.0, math.inf)):
            values = (getattr(self, name if name != 'history' else 'history_s'),
                      *getattr(self, f'{name}_candidates'))
            if any(isinstance(v, bool) or not isinstance(v, numbers.Real)
                   or not (low < v <= high if name == 'history' else low <= v <= high)
                   or not math.isfinite(v) for v in values):
                rng = '> 0 s' if name == 'history' else f'in [{low:g}, {high:g}]'
                raise ConfigError(f'detector.{name} and {name}_candidates must be finite '
                                  f'and {rng}, got {values}')
            setattr(self, f'{name}_candidates',
                    tuple(float(v) for v in getattr(self, f'{name}_candidates')))
        self.history_s = float(self.history_s)
        self.threshold = float(self.threshold)
        self.refractory = float(self.refractory)
        for name in ('trees', 'segments', 'grid_pool', 'steps'):
            _at_least(f'detector.{name}', getattr(self, name), 1)


#: Sections that only shape the training data: a model file written before one existed
#: loads with its defaults (what the fitted model does does not depend on them).
TRAINING_ONLY_SECTIONS: tuple[str, ...] = ('points',)
#: Sections a model file written before they existed lacks: it loads with their defaults,
#: which are what it was trained with (``detector``: off).
DEFAULTED_SECTIONS: tuple[str, ...] = (*TRAINING_ONLY_SECTIONS, 'detector')


@dataclass
class OnlineConfig:
    """Parameters of the online model (saved in the model file).

    Attributes:
        mode: ``1``, ``2``, ``3a`` or ``3b`` (thesis 6.3; see docs/online.md).
        windows, segmentation, graph, routing, stage2, novelty: the stages' settings.
        points: how action-point samples become training repetitions.
        detector: the sliding-window action-point detector (off by default).
        inner_folds: subject folds of the inner calibrations (segmentation and routing;
            novelty uses at least 10).
        random_state: seed of the GMM, the SVMs and the inner streams' clip order.
    """

    mode: str = '3b'
    windows: WindowConfig = field(default_factory=WindowConfig)
    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)
    graph: GraphConfig = field(default_factory=GraphConfig)
    routing: RoutingConfig = field(default_factory=RoutingConfig)
    stage2: Stage2Config = field(default_factory=Stage2Config)
    novelty: NoveltyConfig = field(default_factory=NoveltyConfig)
    points: PointsConfig = field(default_factory=PointsConfig)
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    inner_folds: int = 3
    random_state: int = 0

    def validate(self) -> OnlineConfig:
        """Raise :class:`ConfigError` naming the first invalid field; returns self.

        Candidate and class tuples given as lists are turned into tuples.
        """
        for name, kind in (('windows', WindowConfig), ('segmentation', SegmentationConfig),
                           ('graph', GraphConfig), ('routing', RoutingConfig),
                           ('stage2', Stage2Config), ('novelty', NoveltyConfig),
                           ('points', PointsConfig), ('detector', DetectorConfig)):
            if not isinstance(getattr(self, name), kind):
                raise ConfigError(f'{name} must be a {kind.__name__}, '
                                  f'got {type(getattr(self, name)).__name__}')
        _choice('mode', self.mode, MODES)
        _at_least('inner_folds', self.inner_folds, 2)
        w, s, g, r, s2 = self.windows, self.segmentation, self.graph, self.routing, self.stage2
        for name in ('frames', 'cells', 'pool'):
            _at_least(f'windows.{name}', getattr(w, name), 1)
        if w.seconds is not None and not w.seconds > 0:
            raise ConfigError(f'windows.seconds must be > 0 or None, got {w.seconds}')
        if not w.max_gap_s > 0:
            raise ConfigError(f'windows.max_gap_s must be > 0, got {w.max_gap_s}')
        _choice('segmentation.labels', s.labels, LABEL_METHODS)
        _at_least('segmentation.n_edge', s.n_edge, 0)
        for name in ('confirm_windows', 'min_run_windows', 'max_run_windows', 'neutral_dim',
                     'neutral_max_samples'):
            _at_least(f'segmentation.{name}', getattr(s, name), 1)
        for name, low in (('n_edge_candidates', 0), ('confirm_candidates', 1),
                          ('min_run_candidates', 1)):
            values = tuple(int(v) for v in getattr(s, name))
            if any(v < low for v in values):
                raise ConfigError(f'segmentation.{name} must all be >= {low}, got {values}')
            setattr(s, name, values)
        levels = (s.split_level, *s.split_level_candidates)
        if not isinstance(s.split, bool):
            raise ConfigError(f'segmentation.split must be true or false, got {s.split!r}')
        if any(isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v)
               for v in levels):
            raise ConfigError(f'segmentation.split_level and split_level_candidates must be '
                              f'finite numbers, got {levels}')
        s.split_level = float(s.split_level)
        s.split_level_candidates = tuple(float(v) for v in s.split_level_candidates)
        _choice('segmentation.split_on', s.split_on, SPLIT_ON)
        speeds = (s.split_speed, *s.split_speed_candidates)
        if any(isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v)
               or v <= 0 for v in speeds):
            raise ConfigError(f'segmentation.split_speed and split_speed_candidates must be '
                              f'positive speeds (m/s), got {speeds}')
        s.split_speed = float(s.split_speed)
        s.split_speed_candidates = tuple(float(v) for v in s.split_speed_candidates)
        if s.split and s.split_on != 'neutral' and s2.features != 'batch':
            raise ConfigError(f"segmentation.split_on {s.split_on!r} needs the windows' "
                              f"frames: stage2.features 'batch', got {s2.features!r}")
        s.neutral_classes = tuple(str(x) for x in s.neutral_classes)
        _at_least('graph.dim', g.dim, 1)
        _at_least('graph.n_poses', g.n_poses, 1)
        _choice('graph.decoder', g.decoder, DECODERS)
        _choice('routing.method', r.method, ROUTINGS)
        if not r.relative_threshold >= 1.0:
            raise ConfigError(f'routing.relative_threshold must be >= 1, '
                              f'got {r.relative_threshold}')
        s2.validate()
        if not 0.0 <= self.novelty.quantile < 1.0:
            raise ConfigError(f'novelty.quantile must be in [0, 1), got {self.novelty.quantile}')
        pt = self.points
        for name in ('lead_s', 'tail_s'):
            value = getattr(pt, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real) \
                    or not value >= 0 or (name == 'tail_s' and math.isinf(value)):
                raise ConfigError(f'points.{name} must be seconds >= 0'
                                  f'{" (inf allowed)" if name == "lead_s" else ""}, '
                                  f'got {value!r}')
        self.detector.validate()
        if self.detector.enabled and w.cells % (w.pool * self.detector.grid_pool):
            raise ConfigError(f'detector.grid_pool {self.detector.grid_pool} does not divide '
                              f'the stage-1 grid ({w.cells} cells pooled by {w.pool})')
        return self

    def to_dict(self) -> dict:
        """Plain JSON-able nested dict (tuples as lists, infinities as ``'inf'``)."""
        return _plain(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, d: dict) -> OnlineConfig:
        """Inverse of :meth:`to_dict`; every field must be present and no other.

        A section of :data:`DEFAULTED_SECTIONS` that is absent takes its defaults.

        Raises:
            ConfigError: naming the missing, unknown or invalid field.
        """
        if isinstance(d, dict):
            d = {**{name: _plain(dataclasses.asdict(getattr(cls(), name)))
                    for name in DEFAULTED_SECTIONS}, **d}
        return _build(cls, d, '').validate()


def _choice(name: str, value: object, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ConfigError(f'{name} must be one of {allowed}, got {value!r}')


def _at_least(name: str, value: object, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or int(value) != value \
            or int(value) < low:
        raise ConfigError(f'{name} must be an integer >= {low}, got {value!r}')


def _plain(value):
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, float) and math.isinf(value):
        return 'inf' if value > 0 else '-inf'
    return value


def _build(cls: type, d: object, where: str):
    """``cls`` (a config dataclass) from its :meth:`OnlineConfig.to_dict` form."""
    if not isinstance(d, dict):
        raise ConfigError(f'{where or "config"} must be a mapping, got {type(d).__name__}')
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(d) - set(names))
    missing = [n for n in names if n not in d]
    if unknown or missing:
        what = '; '.join(x for x in (
            f'lacks {", ".join(where + n for n in missing)}' if missing else '',
            f'has unknown {", ".join(where + n for n in unknown)}' if unknown else '') if x)
        raise ConfigError(f'online config {what}')
    values = {}
    for name in names:
        kind, value = hints[name], d[name]
        if dataclasses.is_dataclass(kind):
            values[name] = _build(kind, value, f'{where}{name}.')
        elif isinstance(value, list):
            values[name] = tuple(value)
        elif isinstance(value, str) and value in ('inf', '-inf') and kind is float:
            values[name] = float(value)
        else:
            values[name] = value
    return cls(**values)


#: Named configurations. ``'default'`` equals ``OnlineConfig()``. ``'thesis'`` is the
#: thesis' online framework (4.3-4.4, 6.3): 5-frame windows on a 10^3 grid, neutral SVM on
#: 20-D PCA with 3 edge windows, a run ended by the first neutral window and every run
#: decided, the action graph on 15-D features with 45 salient poses, relative threshold
#: 100, stage 2 the run's short MH-STPs superposed into one 10^3 segment, OCL 40-D and mean
#: cosine. The graph's features are PCA in both (docs/online.md, "Differences from the
#: thesis").
PRESETS: dict[str, OnlineConfig] = {
    'default': OnlineConfig(),
    'thesis': OnlineConfig(
        mode='3b',
        windows=WindowConfig(frames=5, cells=10, pool=1),
        segmentation=SegmentationConfig(
            n_edge=3, n_edge_candidates=(), confirm_windows=1, confirm_candidates=(),
            min_run_windows=1, min_run_candidates=(), split=False),
        graph=GraphConfig(dim=15, n_poses=45, decoder='global-viterbi'),
        routing=RoutingConfig(method='threshold', relative_threshold=100.0),
        stage2=Stage2Config(features='superposed', segments=1, soft=0.0, pool=1,
                            arm_grid=ArmGridConfig(enabled=False),
                            direction_grid=DirectionGridConfig(enabled=False),
                            reduction=ReductionConfig(method='ocl', n_components=40),
                            classifier=ClassifierConfig(kind='cosine'),
                            trajectory=TrajectoryConfig(enabled=False),
                            kinematics=KinematicsConfig(enabled=False))),
}


def preset(name: str) -> OnlineConfig:
    """A copy of ``PRESETS[name]`` (safe to modify)."""
    if name not in PRESETS:
        raise ConfigError(f'unknown online preset {name!r}; choose one of '
                          f'{", ".join(PRESETS)}')
    return copy.deepcopy(PRESETS[name])
