"""The encoder benchmark: how well an encoder's latent describes a scan, and what it is worth.

:func:`bench_encoders` compares any number of encoders (bundled names, ``"module:attribute"``,
protocol objects, torch modules; see :mod:`lidar_nav_envs.encoders`) on one collected dataset
(:mod:`lidar_nav_envs.datasets`) and writes ``results.md``, ``results.csv``, ``results.json``,
``reconstructions.png`` and ``errors.png`` into an output folder. numpy only; torch is imported
only where a torch model runs, scipy only for Welch's test.

The modules, in the order a run uses them:

- :mod:`~lidar_nav_envs.encoder_eval.splits`: the dataset folder and its (capped) splits;
- :mod:`~lidar_nav_envs.encoder_eval.latents`: scans -> encoder inputs -> posterior means;
- :mod:`~lidar_nav_envs.encoder_eval.reconstruction`: FP, FN, MSE of decoded occupancy images
  (the paper's reconstruction table) and how each kind of encoder is decoded;
- :mod:`~lidar_nav_envs.encoder_eval.probes`: ridge probes from latents to the probe targets
  (pole position, nearest-obstacle distance);
- :mod:`~lidar_nav_envs.encoder_eval.probe_set`: the agent probes' fixed, seeded probe set (the
  scripted oracle's states, actions and candidate targets), kept as ``probe_set.npz``;
- :mod:`~lidar_nav_envs.encoder_eval.probe_models`: the agent probes' learners (ridge and
  logistic regression with cross-validated penalties, a small MLP, the AUC), numpy only;
- :mod:`~lidar_nav_envs.encoder_eval.agent_probes`: the expert-action and reward probes on
  held-out episodes, with their cost in CPU-seconds;
- :mod:`~lidar_nav_envs.encoder_eval.stats`: per-metric summaries and Welch's t-test (scipy);
- :mod:`~lidar_nav_envs.encoder_eval.rl_results`: success rates of an RL experiment folder;
- :mod:`~lidar_nav_envs.encoder_eval.report`: ``results.md``, ``results.csv``, ``results.json``;
- :mod:`~lidar_nav_envs.encoder_eval.figures`: ``reconstructions.png`` and ``errors.png``;
- :mod:`~lidar_nav_envs.encoder_eval.run`: :func:`bench_encoders`, the steps above in order;
- :mod:`~lidar_nav_envs.encoder_eval.verdict_only`: :func:`bench_verdict`, the encoder board's
  predicting metric alone and its verdict (``bench-encoders --verdict-only``).
"""

from __future__ import annotations

from lidar_nav_envs.encoder_eval.errors import BenchmarkError, EncoderError
from lidar_nav_envs.encoder_eval.latents import DEFAULT_BATCH_SIZE, encode_dataset
from lidar_nav_envs.encoder_eval.probes import (
    FALLBACK_LAMBDA,
    NO_PROBE,
    PROBE_TARGETS,
    RIDGE_LAMBDAS,
    ProbeResult,
    ProbeTarget,
    RidgeModel,
    fit_ridge,
    linear_probe,
    nearest_obstacle_distance,
)
from lidar_nav_envs.encoder_eval.reconstruction import (
    RECONSTRUCTION_METRICS,
    ReconstructionResult,
    reconstruction_errors,
    reconstruction_metrics,
)
from lidar_nav_envs.encoder_eval.report import (
    CSV_COLUMNS,
    METRIC_DEFINITIONS,
    results_csv,
    results_markdown,
)
from lidar_nav_envs.encoder_eval.rl_results import read_rl_experiment
from lidar_nav_envs.encoder_eval.run import bench_encoders
from lidar_nav_envs.encoder_eval.splits import resolve_dataset
from lidar_nav_envs.encoder_eval.stats import WelchResult, welch_t_test
from lidar_nav_envs.encoder_eval.verdict_only import bench_verdict

__all__ = [
    "CSV_COLUMNS",
    "DEFAULT_BATCH_SIZE",
    "FALLBACK_LAMBDA",
    "METRIC_DEFINITIONS",
    "NO_PROBE",
    "PROBE_TARGETS",
    "RECONSTRUCTION_METRICS",
    "RIDGE_LAMBDAS",
    "BenchmarkError",
    "EncoderError",
    "ProbeResult",
    "ProbeTarget",
    "ReconstructionResult",
    "RidgeModel",
    "WelchResult",
    "bench_encoders",
    "bench_verdict",
    "encode_dataset",
    "fit_ridge",
    "linear_probe",
    "nearest_obstacle_distance",
    "read_rl_experiment",
    "reconstruction_errors",
    "reconstruction_metrics",
    "resolve_dataset",
    "results_csv",
    "results_markdown",
    "welch_t_test",
]
