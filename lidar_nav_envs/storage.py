"""Where jobs keep what is too large to send back to the driver: a shared folder, an object store.

A :class:`Storage` is a folder every node sees (a plain path or ``file://``), or an object store
URL read through fsspec (``s3://bucket/prefix`` with s3fs installed, ``gs://`` with gcsfs, ...).
A job works in :meth:`Storage.workspace`: the storage folder itself on a shared file system,
or a local copy on its node, downloaded when the job starts and uploaded at its checkpoints
(:meth:`Workspace.save`) and at its end. fsspec is imported only for an object store.
"""

from __future__ import annotations

import contextlib
import re
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

_URL = re.compile(r"^(?P<protocol>[A-Za-z][A-Za-z0-9+.-]*)://")
_LOCAL_PROTOCOLS = ("file", "local")


def relative_path(owner: str, path: str) -> PurePosixPath:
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


@dataclass(frozen=True)
class Storage:
    """Where jobs keep their large artefacts (run folders, checkpoints, weights).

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
        relative_path("Storage key", key)
        shared = self.shared_path
        return str(shared / key) if shared is not None else f"{self.uri.rstrip('/')}/{key}"

    @contextlib.contextmanager
    def workspace(self, key: str, *, parts: Sequence[str] = ()) -> Iterator[Workspace]:
        """The folder a job works in for ``key``, with what an earlier attempt left there.

        On a shared file system: the storage folder itself (whatever the job writes atomically
        is safe at once). On an object store: a local scratch copy, downloaded here, uploaded by
        :meth:`Workspace.save` (call it at the job's checkpoints) and when the block ends,
        also after an error, then removed. ``parts``: only these sub-folders of ``key`` are
        the job's (downloaded; default: all of it), where jobs share a folder.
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
            workspace.download([relative_path("Storage part", part).as_posix() for part in parts])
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
    """A job's working folder and, for an object store, where it is kept.

    Attributes:
        folder: where the job reads and writes (a local path).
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
        """Copy what the storage holds for this job (in ``parts``, where given) into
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


__all__ = ["Storage", "Workspace", "relative_path"]
