"""Make the encoder board's population and its agent runs (the maintainers' script).

The board (``results/board``) is a population of SimpleRoom-v0 encoders, each with the paper's
latent-only TD3 agent trained on it at one budget and seed count, so that cheap metrics of the
encoders can be checked against what the agent does. This script makes it, one *item* at a
time, in the order of :data:`ITEMS`; every item is resumable and skipped once done, so the same
command carries on after a stop, and two copies of it (one per core) share the queue through a
lock folder per item::

    taskset -c 1 python examples/encoder_board.py make          # the whole queue, one core
    python examples/encoder_board.py list                       # what is done, what is left
    python examples/encoder_board.py bench                      # the cheap metrics of all
    python examples/encoder_board.py build                      # results/board/board.json
    python examples/encoder_board.py verdicts                   # the predictor's cost
    python examples/encoder_board.py recipe                     # the image-VAE tries' curves
    python examples/encoder_board.py cluttered --steps 200000   # the ClutteredRoom pilot
    taskset -c 1 python examples/encoder_board.py cluttered-agents  # its board's agents
    python examples/encoder_board.py cluttered-bench            # their cheap metrics
    python examples/encoder_board.py cluttered-build            # results/board/cluttered

Items:

- ``vae:RUN``: ``lidar-nav train-vae`` of one range VAE on ``runs/data-simple`` (or the
  fine-tuning of a bundled image VAE, :data:`IMAGE_VAE_RUNS_OF_BOARD`), then
  ``lidar-nav export-vae`` of the run (and of its snapshots) into ``results/board/encoders``
  (the weights live there, outside the wheel);
- ``agents:MEMBER``: the experiment's latent-only TD3 on the member's latent,
  :data:`SEEDS` seeds, :data:`BUDGET_STEPS` steps, into ``runs/board/agents/MEMBER``.

Every command an item runs is appended to ``results/board/commands.log`` as it starts. The
dataset: ``lidar-nav collect --preset simple --out runs/data-simple``.

``bench`` runs ``lidar-nav bench-encoders`` on each member made so far (``runs/board/bench``);
``build`` sets each member's late success beside its metrics (:mod:`lidar_nav_envs.board`)
into ``results/board/board.json``, a copy into the package (``lidar_nav_envs/board/board.json``,
what ``bench-encoders``' verdict reads), and the board's figures. ``verdicts`` runs
``bench-encoders --verdict-only`` on the members (``runs/board/verdicts``): the predictor's own
cost, which a second ``build`` puts on the board.

``cluttered`` and ``cluttered-agents`` begin the same board for ClutteredRoom-v0 with the goal
observed (an obstacle-avoidance task, :data:`CLUTTERED_MEMBERS` against the scan-blind
control): a pilot at a given budget, then every member's agents at
:data:`CLUTTERED_BUDGET_STEPS`, their results and their commands (``commands.log``) kept in
``results/board/cluttered/``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shlex
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

ROOT = Path.cwd()
"""Where the board is made: the repository root (run the script from there)."""
DATASET = "runs/data-simple"
CLUTTERED_DATASET = "runs/data-cluttered"
"""The ClutteredRoom board's dataset (its VAEs' and its benchmark's): ``lidar-nav collect
--preset cluttered --out runs/data-cluttered``."""
VAE_RUNS = Path("runs/board/vae")
AGENT_RUNS = Path("runs/board/agents")
ENCODERS = Path("results/board/encoders")
LOG = Path("results/board/commands.log")
LOCKS = Path("runs/board/locks")
BENCH = Path("runs/board/bench")
BENCH_KEPT = Path("results/board/bench")
"""Each member's ``bench-encoders`` ``results.json``, kept in the repository as ``MEMBER.json``
(the ``runs/`` folders go with the machine; a build reads these)."""
VERDICTS = Path("runs/board/verdicts")
BENCH_MAX_SCANS = 1000
"""Scans per split of the board's benchmark (its cost is stated beside it)."""
BOARD = Path("results/board/board.json")
AGENTS_RECORD = Path("results/board/agents.json")
"""Every member's agent results (and the control's), as ``build`` last read them from
``runs/board/agents``: kept in the repository, so a later ``build`` (a new metric, a new
member) needs the hours of agent runs of none but the new members."""
PACKAGED = Path("lidar_nav_envs/board/board.json")

BUDGET_STEPS = 60_000
"""Environment steps per seed of every member's agent (30 epochs of 2,000 steps)."""
SEEDS = (0, 1, 2)
VAE_IMAGES = 64_000
"""Training scans of every range VAE trained for the board (equal budgets; batch 64, fp32)."""
SNAPSHOT_EVERY = 16_000


@dataclass(frozen=True)
class VAERun:
    """One range-VAE training of the board, and the members it gives."""

    name: str
    small_object_weight: float = 20.0
    beta: float = 1.0
    latent_dim: int = 16
    snapshots: tuple[int, ...] = ()
    dataset: str = DATASET
    """The scans it trains on (the ClutteredRoom board's: :data:`CLUTTERED_DATASET`)."""

    @property
    def members(self) -> dict[str, str]:
        """Member name -> encoder spec (the exported model in :data:`ENCODERS`)."""
        names = {self.name: str(ENCODERS / self.name)}
        for images in self.snapshots:
            member = f"{self.name}-at-{images // 1000}k"
            names[member] = str(ENCODERS / member)
        return names

    @property
    def exports(self) -> dict[str, str]:
        """What its ``vae`` item exports (its members): name -> encoder spec."""
        return self.members


VAE_RUNS_OF_BOARD: tuple[VAERun, ...] = (
    VAERun("range-x20", snapshots=(SNAPSHOT_EVERY, 2 * SNAPSHOT_EVERY)),
    VAERun("range-x3", small_object_weight=3.0),
    VAERun("range-x100", small_object_weight=100.0),
    VAERun("range-x300", small_object_weight=300.0),
    VAERun("range-x20-beta0.3", beta=0.3),
    VAERun("range-x20-beta3", beta=3.0),
    VAERun("range-x20-k8", latent_dim=8),
    VAERun("range-x20-k32", latent_dim=32),
)


IMAGE_VAE_IMAGES = 16_000
"""Training images of an image-VAE fine-tuning unless it says otherwise (batch 32, bf16
autocast: about 25 images/s on one core of a CPU with AVX512-BF16, against 6 in fp32; the
bundled image VAEs were trained in bf16 too)."""


