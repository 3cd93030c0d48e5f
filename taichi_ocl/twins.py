"""Kernel twins made when first asked for.

A law's numpy form and its ``ti.func`` twin live side by side in the law's module
(``droppers``, ``contact``, ``strain``), but the numpy forms serve commands that never step on
Taichi: ``plot``, ``export``, ``compare``, the reference backend, a sweep's client process (which
starts the workers only after its imports). Decorating the twins at import loaded Taichi in all
of them (about 0.5 s of each start-up, on a sweep's critical path before its cluster starts).
So a law module defines its twin inside a maker and lets :func:`kernel_twin` serve it as a
module attribute: ``from taichi_ocl.droppers import dropper_linear_force_ti`` makes it then
(PEP 562), once, with the same source, so the same compiled code and cache entries.
"""

from __future__ import annotations

import sys
from collections.abc import Callable


def kernel_twin(module: str, name: str, make: Callable[[], Callable]) -> Callable[[str], object]:
    """A module-level ``__getattr__`` for ``module`` that serves ``name`` as ``make()``, made at
    the first access and kept in the module's namespace (later accesses do not come here)."""

    def __getattr__(attribute: str) -> object:
        if attribute != name:
            raise AttributeError(f"module {module!r} has no attribute {attribute!r}")
        twin = make()
        twin.__qualname__ = name  # (a module-level name again: pickled by reference)
        setattr(sys.modules[module], name, twin)
        return twin

    return __getattr__
