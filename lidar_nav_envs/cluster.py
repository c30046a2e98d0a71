"""Running a job's tasks: in this process, in local worker processes, or on a Ray cluster.

One executor for every job that splits into independent tasks (dataset collection, one task
per room; the encoder sweep, one task per grid point; the RL experiment). A task is a picklable
top-level function applied to a frozen dataclass with a ``key``; it returns a
:class:`TaskOutput`: its summary and its small files, which :func:`run_tasks` hands to the
driver in the order the tasks finish and writes (atomically) into the driver's folder. Nothing
the driver reports is read from a worker's disk, so the same job runs on one machine or on a
cluster whose nodes share no file system.

What is too large to send back (model weights, checkpoints, replay buffers) stays in a
:class:`Storage`: a folder every node sees (a plain path or ``file://``), or an object store
URL read through fsspec (``s3://bucket/prefix`` with s3fs installed, ``gs://`` with gcsfs, ...).
A task works in :meth:`Storage.workspace`, the storage folder itself on a shared file system,
or a local copy on its node that is uploaded at the task's checkpoints and at its end.

Fault tolerance: on Ray a task whose worker dies (a killed process, a lost node) is run again,
up to ``retries`` times, and resumes from the checkpoint it left in storage; a local pool whose
worker dies is restarted for the unfinished tasks, up to ``retries`` times. After a task raises,
no further task starts (on Ray, running ones are interrupted), the results already finished are
still handed over, and the task's own exception is raised in the driver, chained from a
:class:`TaskFailure` that names the task and holds the worker's traceback. A re-run of the job
skips what its folder shows to be finished.

Ray is optional (``pip install 'lidar-nav-envs[ray]'``) and imported only when an address is
given; ``"auto"`` joins the cluster started on this machine with ``ray start``. Where this
process is already connected to Ray (``ray.init`` called by the caller), that connection is used.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import socket
import tempfile
from collections.abc import Callable, Generator, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any, Protocol, TypeVar

from lidar_nav_envs._validation import check_integer
from lidar_nav_envs.io import atomic_write

DEFAULT_RETRIES = 3
"""Times a task whose worker died is run again (Ray), or a broken local pool is restarted."""

RAY_INSTALL_HINT = "pip install 'lidar-nav-envs[ray]'"


class ClusterError(OSError):
    """The cluster could not run the tasks: Ray unreachable, or a worker died too often."""


class TaskFailure(Exception):
    """Which task failed, with the worker's traceback: the ``__cause__`` of the task's error."""

    def __init__(self, key: str, traceback_text: str) -> None:
        super().__init__(f"task {key!r} failed in a worker:\n{traceback_text}")
        self.key = key
        self.traceback_text = traceback_text


class Task(Protocol):
    """What :func:`run_tasks` runs a function on: a picklable object with a unique ``key``."""

    @property
    def key(self) -> str: ...


T = TypeVar("T", bound=Task)


@dataclass(frozen=True)
class TaskOutput:
    """What a task returns to the driver.

    Attributes:
        key: the task's ``key``.
        summary: small JSON-serialisable figures (for progress lines and the job's report).
        files: ``{path: content}``, paths relative to the driver's output folder (``/``
            separated, inside it); written atomically there as the output arrives.
    """

    key: str
    summary: Mapping[str, Any] = field(default_factory=dict)
    files: Mapping[str, bytes] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.key, str) or not self.key:
            raise ValueError(f"TaskOutput.key must be a non-empty string, got {self.key!r}")
        for path, content in self.files.items():
            _relative_path("TaskOutput.files", path)
            if not isinstance(content, bytes):
                raise TypeError(
                    f"TaskOutput.files[{path!r}] must be bytes, got {type(content).__name__}"
                )


def _relative_path(owner: str, path: str) -> PurePosixPath:
    """``path`` as a relative path that stays inside its folder; ``ValueError`` otherwise."""
    pure = PurePosixPath(path) if isinstance(path, str) else None
    if (
        pure is None
        or not path
        or pure.is_absolute()
        or "\\" in path
        or any(part in ("", ".", "..") for part in path.split("/"))
    ):
        raise ValueError(
            f"{owner}: {path!r} is not a relative path inside the folder ('a/b.json', no '..')"
        )
    return pure


def folder_files(
    folder: str | os.PathLike, names: Sequence[str], *, under: str
) -> dict[str, bytes]:
    """``{"<under>/<name>": content}`` of those files ``names`` of ``folder`` that exist: a
    task's small files for :attr:`TaskOutput.files`, to land in ``<out>/<under>/``."""
    return {
        f"{under}/{name}": Path(folder, name).read_bytes()
        for name in names
        if Path(folder, name).is_file()
    }


