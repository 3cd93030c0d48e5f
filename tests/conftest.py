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


@pytest.fixture(scope="session", autouse=True)
def taichi():
    """Taichi on the CPU in float64, started once for the test session before any test, with
    at least two threads (so the two-thread step is tested on any machine)."""
    runtime.init(threads=max(2, os.cpu_count() or 1))
    yield
