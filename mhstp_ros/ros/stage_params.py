"""Parameters the model-reading stage nodes share, declared once here.

Every stage node loads the same model file (``model_path``); the segmenter and the
classifier hold the same runs, so they read the same run-segmentation overrides
(``confirm_windows``, ``min_run_windows``, ``max_run_windows``; 0 = the model's). With one
parameter file under ``/**:`` both nodes get the same values.
"""

from __future__ import annotations

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.publisher import Publisher

from mhstp_ros.errors import ConfigError
from mhstp_ros.online.recognizer import OnlineRecognizer
from mhstp_ros.ros.node_support import declare

__all__ = ['ACK_TIMEOUT_S', 'declare_model', 'declare_segmentation', 'grid_shapes',
           'wait_acked']

#: How long a stopping node waits for its last messages to be acknowledged (s).
ACK_TIMEOUT_S = 2.0


def declare_model(node: Node) -> OnlineRecognizer:
    """Declare ``model_path`` and load the online model it names.

    Raises:
        ConfigError: no model path given; ModelError: the file is not a usable model.
    """
    path = declare(node, 'model_path', '',
                   'Online model file (.npz) written by `mhstp train`; every stage node '
                   'loads the same file.')
    if not path:
        raise ConfigError('parameter model_path is required (train a model with '
                          '`mhstp train`)')
    return OnlineRecognizer.load(path)


def declare_segmentation(node: Node) -> dict[str, int | None]:
    """Declare the run-segmentation overrides; keyword arguments of ``SegmentFeed``."""
    out: dict[str, int | None] = {}
    for name, what, hi in (
            ('confirm_windows', 'Neutral windows that end a run', 100),
            ('min_run_windows', 'Shortest run (windows) that is decided; shorter runs are '
                                'dropped unless decided as a kept label', 1000),
            ('max_run_windows', 'A run this long (windows) is decided at once', 100_000)):
        value = declare(node, name, 0, f"{what}; 0 = the model's value. The segmenter and "
                                       'the classifier must use the same value.',
                        range=(0, hi))
        out[name] = int(value) or None
    return out


def grid_shapes(recognizer: OnlineRecognizer) -> list[tuple[int, int, int]]:
    """The short windows' grid shapes (main grid first): what the codec checks against."""
    return recognizer.windows_.grid_shapes()


def wait_acked(node: Node, publisher: Publisher, timeout_s: float = ACK_TIMEOUT_S) -> None:
    """Wait until every reliable subscriber acknowledged what ``publisher`` sent.

    A stopping node calls this after publishing what it held: a process that exits with
    samples still unacknowledged may lose them.
    """
    if not publisher.wait_for_all_acked(Duration(seconds=timeout_s)):
        node.get_logger().warn(f'{publisher.topic_name}: not every subscriber acknowledged '
                               f'the last messages within {timeout_s} s')
