"""What did an end-to-end agent's encoder learn about the target pole? Against where it started.

The paper's no-pretraining agent feeds the scan into an untrained encoder of the range VAE's
architecture and trains it end to end with TD3 (``lidar-nav train --obs range-encoder``, or the
``no-pretraining`` setup of ``lidar-nav experiment``). This script scores, with the encoder
benchmark's pole-information probes (:mod:`lidar_nav_envs.encoder_eval.pole`), the encoder each
such agent learned (its actor's, read from the run folder) beside the encoder that run started
from (rebuilt from its config: the same seed gives the same initial weights), and any bundled
models named with ``--with``. Such an encoder has no decoder, so only the probes are filled.

Run from the repository root, e.g. on the experiment's three seeds::

    .venv/bin/python examples/probe_agent_encoders.py --dataset runs/data-simple \\
        --runs runs/experiment-latent/no-pretraining --max-scans 1000 \\
        --with range-vae-simple-k16,range-vae-simple-k16-small-objects-x20 \\
        --out runs/encoders/simple-pole-no-pretraining

``--runs`` takes run folders, or a setup folder of an experiment (its ``seed-*`` folders). One
run folder alone also works with the CLI, without the initial reference:
``lidar-nav bench-encoders --encoders runs/.../seed-0 ...``.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from lidar_nav_envs.encoder_eval import bench_encoders, resolve_dataset, results_markdown
from lidar_nav_envs.rl import TrainingRunError, load_agent_encoder


def run_folders(specs: list[str]) -> list[Path]:
    """Each spec as itself if it holds a run (``config.json``), else its ``seed-*`` folders."""
    folders: list[Path] = []
    for spec in specs:
        path = Path(spec)
        seeds = sorted(path.glob("seed-*")) if not (path / "config.json").exists() else [path]
        if not seeds:
            raise SystemExit(f"error: {path} is neither a run folder nor holds seed-* folders")
        folders.extend(seeds)
    return folders


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--dataset", required=True, help="a collected SimpleRoom dataset")
    parser.add_argument(
        "--runs", required=True, help="comma-separated run folders or experiment setup folders"
    )
    parser.add_argument("--out", required=True, help="folder for results.md/csv/json")
    parser.add_argument("--max-scans", type=int, default=1000, help="scans per split at most")
    parser.add_argument("--with", dest="bundled", default="", help="bundled models beside them")
    parser.add_argument("--seed", type=int, default=0, help="the benchmark's seed (subsets)")
    args = parser.parse_args(argv)

    encoders: list = []
    try:
        for folder in run_folders([s for s in args.runs.split(",") if s]):
            encoders += [load_agent_encoder(folder), load_agent_encoder(folder, initial=True)]
    except TrainingRunError as error:
        raise SystemExit(f"error: {error}") from error
    encoders += [name for name in args.bundled.split(",") if name]
    command = shlex.join(["python", "examples/probe_agent_encoders.py", *sys.argv[1:]])
    results = bench_encoders(
        resolve_dataset(args.dataset),
        encoders,
        args.out,
        max_scans=args.max_scans,
        seed=args.seed,
        command=command if argv is None else None,
    )
    print(results_markdown(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