@dataclass(frozen=True)
class ImageVAERun:
    """One image-VAE fine-tuning of the board: a bundled image VAE, or another try's export
    in :data:`ENCODERS` (kept in the repository, so a fresh clone goes on from it), trained on
    for :attr:`images` more images with another small-object weight (the recipe tries for an
    image VAE that carries the pole and draws the room)."""

    name: str
    init_from: str
    """A bundled image VAE's name or an exported try (``results/board/encoders/NAME``)."""
    small_object_weight: float
    member: bool = False
    """Whether the board trains agents on it (a member); else a recipe try only."""
    beta: float = 1.0
    """KL weight of the fine-tuning (1: the paper's)."""
    images: int = IMAGE_VAE_IMAGES
    """Training images of the fine-tuning."""
    decoder_only: bool = False
    """Whether it trains the decoder alone (the encoder, so the latent, kept)."""
    learning_rate: float = 1e-3
    """Adam's step size (the bundled image VAEs': 0.001)."""

    @property
    def members(self) -> dict[str, str]:
        """Member name -> encoder spec (the exported model in :data:`ENCODERS`)."""
        return self.exports if self.member else {}

    @property
    def exports(self) -> dict[str, str]:
        """What its ``vae`` item exports: name -> encoder spec."""
        return {self.name: str(ENCODERS / self.name)}


IMAGE_SNAPSHOT_EVERY = 4_000

IMAGE_VAE_RUNS_OF_BOARD: tuple[ImageVAERun, ...] = (
    # the paper's ELBO model, then the pole's pixels weighted 30 times: keep the walls, add the pole
    ImageVAERun("image-elbo-then-x30", "image-vae-simple-k16", 30.0),
    # the x1000 model (carries the pole), then a weight of 10: draw the walls again
    ImageVAERun(
        "image-x1000-then-x10", "image-vae-simple-k16-small-objects-x1000", 10.0, member=True
    ),
    # the paper's ELBO model, then a weight of 300
    ImageVAERun("image-elbo-then-x300", "image-vae-simple-k16", 300.0, member=True),
    # the x1000 model, then a weight of 100
    ImageVAERun("image-x1000-then-x100", "image-vae-simple-k16-small-objects-x1000", 100.0),
    # that one, then a weight of 30 (the pole's weight lowered in two steps)
    ImageVAERun(
        "image-x1000-then-x100-then-x30",
        str(ENCODERS / "image-x1000-then-x100"),
        30.0,
        member=True,
    ),
    # the paper's ELBO model, then a weight of 1000
    ImageVAERun("image-elbo-then-x1000", "image-vae-simple-k16", 1000.0),
    # the ELBO-then-1000 one (its latent begins to carry the pole), then a weight of 100
    ImageVAERun("image-elbo-then-x1000-then-x100", str(ENCODERS / "image-elbo-then-x1000"), 100.0),
    # the two-step one, then a weight of 10 (1000 -> 100 -> 30 -> 10)
    ImageVAERun(
        "image-x1000-then-x100-then-x30-then-x10",
        str(ENCODERS / "image-x1000-then-x100-then-x30"),
        10.0,
        member=True,
    ),
    # the x1000-then-x100 one, then a weight of 30 at a KL weight of 0.3 (more of the latent
    # for the walls than the same step at the paper's KL weight)
    ImageVAERun(
        "image-x1000-then-x100-then-x30-beta0.3",
        str(ENCODERS / "image-x1000-then-x100"),
        30.0,
        beta=0.3,
    ),
    # the two-step one, then a weight of 10 at a KL weight of 0.3
    ImageVAERun(
        "image-x1000-then-x100-then-x30-then-x10-beta0.3",
        str(ENCODERS / "image-x1000-then-x100-then-x30"),
        10.0,
        beta=0.3,
    ),
    # the 1000 -> 100 -> 30 -> 10 one trained on at 10 for 48,000 more images (the walls take
    # long: the paper-ELBO model saw 100,000; after 32,000 its MSE was 412.6, the goal 412.5,
    # after 48,000 415.7: the MSE stops falling at this step size)
    ImageVAERun(
        "image-x1000-then-x100-then-x30-then-x10-longer",
        str(ENCODERS / "image-x1000-then-x100-then-x30-then-x10"),
        10.0,
        images=48_000,
    ),
    # that one, then 8,000 images at a tenth of the step size (the learning rate decayed): the
    # MSE falls to 361, below the paper-ELBO model's, with the pole kept (the recipe's goal met)
    ImageVAERun(
        "image-x1000-then-x100-then-x30-then-x10-longer-then-lr0.0001",
        str(ENCODERS / "image-x1000-then-x100-then-x30-then-x10-longer"),
        10.0,
        member=True,
        images=8_000,
        learning_rate=1e-4,
    ),
    # the 1000 -> 100 -> 30 one with its encoder kept (its latent carries the pole and knows the
    # room: obstacle probe R^2 near the paper-ELBO model's) and its decoder trained on at 10
    ImageVAERun(
        "image-x1000-then-x100-then-x30-then-decoder-x10",
        str(ENCODERS / "image-x1000-then-x100-then-x30"),
        10.0,
        images=32_000,
        decoder_only=True,
    ),
)

FIXED_MEMBERS: dict[str, str] = {
    # the bundled SimpleRoom encoders
    "bundled-range-vae": "range-vae-simple-k16",
    "bundled-range-x20": "range-vae-simple-k16-small-objects-x20",
    "bundled-range-x1000": "range-vae-simple-k16-small-objects-x1000",
    # encoders that are not VAEs
    "sector-minimum": "lidar_nav_envs.scan_features:SectorMinimum",
    "sector-mean": "lidar_nav_envs.scan_features:SectorMean",
    "random-projection": "lidar_nav_envs.scan_features:RandomProjection",
    "untrained-range-vae": "lidar_nav_envs.models.untrained:untrained_range_vae",
}
IMAGE_MEMBERS: dict[str, str] = {
    "bundled-image-vae": "image-vae-simple-k16",
    "bundled-image-beta3": "image-vae-simple-k16-beta3",
    "bundled-image-x1000": "image-vae-simple-k16-small-objects-x1000",
}
CONTROL = "learned-pole-blind"
"""The learned pole-blind control (the experiment's setup of that name) at the same budget."""


