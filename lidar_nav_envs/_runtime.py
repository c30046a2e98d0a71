"""Process settings that make torch training fast on the CPU (measured: README, Speed).

- ``THP_MEM_ALLOC_ENABLE=1``: torch's CPU allocator asks for transparent huge pages (must be set
  before torch is imported).
- jemalloc preloaded with ``MALLOC_CONF=thp:always,dirty_decay_ms:-1,muzzy_decay_ms:-1`` keeps
  freed memory instead of returning it, so training is no longer bound by page faults. It can
  only take effect for a new process: :func:`reexec_with_fast_allocator` restarts the current
  command once with it, where the library is installed (Debian: ``libjemalloc2``).

These change speed only. What changes numbers is chosen explicitly, never by the CPU: the
precision (:data:`PRECISION_CHOICES`, fp32 unless bf16 is asked for) and torch's thread count
(:func:`torch_threads_set`, which training takes from its config); and what ran is written into
every record by :func:`machine_record` (docs/reliability.md: which choices change numbers).
"""

from __future__ import annotations

import ctypes.util
import importlib.util
import os
import platform
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

JEMALLOC_CANDIDATES = (
    "/usr/lib/x86_64-linux-gnu/libjemalloc.so.2",
    "/usr/lib/aarch64-linux-gnu/libjemalloc.so.2",
    "/usr/lib64/libjemalloc.so.2",
    "/usr/lib/libjemalloc.so.2",
)
JEMALLOC_CONF = "thp:always,dirty_decay_ms:-1,muzzy_decay_ms:-1"
OPT_OUT_VARIABLE = "LIDAR_NAV_FAST_CPU"
"""Set to ``0`` to keep the process as it is (no restart, no allocator settings)."""


PRECISION_CHOICES = ("fp32", "bf16")
"""What the torch jobs take: ``"fp32"`` (the default everywhere) or ``"bf16"`` (only when asked
for). The package never picks a precision by what the CPU offers: one seed, one run."""
RETIRED_PRECISION = "auto"
"""The choice used before 0.1.0 that picked bf16 where the CPU had AVX512-BF16 or AMX: refused
(one line naming ``"fp32"``), never taken to mean either."""

RETIRED_PRECISION_RECORD = (
    "records precision 'auto' (before 0.1.0), which does not say what ran: write the precision "
    "that ran into it ('fp32', or 'bf16' where the CPU that trained it has avx512_bf16 or "
    "amx_bf16) or train it again"
)
"""How a run record of :data:`RETIRED_PRECISION` is refused (after the record's path)."""

NATIVE_BF16_FLAGS = ("avx512_bf16", "amx_bf16")
RECORDED_CPU_FLAGS = ("avx2", "avx512f", "avx512_bf16", "amx_bf16", "amx_tile")
"""The CPU flags a machine record lists: those that pick torch's and numba's kernels."""


def cpu_description() -> dict[str, Any]:
    """This CPU's model name and which of :data:`RECORDED_CPU_FLAGS` it has (Linux
    ``/proc/cpuinfo``; elsewhere the platform's processor name and no flags)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return {"model": platform.processor() or platform.machine(), "flags": {}}
    fields: dict[str, str] = {}
    for line in text.splitlines():
        key, _, value = line.partition(":")
        fields.setdefault(key.strip(), value.strip())
    present = set(fields.get("flags", fields.get("Features", "")).split())
    model = fields.get("model name") or fields.get("Model") or platform.machine()
    return {"model": model, "flags": {flag: flag in present for flag in RECORDED_CPU_FLAGS}}


def cpu_has_native_bf16() -> bool:
    """Whether this CPU computes bfloat16 in hardware (AVX512-BF16 or AMX; Linux ``cpuinfo``).

    Without it torch emulates bf16 and autocast is 3-30x *slower* than fp32 (measured on a
    2-core AVX-512 Xeon without either flag). Unknown platforms count as without. Only speed
    depends on it: nothing chooses a precision by it.
    """
    flags = cpu_description()["flags"]
    return any(flags.get(flag, False) for flag in NATIVE_BF16_FLAGS)


def check_precision(precision: str, what: str = "precision") -> str:
    """``precision`` itself where it is ``"fp32"`` or ``"bf16"``; a one-line ``ValueError``
    naming ``what`` otherwise (``"auto"`` included, with the choice that replaces it)."""
    if precision == RETIRED_PRECISION:
        raise ValueError(
            f"{what} 'auto' is no longer a choice (it picked bf16 by the CPU, so one seed gave "
            "two runs): use 'fp32' (the default) or ask for 'bf16'"
        )
    if precision not in PRECISION_CHOICES:
        raise ValueError(f"{what} must be one of {PRECISION_CHOICES}, got {precision!r}")
    return precision


def numba_in_use() -> bool:
    """Whether the numba kernels run (installed, importable and not switched off with
    ``LIDAR_NAV_NO_NUMBA``); without them the numpy references do."""
    from lidar_nav_envs._optional import DISABLE_NUMBA_VARIABLE, compiled_kernels

    if compiled_kernels.cache_info().currsize:  # already asked: its answer
        return compiled_kernels() is not None
    if os.environ.get(DISABLE_NUMBA_VARIABLE):
        return False
    return importlib.util.find_spec("numba") is not None


def machine_record(*, precision: str | None = None, device: str | None = None) -> dict[str, Any]:
    """What ran, for every record the package writes (run records, evaluations, exports,
    results): ``precision`` (the torch computations' that feed the numbers, as the job ran
    them), torch's thread count and version, numba on or off, numpy's version and the CPU
    (model name and :data:`RECORDED_CPU_FLAGS`); ``device`` where given.

    Imports torch (where installed) to read its thread count; importing this module does not.
    See docs/reliability.md for which of these change numbers and which only speed.
    """
    import numpy

    record: dict[str, Any] = {}
    if precision is not None:
        record["precision"] = check_precision(precision)
    if device is not None:
        record["device"] = device
    try:
        import torch
    except ImportError:
        record["torch"] = None
        record["torch_threads"] = None
    else:
        record["torch"] = torch.__version__
        record["torch_threads"] = int(torch.get_num_threads())
    record["numba"] = numba_in_use()
    record["numpy"] = numpy.__version__
    record["python"] = platform.python_version()
    record["cpu"] = {**cpu_description(), "cores": os.cpu_count()}
    return record


def machines_after(previous: Any, current: dict[str, Any]) -> list[dict[str, Any]]:
    """A run record's ``machines`` after a session on ``current``: the earlier sessions'
    (``previous``, a list or ``None``) and this one, where it differs from the last."""
    machines = [m for m in previous if isinstance(m, dict)] if isinstance(previous, list) else []
    if not machines or machines[-1] != current:
        machines.append(current)
    return machines


@contextmanager
def torch_threads_set(count: int) -> Iterator[None]:
    """torch's intra-op thread count set to ``count`` inside the block, the caller's again
    after it (an error included). Training sets it: one seed, one run, whoever calls (fp32
    latents differ by about 1e-6 between thread counts, and TD3 amplifies it)."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(int(count))
    try:
        yield
    finally:
        torch.set_num_threads(before)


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
