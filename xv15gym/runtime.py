"""JAX's CPU runtime for a process that steps one aircraft call by call: its threads on one core.

Why: one env step of one aircraft is many small XLA kernels (``benchmarks/kernels.py`` counts
them: ``xla_launches_per_step`` in ``xv15 bench --json``). XLA:CPU runs the independent kernels
of a program concurrently on its thread pool, one worker per core, and on a program this small
the hand-offs between cores cost more than the kernels. Batched runs are the other way round: at
thousands of aircraft the parallel kernels use every core, and XLA's compiler works on the same
threads. So a process that steps one aircraft at a time (a Gymnasium env, a piloted loop, the
single-instance benchmark) calls :func:`one_core_runtime` first; a batched run or a process
dominated by compiles (trims, the gain design) keeps the default. ``xv15 bench --json`` measures
both (docs/performance.md).

How: the pool's size and the placement of the runtime's threads follow the CPU affinity of the
thread that creates JAX's backends; XLA has no option for it. :func:`one_core_runtime` creates
them while the calling thread is restricted to one CPU and then gives the calling thread its
former CPUs back: the threads created with the backends (the pool's one worker, which runs the
kernels, and the client's threads) stay on that core; the rest of the process (Python, numpy,
threads started later) does not.
Linux only (``os.sched_setaffinity``); elsewhere it leaves the runtime as it is and says so.
"""

from __future__ import annotations

import os
import sys
import warnings
from pathlib import Path

# Set to 0 to leave JAX's runtime as it is wherever one_core_runtime() is called.
ENV_VAR = "XV15_ONE_CORE"

# XLA:CPU code generation for the package's programs, set process-wide through XLA_FLAGS when
# xv15gym is imported (xla_cpu_defaults). XLA:CPU emits its loop fusions either with its newer
# fusion emitters (the default in jax 0.10) or with its elemental IR emitter; for this model the
# latter compiles faster and steps no slower (docs/performance.md). Set
# XV15_XLA_DEFAULTS=0 to keep XLA's own defaults.
XLA_ENV_VAR = "XV15_XLA_DEFAULTS"
XLA_CPU_FLAGS = ("--xla_cpu_use_fusion_emitters=false",)
# XLA aborts the process on a flag it does not know, so the flags are only set for the jaxlib
# releases they were checked with.
XLA_CPU_FLAGS_JAXLIB = ((0, 10), (0, 11))  # [from, to)


def xla_cpu_defaults() -> bool:
    """Add :data:`XLA_CPU_FLAGS` to the XLA_FLAGS environment variable for this process.

    Called when ``xv15gym`` is imported. It does nothing (and returns False) with
    ``XV15_XLA_DEFAULTS=0``, on a jaxlib outside :data:`XLA_CPU_FLAGS_JAXLIB`, where XLA_FLAGS
    already names the option (the user's choice stands) or where JAX's backends already exist
    (XLA reads XLA_FLAGS once, when they are created: import xv15gym before using JAX).
    """
    if os.environ.get(XLA_ENV_VAR, "1") == "0":
        return False
    try:
        from jaxlib.version import __version__ as jaxlib_version
    except ImportError:
        return False
    try:
        release = tuple(int(v) for v in jaxlib_version.split(".")[:2])
    except ValueError:
        return False
    lo, hi = XLA_CPU_FLAGS_JAXLIB
    if not lo <= release < hi:
        return False
    if _backends_exist():
        return False
    flags = os.environ.get("XLA_FLAGS", "")
    added = [f for f in XLA_CPU_FLAGS if f.split("=")[0] not in flags]
    if not added:
        return False
    os.environ["XLA_FLAGS"] = " ".join([flags, *added]).strip()
    return True


def _backends_exist() -> bool:
    """Whether JAX has created its backends in this process (without importing JAX: before
    it is imported they cannot exist). Private API, with no public equivalent: where it is
    missing this says False, and one_core_runtime's check of the pool's worker tells instead."""
    bridge = sys.modules.get("jax._src.xla_bridge")
    return bool(bridge is not None and getattr(bridge, "backends_are_initialized", bool)())


def _current_cpu() -> int | None:
    """The CPU the calling thread runs on now (field 39 of /proc/thread-self/stat), or None."""
    try:
        stat = Path("/proc/thread-self/stat").read_text()
    except OSError:
        return None
    # The command name (field 2) is in parentheses and may hold spaces: split after it.
    fields = stat[stat.rfind(")") + 2 :].split()
    try:
        return int(fields[36])
    except (IndexError, ValueError):
        return None


def runtime_threads_on(cpu: int) -> bool:
    """Whether JAX's CPU pool workers (threads named ``tf_XLAEigen``) all run on ``cpu`` only."""
    found = False
    for task in Path("/proc/self/task").iterdir():
        try:
            name = (task / "comm").read_text().strip()
            if not name.startswith("tf_XLAEigen"):
                continue
            if os.sched_getaffinity(int(task.name)) != {cpu}:
                return False
        except (OSError, ValueError):
            continue
        found = True
    return found


def one_core_runtime(cpu: int | None = None) -> int | None:
    """Create JAX's backends with the CPU runtime's threads on one core (module notes).

    Call it before anything in the process uses JAX (creates an array, compiles, lists
    devices); importing ``jax`` or ``xv15gym`` is fine. It is meant for CPU runs of one aircraft
    stepped call by call; batched runs are faster without it.

    Args:
        cpu: the core; by default the one the calling thread runs on now (where the scheduler
            put it). Several such processes started at once may draw the same core and then
            share it for good: a launcher of several (parallel env workers, say) should hand
            each its own, e.g. ``cpu=sorted(os.sched_getaffinity(0))[rank % n_cpus]``.

    Returns:
        The core the runtime runs on, or None where nothing was done: ``XV15_ONE_CORE=0``, a
        platform without ``os.sched_setaffinity``, or JAX's backends already created (a
        warning says so).

    Raises:
        ValueError: ``cpu`` is not one of the process's CPUs.
    """
    if os.environ.get(ENV_VAR, "1") == "0":
        return None
    if not (hasattr(os, "sched_setaffinity") and sys.platform.startswith("linux")):
        warnings.warn(
            "one_core_runtime: CPU affinity is not available on this platform; JAX's runtime "
            "is left as it is",
            stacklevel=2,
        )
        return None
    import jax

    if _backends_exist():
        warnings.warn(
            "one_core_runtime: JAX's backends already exist (something used JAX before it), so "
            "its runtime threads stay where they are; call it at the start of the process",
            stacklevel=2,
        )
        return None
    allowed = os.sched_getaffinity(0)
    if cpu is None:
        cpu = _current_cpu()
        if cpu not in allowed:
            cpu = min(allowed)
    elif cpu not in allowed:
        raise ValueError(f"one_core_runtime: CPU {cpu} is not one of this process's {allowed}")
    os.sched_setaffinity(0, {cpu})
    try:
        jax.devices()
    finally:
        os.sched_setaffinity(0, allowed)
    backend = jax.default_backend()
    if backend == "cpu" and not runtime_threads_on(cpu):
        warnings.warn(
            f"one_core_runtime: JAX's CPU pool worker is not on CPU {cpu} only (its backends "
            "may have existed already, or this JAX version names its threads otherwise)",
            stacklevel=2,
        )
        return None
    if backend != "cpu":
        warnings.warn(
            f"one_core_runtime: JAX runs on {backend}, not the CPU; its CPU "
            f"runtime threads are on CPU {cpu}",
            stacklevel=2,
        )
    return cpu