def members() -> dict[str, str]:
    """Every member of the board: name -> encoder spec."""
    found = dict(FIXED_MEMBERS)
    for run in VAE_RUNS_OF_BOARD:
        found.update(run.members)
    found.update(IMAGE_MEMBERS)
    for image_run in IMAGE_VAE_RUNS_OF_BOARD:
        found.update(image_run.members)
    return found


def benchmarked() -> dict[str, str]:
    """What ``bench`` benchmarks: every member and every image-VAE recipe try."""
    found = members()
    for image_run in IMAGE_VAE_RUNS_OF_BOARD:
        found.update(image_run.exports)
    return found


def _vae_run(name: str) -> VAERun | ImageVAERun:
    runs = (*VAE_RUNS_OF_BOARD, *IMAGE_VAE_RUNS_OF_BOARD, *CLUTTERED_VAE_RUNS)
    return next(r for r in runs if r.name == name)


def items() -> list[str]:
    """The queue: a few agent runs first (so the board has rows early), then trainings and
    the agents on what they made, the image encoders' slow agents last."""
    first = [CONTROL, "bundled-range-x20", "bundled-range-vae", "sector-minimum"]
    queue = [f"agents:{m}" for m in first]
    for index, run in enumerate(VAE_RUNS_OF_BOARD):
        queue.append(f"vae:{run.name}")
        queue += [f"agents:{m}" for m in run.members]
        if index == 0:  # the image VAE of the pitfall early, the other image members last
            queue.append(f"agents:{next(iter(IMAGE_MEMBERS))}")
    queue += [f"agents:{m}" for m in FIXED_MEMBERS if m not in first]
    queue += [f"agents:{m}" for m in IMAGE_MEMBERS if f"agents:{m}" not in queue]
    for image_run in IMAGE_VAE_RUNS_OF_BOARD:
        queue.append(f"vae:{image_run.name}")
        queue += [f"agents:{m}" for m in image_run.members]
    return queue


def _log(command: list[str], log: Path = LOG) -> None:
    """Append ``command`` to ``log`` (a board's ``commands.log``) as it starts."""
    log.parent.mkdir(parents=True, exist_ok=True)
    with log.open("a") as handle:
        handle.write(f"{time.strftime('%Y-%m-%d %H:%M:%S')} {shlex.join(command)}\n")


def _run(command: list[str], log: Path = LOG) -> None:
    _log(command, log)
    subprocess.run(command, check=True, cwd=ROOT)


def _lidar_nav(*args: str) -> list[str]:
    return [sys.executable, "-m", "lidar_nav_envs.cli", *args]


def _training_command(run: VAERun | ImageVAERun) -> list[str]:
    folder = VAE_RUNS / run.name
    if isinstance(run, ImageVAERun):
        return _lidar_nav(
            "train-vae", "--model", "image", "--dataset", DATASET, "--run-dir", str(folder),
            "--init-from", run.init_from, "--small-object-weight", str(run.small_object_weight),
            "--beta", str(run.beta), "--max-images", str(run.images), "--batch-size", "32",
            "--lr", str(run.learning_rate),
            "--precision", "bf16", "--threads", "1", "--seed", "0",
            "--snapshot-every", str(IMAGE_SNAPSHOT_EVERY),
            *(["--decoder-only"] if run.decoder_only else []),
        )  # fmt: skip
    command = _lidar_nav(
        "train-vae", "--model", "range", "--dataset", run.dataset, "--run-dir", str(folder),
        "--latent-dim", str(run.latent_dim), "--beta", str(run.beta),
        "--small-object-weight", str(run.small_object_weight),
        "--max-images", str(VAE_IMAGES), "--batch-size", "64", "--threads", "1",
        "--precision", "fp32", "--seed", "0",
    )  # fmt: skip
    if run.snapshots:
        command += ["--snapshot-every", str(SNAPSHOT_EVERY)]
    return command


def _train_vae(run: VAERun | ImageVAERun, log: Path = LOG) -> None:
    folder = VAE_RUNS / run.name
    exported = ENCODERS / f"{run.name}.json"
    if not exported.is_file():
        command = _training_command(run)
        if (folder / "checkpoint.pt").is_file():
            command.append("--resume")
        _run(command, log)
    for member, spec in run.exports.items():
        if Path(spec + ".json").is_file():
            continue
        command = _lidar_nav("export-vae", "--run-dir", str(folder), "--name", member)
        command += ["--out", str(ENCODERS)]
        if member != run.name:
            command += ["--snapshot", str(int(member.rsplit("-at-", 1)[1][:-1]) * 1000)]
        _run(command, log)


def _agents(member: str) -> None:
    spec = None if member == CONTROL else members()[member]
    _run(
        [
            sys.executable, str(Path(__file__).resolve()), "agents", member,
        ]
        + ([] if spec is None else ["--encoder", spec])
    )  # fmt: skip


def _agents_now(member: str, encoder: str | None) -> None:
    """Train the member's agents in this process (the experiment's batched engine)."""
    from lidar_nav_envs.experiment import SETUPS, run_experiment
    from lidar_nav_envs.rl import AgentConfig

    setup = dict(SETUPS[CONTROL]) if encoder is None else {"observation": "latent"}
    if encoder is not None:
        setup["encoder"] = encoder
    base = AgentConfig(total_steps=BUDGET_STEPS, encoder_precision="fp32")
    run_experiment(AGENT_RUNS / member, setups={member: setup}, seeds=SEEDS, base=base)


