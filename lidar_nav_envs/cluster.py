"""Running a batch of jobs: in this process, in local worker processes, or on a Ray cluster.

One executor for every command that splits into independent jobs (dataset collection, one job
per room; the encoder sweep, one job per grid point; the RL experiment, one job per stack of
seeds). A job is a picklable
top-level function applied to a frozen dataclass with a ``key``; it returns a
:class:`JobOutput`: its summary and its small files, which :func:`run_jobs` hands to the
driver in the order the jobs finish and writes (atomically) into the driver's folder. Nothing
the driver reports is read from a worker's disk, so the same job runs on one machine or on a
cluster whose nodes share no file system.

What is too large to send back (model weights, checkpoints, replay buffers) stays in a
:class:`~lidar_nav_envs.storage.Storage` (a folder every node sees, or an object store), where
a job works in its :meth:`~lidar_nav_envs.storage.Storage.workspace`.

Fault tolerance: on Ray a job whose worker dies (a killed process, a lost node) is run again,
up to ``retries`` times, and resumes from the checkpoint it left in storage; a local pool whose
worker dies is restarted for the unfinished jobs, up to ``retries`` times. After a job raises,
no further job starts (on Ray, running ones are interrupted), the results already finished are
still handed over, and the job's own exception is raised in the driver, chained from a
:class:`JobFailure` that names the job and holds the worker's traceback. A re-run of the
command skips what its folder shows to be finished.

Ray is optional (``pip install 'lidar-nav-envs[ray]'``) and imported only when an address is
given; ``"auto"`` joins the cluster started on this machine with ``ray start``. Where this
process is already connected to Ray (``ray.init`` called by the caller), that connection is used.
"""

from __future__ import annotations

import contextlib
import os
import socket
from collections.abc import Callable, Generator, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, TypeVar

from lidar_nav_envs._validation import check_integer, check_number
from lidar_nav_envs.io import atomic_write
from lidar_nav_envs.storage import relative_path

DEFAULT_RETRIES = 3
"""Times a job whose worker died is run again (Ray), or a broken local pool is restarted."""

RAY_INSTALL_HINT = "pip install 'lidar-nav-envs[ray]'"


class ClusterError(OSError):
    """The cluster could not run the jobs: Ray unreachable, or a worker died too often."""


class JobFailure(Exception):
    """Which job failed, with the worker's traceback: the ``__cause__`` of the job's error."""

    def __init__(self, key: str, traceback_text: str) -> None:
        super().__init__(f"job {key!r} failed in a worker:\n{traceback_text}")
        self.key = key
        self.traceback_text = traceback_text


class Job(Protocol):
    """What :func:`run_jobs` runs a function on: a picklable object with a unique ``key``."""

    @property
    def key(self) -> str: ...


T = TypeVar("T", bound=Job)


@dataclass(frozen=True)
class JobOutput:
    """What a job returns to the driver.

    Attributes:
        key: the job's ``key``.
        summary: small JSON-serialisable figures (for progress lines and the job's report).
        files: ``{path: content}``, paths relative to the driver's output folder (``/``
            separated, inside it); written atomically there as the output arrives.
    """

    key: str
    summary: Mapping[str, Any] = field(default_factory=dict)
    files: Mapping[str, bytes] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.key, str) or not self.key:
            raise ValueError(f"JobOutput.key must be a non-empty string, got {self.key!r}")
        for path, content in self.files.items():
            relative_path("JobOutput.files", path)
            if not isinstance(content, bytes):
                raise TypeError(
                    f"JobOutput.files[{path!r}] must be bytes, got {type(content).__name__}"
                )


def folder_files(
    folder: str | os.PathLike, names: Sequence[str], *, under: str
) -> dict[str, bytes]:
    """``{"<under>/<name>": content}`` of those files ``names`` of ``folder`` that exist: a
    job's small files for :attr:`JobOutput.files`, to land in ``<out>/<under>/``."""
    return {
        f"{under}/{name}": Path(folder, name).read_bytes()
        for name in names
        if Path(folder, name).is_file()
    }


def write_files(output: JobOutput, folder: str | os.PathLike) -> list[Path]:
    """Write ``output.files`` into ``folder`` (each file atomically); the paths written."""
    written = []
    for path, content in output.files.items():
        target = Path(folder, *relative_path("JobOutput.files", path).parts)
        with atomic_write(target) as handle:
            handle.write(content)
        written.append(target)
    return written


# -- the executor ---------------------------------------------------------------------------------