def write_files(output: TaskOutput, folder: str | os.PathLike) -> list[Path]:
    """Write ``output.files`` into ``folder`` (each file atomically); the paths written."""
    written = []
    for path, content in output.files.items():
        target = Path(folder, *_relative_path("TaskOutput.files", path).parts)
        with atomic_write(target) as handle:
            handle.write(content)
        written.append(target)
    return written


# -- the executor ---------------------------------------------------------------------------------


def run_tasks(
    function: Callable[[T], TaskOutput],
    tasks: Sequence[T],
    *,
    workers: int = 1,
    ray_address: str | None = None,
    retries: int = DEFAULT_RETRIES,
    out: str | os.PathLike | None = None,
) -> Generator[TaskOutput, None, None]:
    """Run ``function`` on every task; yield the outputs in the order the tasks finish.

    Closing the generator early (``close()``, or leaving a loop over it by an exception) stops
    the executor: queued tasks are cancelled.

    Args:
        function: a top-level (picklable) function of one task returning a :class:`TaskOutput`.
        tasks: objects with a unique ``key`` (frozen dataclasses).
        workers: processes on this machine (1: in this process, in order); ignored on Ray.
        ray_address: run each task as a Ray task (one CPU each) on the cluster at this address
            (``"auto"``: the one started on this machine); ``None``: on this machine.
        retries: times a task whose worker died is run again (on Ray), or a local pool whose
            worker died is restarted; a task that raises is not retried.
        out: the driver's folder: each output's ``files`` are written into it (atomically)
            before the output is yielded.

    Raises:
        at the call: ValueError for bad arguments, ImportError for ``ray_address`` without Ray
        installed, ClusterError when nothing answers at ``ray_address``; while iterating: the
        task's own exception (chained from a :class:`TaskFailure` naming the task; in this
        process, as it is), ClusterError when a worker died more than ``retries`` times.
    """
    check_integer("run_tasks", "workers", workers, low=1)
    check_integer("run_tasks", "retries", retries, low=0)
    keys = [task.key for task in tasks]
    repeated = sorted({key for key in keys if keys.count(key) > 1})
    if repeated:
        raise ValueError(f"run_tasks: task keys must be unique, repeated: {repeated}")
    if ray_address:
        _check_cluster(ray_address)  # before the caller starts anything (a progress bar)
        outputs = _ray_outputs(function, tasks, ray_address, retries)
    elif workers > 1 and len(tasks) > 1:
        outputs = _pool_outputs(function, tasks, min(workers, len(tasks)), retries)
    else:
        outputs = (function(task) for task in tasks)
    return _delivered(function, outputs, out)


def _delivered(
    function: Callable[..., TaskOutput],
    outputs: Iterator[TaskOutput],
    out: str | os.PathLike | None,
) -> Generator[TaskOutput, None, None]:
    """``outputs``, checked, with their files written into ``out`` before each is handed on."""
    for output in outputs:
        if not isinstance(output, TaskOutput):
            raise TypeError(
                f"{getattr(function, '__name__', function)} returned a "
                f"{type(output).__name__}, not a TaskOutput"
            )
        if out is not None:
            write_files(output, out)
        yield output