def _done(item: str) -> bool:
    kind, _, name = item.partition(":")
    if kind == "vae":
        run = _vae_run(name)
        return all(Path(spec + ".json").is_file() for spec in run.exports.values())
    curves = AGENT_RUNS / name / "curves.csv"
    epochs = (BUDGET_STEPS // 2000) * len(SEEDS)
    return curves.is_file() and len(curves.read_text().splitlines()) - 1 >= epochs


def _exists(spec: str) -> bool:
    """Whether an encoder spec names an encoder there is (bundled, a fixed map, or an export
    its VAE run has made in :data:`ENCODERS`)."""
    return not spec.startswith(str(ENCODERS)) or Path(spec + ".json").is_file()


def _made(member: str) -> bool:
    """Whether the SimpleRoom member's encoder exists (:func:`_exists`)."""
    return _exists(benchmarked()[member])


def _ready(item: str) -> bool:
    """An agent item waits for its encoder's export."""
    kind, _, name = item.partition(":")
    return kind != "agents" or name == CONTROL or _made(name)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def _holder(lock: Path) -> int | None:
    """The process id written in a lock folder (``None``: none written yet)."""
    try:
        return int((lock / "pid").read_text())
    except (FileNotFoundError, ValueError):
        return None


@contextlib.contextmanager
def _claimed(item: str) -> Iterator[bool]:
    """Hold the item's lock folder (with this process's id in it) while its work runs
    (``True``), or ``False`` where another running copy of the script holds it: two copies,
    one per core, share the work. A lock whose process is gone (a copy stopped by a crash or
    the end of a session) is taken over."""
    from lidar_nav_envs.io import write_text

    LOCKS.mkdir(parents=True, exist_ok=True)
    lock = LOCKS / item.replace(":", "-")
    try:
        lock.mkdir()
    except FileExistsError:
        holder = _holder(lock)
        if holder is None or _alive(holder):
            yield False
            return
        print(f"== {item}: its lock's process {holder} is gone; taking it over", flush=True)
    write_text(lock / "pid", str(os.getpid()))
    try:
        yield True
    finally:
        (lock / "pid").unlink(missing_ok=True)
        lock.rmdir()


def make(only: list[str]) -> None:
    """Work through the queue (or only the items ``only`` names, in the queue's order)."""
    for item in items():
        if (only and item not in only) or _done(item) or not _ready(item):
            continue
        with _claimed(item) as mine:
            if not mine:
                continue
            kind, _, name = item.partition(":")
            print(f"== {item}", flush=True)
            try:
                if kind == "vae":
                    _train_vae(_vae_run(name))
                else:
                    _agents(name)
            except subprocess.CalledProcessError as error:  # the next items need not wait
                print(f"== {item} failed ({error}); the queue goes on", flush=True)


def bench() -> None:
    """``bench-encoders`` of every member made so far and not benchmarked yet, one member per
    folder ``runs/board/bench/MEMBER``: :func:`bench_members`."""
    made = {name: spec for name, spec in benchmarked().items() if _made(name)}
    bench_members(made, DATASET, BENCH, BENCH_KEPT)


def _keep(results: Path, kept: Path) -> None:
    """Copy a member's ``results.json`` to ``kept`` (atomically: a build never reads half)."""
    from lidar_nav_envs.io import write_text

    write_text(kept, results.read_text())


def _bench_results(root: Path, kept: Path) -> list[Path]:
    """The members' ``results.json``: those kept in the repository, and those in ``root``'s
    folders not kept (a build reads both; a later file's row replaces an earlier one's)."""
    names = {path.stem for path in kept.glob("*.json")}
    found = [path for path in root.glob("*/results.json") if path.parent.name not in names]
    return sorted(found) + sorted(kept.glob("*.json"))


def bench_members(
    specs: dict[str, str], dataset: str, root: Path, kept: Path, log: Path = LOG
) -> None:
    """``bench-encoders`` on ``dataset`` of each member ``specs`` names, one per folder
    ``root/MEMBER``, its ``results.json`` kept as ``kept/MEMBER.json`` and each command
    appended to ``log`` (resumable: a member with its results is skipped; the agent probes'
    probe set is built once and copied to each folder; two copies share the members through
    the lock folders)."""
    import shutil

    for name, spec in specs.items():
        out = root / name
        if (kept / f"{name}.json").is_file():
            continue
        if (out / "results.json").is_file():
            _keep(out / "results.json", kept / f"{name}.json")
            continue
        with _claimed(f"{root.parent.name}-bench:{name}") as mine:  # one lock per board
            if not mine:
                continue
            probe_sets = sorted(root.glob("*/probe_set.npz"))
            out.mkdir(parents=True, exist_ok=True)
            if probe_sets and not (out / "probe_set.npz").exists():
                shutil.copyfile(probe_sets[0], out / "probe_set.npz")
            _run(
                _lidar_nav(
                    "bench-encoders", "--dataset", dataset, "--encoders", spec,
                    "--max-scans", str(BENCH_MAX_SCANS), "--threads", "1", "--out", str(out),
                ),
                log,
            )  # fmt: skip
            _keep(out / "results.json", kept / f"{name}.json")


def verdicts() -> None:
    """``bench-encoders --verdict-only`` of every member on the board, in one call (the
    predictor's metric alone, timed per encoder): the predictor's cost on the board."""
    from lidar_nav_envs.board import read_board

    on_board = {row.encoder for row in read_board(BOARD).rows}
    specs = [spec for name, spec in members().items() if name in on_board]
    _run(
        _lidar_nav(
            "bench-encoders", "--dataset", DATASET, "--encoders", ",".join(specs),
            "--max-scans", str(BENCH_MAX_SCANS), "--threads", "1", "--verdict-only",
            "--out", str(VERDICTS),
        )
    )  # fmt: skip


def _recorded_commands(log: Path = LOG) -> list[str]:
    """A board's ``commands.log`` as a user would type it: ``lidar-nav ...`` and
    ``python examples/encoder_board.py ...`` (the interpreter's path left out)."""
    found = []
    for line in log.read_text().splitlines() if log.is_file() else []:
        words = shlex.split(line)[2:]
        if words[1:3] == ["-m", "lidar_nav_envs.cli"]:
            words = ["lidar-nav", *words[3:]]
        elif words[1].endswith("encoder_board.py"):
            words = ["python", "examples/encoder_board.py", *words[2:]]
        command = shlex.join(words)
        if command not in found:
            found.append(command)
    return found


def _recorded(path: Path) -> dict[str, dict]:
    """A record of agent results kept in the repository (name -> result), or none yet."""
    return json.loads(path.read_text()) if path.is_file() else {}


def _agent_results(
    record: Path = AGENTS_RECORD,
    runs: Path = AGENT_RUNS,
    specs: dict[str, str | None] | None = None,
    budget_steps: int = BUDGET_STEPS,
) -> dict[str, dict]:
    """``record`` (:data:`AGENTS_RECORD`) with what the experiment folders in ``runs`` hold
    now put in, for each name of ``specs`` (name -> encoder spec, kept beside the results where
    given; default: the control and every member) that reached ``budget_steps`` (written
    back): the agent results a build uses where a member's experiment folder is gone."""
    from lidar_nav_envs.board import BoardError
    from lidar_nav_envs.board.build import agent_result
    from lidar_nav_envs.io import write_json

    found = _recorded(record)
    for name, spec in (specs or dict.fromkeys([CONTROL, *members()])).items():
        try:
            result = agent_result(runs / name, name)
        except BoardError:
            continue
        if min(result["steps"]) >= budget_steps:
            found[name] = result if spec is None else {"encoder": spec, **result}
    write_json(record, dict(sorted(found.items())))
    return found


def _board_record(dataset: str, preset: str, **board) -> dict:
    """``build_board(**board)`` at the board's seeds and scans per split, with the benchmark's
    command on ``dataset`` (made by ``lidar-nav collect --preset PRESET``) recorded."""
    from lidar_nav_envs.board.build import build_board

    record = build_board(seeds=SEEDS, bench_max_scans=BENCH_MAX_SCANS, **board)
    record["bench"] = (
        f"lidar-nav bench-encoders --dataset {dataset} --max-scans {BENCH_MAX_SCANS} "
        f"(the dataset: lidar-nav collect --preset {preset} --out {dataset})"
    )
    return record


def _say_missing(record: dict) -> None:
    for name, why in record["missing"].items():
        print(f"  not on it yet: {name}: {why}")


def build() -> None:
    """``results/board/board.json`` and its packaged copy, from the agents (their experiment
    folders, else :data:`AGENTS_RECORD`) and the bench."""
    from lidar_nav_envs.board.report import write_board_report
    from lidar_nav_envs.io import write_json

    record = _board_record(
        DATASET,
        "simple",
        members=members(),
        agents=AGENT_RUNS,
        recorded_agents=_agent_results(),
        bench_results=_bench_results(BENCH, BENCH_KEPT),
        control=CONTROL,
        budget_steps=BUDGET_STEPS,
        commands=_recorded_commands(),
        verdict_results=found if (found := VERDICTS / "verdict.json").is_file() else None,
    )
    write_json(BOARD, record)
    write_json(PACKAGED, record)
    write_board_report(record, BOARD.parent)
    write_recipe(recipe_rows())
    cluttered = write_cluttered_results()
    print(
        f"{len(record['encoders'])} members on the board; {BOARD} and {PACKAGED}; {RECIPE}; "
        f"{cluttered}"
    )
    _say_missing(record)


RECIPE_DIR = Path("results/board/image_recipe")
"""The image-VAE recipe tries: ``recipe.md`` (written by ``build``: each try beside the bundled
image VAEs) and ``pole_curve.csv``/``.png`` (``recipe``: each try's snapshots)."""
RECIPE = RECIPE_DIR / "recipe.md"
RECIPE_CURVE_SCANS = 300
"""Scans per split of the recipe's pole curves (a quick look along each try's training)."""
RECIPE_GOAL_MSE = 1.1
"""The recipe's goal: MSE within this factor of the paper-ELBO image VAE's..."""
RECIPE_GOAL_POLE = 0.5
"""...and the pole's pixels drawn at least this share as surely as the walls'."""


def _validation_kl(spec: str) -> float | None:
    """The KL term (nats per scan) on the validation scans at the end of the model's training,
    from its sidecar (an export's, or a bundled model's)."""
    from lidar_nav_envs import pretrained

    sidecar = Path(spec + ".json")
    meta = json.loads(sidecar.read_text()) if sidecar.is_file() else pretrained.metadata(spec)
    return (meta.get("losses") or {}).get("final_validation_kl")


def recipe_rows() -> list[dict[str, object]]:
    """Per image VAE (the bundled ones, then each fine-tuning) its pole and wall probability,
    MSE and pole gain from its benchmark row, and whether it meets the recipe's goal."""
    tries = {run.name: run for run in IMAGE_VAE_RUNS_OF_BOARD}
    found = []
    for member in [*IMAGE_MEMBERS, *tries]:
        path = BENCH / member / "results.json"
        if not path.is_file():
            continue
        row = json.loads(path.read_text())["encoders"][0]
        pole = row["pole_reconstruction"] or {}
        found.append(
            {
                "member": member,
                "start": Path(tries[member].init_from).name if member in tries else "(bundled)",
                "weight": tries[member].small_object_weight if member in tries else None,
                "beta": tries[member].beta if member in tries else None,
                "images": tries[member].images if member in tries else None,
                "pole_probability": pole.get("pole_probability"),
                "wall_probability": pole.get("wall_probability"),
                "mse": (row.get("mse") or {}).get("mean"),
                "pole_gain_mlp": ((row.get("pole_information") or {}).get("mlp") or {}).get("gain"),
                "kl": _validation_kl(benchmarked()[member]),
            }
        )
    elbo = next((r["mse"] for r in found if r["member"] == "bundled-image-vae"), None)
    for row in found:
        row["meets_goal"] = bool(
            elbo is not None
            and row["mse"] is not None
            and row["mse"] <= RECIPE_GOAL_MSE * elbo
            and row["pole_probability"] >= RECIPE_GOAL_POLE * row["wall_probability"]
            and row["pole_gain_mlp"] > 0.1
        )
    return found


def write_recipe(rows: list[dict[str, object]]) -> None:
    from lidar_nav_envs.io import write_json, write_text

    lines = [
        "| image VAE | trained from | pole weight | KL weight | images | p(pole) | p(wall) | MSE "
        "| KL (nats) | pole gain (MLP) | goal met |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        weight, beta, images = (
            "-" if r[key] is None else f"{r[key]:,g}" for key in ("weight", "beta", "images")
        )
        lines.append(
            f"| {r['member']} | {r['start']} | {weight} | {beta} | {images} | "
            f"{r['pole_probability']:.3f} | "
            f"{r['wall_probability']:.3f} | {r['mse']:.0f} | "
            f"{'-' if r['kl'] is None else format(r['kl'], '.0f')} | {r['pole_gain_mlp']:+.2f} | "
            f"{'yes' if r['meets_goal'] else 'no'} |"
        )
    lines += [
        "",
        f"Goal: MSE at most {RECIPE_GOAL_MSE:g} x the paper-ELBO image VAE's "
        f"(bundled-image-vae), the pole's pixels drawn at least {RECIPE_GOAL_POLE:g} as surely "
        "as the walls' (p(pole) >= 0.5 p(wall), the decoder's mean occupancy at those pixels) "
        "and the latent carrying the pole (MLP gain above 0.1). Images: those each fine-tuning "
        "trained on its start; KL: the KL term on the validation scans at the end of the "
        "training (its sidecar); the other figures from the board's benchmark (at most "
        f"{BENCH_MAX_SCANS:,} test scans).",
        "",
    ]
    write_text(RECIPE, "\n".join(lines))
    write_json(RECIPE.with_suffix(".json"), rows)
    _recipe_figure(rows)


def _recipe_figure(rows: list[dict[str, object]]) -> None:
    """``recipe.png``: each image VAE's MSE against its pole gain, the goal's corner shaded."""
    from lidar_nav_envs import plotting

    if not plotting.plotting_available():
        return
    elbo = next(r["mse"] for r in rows if r["member"] == "bundled-image-vae")
    figure, axes = plotting.new_figure(figsize=(10.0, 4.8))
    top = max(float(r["pole_gain_mlp"]) for r in rows) + 0.05
    axes.fill_between(
        [0.0, RECIPE_GOAL_MSE * elbo], 0.1, top, color="tab:green", alpha=0.12, zorder=0,
        label="the goal's MSE and gain",
    )  # fmt: skip
    # each point numbered, its name in the legend (the names are long and the points close)
    for number, row in enumerate(rows, start=1):
        bundled = row["weight"] is None
        name = str(row["member"]).replace("image-", "").replace("bundled-", "bundled ")
        axes.scatter(
            row["mse"], row["pole_gain_mlp"], marker="s" if bundled else "o", zorder=2,
            edgecolors="black" if row["meets_goal"] else "none",
            label=f"{number}  {name}" + ("  (the goal met)" if row["meets_goal"] else ""),
        )  # fmt: skip
        axes.annotate(
            str(number), (row["mse"], row["pole_gain_mlp"]), fontsize=7, xytext=(4, 3),
            textcoords="offset points",
        )  # fmt: skip
    axes.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=7, frameon=False)
    axes.axvline(RECIPE_GOAL_MSE * elbo, color="0.5", linestyle=":", linewidth=1)
    axes.axhline(0.1, color="0.5", linestyle=":", linewidth=1)
    axes.set_xlim(0.0, max(float(r["mse"]) for r in rows) * 1.25)
    axes.set_ylim(-0.08, top)
    axes.set_xlabel("reconstruction MSE (pixels, per test scan)")
    axes.set_ylabel("pole gain (MLP probe)")
    axes.set_title(
        "image VAEs: squares bundled, circles fine-tuned for the board (pole gain against MSE)",
        fontsize=9,
    )
    figure.tight_layout()
    plotting.save_figure(RECIPE.with_suffix(".png"), figure)