def run_jobs(
    function: Callable[[T], JobOutput],
    jobs: Sequence[T],
    *,
    workers: int = 1,
    ray_address: str | None = None,
    retries: int = DEFAULT_RETRIES,
    out: str | os.PathLike | None = None,
    gpus_per_job: float = 0.0,
) -> Generator[JobOutput, None, None]:
    """Run ``function`` on every job; yield the outputs in the order the jobs finish.

    Closing the generator early (``close()``, or leaving a loop over it by an exception) stops
    the executor: queued jobs are cancelled.

    Args:
        function: a top-level (picklable) function of one job returning a :class:`JobOutput`.
        jobs: objects with a unique ``key`` (frozen dataclasses).
        workers: processes on this machine (1: in this process, in order); ignored on Ray.
        ray_address: run each job as a Ray task (one CPU each) on the cluster at this address
            (``"auto"``: the one started on this machine); ``None``: on this machine.
        retries: times a job whose worker died is run again (on Ray), or a local pool whose
            worker died is restarted; a job that raises is not retried.
        out: the driver's folder: each output's ``files`` are written into it (atomically)
            before the output is yielded.
        gpus_per_job: GPUs each Ray task asks for (fractions share one GPU); Ray hides the
            GPUs from a job that asks for none. Ignored on this machine, where every job
            sees the machine's GPUs.

    Raises:
        at the call: ValueError for bad arguments, ImportError for ``ray_address`` without Ray
        installed, ClusterError when nothing answers at ``ray_address``; while iterating: the
        job's own exception (chained from a :class:`JobFailure` naming the job; in this
        process, as it is), ClusterError when a worker died more than ``retries`` times.
    """
    check_integer("run_jobs", "workers", workers, low=1)
    check_integer("run_jobs", "retries", retries, low=0)
    check_number("run_jobs", "gpus_per_job", gpus_per_job, low=0)
    keys = [job.key for job in jobs]
    repeated = sorted({key for key in keys if keys.count(key) > 1})
    if repeated:
        raise ValueError(f"run_jobs: job keys must be unique, repeated: {repeated}")
    if ray_address:
        _check_cluster(ray_address)  # before the caller starts anything (a progress bar)
        outputs = _ray_outputs(function, jobs, ray_address, retries, gpus_per_job)
    elif workers > 1 and len(jobs) > 1:
        outputs = _pool_outputs(function, jobs, min(workers, len(jobs)), retries)
    else:
        outputs = (function(job) for job in jobs)
    return _delivered(function, outputs, out)


def _delivered(
    function: Callable[..., JobOutput],
    outputs: Iterator[JobOutput],
    out: str | os.PathLike | None,
) -> Generator[JobOutput, None, None]:
    """``outputs``, checked, with their files written into ``out`` before each is handed on."""
    for output in outputs:
        if not isinstance(output, JobOutput):
            raise TypeError(
                f"{getattr(function, '__name__', function)} returned a "
                f"{type(output).__name__}, not a JobOutput"
            )
        if out is not None:
            write_files(output, out)
        yield output


def _pool_outputs(
    function: Callable[[T], JobOutput], jobs: Sequence[T], workers: int, retries: int
) -> Iterator[JobOutput]:
    """Outputs from a local process pool, as jobs finish; a broken pool is restarted."""
    unfinished = list(jobs)
    restarts = 0
    while unfinished:
        executor = ProcessPoolExecutor(max_workers=min(workers, len(unfinished)))
        futures: dict[Future, T] = {executor.submit(function, job): job for job in unfinished}
        failure: BaseException | None = None
        broken = False
        try:
            pending = set(futures)
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    job = futures[future]
                    if future.cancelled():
                        continue
                    error = future.exception()
                    if isinstance(error, BrokenProcessPool):
                        broken = True
                    elif error is not None:
                        if failure is None:
                            failure = _chained(error, job.key, str(error.__cause__ or ""))
                            for other in pending:  # no new job starts; running ones finish
                                other.cancel()
                    else:
                        unfinished.remove(job)
                        yield future.result()
        finally:
            executor.shutdown(wait=True, cancel_futures=True)
        if failure is not None:
            raise failure
        if broken:
            restarts += 1
            if restarts > retries:
                raise ClusterError(
                    f"a worker process died {restarts} times (killed, or out of memory); "
                    f"{len(unfinished)} job(s) unfinished: run the job again to resume them"
                )


def _chained(error: BaseException, key: str, traceback_text: str) -> BaseException:
    """``error`` with a :class:`JobFailure` naming the job as its cause."""
    error.__cause__ = JobFailure(key, traceback_text)
    return error


