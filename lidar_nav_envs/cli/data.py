"""``lidar-nav collect`` and ``lidar-nav import-scans``: the commands that make a dataset, by
random driving in generated rooms or from a real recording."""

from __future__ import annotations

import argparse
from collections.abc import Iterable, Iterator
from typing import Any

from lidar_nav_envs.cli._common import (
    NON_NEGATIVE,
    POSITIVE,
    POSITIVE_NUMBER,
    CliError,
    add_ray_address,
)

COMMANDS: dict[str, tuple[str, str]] = {
    "collect": (
        "Record a scan dataset by random driving in generated rooms; the rooms are split into "
        "train, validation and test. Resumable (run it again on the same --out) and parallel "
        "(local workers, or one task per room on a Ray cluster).",
        "lidar-nav collect --preset cluttered --out data/cluttered --workers 2",
    ),
    "import-scans": (
        "Store a real lidar recording (the Killian Court log, a g2o or CARMEN log, a ROS bag) as "
        "a dataset, split by blocks of consecutive scans.",
        "lidar-nav import-scans --source killian --out data/real",
    ),
}
"""Each command's description and example, as its ``--help`` shows them."""


# -- collect ----------------------------------------------------------------------------------


def add_collect(commands) -> None:
    collect = commands.add_parser(
        "collect", help="record a scan dataset by random driving (resumable, parallel)"
    )
    collect.add_argument(
        "--preset", default="simple", choices=["simple", "cluttered"], help="room generator"
    )
    collect.add_argument("--out", required=True, help="dataset folder (created or resumed)")
    collect.add_argument("--rooms", type=POSITIVE, help="rooms to generate (default: the preset's)")
    collect.add_argument(
        "--trajectories", type=POSITIVE, help="trajectories per room (default: the preset's)"
    )
    collect.add_argument(
        "--max-steps", type=POSITIVE, help="scans per trajectory at most (default: the preset's)"
    )
    collect.add_argument(
        "--seed", type=NON_NEGATIVE, help="seed of rooms, walks and splits (default: the preset's)"
    )
    collect.add_argument(
        "--backend", choices=["analytic", "pybullet"], help="lidar backend (default: the preset's)"
    )
    collect.add_argument("--workers", type=POSITIVE, default=1, help="parallel processes")
    add_ray_address(collect, "collect one room per task on this Ray cluster")
    collect.set_defaults(run=_collect)


def _collect(args: argparse.Namespace) -> int:
    from lidar_nav_envs.datasets import collect, preset, read_manifest
    from lidar_nav_envs.progress import progress_bar

    overrides = {
        key: value
        for key, value in {
            "rooms": args.rooms,
            "trajectories_per_room": args.trajectories,
            "max_steps": args.max_steps,
            "seed": args.seed,
            "backend": args.backend,
        }.items()
        if value is not None
    }
    config = preset(args.preset, **overrides)

    def progress(results, total):
        bar = progress_bar(total, description=f"collect {args.preset}", unit="room")
        return results if bar is None else _tracked(results, bar)

    manifest_path = collect(
        config, args.out, workers=args.workers, ray_address=args.ray_address, progress=progress
    )
    manifest = read_manifest(args.out)
    print(
        f"{manifest['num_scans']} scans from {config.rooms} rooms in {args.out} "
        f"(splits by room: "
        + ", ".join(f"{k} {len(v)}" for k, v in manifest["splits"].items())
        + f"); {manifest_path}"
    )
    return 0


def _tracked(items: Iterable[Any], bar) -> Iterator[Any]:
    """``items``, advancing ``bar`` by one per item; the bar is closed at the end."""
    try:
        for item in items:
            bar.update(1)
            yield item
    finally:
        bar.close()


# -- import-scans -----------------------------------------------------------------------------


def add_import_scans(commands) -> None:
    import_scans = commands.add_parser(
        "import-scans", help="store a real recording as a dataset (split by trajectory blocks)"
    )
    import_scans.add_argument(
        "--source",
        default="killian",
        help="'killian' (rtb-data) or a g2o / CARMEN log / ROS bag path",
    )
    import_scans.add_argument("--out", required=True, help="the dataset folder to write")
    import_scans.add_argument(
        "--block-scans", type=POSITIVE, default=100, help="scans per block (a block is a 'room')"
    )
    import_scans.add_argument(
        "--max-range",
        type=_stored_max_range,
        default=10.0,
        help="metres; longer ranges become no return (at most 65.535: stored as uint16 mm)",
    )
    import_scans.add_argument(
        "--seed", type=NON_NEGATIVE, default=0, help="seeds the split of blocks"
    )
    import_scans.add_argument(
        "--topic", help="ROS bags: the sensor_msgs/LaserScan topic (the reader's default: /scan)"
    )
    import_scans.add_argument(
        "--message",
        action="append",
        choices=["FLASER", "ROBOTLASER1"],
        help="CARMEN logs: read only this scan message (repeat for both; default: both)",
    )
    import_scans.add_argument(
        "--sensor-max-range",
        type=POSITIVE_NUMBER,
        help="CARMEN FLASER: metres at and above which a range is the scanner's no-return "
        "code (default: found from the log's codes, see the summary)",
    )
    import_scans.add_argument(
        "--on-error",
        choices=["raise", "skip"],
        default="raise",
        help="malformed lines or messages: fail naming the first, or skip them (the summary "
        "counts them by kind)",
    )
    import_scans.set_defaults(run=_import_scans)


def _stored_max_range(text: str) -> float:
    """``import-scans --max-range``: metres, positive and at most what a dataset stores."""
    from lidar_nav_envs.datasets import MAX_STORED_RANGE

    value = POSITIVE_NUMBER(text)
    if value > MAX_STORED_RANGE:
        raise argparse.ArgumentTypeError(
            f"expected at most {MAX_STORED_RANGE:g} (metres: datasets store ranges as uint16 "
            f"millimetres), got {text!r}"
        )
    return value


def _import_scans(args: argparse.Namespace) -> int:
    """Read a recording, store it as a dataset and print the import's summary; an unknown
    format's refusal carries the example that builds a recording from its arrays."""
    import warnings

    from lidar_nav_envs.datasets import describe_import, import_recording
    from lidar_nav_envs.readers import ReaderWarning, UnknownFormatError, load_killian, read_scans

    options = {
        name: value
        for name, value in (
            ("topic", args.topic),
            ("messages", args.message),
            ("max_range", args.sensor_max_range),
        )
        if value is not None
    }
    if args.source == "killian" and options:
        raise CliError(
            "killian: --topic, --message and --sensor-max-range do not apply "
            "(Killian Court states its geometry and maximum range)"
        )
    try:
        with warnings.catch_warnings():  # what they say is in the summary
            warnings.simplefilter("ignore", ReaderWarning)
            if args.source == "killian":
                recording = load_killian(on_error=args.on_error)
            else:
                recording = read_scans(args.source, on_error=args.on_error, **options)
            import_recording(
                recording,
                args.out,
                block_scans=args.block_scans,
                seed=args.seed,
                max_range=args.max_range,
            )
    except UnknownFormatError as error:  # one line, then the example
        problem, _, example = str(error).partition("\n")
        raise CliError(problem, example=example) from error
    print(describe_import(args.out))
    return 0