def recipe_curves() -> None:
    """``lidar-nav pole-curve`` of every image-VAE fine-tuning's snapshots (resumable: the
    snapshots scored before are kept)."""
    runs = [str(VAE_RUNS / run.name) for run in IMAGE_VAE_RUNS_OF_BOARD]
    found = [run for run in runs if (Path(run) / "snapshots").is_dir()]
    _run(
        _lidar_nav(
            "pole-curve", *(a for run in found for a in ("--run-dir", run)), "--dataset",
            DATASET, "--out", str(RECIPE_DIR), "--max-scans", str(RECIPE_CURVE_SCANS),
            "--threads", "1",
        )
    )  # fmt: skip


CLUTTERED_RUNS = Path("runs/board/cluttered")
CLUTTERED_RESULTS = Path("results/board/cluttered")
CLUTTERED_AGENTS_RECORD = CLUTTERED_RESULTS / "agents.json"
CLUTTERED_LOG = CLUTTERED_RESULTS / "commands.log"
"""The ClutteredRoom board's commands (the SimpleRoom board's are in :data:`LOG`)."""
CLUTTERED_BUDGET_STEPS = 200_000
"""The ClutteredRoom board's agent budget: at 60,000 steps the scan latent's agent is still
below the scan-blind control (``results/board/cluttered/pilot-60000.json``), at 200,000 above
it (``pilot-200000.json``)."""
CLUTTERED_CONTROL = "scan-blind"
"""The ClutteredRoom board's control: a latent of zeros (the agent knows the goal, not the
room), the ``ScanBlind`` encoder."""
CLUTTERED_VAE_RUNS: tuple[VAERun, ...] = tuple(
    VAERun(f"cluttered-{name}", dataset=CLUTTERED_DATASET, **{"latent_dim": 32, **fields})
    for name, fields in (
        ("range-elbo", {"small_object_weight": 1.0}),
        ("range-x20", {"snapshots": (SNAPSHOT_EVERY, 2 * SNAPSHOT_EVERY)}),
        ("range-x3", {"small_object_weight": 3.0}),
        ("range-x100", {"small_object_weight": 100.0}),
        ("range-x300", {"small_object_weight": 300.0}),
        ("range-x20-beta0.3", {"beta": 0.3}),
        ("range-x20-beta3", {"beta": 3.0}),
        ("range-x20-k8", {"latent_dim": 8}),
        ("range-x20-k16", {"latent_dim": 16}),
    )
)
"""The ClutteredRoom board's range VAEs, trained on :data:`CLUTTERED_DATASET` as the
SimpleRoom board's on its own (64,000 scans, batch 64, fp32, seed 0; k = 32 as the bundled
ClutteredRoom VAEs unless named). The SimpleRoom board's VAEs are no members: an agent refuses
an encoder trained on another env's scans."""
CLUTTERED_MEMBERS: dict[str, str] = {
    CLUTTERED_CONTROL: "lidar_nav_envs.scan_features:ScanBlind",
    # the bundled ClutteredRoom range VAEs
    "bundled-range-cluttered": "range-vae-cluttered-k32",
    "bundled-range-cluttered-x20": "range-vae-cluttered-k32-small-objects-x20",
    # encoders that are not VAEs (fixed maps of any scan, and an untrained network)
    **{name: spec for name, spec in FIXED_MEMBERS.items() if not spec.startswith("range-vae")},
    **{name: spec for run in CLUTTERED_VAE_RUNS for name, spec in run.members.items()},
    # the image VAE last (its agents take six times as long)
    "bundled-image-cluttered": "image-vae-cluttered-k32",
}
"""The ClutteredRoom board's members (its control first): name -> encoder spec."""


