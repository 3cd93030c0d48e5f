"""taichi-ocl: pantograph-overhead contact line dynamics (Cho 2008 model) on Taichi.

The Python API (everything is imported on first use, so ``import taichi_ocl`` is quick)::

    import taichi_ocl as ocl

    case = ocl.load_case("en50318_250.toml", overrides={"train.speed_km_h": 230.0})
    results = ocl.simulate(case, output="run.h5")       # a Results (overwrite=True: replace)
    stats = results.statistics()                          # EN 50317 quantities per pantograph
    faster = ocl.with_values(case, {"train.speed_km_h": 280.0})
    batch = ocl.simulate_batch([case, faster])            # lanes of one kernel
    again = ocl.read_results("run.h5")                    # the same Results, from the file

Overrides and variants take one key syntax, shared with sweep files: dotted run-file keys
(``"train.speed_km_h"``, same as ``"run.train.speed_km_h"``), line keys
(``"line.droppers.mass_kg"``), pantograph keys (``"pantographs[0].static_force_N"``), or
nested dicts. ``docs/configuration.md`` lists every key.
"""

from __future__ import annotations

import functools
import importlib
import os
import subprocess
from pathlib import Path
from typing import Any

__version__ = "0.1.0"

# Taichi asks its server for a newer version once a day, from a thread of every process that
# starts it, until one request succeeds: where none can (no network), every process asks, and
# one that ends while the thread is in OpenSSL's set-up died of SIGSEGV (a fifth of the
# processes here, 2026-12-24, in a gdb backtrace of the crash). A simulator has no business
# calling out; TI_SKIP_VERSION_CHECK=OFF turns the check back on. (Set here, where both a
# command's client and the warm server import the package, so their environments agree.)
os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")

#: Taichi prints a banner when it is imported unless ENABLE_TAICHI_HEADER_PRINT says not to:
#: hidden here unless the user set it (``taichi-ocl -v`` shows it; ``code_version`` and
#: ``taichi-ocl --version`` tell Taichi's version)
BANNER_DEFAULTED = "ENABLE_TAICHI_HEADER_PRINT" not in os.environ
#: the command line's log lines, and a sweep worker's: as its own messages read
#: ("taichi-ocl: WARNING: ..."; they named our modules, 'WARNING taichi_ocl.output: ...', and
#: the plotting module's in an export: a newcomer's trial); with -v the module too
LOG_FORMAT = "taichi-ocl: %(levelname)s: %(message)s"
DEBUG_LOG_FORMAT = "%(levelname)s %(name)s: %(message)s"
os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")

#: public name -> module that defines it (imported when the name is first used)
_API = {
    "load_case": "config", "build_case": "config", "Case": "config", "ConfigError": "config",
    "with_values": "variants",
    "simulate": "driver", "simulate_batch": "driver", "Results": "driver",
    "SimulationError": "driver", "Interrupted": "driver", "stop_on_signals": "driver",
    "read_results": "result_file", "InputError": "output",
    "ContactStatistics": "analysis",
    "compare_measured": "measured", "read_measured": "measured",
    "compare_runs": "compare",  # (not 'compare': the submodule of that name takes the
}                               # package's attribute once imported)

__all__ = [*_API, "code_version", "__version__"]


def __getattr__(name: str) -> Any:
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'taichi_ocl' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The API and the package's own attributes; not the modules it imports for itself (os,
    subprocess, ...: ``dir(taichi_ocl)`` listed them)."""
    return sorted({n for n in globals() if n.startswith("__")} | set(__all__))




@functools.cache
def code_version() -> str:
    """Package version plus the git commit (and '-dirty') when run from a checkout; asked of
    git once per process (the code it runs was loaded once; a sweep worker's 12 result files
    each ran git, 8 ms apiece)."""
    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "-C", str(here), "describe", "--always", "--dirty"],
                             capture_output=True, text=True, timeout=5, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return __version__
    return f"{__version__}+g{rev}" if rev else __version__
