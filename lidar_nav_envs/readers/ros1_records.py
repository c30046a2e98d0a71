"""ROS1 bags (format 2.0) read record by record, without their index.

``rosbags`` (0.11) reads a ROS1 bag through its index and rejects bags written by early
rosbag versions whose index records state a wrong length (such as the CCNY
laser_scan_matcher demo bag of 2010: 20 instead of 12 bytes per entry). Their chunks are
intact, and the connection records are repeated inside them, so the messages can be read in
file order without the index: :func:`read_unindexed`. Chunks are stored plain, bz2 or lz4
(lz4 needs the ``lz4`` package, in the ``[real]`` extra).
"""

from __future__ import annotations

import bz2
import mmap
import struct
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lidar_nav_envs.readers.recording import ReaderError

ROS1_MAGIC = b"#ROSBAG V2.0\n"

_OP_MESSAGE = b"\x02"
_OP_BAG_HEADER = b"\x03"
_OP_INDEX_DATA = b"\x04"
_OP_CHUNK = b"\x05"
_OP_CONNECTION = b"\x07"


class BagFormatError(ReaderError):
    """The bytes of a ROS1 bag do not follow the format (the index-free walk gives up)."""


@dataclass(frozen=True)
class Connection:
    """A ROS1 bag connection: its topic, message type and message definition md5."""

    topic: str
    msgtype: str
    md5sum: str


def read_unindexed(path: Path) -> tuple[dict[int, Connection], list[tuple[int, bytes]]]:
    """The connections (by id) and the raw messages ``(connection id, bytes)`` of a ROS1 v2.0
    bag, in file order, read from its chunks without the index.

    Raises :class:`BagFormatError` where the bytes do not follow the format.
    """
    connections: dict[int, Connection] = {}
    messages: list[tuple[int, bytes]] = []
    with path.open("rb") as handle, mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ) as buf:
        # The bag header record comes first; the index (connections, chunk infos) from
        # index_pos on is not needed: connection records are repeated inside the chunks.
        first = next(_records(buf, len(ROS1_MAGIC), len(buf)), None)
        if first is None:
            raise BagFormatError("nothing after the magic line")
        header, _, after_header = first
        if header.get("op") != _OP_BAG_HEADER or len(header.get("index_pos", b"")) != 8:
            raise BagFormatError("no bag header record after the magic line")
        (index_pos,) = struct.unpack("<Q", header["index_pos"])
        stop = index_pos if after_header < index_pos <= len(buf) else len(buf)
        for header, data_start, data_stop in _records(buf, after_header, stop):
            if header.get("op") != _OP_CHUNK:
                continue
            chunk = _chunk_data(header, buf[data_start:data_stop])
            for inner, begin, end in _records(chunk, 0, len(chunk)):
                if inner.get("op") == _OP_CONNECTION:
                    info = _header(chunk, begin, end)
                    connections[_u32(inner, "conn")] = Connection(
                        topic=inner.get("topic", b"").decode("utf-8", "replace"),
                        msgtype=info.get("type", b"").decode("utf-8", "replace"),
                        md5sum=info.get("md5sum", b"").decode("ascii", "replace"),
                    )
                elif inner.get("op") == _OP_MESSAGE:
                    messages.append((_u32(inner, "conn"), chunk[begin:end]))
    return connections, messages


def _header(buf: Any, start: int, stop: int) -> dict[str, bytes]:
    fields: dict[str, bytes] = {}
    pos = start
    while pos < stop:
        if pos + 4 > stop:
            raise BagFormatError(f"record header cut short at byte {pos}")
        (size,) = struct.unpack_from("<I", buf, pos)
        entry = bytes(buf[pos + 4 : pos + 4 + size])
        if pos + 4 + size > stop or b"=" not in entry:
            raise BagFormatError(f"bad record header field at byte {pos}")
        name, _, value = entry.partition(b"=")
        fields[name.decode("ascii", "replace")] = value
        pos += 4 + size
    return fields


def _u32(header: Mapping[str, bytes], name: str) -> int:
    value = header.get(name, b"")
    if len(value) != 4:
        raise BagFormatError(f"record header field {name!r} missing or not 4 bytes")
    return int(struct.unpack("<I", value)[0])


def _records(buf: Any, start: int, stop: int) -> Iterator[tuple[dict[str, bytes], int, int]]:
    """``(header, data_start, data_stop)`` of the records in ``buf[start:stop]``."""
    pos = start
    while pos < stop:
        if pos + 4 > stop:
            raise BagFormatError(f"record cut short at byte {pos}")
        (header_size,) = struct.unpack_from("<I", buf, pos)
        header_stop = pos + 4 + header_size
        if header_stop + 4 > stop:
            raise BagFormatError(f"record header at byte {pos} runs past the end")
        header = _header(buf, pos + 4, header_stop)
        (data_size,) = struct.unpack_from("<I", buf, header_stop)
        if header.get("op") == _OP_INDEX_DATA and _u32(header, "ver") == 1:
            # Index data v1 holds count * 12 bytes; early rosbag wrote a wrong data length.
            data_size = 12 * _u32(header, "count")
        data_start = header_stop + 4
        if data_start + data_size > stop:
            raise BagFormatError(f"record data at byte {data_start} runs past the end")
        yield header, data_start, data_start + data_size
        pos = data_start + data_size


def _chunk_data(header: Mapping[str, bytes], data: bytes) -> bytes:
    compression = header.get("compression", b"none").decode("ascii", "replace")
    if compression == "none":
        return bytes(data)
    if compression == "bz2":
        try:
            return bz2.decompress(data)
        except (OSError, ValueError) as error:
            raise BagFormatError(f"bad bz2 chunk ({error})") from error
    if compression == "lz4":
        try:
            import lz4.frame  # type: ignore[import-not-found]
        except ImportError as error:
            raise BagFormatError(
                "an lz4 chunk, and the lz4 package is not installed: "
                "pip install 'lidar-nav-envs[real]'"
            ) from error
        return bytes(lz4.frame.decompress(data))
    raise BagFormatError(f"unknown chunk compression {compression!r}")
