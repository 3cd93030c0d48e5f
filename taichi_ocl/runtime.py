"""Taichi runtime initialisation: called by entry points, never at import."""

import contextlib
import io
import logging
import os

import taichi as ti

BANNER_VARIABLE = "ENABLE_TAICHI_HEADER_PRINT"  #: read by taichi when it is imported

log = logging.getLogger(__name__)
_initialised = False
_threads = 1


def init(threads: int | None = None, offline_cache: bool = True) -> None:
    """Start Taichi on the CPU in float64 (once per process)."""
    global _initialised, _threads
    if _initialised:
        return
    # Taichi's advanced (IR-level) optimisation triples the compile time of the step kernel
    # (10.5 s -> 3.1 s measured) without changing its speed: LLVM still optimises.
    kwargs = {"arch": ti.cpu, "default_fp": ti.f64, "default_ip": ti.i32,
              "log_level": ti.WARN, "offline_cache": offline_cache,
              "advanced_optimization": False}
    if threads:
        kwargs["cpu_max_num_threads"] = threads
    if banner_hidden():  # Taichi prints "[Taichi] Starting on arch=..." itself
        with contextlib.redirect_stdout(io.StringIO()):
            ti.init(**kwargs)
    else:
        ti.init(**kwargs)
    _threads = threads or os.cpu_count() or 1
    _initialised = True
    log.debug("taichi initialised: %s", kwargs)


def banner_hidden() -> bool:
    """Taichi's own switch for its header at import (``ENABLE_TAICHI_HEADER_PRINT=0``, set by
    ``taichi-ocl -q``) also hides its start-up line."""
    return os.environ.get(BANNER_VARIABLE, "True").lower() in ("false", "0", "f")


def threads() -> int:
    """CPU threads of the Taichi runtime (1 before it is started)."""
    return _threads if _initialised else 1


def reset() -> None:
    global _initialised
    ti.reset()
    _initialised = False