def _cluttered_base(steps: int):
    """The agents' configuration on ClutteredRoom-v0 with the goal observed (an
    obstacle-avoidance task; the paper's latent-only TD3 otherwise)."""
    from lidar_nav_envs.rl import AgentConfig

    return AgentConfig(
        env_id="ClutteredRoom-v0", goal_in_observation=True, total_steps=steps,
        encoder_precision="fp32",
    )  # fmt: skip


def _this_command() -> list[str]:
    return [sys.executable, str(Path(__file__).resolve()), *sys.argv[1:]]


def cluttered_pilot(steps: int, seeds: int) -> None:
    """ClutteredRoom-v0 with the goal observed, the agent on the bundled cluttered range VAE
    that carries the pole beside the scan-blind control at ``steps``: a board of ClutteredRoom
    encoders can rank them at that budget only where the scan helps beyond knowing the goal.
    Each setup's agent results go to ``results/board/cluttered/pilot-STEPS.json``."""
    from lidar_nav_envs.board.build import agent_result
    from lidar_nav_envs.experiment import run_experiment
    from lidar_nav_envs.io import write_json

    _log(_this_command(), CLUTTERED_LOG)
    out = CLUTTERED_RUNS / f"pilot-{steps}"
    pilot = {"range-x20-cluttered": "bundled-range-cluttered-x20", "scan-blind": CLUTTERED_CONTROL}
    setups = {
        n: {"observation": "latent", "encoder": CLUTTERED_MEMBERS[m]} for n, m in pilot.items()
    }
    run_experiment(out, setups=setups, seeds=tuple(range(seeds)), base=_cluttered_base(steps))
    found = {name: agent_result(out, name) for name in setups}
    record = {
        "env_id": "ClutteredRoom-v0",
        "goal_in_observation": True,
        "budget_steps": steps,
        "seeds": list(range(seeds)),
        "setups": {name: {"encoder": setups[name]["encoder"], **found[name]} for name in found},
    }
    path = write_json(CLUTTERED_RESULTS / f"pilot-{steps}.json", record)
    for name, result in found.items():
        print(f"{name}: late success {result['late_success']:.2f}, AUC {result['auc']:.2f}")
    print(f"written: {path}, {write_cluttered_results()}")


