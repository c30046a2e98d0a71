"""Process settings that make torch training fast on the CPU (measured: README, Speed).

- ``THP_MEM_ALLOC_ENABLE=1``: torch's CPU allocator asks for transparent huge pages (must be set
  before torch is imported).
- jemalloc preloaded with ``MALLOC_CONF=thp:always,dirty_decay_ms:-1,muzzy_decay_ms:-1`` keeps
  freed memory instead of returning it, so training is no longer bound by page faults. It can
  only take effect for a new process: :func:`reexec_with_fast_allocator` restarts the current
  command once with it, where the library is installed (Debian: ``libjemalloc2``).
"""

from __future__ import annotations

import ctypes.util
import os
import sys
from pathlib import Path

JEMALLOC_CANDIDATES = (
    "/usr/lib/x86_64-linux-gnu/libjemalloc.so.2",
    "/usr/lib/aarch64-linux-gnu/libjemalloc.so.2",
    "/usr/lib64/libjemalloc.so.2",
    "/usr/lib/libjemalloc.so.2",
)
JEMALLOC_CONF = "thp:always,dirty_decay_ms:-1,muzzy_decay_ms:-1"
OPT_OUT_VARIABLE = "LIDAR_NAV_FAST_CPU"
"""Set to ``0`` to keep the process as it is (no restart, no allocator settings)."""


PRECISION_CHOICES = ("auto", "fp32", "bf16")
"""What the torch jobs take: ``"auto"`` picks bf16 only where the CPU computes it natively."""

NATIVE_BF16_FLAGS = ("avx512_bf16", "amx_bf16")


def cpu_has_native_bf16() -> bool:
    """Whether this CPU computes bfloat16 in hardware (AVX512-BF16 or AMX; Linux ``cpuinfo``).

    Without it torch emulates bf16 and autocast is 3-30x *slower* than fp32 (measured on a
    2-core AVX-512 Xeon without either flag). Unknown platforms count as without.
    """
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    return any(flag in flags.split() for flag in NATIVE_BF16_FLAGS)


def resolve_precision(precision: str) -> str:
    """``"fp32"`` or ``"bf16"`` for ``precision`` (``"auto"``: bf16 where native, else fp32)."""
    if precision not in PRECISION_CHOICES:
        raise ValueError(f"precision must be one of {PRECISION_CHOICES}, got {precision!r}")
    if precision == "auto":
        return "bf16" if cpu_has_native_bf16() else "fp32"
    return precision


def resolve_device(device: str) -> str:
    """``"auto"`` -> ``"cuda"`` where torch sees a GPU, else ``"cpu"``; other names unchanged
    (checked by torch when used)."""
    if device != "auto":
        return device
    import torch

    return "cuda" if torch.cuda.is_available() else "cpu"


def find_jemalloc() -> str | None:
    """Path of ``libjemalloc.so.2`` where installed, else ``None``."""
    for candidate in JEMALLOC_CANDIDATES:
        if Path(candidate).exists():
            return candidate
    found = ctypes.util.find_library("jemalloc")
    return found if found and Path(found).is_absolute() else None


def fast_environment(*, huge_pages: bool = True, jemalloc: bool = True) -> dict[str, str]:
    """Environment variables for a fast torch CPU process (to be set before it starts)."""
    env: dict[str, str] = {}
    if huge_pages:
        env["THP_MEM_ALLOC_ENABLE"] = "1"
    library = find_jemalloc() if jemalloc else None
    if library:
        preload = os.environ.get("LD_PRELOAD", "")
        env["LD_PRELOAD"] = f"{library}:{preload}" if preload else library
        env["MALLOC_CONF"] = JEMALLOC_CONF
    return env


def enable_huge_pages() -> None:
    """Ask torch for huge pages, if torch is not imported yet (otherwise it is too late)."""
    if os.environ.get(OPT_OUT_VARIABLE) != "0" and "torch" not in sys.modules:
        os.environ.setdefault("THP_MEM_ALLOC_ENABLE", "1")


def reexec_with_fast_allocator(module: str, argv: list[str]) -> None:
    """Restart ``python -m module argv...`` once with jemalloc preloaded, where it is installed.

    Does nothing when jemalloc is missing, already preloaded, or ``LIDAR_NAV_FAST_CPU=0``.
    """
    if os.environ.get(OPT_OUT_VARIABLE) == "0" or "jemalloc" in os.environ.get("LD_PRELOAD", ""):
        return
    env = fast_environment()
    if "LD_PRELOAD" not in env:
        return
    sys.stdout.flush()
    sys.stderr.flush()
    os.execve(sys.executable, [sys.executable, "-m", module, *argv], {**os.environ, **env})
