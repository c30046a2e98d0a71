"""The encoder board: a population of SimpleRoom-v0 encoders, each with the paper's latent-only
TD3 agent trained on it at one budget, set against cheap metrics of the encoders; and the
verdict it gives on a new encoder (its agent's late success predicted, with an interval).

- :mod:`.metrics`: the benchmark's figures the board correlates, by flat names;
- :mod:`.statistics`: rank correlations with bootstrap intervals; the calibrated predictor;
- :mod:`.records`: ``board.json`` (the repository's ``results/board/board.json``; the package
  carries a copy, :data:`~lidar_nav_envs.board.records.PACKAGED_BOARD`);
- :mod:`.build`: the board from its members' experiment folders and benchmark rows;
- :mod:`.verdict`: the prediction for one encoder, its place, and whether to trust it.

numpy only, except the rank correlations (scipy) when a board is built. ``bench-encoders``
prints the verdict; the page is ``docs/results/board.md``.
"""

from lidar_nav_envs.board.metrics import BOARD_METRICS, METRIC_NAMES, BoardMetric, metrics_of
from lidar_nav_envs.board.records import (
    PACKAGED_BOARD,
    Board,
    BoardError,
    BoardRow,
    read_board,
)
from lidar_nav_envs.board.verdict import MAX_TRUSTED_WIDTH, Verdict, verdict, verdict_lines

__all__ = [
    "BOARD_METRICS",
    "MAX_TRUSTED_WIDTH",
    "METRIC_NAMES",
    "PACKAGED_BOARD",
    "Board",
    "BoardError",
    "BoardMetric",
    "BoardRow",
    "Verdict",
    "metrics_of",
    "read_board",
    "verdict",
    "verdict_lines",
]