def _late(result: dict) -> str:
    seeds = ", ".join(f"{v:.2f}" for v in result["late_success_per_seed"])
    return f"{result['late_success']:.2f} ({seeds})"


def cluttered_tables() -> str:
    """The pilots (each budget's setups) and, until every member's are in, the members' agents
    finished so far (then the board's own table has them), from their JSON files in
    ``results/board/cluttered``, as markdown tables."""
    lines = [
        "| pilot budget (steps) | seeds | setup | encoder | late success (per seed) | AUC |",
        "|---:|---:|---|---|---|---:|",
    ]
    pilots = sorted(CLUTTERED_RESULTS.glob("pilot-*.json"), key=lambda p: int(p.stem[6:]))
    for path in pilots:
        record = json.loads(path.read_text())
        for name, result in record["setups"].items():
            lines.append(
                f"| {record['budget_steps']:,} | {len(record['seeds'])} | {name} | "
                f"`{result['encoder']}` | {_late(result)} | {result['auc']:.2f} |"
            )
    agents = _recorded(CLUTTERED_AGENTS_RECORD)
    if set(CLUTTERED_MEMBERS) <= set(agents):
        return "\n".join(lines) + "\n"
    lines += [
        "",
        f"The board's members so far ({len(agents)} of {len(CLUTTERED_MEMBERS)}, "
        f"{CLUTTERED_BUDGET_STEPS:,} steps x {len(SEEDS)} seeds; the control "
        f"{CLUTTERED_CONTROL} first):",
        "",
        "| member | encoder | late success (per seed) | AUC | agents s |",
        "|---|---|---|---:|---:|",
    ]
    for name in CLUTTERED_MEMBERS:
        if name in agents:
            result = agents[name]
            lines.append(
                f"| {name} | `{result['encoder']}` | {_late(result)} | {result['auc']:.2f} | "
                f"{result['agent_seconds']:.0f} |"
            )
    return "\n".join(lines) + "\n"


def write_cluttered_results() -> Path:
    """``results/board/cluttered/results.md`` (the board page includes it):
    :func:`cluttered_tables`; and ``pilot.png``, the pilots' success curves."""
    from lidar_nav_envs.io import write_text

    _cluttered_pilot_figure()
    return write_text(CLUTTERED_RESULTS / "results.md", cluttered_tables())


def _cluttered_pilot_figure() -> None:
    """``pilot.png``: each pilot's setups, success rate per evaluation against the steps
    (the mean over the seeds, their range shaded), one panel per budget."""
    import numpy as np

    from lidar_nav_envs import plotting

    pilots = [json.loads(p.read_text()) for p in CLUTTERED_RESULTS.glob("pilot-*.json")]
    pilots = sorted(
        (p for p in pilots if all("success_per_seed" in r for r in p["setups"].values())),
        key=lambda p: p["budget_steps"],
    )
    if not pilots or not plotting.plotting_available():
        return
    figure, axes = plotting.new_figure(
        1, len(pilots), figsize=(5.0 * len(pilots), 3.8), squeeze=False
    )
    for panel, pilot in zip(axes[0], pilots, strict=True):
        for name, result in pilot["setups"].items():
            curves = np.array(result["success_per_seed"], dtype=np.float64)
            thousands = pilot["budget_steps"] / 1000 / curves.shape[1]
            steps = np.arange(1, curves.shape[1] + 1) * thousands
            panel.plot(steps, curves.mean(axis=0), label=f"{name} ({result['encoder']})")
            panel.fill_between(steps, curves.min(axis=0), curves.max(axis=0), alpha=0.2)
        panel.set_ylim(0.0, 1.0)
        panel.set_xlabel("env steps (thousands)")
        panel.set_ylabel("success rate per evaluation")
        seeds = len(pilot["seeds"])
        panel.set_title(
            f"{pilot['budget_steps']:,} steps x {seeds} seed{'s' if seeds > 1 else ''}",
            fontsize=9,
        )
        panel.legend(loc="lower right", fontsize=6)
    figure.suptitle(
        "ClutteredRoom-v0, the goal observed: a scan latent against the scan-blind control",
        fontsize=9,
    )
    figure.tight_layout()
    plotting.save_figure(CLUTTERED_RESULTS / "pilot.png", figure)


def cluttered_bench() -> None:
    """``bench-encoders`` of every ClutteredRoom member but the control whose encoder exists
    (its VAE trained by ``cluttered-agents``) on :data:`CLUTTERED_DATASET`, into
    ``runs/board/cluttered/bench/MEMBER``, each ``results.json`` kept as
    ``results/board/cluttered/bench/MEMBER.json``."""
    members = {n: s for n, s in CLUTTERED_MEMBERS.items() if n != CLUTTERED_CONTROL and _exists(s)}
    bench_members(
        members, CLUTTERED_DATASET, CLUTTERED_RUNS / "bench", CLUTTERED_RESULTS / "bench",
        CLUTTERED_LOG,
    )  # fmt: skip


