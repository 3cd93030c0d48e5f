"""Taichi, imported so that a Ctrl-C while it loads is not lost or mistaken for a broken install.

Every module of ours that uses Taichi imports it from here (``from ._taichi import ti``).
Two things in Taichi 1.7 turn a Ctrl-C during the imports (the first second of every command)
into something else, both measured with ``timeout -s INT T taichi-ocl run`` for T around the
imports:

* a SIGINT while its compiled core initialises makes the core's import fail: Taichi prints
  "Share object taichi_python import failed, check this page for possible solutions" and the
  command ends with ``ImportError: initialization failed`` (exit 1), as if the install were
  broken. So Taichi is imported with SIGINT deferred: a Ctrl-C during that import raises
  ``KeyboardInterrupt`` once it is done (a fraction of a second later).
* every ``@ti.func`` and ``@ti.kernel`` looks at its caller's source line inside a bare
  ``except: pass`` (``taichi.lang.kernel_impl._inside_class``), which swallows the
  ``KeyboardInterrupt`` of a Ctrl-C arriving there: our modules decorate some hundred
  functions while they load, and a Ctrl-C then was simply lost, the run going on to its end.
  The same function with ``except Exception`` takes its place.
"""

from __future__ import annotations

import inspect
import signal
import sys
import threading
from contextlib import contextmanager


@contextmanager
def interrupts_deferred():
    """Within the block a SIGINT is only noted; at its end it acts as it would have (the
    handler in place before the block is called: Python's raises ``KeyboardInterrupt``). In
    threads other than the main one (no signal handlers there) the block runs as it is."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    noted: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, _frame: noted.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if noted and callable(previous):
        previous(noted[0], sys._getframe())
    elif noted and previous == signal.SIG_DFL:
        signal.raise_signal(noted[0])


def _inside_class(level_of_class_stackframe):
    """``taichi.lang.kernel_impl._inside_class`` as it is, but for ``except Exception``: is the
    function being decorated defined in a class body (a ``@ti.data_oriented`` one)?"""
    try:
        maybe_class_frame = sys._getframe(level_of_class_stackframe)
        statement_list = inspect.getframeinfo(maybe_class_frame)[3]
        first_statement = statement_list[0].strip()
        for pattern in _kernel_impl._KERNEL_CLASS_STACKFRAME_STMT_RES:
            if pattern.match(first_statement):
                return True
    except Exception:  # what Taichi's ignores (no source, no frame), interrupts excepted
        pass
    return False


with interrupts_deferred():
    import taichi as ti
    from taichi.lang import kernel_impl as _kernel_impl

if hasattr(_kernel_impl, "_inside_class") and hasattr(_kernel_impl,
                                                       "_KERNEL_CLASS_STACKFRAME_STMT_RES"):
    _kernel_impl._inside_class = _inside_class

__all__ = ["interrupts_deferred", "ti"]