# -- Ray ------------------------------------------------------------------------------------------


def _import_ray():
    try:
        import ray
    except ImportError as error:
        raise ImportError(f"running on a Ray cluster needs Ray: {RAY_INSTALL_HINT}") from error
    return ray


@contextlib.contextmanager
def ray_connection(address: str) -> Iterator[Any]:
    """The ``ray`` module, connected to the cluster at ``address`` (for the block's length).

    A connection this process already has is used and kept; one made here is closed after.
    """
    ray = _check_cluster(address)
    if ray.is_initialized():
        yield ray
        return
    try:
        ray.init(address=address, logging_level="WARNING", log_to_driver=True)
    except (ConnectionError, TimeoutError, RuntimeError, ValueError) as error:
        raise _unreachable(address, error) from error
    try:
        yield ray
    finally:
        ray.shutdown()


def _unreachable(address: str, error: BaseException) -> ClusterError:
    return ClusterError(
        f"cannot reach a Ray cluster at {address!r}: {' '.join(str(error).split())}; start one "
        "with 'ray start --head' (and 'ray start --address HEAD:6379' on the other machines)"
    )


def _check_cluster(address: str):
    """The ``ray`` module, after checking that ``address`` answers (where not connected yet)."""
    ray = _import_ray()
    if not ray.is_initialized():
        try:
            _check_reachable(address)
        except ConnectionError as error:
            raise _unreachable(address, error) from error
    return ray


REACH_TIMEOUT_S = 5.0
"""Seconds to wait for a TCP connection to a cluster's head before calling it unreachable
(Ray itself retries an unreachable address for minutes)."""


def _check_reachable(address: str) -> None:
    """``ConnectionError`` when ``host:port`` (or ``ray://host:port``) accepts no connection."""
    if address == "auto":
        address = os.environ.get("RAY_ADDRESS", "")
        recorded = Path(os.environ.get("RAY_TMPDIR", "/tmp"), "ray", "ray_current_cluster")
        if not address and recorded.is_file():  # where 'ray start' records its cluster
            address = recorded.read_text().strip()
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        return  # "auto" without a cluster, "local": Ray answers these at once itself
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=REACH_TIMEOUT_S).close()
    except OSError as error:
        raise ConnectionError(f"nothing answers at {host}:{port}: {error}") from error


def _ray_outputs(
    function: Callable[[T], JobOutput],
    jobs: Sequence[T],
    address: str,
    retries: int,
    gpus_per_job: float,
) -> Iterator[JobOutput]:
    """Outputs of Ray tasks (one CPU, ``gpus_per_job`` GPUs each) as they finish; dead
    workers' jobs are retried."""
    with ray_connection(address) as ray:
        remote = ray.remote(function).options(
            num_cpus=1, num_gpus=gpus_per_job, max_retries=retries, retry_exceptions=False
        )
        pending = {remote.remote(job): job.key for job in jobs}
        failure: BaseException | None = None
        try:
            while pending:
                (ref,), _ = ray.wait(list(pending), num_returns=1)
                key = pending.pop(ref)
                try:
                    output = ray.get(ref)
                except ray.exceptions.TaskCancelledError:
                    continue
                except ray.exceptions.RayTaskError as error:
                    if failure is None:
                        failure = _ray_job_error(error, key)
                        for other in pending:
                            ray.cancel(other)
                    continue
                except ray.exceptions.RayError as error:
                    if failure is None:
                        failure = ClusterError(
                            f"job {key!r} was lost: {type(error).__name__} (its worker or node "
                            f"died {retries + 1} times); run the job again to resume it"
                        )
                        failure.__cause__ = error
                        for other in pending:
                            ray.cancel(other)
                    continue
                yield output
        finally:
            for ref in pending:
                ray.cancel(ref)
        if failure is not None:
            raise failure


def _ray_job_error(error: Any, key: str) -> BaseException:
    """The job's own exception out of Ray's wrapper, chained from a :class:`JobFailure`."""
    traceback_text = getattr(error, "traceback_str", "") or str(error)
    cause = getattr(error, "cause", None)
    if isinstance(cause, BaseException) and not isinstance(cause, KeyboardInterrupt):
        return _chained(cause, key, traceback_text)
    return JobFailure(key, traceback_text)


__all__ = [
    "DEFAULT_RETRIES",
    "RAY_INSTALL_HINT",
    "ClusterError",
    "Job",
    "JobFailure",
    "JobOutput",
    "folder_files",
    "ray_connection",
    "run_jobs",
    "write_files",
]