def cluttered_build() -> None:
    """``results/board/cluttered/board.json``, its report and ``results.md``, from the
    members' agents (:data:`CLUTTERED_AGENTS_RECORD`) and their benchmark, as the SimpleRoom
    board's; the members without both are listed under ``missing``."""
    from lidar_nav_envs.board.report import write_board_report
    from lidar_nav_envs.io import write_json

    record = _board_record(
        CLUTTERED_DATASET,
        "cluttered",
        members={n: s for n, s in CLUTTERED_MEMBERS.items() if n != CLUTTERED_CONTROL},
        agents=CLUTTERED_RUNS / "agents",
        recorded_agents=_cluttered_agent_results(),
        bench_results=_bench_results(CLUTTERED_RUNS / "bench", CLUTTERED_RESULTS / "bench"),
        control=CLUTTERED_CONTROL,
        budget_steps=CLUTTERED_BUDGET_STEPS,
        env_id="ClutteredRoom-v0",
        commands=_recorded_commands(CLUTTERED_LOG),
        control_what="scan-blind control (the goal observed, a latent of zeros)",
    )
    path = write_json(CLUTTERED_RESULTS / "board.json", record)
    write_board_report(record, CLUTTERED_RESULTS)
    tables = write_cluttered_results()
    print(f"{len(record['encoders'])} members on the ClutteredRoom board; {path}; {tables}")
    _say_missing(record)


def _cluttered_agent_results() -> dict[str, dict]:
    """:data:`CLUTTERED_AGENTS_RECORD` with the finished experiment folders put in."""
    return _agent_results(
        CLUTTERED_AGENTS_RECORD, CLUTTERED_RUNS / "agents", CLUTTERED_MEMBERS,
        CLUTTERED_BUDGET_STEPS,
    )  # fmt: skip


def cluttered_agents(only: list[str]) -> None:
    """The ClutteredRoom board's agents: each member's (or those ``only`` names), at
    :data:`CLUTTERED_BUDGET_STEPS` x :data:`SEEDS`, into ``runs/board/cluttered/agents/NAME``,
    each finished one's results put in :data:`CLUTTERED_AGENTS_RECORD` (kept in the
    repository). Resumable, and two copies share the members through the lock folders."""
    from lidar_nav_envs.experiment import run_experiment

    for name, spec in CLUTTERED_MEMBERS.items():
        if only and name not in only:
            continue
        record = _recorded(CLUTTERED_AGENTS_RECORD)
        if name in record:
            continue
        with _claimed(f"cluttered-agents:{name}") as mine:
            if not mine:
                continue
            print(f"== cluttered-agents:{name}", flush=True)
            run = next((r for r in CLUTTERED_VAE_RUNS if name in r.members), None)
            if run is not None:  # its VAE trained and exported first (resumable)
                _train_vae(run, CLUTTERED_LOG)
            _log([*_this_command()[:2], "cluttered-agents", name], CLUTTERED_LOG)
            out = CLUTTERED_RUNS / "agents" / name
            run_experiment(
                out,
                setups={name: {"observation": "latent", "encoder": spec}},
                seeds=SEEDS,
                base=_cluttered_base(CLUTTERED_BUDGET_STEPS),
            )
            result = _cluttered_agent_results().get(name)
            write_cluttered_results()
            if result is None:
                print(f"== cluttered-agents:{name} has no finished results", flush=True)
                continue
            print(f"== {name}: late success {result['late_success']:.2f}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    make_parser = sub.add_parser("make", help="work through the queue (resumable)")
    make_parser.add_argument(
        "only", nargs="*", metavar="ITEM", help="only these items (as 'list' names them)"
    )
    sub.add_parser("list", help="each item, done or not")
    sub.add_parser("bench", help="bench-encoders of every member made so far")
    sub.add_parser("build", help="results/board/board.json from the agents and the bench")
    sub.add_parser("verdicts", help="bench-encoders --verdict-only of the board's members")
    sub.add_parser("recipe", help="pole-curve of every image-VAE fine-tuning's snapshots")
    agents = sub.add_parser("agents", help="one member's agent runs, in this process")
    agents.add_argument("member")
    agents.add_argument("--encoder", default=None)
    cluttered = sub.add_parser(
        "cluttered", help="ClutteredRoom pilot: a scan latent beside the scan-blind control"
    )
    cluttered.add_argument("--steps", type=int, default=BUDGET_STEPS)
    cluttered.add_argument("--seeds", type=int, default=1)
    cluttered_board = sub.add_parser(
        "cluttered-agents", help="the ClutteredRoom board's agents (resumable)"
    )
    cluttered_board.add_argument("only", nargs="*", metavar="MEMBER")
    sub.add_parser("cluttered-bench", help="bench-encoders of the ClutteredRoom members")
    sub.add_parser("cluttered-build", help="results/board/cluttered/board.json")
    args = parser.parse_args()
    if args.command == "make":
        unknown = sorted(set(args.only) - set(items()))
        if unknown:
            parser.error(f"not items of the board: {', '.join(unknown)} (see: list)")
        while True:  # agents waiting for an export become ready as the queue goes on
            before = [i for i in items() if not _done(i)]
            make(args.only)
            after = [i for i in items() if not _done(i)]
            if not after or after == before:
                break
    elif args.command == "bench":
        bench()
    elif args.command == "build":
        build()
    elif args.command == "verdicts":
        verdicts()
    elif args.command == "recipe":
        recipe_curves()
    elif args.command == "cluttered":
        cluttered_pilot(args.steps, args.seeds)
    elif args.command == "cluttered-agents":
        unknown = sorted(set(args.only) - set(CLUTTERED_MEMBERS))
        if unknown:
            parser.error(f"not members of the ClutteredRoom board: {', '.join(unknown)}")
        cluttered_agents(args.only)
    elif args.command == "cluttered-bench":
        cluttered_bench()
    elif args.command == "cluttered-build":
        cluttered_build()
    elif args.command == "list":
        for item in items():
            print(f"{'done' if _done(item) else '    '}  {item}")
    else:
        _agents_now(args.member, args.encoder)


if __name__ == "__main__":
    main()
