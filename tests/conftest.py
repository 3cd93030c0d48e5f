import atexit
import os
import shutil
import tempfile

if os.environ.get("PYTEST_XDIST_WORKER"):  # test processes share the cores: no BLAS threads
    for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_name, "1")
# pytest wraps sys.stdout: Taichi would note so on the console (no kernel of ours prints);
# and its banner, printed by each test process, says nothing the suite needs
os.environ.setdefault("TI_ENABLE_PYBUF", "0")
os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")
# the suite meets no warm server of the user's: its mode unset (``TAICHI_OCL_SERVER=off`` in
# the shell failed two server tests, ``auto`` would start servers) and an empty server folder
# of its own (a sweep would use the cluster of a server the user keeps); the server tests set
# both for themselves
os.environ.pop("TAICHI_OCL_SERVER", None)
os.environ["TAICHI_OCL_SERVER_DIR"] = tempfile.mkdtemp(prefix="ocl-tests-")  # (mode 700)

import pytest

from taichi_ocl import runtime

atexit.register(shutil.rmtree, os.environ["TAICHI_OCL_SERVER_DIR"], ignore_errors=True)


def _tool_module(name: str):
    """The script ``tools/<name>.py`` as a module (the tools are no package)."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location(
        name, Path(__file__).parent.parent / "tools" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="session")
def tool():
    """``tool("perf_table")``: the script ``tools/perf_table.py`` as a module."""
    return _tool_module


@pytest.fixture(scope="session", autouse=True)
def taichi():
    """Taichi on the CPU in float64, started once for the test session before any test, with
    at least two threads (so the two-thread step is tested on any machine)."""
    runtime.init(threads=max(2, os.cpu_count() or 1))
    yield


# ------------------------------------------------------------------ the test files' workers
#
# Taichi's offline cache keys a kernel by the ids of the fields it uses, which count every
# field a process made before: a kernel is found in the cache only by a process that made the
# same fields in the same order. pytest-xdist's default hands the test files to whichever
# worker is free, so each run's workers made their fields in another order and compiled most
# kernels again (the suite took 2:37 to 5:22 on one quiet machine, alternating runs). Here each
# worker runs a fixed share of the files, in a fixed order: a run after one of the same code
# finds its kernels in the cache. The shares are balanced by the seconds below (a warm run,
# ``--durations=0`` summed per file; a file not listed counts 1 s); ``--dist`` other than the
# default ``load`` keeps xdist's own scheduling.

FILE_SECONDS = {
    "test_long_lines.py": 50.8, "test_server.py": 32.7, "test_tools.py": 25.2,
    "test_sweep.py": 24.0, "test_stitch.py": 16.4, "test_output.py": 15.6,
    "test_faults.py": 12.7, "test_irregularity.py": 11.2, "test_validation.py": 9.1,
    "test_resume.py": 8.4, "test_split.py": 7.8, "test_api.py": 7.3, "test_waves.py": 6.7,
    "test_batch.py": 6.4, "test_readme.py": 5.6, "test_fast_vs_reference.py": 5.5,
    "test_measured.py": 5.3, "test_pantograph.py": 4.9, "test_config.py": 4.7,
    "test_paper.py": 3.2, "test_en50318.py": 2.9, "test_banded.py": 2.6,
    "test_droppers.py": 2.3, "test_moving_mass.py": 2.2, "test_reflection.py": 2.2,
    "test_energy.py": 2.1, "test_elasticity.py": 2.0,
}
UNLISTED_FILE_SECONDS = 1.0


def fixed_shares(scopes: list[str], n: int) -> list[list[str]]:
    """The test files (``scopes``: node ids up to the file) in ``n`` shares of about equal
    seconds (the longest first to the least loaded share), each share in name order."""
    shares: list[list[str]] = [[] for _ in range(n)]
    load = [0.0] * n

    def seconds(scope: str) -> float:
        return FILE_SECONDS.get(scope.split("::")[0].rsplit("/", 1)[-1], UNLISTED_FILE_SECONDS)

    for scope in sorted(scopes, key=lambda s: (-seconds(s), s)):
        k = min(range(n), key=lambda i: (load[i], i))
        shares[k].append(scope)
        load[k] += seconds(scope)
    return [sorted(share) for share in shares]


def pytest_xdist_make_scheduler(config, log):
    if getattr(config.option, "dist", "load") != "load":
        return None
    from xdist.scheduler import LoadScopeScheduling

    class FixedShares(LoadScopeScheduling):
        """xdist's scheduling by file, every file given at the start to the worker of its share
        (``fixed_shares``). A worker that crashes is replaced as xdist does it, the files it had
        not finished going to the workers still running, as with xdist's own scheduling."""

        def schedule(self) -> None:
            assert self.collection_is_completed
            if self.collection is not None:  # a worker added later: xdist's own way
                super().schedule()
                return
            if not self._check_nodes_have_same_collection():
                self.log("**Different tests collected, aborting run**")
                return
            self.collection = list(next(iter(self.registered_collections.values())))
            if not self.collection:
                return
            units: dict[str, dict[str, bool]] = {}
            for nodeid in self.collection:
                units.setdefault(self._split_scope(nodeid), {})[nodeid] = False
            nodes = sorted((n for n in self.nodes if n in self.registered_collections),
                           key=lambda n: n.gateway.id)
            for node, share in zip(nodes, fixed_shares(list(units), len(nodes)), strict=True):
                collection = self.registered_collections[node]
                for scope in share:
                    self.assigned_work[node][scope] = units[scope]
                indexes = [collection.index(nodeid) for scope in share for nodeid in units[scope]]
                if indexes:
                    node.send_runtest_some(indexes)
                node.shutdown()  # (it runs what it was given, then ends)

    return FixedShares(config, log)