def _pool_outputs(
    function: Callable[[T], TaskOutput], tasks: Sequence[T], workers: int, retries: int
) -> Iterator[TaskOutput]:
    """Outputs from a local process pool, as tasks finish; a broken pool is restarted."""
    unfinished = list(tasks)
    restarts = 0
    while unfinished:
        executor = ProcessPoolExecutor(max_workers=min(workers, len(unfinished)))
        futures: dict[Future, T] = {executor.submit(function, task): task for task in unfinished}
        failure: BaseException | None = None
        broken = False
        try:
            pending = set(futures)
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    task = futures[future]
                    if future.cancelled():
                        continue
                    error = future.exception()
                    if isinstance(error, BrokenProcessPool):
                        broken = True
                    elif error is not None:
                        if failure is None:
                            failure = _chained(error, task.key, str(error.__cause__ or ""))
                            for other in pending:  # no new task starts; running ones finish
                                other.cancel()
                    else:
                        unfinished.remove(task)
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
                    f"{len(unfinished)} task(s) unfinished: run the job again to resume them"
                )


def _chained(error: BaseException, key: str, traceback_text: str) -> BaseException:
    """``error`` with a :class:`TaskFailure` naming the task as its cause."""
    error.__cause__ = TaskFailure(key, traceback_text)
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
    function: Callable[[T], TaskOutput], tasks: Sequence[T], address: str, retries: int
) -> Iterator[TaskOutput]:
    """Outputs of Ray tasks (one CPU each) as they finish; dead workers' tasks are retried."""
    with ray_connection(address) as ray:
        remote = ray.remote(function).options(
            num_cpus=1, max_retries=retries, retry_exceptions=False
        )
        pending = {remote.remote(task): task.key for task in tasks}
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
                        failure = _ray_task_error(error, key)
                        for other in pending:
                            ray.cancel(other)
                    continue
                except ray.exceptions.RayError as error:
                    if failure is None:
                        failure = ClusterError(
                            f"task {key!r} was lost: {type(error).__name__} (its worker or node "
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


def _ray_task_error(error: Any, key: str) -> BaseException:
    """The task's own exception out of Ray's wrapper, chained from a :class:`TaskFailure`."""
    traceback_text = getattr(error, "traceback_str", "") or str(error)
    cause = getattr(error, "cause", None)
    if isinstance(cause, BaseException) and not isinstance(cause, KeyboardInterrupt):
        return _chained(cause, key, traceback_text)
    return TaskFailure(key, traceback_text)


# -- storage --------------------------------------------------------------------------------------

_URL = re.compile(r"^(?P<protocol>[A-Za-z][A-Za-z0-9+.-]*)://")
_LOCAL_PROTOCOLS = ("file", "local")


@dataclass(frozen=True)
class Storage:
    """Where tasks keep their large artefacts (run folders, checkpoints, weights).

    Attributes:
        uri: a folder every node sees (a plain path, or ``file:///...``; kept as an absolute
            path), or an fsspec URL of an object store (``s3://bucket/prefix``, ``gs://...``;
            needs that fsspec backend, e.g. ``pip install s3fs``; ``memory://`` works within one
            process).
    """

    uri: str

    def __post_init__(self) -> None:
        if not isinstance(self.uri, str) or not self.uri.strip():
            raise ValueError(f"Storage.uri must be a path or a URL, got {self.uri!r}")
        shared = self.shared_path
        if shared is not None:  # absolute here, so that it means the same on every node
            object.__setattr__(self, "uri", str(shared))

    @property
    def shared_path(self) -> Path | None:
        """The folder, where the storage is a path on a file system (else ``None``)."""
        match = _URL.match(self.uri)
        if "::" in self.uri or (match and match["protocol"].lower() not in _LOCAL_PROTOCOLS):
            return None
        return Path(self.uri[match.end() :] if match else self.uri).expanduser().absolute()

    def location(self, key: str) -> str:
        """Where ``key`` (a relative ``a/b`` path) lives in the storage, as a path or URL."""
        _relative_path("Storage key", key)
        shared = self.shared_path
        return str(shared / key) if shared is not None else f"{self.uri.rstrip('/')}/{key}"

    @contextlib.contextmanager
    def workspace(self, key: str, *, parts: Sequence[str] = ()) -> Iterator[Workspace]:
        """The folder a task works in for ``key``, with what an earlier attempt left there.

        On a shared file system: the storage folder itself (whatever the task writes atomically
        is safe at once). On an object store: a local scratch copy, downloaded here, uploaded by
        :meth:`Workspace.save` (call it at the task's checkpoints) and when the block ends,
        also after an error, then removed. ``parts``: only these sub-folders of ``key`` are
        the task's (downloaded; default: all of it), where tasks share a folder.
        """
        shared = self.shared_path
        if shared is not None:
            folder = Path(self.location(key))
            folder.mkdir(parents=True, exist_ok=True)
            yield Workspace(folder)
            return
        filesystem, remote = _filesystem(self.location(key))
        scratch = Path(tempfile.mkdtemp(prefix="lidar-nav-workspace-"))
        try:
            workspace = Workspace(scratch, filesystem, remote)
            workspace.download([_relative_path("Storage part", part).as_posix() for part in parts])
            try:
                yield workspace
            finally:
                workspace.save()
        finally:
            shutil.rmtree(scratch, ignore_errors=True)


def _filesystem(url: str) -> tuple[Any, str]:
    try:
        import fsspec
    except ImportError as error:
        raise ImportError(
            f"storage at {url!r} needs fsspec and its backend: pip install fsspec s3fs (or the "
            "package of your store)"
        ) from error
    try:
        filesystem, path = fsspec.url_to_fs(url)
    except (ImportError, ValueError) as error:
        raise ImportError(f"storage at {url!r}: {error}") from error
    return filesystem, path.rstrip("/")


@dataclass
class Workspace:
    """A task's working folder and, for an object store, where it is kept.

    Attributes:
        folder: where the task reads and writes (a local path).
        filesystem, remote: the fsspec file system and folder it is uploaded to (``None`` for a
            shared file system, where ``folder`` is the storage itself).
    """

    folder: Path
    filesystem: Any = None
    remote: str | None = None
    _kept: dict[str, tuple[int, int]] = field(default_factory=dict, repr=False)

    def _state(self, path: Path) -> tuple[int, int]:
        status = path.stat()
        return status.st_size, status.st_mtime_ns

    def download(self, parts: Sequence[str] = ()) -> None:
        """Copy what the storage holds for this task (in ``parts``, where given) into
        ``folder``."""
        if self.filesystem is None or not self.filesystem.exists(self.remote):
            return
        for remote_file in sorted(self.filesystem.find(self.remote)):
            relative = remote_file[len(self.remote) :].lstrip("/")
            if parts and relative.split("/", 1)[0] not in parts:
                continue
            local = self.folder / relative
            local.parent.mkdir(parents=True, exist_ok=True)
            self.filesystem.get_file(remote_file, str(local))
            self._kept[relative] = self._state(local)

    def save(self) -> None:
        """Upload the files changed since the last upload, oldest first (so a checkpoint, written
        last, arrives after the logs it follows); nothing to do on a shared file system."""
        if self.filesystem is None:
            return
        changed = []
        for local in self.folder.rglob("*"):
            if not local.is_file() or local.name.startswith("."):  # atomic writes' temporaries
                continue
            relative = local.relative_to(self.folder).as_posix()
            state = self._state(local)
            if self._kept.get(relative) != state:
                changed.append((state[1], relative, state))
        for _, relative, state in sorted(changed):
            target = f"{self.remote}/{relative}"
            self.filesystem.makedirs(target.rsplit("/", 1)[0], exist_ok=True)
            self.filesystem.put_file(str(self.folder / relative), target)
            self._kept[relative] = state


__all__ = [
    "DEFAULT_RETRIES",
    "RAY_INSTALL_HINT",
    "ClusterError",
    "Storage",
    "Task",
    "TaskFailure",
    "TaskOutput",
    "Workspace",
    "folder_files",
    "ray_connection",
    "run_tasks",
    "write_files",
]
