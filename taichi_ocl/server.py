"""A warm process for the command line: start-up paid once, not by every command.

Every ``taichi-ocl`` process pays its start-up before it steps: imports, Taichi's start, its
Python front end and LLVM's code generation for each kernel (Taichi 1.7 caches a kernel's LLVM
IR, not its machine code, so a warm offline cache still leaves code generation to every
process). For the EN 50318 case that is about 3 s before 0.5-1 s of stepping.
``taichi-ocl server start`` keeps one process with all of that done::

    taichi-ocl server start      # a server for this installation; ready when the command ends
    taichi-ocl run               # run, validate, paper, plot, export, compare, measured and
                                 # elasticity now run in it (sweep in its own processes)
    taichi-ocl server status     # what runs, for which installation; its log
    taichi-ocl server stop       # it also ends after 30 minutes without a command

A served command is the same command: its arguments, working folder, environment, umask,
standard input and output (the terminal itself: the descriptors are passed over the socket),
exit status and files are the client's. Ctrl-C and SIGTERM go to the server's run (it stops at
the end of the chunk it is stepping, keeping the run in its file, as at any other time: only a
Ctrl-C while the kernels compile, which ends a process of its own at once, waits for them
here); a client that dies (kill -9, a closed terminal) stops its run so. A command runs in the
server only when the server was started by this installation with the same code, Python and
environment variables that steer Taichi, the libraries or the package (``installation_key``),
from a process of the same user, limits, priority and cores, and is not busy with another
command; otherwise, and with ``TAICHI_OCL_SERVER=off``, it runs in a process of its own as
without a server. A command whose standard error is a terminal (someone at it) that finds no
server starts one once it has ended, for the next command (``TAICHI_OCL_SERVER=auto``: every
command does; ``manual``: only ``server start`` does, the default of scripts and CI).
``python -m taichi_ocl.cli`` never uses one. What the server compiles reaches Taichi's offline
cache when it ends (Taichi writes its cache only then): until then a command in a process of
its own compiles a new structure again.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import signal
import socket
import stat
import struct
import sys
import tempfile
import threading
import time
from pathlib import Path

#: "auto": a command that finds no server of this installation runs in a process of its own and
#: starts one once it has ended (for the next command; a run's case compiled in it); "manual": a
#: server started by ``taichi-ocl server start`` is used, none is started; "off" (or 0, no,
#: false): every command runs in a process of its own. Unset: "auto" for a command whose errors
#: go to a terminal (someone at it), "manual" for others (scripts, CI, a test's subprocess)
SERVER_VARIABLE = "TAICHI_OCL_SERVER"
#: the folder of the servers' sockets and logs (default: $XDG_RUNTIME_DIR/taichi-ocl, else a
#: folder of the user's in the temporary folder); it must be the user's alone
FOLDER_VARIABLE = "TAICHI_OCL_SERVER_DIR"
#: the commands a server runs: all that read a case or a result; a sweep starts its own cluster
SERVED = ("run", "validate", "paper", "plot", "export", "compare", "measured", "elasticity")
IDLE_MINUTES = 30.0  #: a server ends after so long without a command
HANDSHAKE_S = 2.0  #: a server that does not answer within it is passed by (a compile holds it)
NOTE_AFTER_S = 1.0  #: a stop that takes longer is explained (its kernels compile)
READY_S = 300.0  #: how long ``server start`` waits (a cold cache compiles for 10-60 s)
STOP_WAIT_S = 60.0  #: how long ``server stop`` waits for a command to end
#: a server ends after a command that leaves it holding more memory than this share of what
#: the machine (or its control group) gives (every kernel structure it compiled keeps its fields)
MEMORY_SHARE = 0.25
#: the environment variables a server's process depends on beyond its start (Taichi's, the
#: package's, Python's, the libraries' and their loader's, the locale, the folders read once):
#: a client whose values differ does not use it
_KEY_PREFIXES = ("TI_", "TAICHI_", "ENABLE_TAICHI", "PYTHON", "LC_", "OMP_", "OPENBLAS_",
                 "MKL_", "LD_", "HDF5_", "MPL", "TQDM_", "XDG_CACHE", "XDG_CONFIG", "NUMPY_",
                 "SCIPY_", "DASK_")
_KEY_NAMES = ("LANG", "LANGUAGE", "HOME", "TMPDIR", "TZ")
#: a batch job's id (Slurm, PBS / Torque, LSF, Grid Engine, HTCondor, Flux): a job's commands use
#: no server started outside it (whose work would escape the job's accounting and limits where
#: the scheduler gives the job no control group of its own, which ``process_traits`` compares)
_JOB_NAMES = ("SLURM_JOB_ID", "PBS_JOBID", "LSB_JOBID", "JOB_ID", "_CONDOR_JOB_AD", "FLUX_JOB_ID")
_OFF = ("off", "0", "no", "false")
_MODES = ("auto", "manual", "off")
_WARNED: set[str] = set()
_SOCKET_NAME = re.compile(r"^[0-9a-f]{24}\.sock$")
_SOCKET_PATH_MAX = 107  #: bytes of a Unix socket's path (Linux's limit, less its final zero)
#: a SIGTERM this soon after a command ended is taken for a late forward of its client's
_LATE_SIGNAL_S = 1.0


# ---------------------------------------------------------------- where servers are, and whose


def server_folder(create: bool = False) -> Path | None:
    """The user's folder of server sockets and logs (made if ``create``); None if it does not
    exist, or is not a folder of the user's alone (a symbolic link, another owner, open to
    others: nothing is served then, as another user could answer in a server's place)."""
    given = os.environ.get(FOLDER_VARIABLE)
    if given:
        folder = Path(given)
    elif os.environ.get("XDG_RUNTIME_DIR"):
        folder = Path(os.environ["XDG_RUNTIME_DIR"]) / "taichi-ocl"
    else:
        folder = Path(tempfile.gettempdir()) / f"taichi-ocl-{os.getuid()}"
    try:
        if create:
            with contextlib.suppress(FileExistsError):
                folder.mkdir(mode=0o700)
        info = os.lstat(folder)
    except OSError:
        return None
    if not stat.S_ISDIR(info.st_mode) or info.st_uid != os.getuid() or info.st_mode & 0o077:
        return None
    return folder


def _key_variables(environ) -> dict[str, str]:
    skip = (SERVER_VARIABLE, FOLDER_VARIABLE)
    return {k: v for k, v in sorted(environ.items())
            if k not in skip and (k.startswith(_KEY_PREFIXES) or k in _KEY_NAMES + _JOB_NAMES)}


def installation_key(environ=None) -> str:
    """What a server must share with a client to run its commands: this package's files (path,
    size and modification time of every module), the Python interpreter, the folders it imports
    from (an installed, upgraded or removed library changes its folder), Taichi's installation
    and the environment variables that steer them (the code's version a result file records,
    with its git commit, is asked anew for each command). A changed module, another checkout
    or virtual environment, another ``TI_OFFLINE_CACHE_FILE_PATH``: another key, so a stale
    server is never used. About a millisecond (stat calls, no imports)."""
    import importlib.util

    environ = os.environ if environ is None else environ
    here = Path(__file__).resolve().parent
    digest = hashlib.sha256()

    def add(*parts) -> None:
        digest.update(repr(parts).encode())

    add(_interpreter(), sys.version, str(here))
    for folder, _dirs, files in sorted(os.walk(here)):
        for name in sorted(files):
            if name.endswith(".py"):
                with contextlib.suppress(OSError):
                    info = os.stat(os.path.join(folder, name))
                    add(folder, name, info.st_size, info.st_mtime_ns)
    for entry in sys.path[1:]:  # (the first is the script's folder, or the working one)
        with contextlib.suppress(OSError):
            add(entry, os.stat(entry or ".").st_mtime_ns)
    spec = importlib.util.find_spec("taichi")
    if spec is not None and spec.origin:
        with contextlib.suppress(OSError):
            add("taichi", spec.origin, os.stat(Path(spec.origin).parent).st_mtime_ns)
    add(_key_variables(environ))
    return digest.hexdigest()[:24]


def _interpreter() -> str:
    """The Python a process runs: its binary (links resolved: ``python`` and ``python3`` of one
    environment are one) and its environment's prefix (two virtual environments of one binary
    are two)."""
    return f"{os.path.realpath(sys.executable)} ({sys.prefix})"


def process_traits() -> dict:
    """What a process of its own would run with beyond its environment: user, groups, priority,
    cores, resource limits, control group. A client whose traits differ from the server's runs
    its command itself (``nice taichi-ocl run`` stays nice)."""
    import resource

    traits: dict = {"uid": os.getuid(), "gid": os.getgid(), "groups": sorted(os.getgroups())}
    with contextlib.suppress(OSError, AttributeError):
        traits["nice"] = os.getpriority(os.PRIO_PROCESS, 0)
    with contextlib.suppress(OSError, AttributeError):
        traits["cores"] = sorted(os.sched_getaffinity(0))
    for name in ("RLIMIT_AS", "RLIMIT_DATA", "RLIMIT_FSIZE", "RLIMIT_NOFILE", "RLIMIT_STACK"):
        with contextlib.suppress(OSError, AttributeError, ValueError):
            traits[name] = list(resource.getrlimit(getattr(resource, name)))
    with contextlib.suppress(OSError), open("/proc/self/cgroup") as f:
        traits["cgroup"] = f.read()
    return traits


def socket_path(folder: Path, key: str) -> Path:
    return folder / f"{key}.sock"


def log_path(folder: Path, key: str) -> Path:
    return folder / f"{key}.log"


def _peer_uid(sock: socket.socket) -> int | None:
    """The user of the process at the other end (Linux); None where it cannot be asked."""
    option = getattr(socket, "SO_PEERCRED", None)
    if option is None:
        return None
    with contextlib.suppress(OSError):
        _pid, uid, _gid = struct.unpack("3i", sock.getsockopt(socket.SOL_SOCKET, option,
                                                              struct.calcsize("3i")))
        return uid
    return None


def _ours(sock: socket.socket) -> bool:
    uid = _peer_uid(sock)
    return uid is None or uid == os.getuid()


# ---------------------------------------------------------------- messages: a JSON object a line


class _Lines:
    """The JSON messages of a socket, one a line; None at its end."""

    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock
        self.buffer = b""

    def read(self) -> dict | None:
        while b"\n" not in self.buffer:
            try:
                data = self.sock.recv(65536)
            except OSError:  # (a timeout too)
                return None
            if not data:
                return None
            self.buffer += data
        line, self.buffer = self.buffer.split(b"\n", 1)
        try:
            message = json.loads(line)
        except ValueError:
            return {}
        return message if isinstance(message, dict) else {}


def _send(sock: socket.socket, message: dict) -> None:
    sock.sendall(json.dumps(message).encode() + b"\n")


NONE, SILENT, ANSWER = "none", "silent", "answer"  #: what a probe of a socket finds


def _probe(path: Path, message: dict, timeout: float = HANDSHAKE_S) -> tuple[str, dict | None]:
    """One question to the server at ``path``: (ANSWER, its answer); (SILENT, None) if one
    listens but does not answer in time (a kernel compiling holds it); (NONE, None) if none
    listens (a socket left by a killed server is removed, unless replaced meanwhile)."""
    try:
        before = os.lstat(path)
    except OSError:
        return NONE, None
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
        sock.settimeout(timeout)
        try:
            sock.connect(str(path))
        except ConnectionRefusedError:
            with contextlib.suppress(OSError):
                if os.lstat(path).st_ino == before.st_ino:
                    path.unlink()
            return NONE, None
        except OSError:
            return NONE, None
        if not _ours(sock):
            return NONE, None
        try:
            _send(sock, message)
        except OSError:
            return SILENT, None
        answer = _Lines(sock).read()
        return (ANSWER, answer) if answer else (SILENT, None)


def _ask(path: Path, message: dict, timeout: float = HANDSHAKE_S) -> dict | None:
    """The answer of the server at ``path`` to one question; None without one."""
    return _probe(path, message, timeout)[1]


# ---------------------------------------------------------------- the client: the `taichi-ocl` command


def command_of(argv: list[str]) -> str | None:
    """The command word of a ``taichi-ocl`` argument list (the first that is not an option)."""
    return next((a for a in argv if not a.startswith("-")), None)


#: what the server needs of the system: Unix sockets that pass descriptors, signal masks
POSIX = os.name == "posix" and hasattr(socket, "send_fds") and hasattr(signal, "pthread_sigmask")


def mode(environ=None, at_terminal: bool | None = None) -> str:
    """How commands use a server (``SERVER_VARIABLE``): "auto", "manual" or "off"; unset (or
    empty), "auto" when standard error is a terminal, else "manual"."""
    given = (os.environ if environ is None else environ).get(SERVER_VARIABLE, "").strip().lower()
    if given in _OFF:
        return "off"
    if given in _MODES:
        return given
    if given:
        if given not in _WARNED:  # (once a process: server status said it twice)
            _WARNED.add(given)
            print(f"taichi-ocl: {SERVER_VARIABLE}={given!r} is none of {', '.join(_MODES)}; "
                  "taken as manual (a server started by taichi-ocl server start is used, none is "
                  "started)", file=sys.stderr)
        return "manual"
    if at_terminal is None:
        at_terminal = _at_terminal()
    return "auto" if at_terminal else "manual"


def _at_terminal() -> bool:
    try:
        return os.isatty(2)
    except OSError:
        return False


def _servable(argv: list[str], how: str) -> bool:
    if not POSIX or how == "off":
        return False
    if command_of(argv) not in SERVED or any(a in ("-h", "--help", "--version") for a in argv):
        return False
    # a path to this process's own descriptors (process substitution) means nothing there; a
    # matplotlibrc here would be read by a process of its own (matplotlib reads the folder's)
    if any(a.startswith(("/dev/fd/", "/proc/self/")) for a in argv):
        return False
    return not os.path.exists("matplotlibrc")


def served(argv: list[str]) -> int | None:
    """Run ``taichi-ocl ARGV`` in this installation's server and return its exit status; None
    if there is none to run it (no server, another installation's, busy, switched off): the
    caller then runs the command itself."""
    how = mode()
    if command_of(argv) == "sweep" and how == "auto" and POSIX \
            and not any(a in ("-h", "--help") or a.startswith("--sch") for a in argv):
        folder = server_folder()  # (a sweep runs here, on the cluster a server keeps if one runs)
        path = None if folder is None else socket_path(folder, installation_key())
        if path is not None and _probe(path, {"ping": True})[0] != NONE:
            return None  # (a killed server's socket: removed by the probe, one started below)
        stale = folder is not None and _say_why_not(folder, argv, auto=True)
        _start_afterwards(argv, how, stale)
        return None
    if not _servable(argv, how):
        return None
    folder = server_folder()
    if folder is None:
        _start_afterwards(argv, how)
        return None
    key = installation_key()
    path = socket_path(folder, key)
    if not path.exists():
        stale = _say_why_not(folder, argv, auto=how == "auto")
        _start_afterwards(argv, how, stale)
        return None
    try:
        for fd in (0, 1, 2):  # (a closed standard stream: the command runs here, as it would)
            os.fstat(fd)
        here = os.open(".", os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return None
    # the signals that would end the command wait until they can be forwarded (or, if it is
    # not served, until the command runs here)
    mask = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}
    signal.pthread_sigmask(signal.SIG_BLOCK, mask)
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    lines = _Lines(sock)
    try:
        before = os.lstat(path)
        sock.settimeout(HANDSHAKE_S)
        sock.connect(str(path))
        if not _ours(sock):
            raise OSError("the socket's server is another user's")
        umask = os.umask(0o022)
        os.umask(umask)
        _send(sock, {"job": argv, "key": key, "cwd": os.getcwd(), "env": dict(os.environ),
                     "pid": os.getpid(), "umask": umask, "traits": process_traits()})
        reply = lines.read()
        if not reply or not reply.get("accept"):
            sock.close()
            _say_declined(reply, argv)
            signal.pthread_sigmask(signal.SIG_UNBLOCK, mask)
            return None
        socket.send_fds(sock, [b"F"], [0, 1, 2, here])
    except ConnectionRefusedError:  # a killed server's socket: removed (unless replaced)
        sock.close()
        with contextlib.suppress(OSError):
            if os.lstat(path).st_ino == before.st_ino:
                path.unlink()
        signal.pthread_sigmask(signal.SIG_UNBLOCK, mask)
        _start_afterwards(argv, how)
        return None
    except OSError:
        sock.close()
        signal.pthread_sigmask(signal.SIG_UNBLOCK, mask)
        return None
    finally:
        os.close(here)
    sock.settimeout(None)
    return _wait_for(sock, lines, reply["pid"], log_path(folder, key), mask)


def _start_afterwards(argv: list[str], how: str, stale: bool = False) -> None:
    """In auto mode: a detached process that starts a server of this installation once this
    command has ended (so that the two do not share the cores), its run file's kernels
    compiled in it; servers of this installation left from before a change of its code or
    environment are stopped first. One such process at a time; said on one line (unless
    ``-q``) when it comes of the default rather than of ``TAICHI_OCL_SERVER=auto``."""
    if how != "auto":
        return
    import subprocess

    folder = server_folder(create=True)
    if folder is None:  # (one made by hand, open to others: no server, and no word of it; a
        if os.path.lexists(server_folder_path()):  # newcomer's trial)
            _say_not_private("no server can start: ")
        return
    if _failed_lately(folder):
        return
    key = installation_key()
    waiting = folder / f"{key}.starter"
    with contextlib.suppress(OSError, ValueError):
        if _alive(int(waiting.read_text())):
            return  # (a command before this one has one waiting)
    with contextlib.suppress(OSError):  # (from "/": a checkout in this folder is not imported)
        starter = subprocess.Popen(
            [sys.executable, "-c", "import sys; from taichi_ocl.server import start_after; "
             "start_after(int(sys.argv[1]), sys.argv[2:])", str(os.getpid()), *warm_for(argv)],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True, cwd=os.path.abspath(os.sep))
        starter.returncode = 0  # (detached, never waited for: no ResourceWarning at exit)
        waiting.write_text(str(starter.pid))
        if not os.environ.get(SERVER_VARIABLE, "").strip() and not stale:  # (-q too: it hides
            # the progress bar, and a process left running unsaid surprised a newcomer; after a
            # stale server's line, "no server runs" contradicted it: a newcomer's trial)
            what = "starts its own cluster; once it has ended a server starts, and the next " \
                "sweep starts a cluster the server keeps for the ones after it" \
                if command_of(argv) == "sweep" else "pays its start-up (some 3 s); once it has " \
                "ended a server starts and runs the next commands without it"
            print(f"taichi-ocl: no server runs, so this command {what} (it ends after "
                  f"{IDLE_MINUTES:g} idle minutes, or with taichi-ocl server stop; "
                  f"{SERVER_VARIABLE}=off: none)", file=sys.stderr, flush=True)


FAILED_BACKOFF_S = 600.0  #: after a server failed to start, auto mode waits so long


def _failed_lately(folder: Path) -> bool:
    with contextlib.suppress(OSError):
        return time.time() - os.stat(folder / "failed").st_mtime < FAILED_BACKOFF_S
    return False


def warm_for(argv: list[str]) -> list[str]:
    """The run file whose kernels a server started after ``taichi-ocl ARGV`` compiles: a run's
    (by path, resolved here, or bundled name), else none."""
    if command_of(argv) != "run" or any(a.startswith("--res") for a in argv):
        return []

    def takes_value(a: str) -> bool:  # -o, --output, --backend, their abbreviations, -qo
        return "=" not in a and (a.startswith("--") and len(a) > 4 and
                                 ("--output".startswith(a) or "--backend".startswith(a))
                                 or not a.startswith("--") and a.startswith("-")
                                 and a.endswith("o"))

    words = argv[argv.index("run") + 1:]
    given = [a for i, a in enumerate(words)
             if not a.startswith("-") and (i == 0 or not takes_value(words[i - 1]))]
    config = given[0] if given else "en50318_250.toml"
    return [str(Path(config).resolve()) if Path(config).exists() else config]


def start_after(pid: int, warm: list[str]) -> None:
    """Wait for process ``pid`` to end, then start a server (``_start_afterwards``)."""
    try:
        _start_after(pid, warm)
    finally:
        folder = server_folder()
        waiting = folder / f"{installation_key()}.starter" if folder is not None else None
        with contextlib.suppress(OSError, ValueError):
            if waiting is not None and int(waiting.read_text()) == os.getpid():
                waiting.unlink()


def _start_after(pid: int, warm: list[str]) -> None:
    deadline = time.monotonic() + 3600.0
    while _alive(pid):
        if time.monotonic() > deadline:  # (a server's warm-up beside a long run: not wanted)
            return
        time.sleep(0.1)
    folder = server_folder(create=True)
    if folder is None:
        return
    key, here = installation_key(), str(Path(__file__).resolve().parent)
    ours = _key_variables(os.environ)
    for path in _sockets(folder):  # this installation's, idle, from before its code changed
        answer = _ask(path, {"ping": True})
        if answer and answer.get("key") != key and answer.get("package") == here \
                and answer.get("python") == _interpreter() \
                and answer.get("variables") == ours and not answer.get("running") \
                and not (answer.get("cluster") or {}).get("sweeps"):
            _ask(path, {"stop": True})
    with contextlib.suppress(Exception), contextlib.redirect_stdout(sys.stderr):
        from .config import find_run_file, load_case

        warm = [str(find_run_file(w).resolve()) for w in warm]
        for w in warm:
            load_case(w)  # (a file that does not load: no warm-up, the server still starts)
    if any(not Path(w).is_file() for w in warm):
        warm = []
    if start(IDLE_MINUTES, warm) != 0:
        with contextlib.suppress(OSError):
            (folder / "failed").touch()


def _say_declined(reply: dict | None, argv: list[str]) -> None:
    if reply is None:
        print("taichi-ocl: the server did not answer within "
              f"{HANDSHAKE_S:g} s (a kernel it compiles holds it); this command runs in a "
              "process of its own (its start-up: some 3 s)", file=sys.stderr)
    elif reply.get("why") == "busy":
        print(f"taichi-ocl: the server (pid {reply['pid']}) runs another command "
              f"(taichi-ocl {' '.join(reply.get('running') or ())}); this one runs in a "
              "process of its own (its start-up: some 3 s)", file=sys.stderr)
    elif reply.get("why") == "ending":
        print(f"taichi-ocl: the server (pid {reply['pid']}) is ending ({reply.get('ending')}); "
              "this command runs in a process of its own", file=sys.stderr)
    elif str(reply.get("why", "")).startswith("its process differs"):
        print(f"taichi-ocl: this command runs in a process of its own: {reply['why']} (started "
              "under other limits, priority or cores)", file=sys.stderr)
    elif any(a in ("-v", "--verbose") for a in argv):
        print(f"taichi-ocl: the server does not run this command ({reply.get('why')}); it runs "
              "in a process of its own", file=sys.stderr)


def _say_why_not(folder: Path, argv: list[str], auto: bool = False) -> bool:
    """Why a server that runs does not serve this command, if one does: always when it is this
    installation's, started before its code or environment changed (a command of an engineer who
    started it, several seconds slower, without a word: a newcomer's trial); with -v for a
    server of another installation."""
    sockets = [p for p in folder.glob("*.sock") if _SOCKET_NAME.match(p.name)]
    if not sockets:
        return False
    here = str(Path(__file__).resolve().parent)
    verbose = any(a in ("-v", "--verbose") for a in argv)
    for path in sockets:
        answer = _ask(path, {"ping": True}, timeout=0.5)
        if answer is None:
            continue
        if answer.get("package") != here or answer.get("python") != _interpreter():
            if verbose:
                print(f"taichi-ocl: the server (pid {answer['pid']}) serves another installation "
                      f"({answer.get('package')}, {answer.get('python')}); this command runs in "
                      "a process of its own", file=sys.stderr)
            continue
        then = "once it has ended a server of this code and environment starts" if auto else \
            "taichi-ocl server stop, then start, makes a server of this code and environment"
        print(f"taichi-ocl: the server (pid {answer['pid']}) was started {_difference(answer)}; "
              f"this command runs in a process of its own (its start-up: some 3 s; {then})",
              file=sys.stderr)
        return True
    return False


def _difference(answer: dict) -> str:
    """How a server of this installation differs from this command: its environment, else its
    code or libraries."""
    theirs, ours = answer.get("variables") or {}, _key_variables(os.environ)
    names = sorted(k for k in set(theirs) | set(ours) if theirs.get(k) != ours.get(k))
    if not names:
        return "before the package's code or its libraries last changed"

    def value(env, k):
        return repr(env[k]) if k in env else "unset"

    shown = "; ".join(f"{k} {value(theirs, k)} there, {value(ours, k)} here" for k in names[:4])
    more = f" and {len(names) - 4} more" if len(names) > 4 else ""
    return f"with other environment variables ({shown}{more})"


def _wait_for(sock: socket.socket, lines: _Lines, pid: int, log: Path, mask: set) -> int | None:
    """Forward the signals that would end this command to the server's run until it ends; its
    exit status (None: the server declined it after all, as it ended: run it here)."""
    given: list[int] = []
    ended = threading.Event()

    def note() -> None:  # a run whose kernels compile acts on the stop only once they are ready
        if not ended.wait(NOTE_AFTER_S):
            print("taichi-ocl: the server stops the run at the end of the chunk it steps, or "
                  "once its kernels are compiled (a third Ctrl-C leaves the command to the "
                  "server)", file=sys.stderr, flush=True)

    def forward(signum, _frame):
        given.append(signum)
        if len(given) == 1:
            threading.Thread(target=note, daemon=True).start()
        if signum == signal.SIGINT and given.count(signal.SIGINT) >= 3:  # a server that hangs
            print(f"taichi-ocl: the server (pid {pid}) has not ended the command; left to it "
                  "(taichi-ocl server stop ends the server)", file=sys.stderr)
            os._exit(128 + signum)
        with contextlib.suppress(OSError):
            _send(sock, {"signal": int(signal.SIGTERM if signum == signal.SIGHUP else signum)})

    def pause(_signum, _frame):  # Ctrl-Z: the server's run waits at its chunk's end while
        with contextlib.suppress(OSError):  # this process is stopped (it stepped on, writing
            _send(sock, {"pause": True})  # to the terminal while the shell had it)
        signal.signal(signal.SIGTSTP, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGTSTP)  # stopped here until fg or bg continues it
        signal.signal(signal.SIGTSTP, pause)
        with contextlib.suppress(OSError):
            _send(sock, {"pause": False})

    for s in mask:
        signal.signal(s, forward)
    stop_key = signal.signal(signal.SIGTSTP, pause)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, mask)  # (one given meanwhile is forwarded now)
    reply = lines.read()
    ended.set()
    signal.signal(signal.SIGTSTP, stop_key)
    sock.close()
    if reply is not None and reply.get("declined"):
        for s in mask:
            signal.signal(s, signal.default_int_handler if s == signal.SIGINT else signal.SIG_DFL)
        return None
    if reply is None or "status" not in reply:
        print(f"taichi-ocl: the server (pid {pid}) ended before the command did (its log: "
              f"{log}); an output file may hold the run so far", file=sys.stderr)
        return 1
    return int(reply["status"])


def console() -> None:
    """The ``taichi-ocl`` command: in this installation's server if one runs, else here."""
    try:
        status = served(sys.argv[1:])
    except KeyboardInterrupt:  # (before the command reached the server)
        print("taichi-ocl: interrupted by SIGINT", file=sys.stderr)
        os._exit(128 + signal.SIGINT)
    if status is None:
        from .cli import console as here

        here()
        return
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(status)


# ---------------------------------------------------------------- the sweeps' kept cluster

CLUSTER_START_S = 120.0  #: how long a server waits for its sweeps' cluster to start
CLUSTER_IDLE_MINUTES = 10.0  #: the kept cluster ends after so long without a sweep or command


@contextlib.contextmanager
def kept_cluster(workers: int, sweep_id: str = ""):
    """The scheduler address of the Dask cluster of ``workers`` workers (one thread each) that
    this installation's server keeps for sweeps, started at its first sweep (None if no server
    serves this command's installation and process, or it keeps another number of workers).
    Its workers keep Taichi started and the kernels they compiled, so a sweep's second run
    skips the cluster's start, the workers' imports and the kernels' compile: the 24-point
    speed sweep took 11.4-13.5 s against 16.9-19.7 s with a cluster of its own. The server
    does not end (idle) while a sweep holds it."""
    how = mode()
    folder = server_folder() if POSIX and how != "off" else None
    sock = None
    address = None
    if folder is not None:
        path = socket_path(folder, installation_key())
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            sock.settimeout(CLUSTER_START_S)
            sock.connect(str(path))
            if _ours(sock):
                _send(sock, {"cluster": int(workers), "key": installation_key(),
                             "pid": os.getpid(), "traits": process_traits(),
                             "sweep": sweep_id})
                reply = _Lines(sock).read() or {}
                address = reply.get("address")
                said = cluster_reply_said(reply)
                if said:
                    from .driver import progress_log

                    progress_log.info("%s", said)
        except (OSError, ValueError):
            address = None
        if address is None:
            sock.close()
            sock = None
    clean = False
    try:
        yield address
        clean = True
    finally:
        if sock is not None:
            if clean:  # (a closed connection without it is a sweep that died or was cut short
                # by a second Ctrl-C: the server stops what of it still runs there)
                with contextlib.suppress(OSError):
                    _send(sock, {"done": True})
            sock.close()


def cluster_reply_said(reply: dict) -> str | None:
    """What a sweep says of the server's answer to its request for the kept cluster: why it
    starts one of its own, or that the cluster runs other sweeps too (a sweep queued behind
    another sat silent until its first scenario ended)."""
    if reply.get("address") is None:
        return (f"the server keeps no cluster for this sweep ({reply['why']}): it starts one "
                "of its own") if reply.get("why") else None
    n = int(reply.get("others") or 0)
    if n <= 0:
        return None
    return (f"the server's cluster is running {'another sweep' if n == 1 else f'{n} other sweeps'}"
            " as well: this one's scenarios start as its workers come free")


#: Dask settings of a cluster of few long tasks (a sweep's): no profiler, slow monitors
QUIET_DASK = {"distributed.worker.profile.enabled": False,
              "distributed.admin.tick.interval": "1s",
              "distributed.scheduler.work-stealing": False,
              "distributed.worker.memory.monitor-interval": "1s",
              "distributed.admin.system-monitor.interval": "5s"}


def keep_cluster(workers: int, parent: int) -> None:
    """A server's kept cluster (its own process and session): a local Dask cluster of
    ``workers`` processes of one thread; its address on standard output; it ends with SIGTERM
    or when its server (``parent``) has gone."""
    import logging

    import dask
    from dask.distributed import LocalCluster

    logging.getLogger("distributed").setLevel(logging.WARNING)
    # idle, its scheduler and workers took 14 % of a core (5 % + 4 % + 4 %, measured): the
    # workers' profiler samples every thread every 10 ms, every event loop's tick monitor runs
    # every 20 ms, the scheduler's work stealing every 100 ms, the memory monitors every 100 ms,
    # the system monitors every 500 ms. A kept cluster of a few tasks needs none of that
    dask.config.set(QUIET_DASK)
    answer = os.fdopen(os.dup(1), "w")  # (the address's pipe: the workers get stderr as
    os.dup2(2, 1)                       # their stdout, not a pipe no one reads after it)
    sys.stdout = os.fdopen(1, "w", closefd=False)
    from .sweep import DaskScratch

    scratch = DaskScratch()
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=":0", scheduler_kwargs={"dashboard": False},
                           silence_logs=logging.CRITICAL, local_directory=scratch.path)
    answer.write(f"{cluster.scheduler_address}\n")
    answer.close()
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    client, last = None, time.monotonic()
    limit = MEMORY_SHARE * _machine_bytes() / max(workers, 1)
    while not done.wait(1.0) and os.getppid() == parent:
        if time.monotonic() - last < KEEPER_CHECK_S:
            continue
        last = time.monotonic()
        with contextlib.suppress(Exception):
            if client is None:
                from dask.distributed import Client

                client = Client(cluster, timeout=30)
            heavy = trim_workers(client, limit)
            if heavy:
                print(f"{time.strftime('%H:%M:%S')} the sweeps' cluster restarted {len(heavy)} "
                      f"idle worker(s) holding more than {limit / 2**30:.1f} GiB (their kernels "
                      "compile again)", file=sys.stderr, flush=True)
    with contextlib.suppress(Exception):
        if client is not None:
            client.close()
        cluster.close(timeout=10)
    scratch.remove()


KEEPER_CHECK_S = 30.0  #: how often a kept cluster looks at its workers' memory


def _busy_tasks(dask_scheduler) -> int:
    return sum(ts.state in ("processing", "queued", "no-worker", "waiting")
               for ts in list(dask_scheduler.tasks.values()))


def trim_workers(client, limit: float) -> list[str]:
    """Restart the kept cluster's workers that hold more than ``limit`` bytes, while it runs no
    task: each catenary structure a worker compiles stays in it (some 100 MB; Taichi frees no
    field), so a day of design sweeps grew them towards Dask's own limit, which kills a worker
    in the middle of its task. Returns the workers restarted."""
    if client.run_on_scheduler(_busy_tasks):
        return []
    workers = client.scheduler_info().get("workers", {})
    heavy = [a for a, w in workers.items() if (w.get("metrics") or {}).get("memory", 0) > limit]
    if heavy:
        client.restart_workers(heavy)
    return heavy


def _stop_sweep(address: str, sweep_id: str, environ: dict) -> None:
    """Stop a sweep's scenarios on the kept cluster, from a process of its own (the server
    imports no Dask)."""
    import subprocess

    with contextlib.suppress(OSError):
        subprocess.Popen([sys.executable, "-c", "import sys; from taichi_ocl.sweep import "
                          "stop_sweep_on; stop_sweep_on(sys.argv[1], sys.argv[2])", address,
                          sweep_id], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, cwd=os.path.abspath(os.sep), env=environ,
                         start_new_session=True).returncode = 0


def _line_within(stream, seconds: float) -> str:
    """The first line a process writes to ``stream`` within ``seconds`` ("" if none)."""
    got: list[str] = []
    reader = threading.Thread(target=lambda: got.append(stream.readline().decode().strip()),
                              daemon=True)
    reader.start()
    reader.join(seconds)
    return got[0] if got else ""


def _end_group(process) -> None:
    """End a process of its own session and what it started (SIGTERM, then SIGKILL)."""
    import subprocess

    for sig, wait in ((signal.SIGTERM, 15.0), (signal.SIGKILL, 5.0)):
        with contextlib.suppress(OSError):
            os.killpg(process.pid, sig)
        try:
            process.wait(wait)
            break
        except subprocess.TimeoutExpired:
            continue
    with contextlib.suppress(OSError):
        os.killpg(process.pid, signal.SIGKILL)  # (workers left behind by a keeper gone)


# ---------------------------------------------------------------- server start / stop / status


def _sockets(folder: Path) -> list[Path]:
    return sorted(p for p in folder.glob("*.sock") if _SOCKET_NAME.match(p.name))


@contextlib.contextmanager
def _starting(folder: Path, key: str):
    """One ``server start`` of a key at a time (two at once would start two servers)."""
    import fcntl

    with open(folder / f"{key}.lock", "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        yield


def start(idle_minutes: float = IDLE_MINUTES, warm: list[str] | None = None) -> int:
    """``taichi-ocl server start``: a server for this installation (none if one runs), ready
    when this returns; ``warm``: run files (paths) whose kernels it compiles first."""
    import subprocess

    if not POSIX:
        print("taichi-ocl: the server needs a POSIX system (Linux, macOS): Unix sockets that "
              "pass descriptors; every command runs in a process of its own here",
              file=sys.stderr)
        return 1
    folder = _folder_or_say(create=True)
    if folder is None:
        return 1
    key = installation_key()
    path, log = socket_path(folder, key), log_path(folder, key)
    if len(os.fsencode(path)) > _SOCKET_PATH_MAX:
        print(f"taichi-ocl: {folder} is too long a path for a server's socket "
              f"({len(os.fsencode(path))} bytes with its name; {_SOCKET_PATH_MAX} at most): set "
              f"{FOLDER_VARIABLE} to a shorter one", file=sys.stderr)
        return 1
    with _starting(folder, key):
        found, answer = _probe(path, {"ping": True}, timeout=5.0)
        if found == ANSWER and answer.get("ending"):
            print(f"taichi-ocl: the server (pid {answer['pid']}) is ending ({answer['ending']}); "
                  "a new one starts once it has ended", flush=True)
            deadline = time.perf_counter() + STOP_WAIT_S
            while _alive(answer["pid"]) and time.perf_counter() < deadline:
                time.sleep(0.1)
            if _alive(answer["pid"]):
                print(f"taichi-ocl: the server (pid {answer['pid']}) is still ending after "
                      f"{STOP_WAIT_S:g} s (its command goes on); start again once it has "
                      "ended", file=sys.stderr)
                return 1
            found, answer = _probe(path, {"ping": True}, timeout=5.0)
        if found == ANSWER:
            print(f"taichi-ocl: a server for this installation runs already (pid "
                  f"{answer['pid']}, {answer['served']} commands served); taichi-ocl server "
                  "status tells more" + ("; --warm is for a new server (a case's kernels "
                                         "compile in this one at its first command)"
                                         if warm else ""))
            return 0
        if found == SILENT:
            print("taichi-ocl: a server for this installation runs already (busy: it does not "
                  "answer now, a kernel it compiles holds it)")
            return 0
        warm = [] if warm is None else warm
        argv = [sys.executable, "-m", "taichi_ocl.server", "--socket", str(path),
                "--idle-minutes", repr(float(idle_minutes)), "--key", key, *warm]
        t0 = time.perf_counter()
        with open(log, "ab") as out:
            process = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=out, stderr=out,
                                       cwd=folder, start_new_session=True)
        while time.perf_counter() - t0 < READY_S:
            if process.poll() is not None:
                tail = log.read_text(errors="replace").splitlines()[-12:]
                print("taichi-ocl: the server did not start (exit status "
                      f"{process.returncode}); the end of its log, {log}:", file=sys.stderr)
                print("\n".join(f"  {ln}" for ln in tail), file=sys.stderr)
                return 1
            if path.exists() and _ask(path, {"ping": True}, timeout=0.5) is not None:
                warmed = f"; the kernels of {', '.join(Path(w).name for w in warm)} compiled" \
                    if warm else ""
                idle = f"after {idle_minutes:g} minutes without a command, or " \
                    if idle_minutes > 0 else ""
                print(f"taichi-ocl: server ready in {time.perf_counter() - t0:.1f} s (pid "
                      f"{process.pid}{warmed}). The commands {', '.join(SERVED)} of this "
                      f"installation run in it; it ends {idle}with taichi-ocl server stop. "
                      f"Its log: {log}")
                return 0
            time.sleep(0.05)
    process.kill()  # (else it would listen later, beside the next one started)
    print(f"taichi-ocl: the server (pid {process.pid}) was not ready after {READY_S:g} s, "
          f"and is ended; its log: {log}", file=sys.stderr)
    return 1


def _say_stopping(answer: dict) -> None:
    """What a server asked to stop still waits for (its command, the sweeps on its cluster)."""
    if answer.get("running"):
        print(f"taichi-ocl: the server (pid {answer['pid']}) ends once its command "
              f"(taichi-ocl {' '.join(answer['running'])}) has ended; waiting for it "
              f"(at most {STOP_WAIT_S:g} s; Ctrl-C leaves it to end alone)", flush=True)
    sweeps = (answer.get("cluster") or {}).get("sweeps")
    if sweeps:
        print(f"taichi-ocl: the server (pid {answer['pid']}) and the cluster it keeps "
              f"end once the {sweeps} sweep{'s' * (sweeps > 1)} on it ha"
              f"{'ve' if sweeps > 1 else 's'} ended (new ones start clusters of their "
              f"own); waiting for {'them' if sweeps > 1 else 'it'} (at most "
              f"{STOP_WAIT_S:g} s; Ctrl-C leaves it to end alone)", flush=True)


def stop() -> int:
    """``taichi-ocl server stop``: end every server of this user (each after the command it
    runs)."""
    folder = _folder_or_say()
    if folder is None:
        print("taichi-ocl: no server runs")
        return 0
    pids, silent, asked_silent = [], 0, 0
    paths = _sockets(folder)
    for attempt in range(2):
        found_silent = []
        for path in paths:
            found, answer = _probe(path, {"stop": True}, timeout=30.0)  # (a compile holds it)
            if found == ANSWER:
                pids.append(answer["pid"])
                _say_stopping(answer)
            elif found == SILENT:
                found_silent.append(path)
        # a server that closed without an answer was ending already (a test's teardown said
        # "1 that did not answer" of one that was gone a moment later): asked once more
        paths = found_silent
        if attempt == 0:
            asked_silent = len(found_silent)
        if not paths:
            break
        time.sleep(0.5)
    silent = len(paths)
    if not pids and not silent:  # (one that took the request and closed at once, gone when
        # asked again, was said not to run: the README's check, the log saying it was asked)
        print("taichi-ocl: server ended (it closed as it was asked)" if asked_silent else
              "taichi-ocl: no server runs")
        return 0
    deadline = time.perf_counter() + STOP_WAIT_S
    while time.perf_counter() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.05)
    left = [p for p in pids if _alive(p)]
    if left or silent:
        print(f"taichi-ocl: asked to end; still running a command or a sweep on its cluster: "
              f"{', '.join(f'pid {p}' for p in left) or f'{silent} that did not answer'} (each "
              "ends after it)")
        return 1
    print(f"taichi-ocl: server{'s' * (len(pids) > 1)} ended (pid {', '.join(map(str, pids))})")
    return 0


def status() -> int:
    """``taichi-ocl server status``: every server of this user, which installation it serves;
    exit status 0 if one serves this installation."""
    folder = _folder_or_say()
    if folder is None:
        print("taichi-ocl: no server runs (taichi-ocl server start starts one)")
        return 1
    key = installation_key()
    here = str(Path(__file__).resolve().parent)
    ours = found_any = False
    for path in _sockets(folder):
        found, answer = _probe(path, {"ping": True}, timeout=5.0)
        if found == SILENT:
            found_any = True
            ours |= path == socket_path(folder, key)
            print(f"{path.name}: a server that does not answer within 5 s (a kernel it compiles "
                  f"holds it); log {path.with_suffix('.log')}")
        if found != ANSWER:
            continue
        found_any = True
        mine = answer.get("key") == key
        ours |= mine
        same_place = answer.get("package") == here and answer.get("python") == _interpreter()
        whose = "this installation" if mine else \
            f"this installation, started {_difference(answer)}" if same_place else \
            f"another installation ({answer.get('package')}, {answer.get('python')})"
        runs = f"running: taichi-ocl {' '.join(answer['running'])}" if answer.get("running") \
            else "idle"
        if answer.get("ending"):
            runs += f", ending ({answer['ending']})"
        idle = f", ends after {answer['idle_minutes']:g} min idle" if answer["idle_minutes"] > 0 \
            else ""
        cluster = answer.get("cluster")
        kept = f"; a cluster of {cluster['workers']} workers kept for sweeps ({cluster['sweeps']} " \
            f"using it)" if cluster else ""
        print(f"pid {answer['pid']}: {whose}; up {answer['up_s'] / 60:.1f} min, "
              f"{answer['served']} commands served, {runs}; {answer['structures']} solver "
              f"structures kept, {answer['rss_mb']:.0f} MB{idle}{kept}; log "
              f"{path.with_suffix('.log')}")
    with contextlib.suppress(OSError, ValueError):
        starter = int((folder / f"{key}.starter").read_text())
        if not ours and _alive(starter):
            found_any = True
            print(f"taichi-ocl: a server for this installation is on its way (pid {starter} "
                  f"starts it once the command that asked for it has ended)")
    if not found_any:
        print("taichi-ocl: no server runs (taichi-ocl server start starts one)")
    how = mode()
    given = os.environ.get(SERVER_VARIABLE, "").strip()
    why = f"{SERVER_VARIABLE}={given}" if given else \
        f"{SERVER_VARIABLE} unset, standard error {'a' if how == 'auto' else 'no'} terminal"
    print(f"taichi-ocl: commands from here: {how} ({why}): " + {
        "auto": "one that finds no server starts one after it",
        "manual": "a server is used if one runs, none is started",
        "off": "each runs in a process of its own"}[how])
    return 0 if ours else 1


def _folder_or_say(create: bool = False) -> Path | None:
    folder = server_folder(create)
    if folder is None and (create or os.path.lexists(server_folder_path())):
        _say_not_private()
    return folder


def _say_not_private(what: str = "") -> None:
    print(f"taichi-ocl: {what}{server_folder_path()} is no folder of yours alone (a server's "
          f"socket must be private: chmod 700 it, or set {FOLDER_VARIABLE} to a folder only you "
          "can read)", file=sys.stderr, flush=True)


def server_folder_path() -> Path:
    """Where ``server_folder`` looks (whether or not it exists)."""
    given = os.environ.get(FOLDER_VARIABLE)
    if given:
        return Path(given).absolute()  # (a relative one: the starter and server run from /)
    if os.environ.get("XDG_RUNTIME_DIR"):
        return Path(os.environ["XDG_RUNTIME_DIR"]) / "taichi-ocl"
    return Path(tempfile.gettempdir()) / f"taichi-ocl-{os.getuid()}"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    with contextlib.suppress(OSError):  # a zombie (our own child) is gone for us
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    return True


# ---------------------------------------------------------------- the server


class Server:
    """One process that runs the served commands one at a time, in its main thread (Taichi's
    runtime belongs to the thread that started it); a thread answers each connection."""

    def __init__(self, path: Path, key: str, idle_minutes: float) -> None:
        self.path, self.key, self.idle_minutes = path, key, idle_minutes
        self.lock = threading.Lock()
        self.ready = threading.Condition(self.lock)
        self.jobs: list = []
        self.running: list[str] | None = None  #: the command that runs (None: idle)
        self.busy = False  #: a command accepted and not yet answered
        self.ending: str | None = None  #: why the server ends (None: it goes on)
        self.served = 0
        self.started = time.time()
        self.last_end = time.monotonic()
        self.sock: socket.socket | None = None
        self.inode: int | None = None  #: the socket file's (unlinked at the end if still ours)
        self.variables = _key_variables(os.environ)  #: (os.environ is a client's during a command)
        self.traits = process_traits()
        self.forward_lock = threading.Lock()  #: a client's signal raised only while it runs
        self.environ = dict(os.environ)  #: the server's own (a keeper started mid-command)
        self.cluster_lock = threading.Lock()  #: one keeper start at a time
        self.keeper: dict | None = None  #: the sweeps' kept cluster: process, address, workers
        self.cluster_users = 0  #: sweeps that use it now (the server does not end idle meanwhile)

    # the listening side, in threads

    def listen(self) -> None:
        """Listen at the socket's path: bound under a temporary name and moved into place once
        it listens (a client never finds a socket that refuses)."""
        if _probe(self.path, {"ping": True}, timeout=5.0)[0] != NONE:
            raise SystemExit(f"a server answers at {self.path} already")
        temporary = self.path.with_name(f".{os.getpid()}.tmp")
        with contextlib.suppress(OSError):
            temporary.unlink()
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.sock.bind(str(temporary))
        os.chmod(temporary, 0o600)
        self.sock.listen(16)
        os.replace(temporary, self.path)
        self.inode = os.lstat(self.path).st_ino
        threading.Thread(target=self._accept, name="accept", daemon=True).start()

    def _accept(self) -> None:
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            if not _ours(conn):
                conn.close()
                continue
            threading.Thread(target=self._greet, args=(conn,), daemon=True).start()

    def _greet(self, conn: socket.socket) -> None:
        conn.settimeout(HANDSHAKE_S * 2)
        lines = _Lines(conn)
        try:
            request = lines.read()
            if not request:
                conn.close()
                return
            if "ping" in request:
                _send(conn, self.describe())
            elif "stop" in request:
                self.end("asked to stop")
                _send(conn, self.describe())
            elif "job" in request:
                self._take(conn, lines, request)
                return
            elif "cluster" in request:
                self._lend_cluster(conn, lines, request)
                return
        except (OSError, ValueError, TypeError, KeyError):
            pass
        conn.close()

    # the sweeps' kept cluster, in the connection's thread

    def _lend_cluster(self, conn: socket.socket, lines: _Lines, request: dict) -> None:
        """Answer a sweep's request for the kept Dask cluster (started at the first, its
        workers then keep Taichi started and the kernels they compiled): its scheduler's
        address, or None (another installation or process, another number of workers, a
        cluster that did not start); held until the sweep's connection closes."""
        why = self._refusal(request)
        why = None if why == "busy" else why  # (a served command beside: the cluster is apart)
        workers = int(request["cluster"])
        address, others = None, 0
        if why is None:
            with self.cluster_lock:
                address, why = self._cluster_address(workers)
                if address is not None:
                    with self.lock:  # (counted before the idle end can look)
                        others = self.cluster_users
                        self.cluster_users += 1
        if address is None:
            _send(conn, {"address": None, "why": why})
            conn.close()
            return
        client, sweep = request.get("pid"), str(request.get("sweep", ""))
        ended = None
        try:
            _send(conn, {"address": address, "workers": workers, "pid": os.getpid(),
                         "others": others})
            self.log(f"a sweep (client pid {client}) uses the cluster at {address}")
            conn.settimeout(None)
            ended = lines.read()  # (until the sweep ends and closes its connection)
        except (OSError, ValueError):
            pass
        finally:
            conn.close()
            if not (ended or {}).get("done"):  # its client died: its tasks stop there
                self.log(f"the sweep of client pid {client} ended without its last word "
                         "(interrupted or killed): what of it still runs on the cluster is "
                         "stopped")
                _stop_sweep(address, sweep, self.environ)
            else:
                self.log(f"the sweep of client pid {client} ended")
            with self.lock:
                self.cluster_users -= 1
                self.last_end = time.monotonic()
                self.ready.notify_all()

    def log(self, text: str) -> None:
        """A line in the server's log, from any thread (``print`` writes to a served command's
        stdout while one runs: a newcomer's review found these lines in a client's output)."""
        with contextlib.suppress(OSError), \
                open(log_path(self.path.parent, self.key), "a") as log:
            log.write(f"{time.strftime('%H:%M:%S')} {text}\n")

    def _cluster_address(self, workers: int) -> tuple[str | None, str | None]:
        keeper = self._keeper()
        if keeper is not None:
            if keeper["workers"] != workers:
                return None, f"its cluster has {keeper['workers']} workers, not {workers}"
            return keeper["address"], None
        if self.ending:
            return None, "ending"
        import subprocess

        t0 = time.perf_counter()
        with open(log_path(self.path.parent, self.key), "ab") as log:
            process = subprocess.Popen(
                [sys.executable, "-c", "import sys; from taichi_ocl.server import keep_cluster; "
                 "keep_cluster(int(sys.argv[1]), int(sys.argv[2]))", str(workers),
                 str(os.getpid())], stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                stderr=log, cwd=os.path.abspath(os.sep), env=self.environ,
                start_new_session=True)
        address = _line_within(process.stdout, CLUSTER_START_S)
        if not address.startswith(("tcp://", "inproc://", "ucx://", "tls://")):
            _end_group(process)
            return None, "its cluster did not start (its log says why)"
        self.keeper = {"process": process, "address": address, "workers": workers}
        self.log(f"the sweeps' cluster started: {workers} workers at {address}, in "
                 f"{time.perf_counter() - t0:.1f} s (pid {process.pid})")
        return address, None

    def _keeper(self) -> dict | None:
        """The kept cluster if its process lives (one that died is reaped and forgotten)."""
        keeper = self.keeper
        if keeper is not None and keeper["process"].poll() is not None:
            self.log(f"the sweeps' cluster ended (exit status {keeper['process'].returncode})")
            self.keeper = keeper = None
        return keeper

    def _end_idle_cluster(self) -> None:
        """End the kept cluster after ``CLUSTER_IDLE_MINUTES`` without a sweep or command (its
        workers hold some 300 MB each)."""
        with self.cluster_lock:
            if self.keeper is None or self.cluster_users \
                    or time.monotonic() - self.last_end <= CLUSTER_IDLE_MINUTES * 60.0:
                return
            _end_group(self.keeper["process"])
            self.keeper = None
        self.log(f"the sweeps' cluster ended after {CLUSTER_IDLE_MINUTES:g} minutes without a "
                 "sweep")

    def end_cluster(self) -> None:
        """End the kept cluster once the sweeps that use it have ended (however long they
        take: they are the user's, and a cluster ended under one lost its running chunks)."""
        with self.lock:
            if self.cluster_users:
                self.log(f"waiting for {self.cluster_users} sweep(s) on the cluster to end")
            while self.cluster_users:
                self.ready.wait(0.5)
        with self.cluster_lock:
            if self.keeper is not None:
                _end_group(self.keeper["process"])
                self.keeper = None
                self.log("the sweeps' cluster ended with the server")

    def _refusal(self, request: dict) -> str | None:
        if request.get("key") != self.key:
            return "another installation"
        theirs = request.get("traits") or {}
        differ = sorted(k for k in set(theirs) | set(self.traits)
                        if theirs.get(k) != self.traits.get(k))
        if differ:
            return f"its process differs from the server's: {', '.join(differ)}"
        return "ending" if self.ending else "busy" if self.busy else None

    def _take(self, conn: socket.socket, lines: _Lines, request: dict) -> None:
        with self.lock:
            why = self._refusal(request)
            if why is None:
                self.busy = True
        if why is not None:
            _send(conn, {"accept": False, "why": why, "pid": os.getpid(),
                         "running": self.running, "ending": self.ending})
            conn.close()
            return
        fds: list[int] = []
        try:
            _send(conn, {"accept": True, "pid": os.getpid()})
            _msg, fds, _flags, _addr = socket.recv_fds(conn, 1, 4)
            if len(fds) != 4 or lines.buffer:
                raise OSError("the standard streams and folder did not come with the command")
        except (OSError, ValueError):
            _close_all(fds)
            conn.close()
            with self.lock:
                self.busy = False
            return
        conn.settimeout(None)
        with self.lock:
            if self.ending:  # (ended as the command came: its client runs it itself)
                self.busy = False
                queued = False
            else:
                self.jobs.append((conn, lines, request, fds))
                self.ready.notify()
                queued = True
        if not queued:
            _decline(conn, fds)

    def end(self, why: str) -> None:
        with self.lock:
            self.ending = self.ending or why
            self.ready.notify()

    def describe(self) -> dict:
        kept = sys.modules.get("taichi_ocl.solvers.fast.solver")
        return {"pid": os.getpid(), "key": self.key, "served": self.served,
                "package": str(Path(__file__).resolve().parent), "python": _interpreter(),
                "variables": self.variables, "running": self.running, "ending": self.ending,
                "idle_minutes": self.idle_minutes, "up_s": time.time() - self.started,
                "structures": len(kept._SOLVERS) if kept else 0,
                "rss_mb": _resident_bytes() / 2**20,
                "cluster": None if (k := self._keeper()) is None else
                {"address": k["address"], "workers": k["workers"], "sweeps": self.cluster_users,
                 "pid": k["process"].pid}}

    # the commands, in the main thread

    def serve(self) -> str:
        """Run commands until stopped or idle; returns why it ended. Signals only set flags
        here (``_idle_signals``): the loop looks at them twice a second."""
        idle_s = self.idle_minutes * 60.0 if self.idle_minutes > 0 else None
        _idle_signals(self)
        while True:
            with self.lock:
                if not self.jobs and not self.ending:
                    self.ready.wait(0.5)
                idle_cluster = self.keeper is not None and not self.cluster_users \
                    and time.monotonic() - self.last_end > CLUSTER_IDLE_MINUTES * 60.0
                if not self.jobs and not self.ending and not self.busy and idle_s is not None \
                        and not self.cluster_users \
                        and time.monotonic() - self.last_end > idle_s:
                    self.ending = f"{self.idle_minutes:g} minutes without a command"
                if self.ending:
                    queued, self.jobs = self.jobs, []
                    break
                job = self.jobs.pop(0) if self.jobs else None
            if job is None:
                if idle_cluster:  # (outside the lock: its end waits for its processes)
                    self._end_idle_cluster()
                continue
            try:
                self.run(*job)
            except Exception as exc:  # (run answers its client whatever happens; a bug of ours)
                print(f"a command's clean-up failed: {exc!r}", flush=True)
            limit = MEMORY_SHARE * _machine_bytes()
            if _resident_bytes() > limit:
                given = limit / MEMORY_SHARE / 2**30
                self.end(f"holding {_resident_bytes() / 2**30:.1f} GiB, more than "
                         f"{MEMORY_SHARE:.0%} of the memory given ({given:.1f} GiB)")
        for conn, _lines, _request, fds in queued:
            _decline(conn, fds)
        return self.ending

    def run(self, conn: socket.socket, lines: _Lines, request: dict, fds: list[int]) -> None:
        """One command, as its client's process would run it; its client always gets an answer
        (a broken stream of the client's, a bug of ours: the server goes on)."""
        import gc
        import logging
        import warnings

        from . import cli, code_version, driver

        argv = [str(a) for a in request.get("job", [])]
        t0 = time.perf_counter()
        active = threading.Event()
        active.set()
        monitor = threading.Thread(target=_forward_signals,
                                   args=(lines, active, self.forward_lock), daemon=True)
        root = logging.getLogger()
        status, ends_server = 1, None
        driver.SETUP_INTERRUPTED = driver.CLEAN_STOP = False
        try:
            saved = _swap_process(request, fds)
        except Exception as exc:  # (its folder cannot be entered...: its client runs it itself)
            print(f"declined taichi-ocl {' '.join(argv)}: {exc}", flush=True)
            _decline(conn, fds)
            with self.lock:
                self.busy = False
            return
        try:
            code_version.cache_clear()  # (a commit since the last command: the files record it)
            for h in list(root.handlers):  # the previous command's basicConfig
                root.removeHandler(h)
                h.close()
            root.setLevel(logging.WARNING)
            self.running = argv
            _job_signals()
            monitor.start()
            kept = sys.modules.get("taichi_ocl.solvers.fast.solver")
            structures = set(kept._SOLVERS) if kept else set()
            with warnings.catch_warnings():  # (and each 'once' warning shown anew)
                status = _command(cli.main, argv)
            kept = sys.modules.get("taichi_ocl.solvers.fast.solver")
            new = kept is not None and not set(kept._SOLVERS) <= structures
            if new and status in (128 + signal.SIGINT, 128 + signal.SIGTERM) \
                    and not driver.CLEAN_STOP:  # (a kernel of it may have been cut short;
                # not if its run stopped at a chunk's end: a killed client's, as a newcomer
                # found, which ended the server for nothing)
                driver.SETUP_INTERRUPTED = True
            if driver.SETUP_INTERRUPTED:  # a kernel's compile cut short: nothing half-built kept
                ends_server = "a command stopped by a signal while it built new kernels"
                _say("taichi-ocl: the server ends: this command was stopped by a signal while it "
                     "built new kernels, which may be half built (taichi-ocl server start starts "
                     "another)")
        except BaseException as exc:  # (what would end the client's process with a traceback)
            import traceback

            with contextlib.suppress(Exception):
                traceback.print_exc()
            status = 128 + exc.signum if isinstance(exc, driver.Interrupted) else 1
        finally:
            with self.forward_lock:
                active.clear()
                driver.PAUSED.clear()  # (a client stopped as its command ended)
            _idle_signals(self)
            _tidy_after_command()
            _restore_process(saved)
            with contextlib.suppress(Exception):
                gc.collect()
            self.served += 1
            self.running = None
            with contextlib.suppress(OSError):
                _send(conn, {"status": int(status)})
                conn.shutdown(socket.SHUT_RDWR)  # (wakes the thread reading it)
            conn.close()
            self.last_end = time.monotonic()
            with self.lock:
                self.busy = False
        print(f"{time.strftime('%H:%M:%S')} taichi-ocl {' '.join(argv)}: exit status {status}, "
              f"{time.perf_counter() - t0:.2f} s (client pid {request.get('pid')})", flush=True)
        if ends_server:
            self.end(ends_server)

    def close(self) -> None:
        if self.sock is not None:
            with contextlib.suppress(OSError):
                if os.lstat(self.path).st_ino == self.inode:  # (not a successor's)
                    self.path.unlink()
            self.sock.close()


def _command(main, argv: list[str]) -> int:
    """``main(argv)``'s exit status, as the client's own process would end."""
    from .driver import Interrupted

    try:
        return main(argv)
    except SystemExit as exc:  # argparse; a message of its own
        if isinstance(exc.code, int) or exc.code is None:
            return exc.code or 0
        _say(str(exc.code))
        return 1
    except KeyboardInterrupt as exc:  # outside a run (a run reports its own)
        signum = exc.signum if isinstance(exc, Interrupted) else int(signal.SIGINT)
        _say(f"taichi-ocl: interrupted by {signal.Signals(signum).name}")
        return 128 + signum


def _say(text: str) -> None:
    """A line on the client's stderr, if it still reads."""
    with contextlib.suppress(Exception):
        print(text, file=sys.stderr, flush=True)


def _decline(conn: socket.socket, fds: list[int]) -> None:
    _close_all(fds)
    with contextlib.suppress(OSError):
        _send(conn, {"declined": True})
    conn.close()


def _close_all(fds: list[int]) -> None:
    for fd in fds:
        with contextlib.suppress(OSError):
            os.close(fd)


def _forward_signals(lines: _Lines, active: threading.Event, lock: threading.Lock) -> None:
    """The client's signals, raised in this process while its command runs; a client gone
    before its command ended (killed, its terminal closed) stops the command as SIGTERM does."""
    from .driver import PAUSED

    while True:
        message = lines.read()
        with lock:
            if not active.is_set():
                return
            if message is None:
                PAUSED.clear()
                os.kill(os.getpid(), signal.SIGTERM)
                return
            if "pause" in message:  # its client stopped (Ctrl-Z) or continued (fg, bg)
                (PAUSED.set if message["pause"] else PAUSED.clear)()
            if message.get("signal") in (signal.SIGINT, signal.SIGTERM):
                os.kill(os.getpid(), int(message["signal"]))


def _idle_signals(server: Server) -> None:
    """Between commands a Ctrl-C does nothing, a SIGHUP neither (the server has no terminal), a
    SIGTERM ends the server (but one just after a command, a late forward of its client's)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)

    def end(_signum, _frame):
        if time.monotonic() - server.last_end > _LATE_SIGNAL_S:
            server.ending = server.ending or "SIGTERM"

    signal.signal(signal.SIGTERM, end)


def _job_signals() -> None:
    """During a command, what a process of its own does with a Ctrl-C (KeyboardInterrupt; a run
    installs its own stop); a SIGTERM outside a run ends the command, not the server."""
    from .driver import Interrupted

    signal.signal(signal.SIGINT, signal.default_int_handler)

    def term(signum, _frame):
        raise Interrupted(signum)

    signal.signal(signal.SIGTERM, term)


def _flush_c_streams() -> None:
    """C's stdio buffers (Taichi's and HDF5's messages) out before the descriptors change."""
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL(None).fflush(None)


def _swap_process(request: dict, fds: list[int]) -> dict:
    """The client's standard streams, working folder (its descriptor: a folder renamed
    meanwhile is still its), environment, umask and argv, in place of ours; if any part fails,
    ours again and the error raised (the client then runs the command itself)."""
    import io

    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    _flush_c_streams()
    here = os.open(".", os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        os.fchdir(fds[3])  # (first: a folder that cannot be entered changes nothing)
    except OSError:
        os.close(here)
        raise
    saved = {"fds": [], "cwd": here, "env": dict(os.environ), "argv": sys.argv,
             "streams": (sys.stdin, sys.stdout, sys.stderr), "raw": [], "umask": None}

    def text(fd: int, mode: str, line: bool, errors: str):
        raw = io.FileIO(os.dup(fd), mode, closefd=True)
        saved["raw"].append(raw)
        buffered = io.BufferedReader(raw) if mode == "r" else io.BufferedWriter(raw)
        return io.TextIOWrapper(buffered, encoding=saved["streams"][fd].encoding, errors=errors,
                                line_buffering=line)

    try:
        for i in (0, 1, 2):
            saved["fds"].append(os.dup(i))
        for i, fd in enumerate(fds[:3]):
            os.dup2(fd, i)
        # streams of the command's own, on descriptors of their own: what one could not write
        # (a closed pipe) is dropped with them, never written later to the log or another
        # client (a writer that kept one and writes after the command gets a ValueError)
        sys.stdin = text(0, "r", False, "strict")
        sys.stdout = text(1, "w", os.isatty(1), "strict")
        sys.stderr = text(2, "w", True, "backslashreplace")
        env = {str(k): str(v) for k, v in (request.get("env") or {}).items()}
        umask = int(request.get("umask", 0o022))
        os.environ.clear()
        os.environ.update(env)
        saved["umask"] = os.umask(umask)
        sys.argv = ["taichi-ocl", *map(str, request.get("job", []))]
    except BaseException:
        _restore_process(saved)
        raise
    _close_all(fds)
    return saved


def _restore_process(saved: dict) -> None:
    """Ours again, each part whatever happens to the others."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    _flush_c_streams()
    for raw in saved["raw"]:  # (a wrapper still holding text then closes without writing it)
        with contextlib.suppress(Exception):
            raw.close()
    sys.stdin, sys.stdout, sys.stderr = saved["streams"]
    for i, fd in enumerate(saved["fds"]):
        with contextlib.suppress(OSError):
            os.dup2(fd, i)
    _close_all(saved["fds"])
    with contextlib.suppress(OSError):
        os.fchdir(saved["cwd"])
    _close_all([saved["cwd"]])
    os.environ.clear()
    os.environ.update(saved["env"])
    if saved["umask"] is not None:
        os.umask(saved["umask"])
    sys.argv = saved["argv"]


def _tidy_after_command() -> None:
    """What a command may leave open when it ends early (a process of its own would end with
    it): HDF5 files (closed: a later --resume or plot must open them), figures, progress bars."""
    h5py = sys.modules.get("h5py")
    if h5py is not None:
        with contextlib.suppress(Exception):
            for fid in h5py.h5f.get_obj_ids(types=h5py.h5f.OBJ_FILE):
                with contextlib.suppress(Exception):
                    h5py.File(fid).close()
    pyplot = sys.modules.get("matplotlib.pyplot")
    if pyplot is not None:
        with contextlib.suppress(Exception):
            pyplot.close("all")
    tqdm = sys.modules.get("tqdm")
    if tqdm is not None:
        with contextlib.suppress(Exception):
            for bar in list(tqdm.tqdm._instances):
                bar.disable = True
                tqdm.tqdm._instances.discard(bar)


def _resident_bytes() -> int:
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError):
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def _machine_bytes() -> int:
    """The memory this process may use: the machine's, or its control group's if less."""
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (OSError, ValueError):
        total = 1 << 34
    for path in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        with contextlib.suppress(OSError, ValueError), open(path) as f:
            total = min(total, int(f.read().strip()))
    return total


def _warm_up(configs: list[str]) -> None:
    """Run each case once to its end, output discarded: its kernels compiled and kept."""
    import io
    import shutil

    from . import cli

    scratch = tempfile.mkdtemp(prefix="taichi-ocl-warm-")
    try:
        for i, config in enumerate(configs):
            out = io.StringIO()
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
                status = _command(cli.main, ["run", config, "-q", "-o",
                                             os.path.join(scratch, f"{i}.h5")])
            print(f"warmed {config}: exit status {status}" + (f"\n{out.getvalue()}" if status
                                                              else ""), flush=True)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def main(argv: list[str] | None = None) -> None:
    """``python -m taichi_ocl.server``: the server process (``taichi-ocl server start`` starts
    it, detached, its output to its log)."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m taichi_ocl.server")
    parser.add_argument("--socket", required=True)
    parser.add_argument("--key", required=True)
    parser.add_argument("--idle-minutes", type=float, default=IDLE_MINUTES)
    parser.add_argument("warm", nargs="*", help="run files whose kernels to compile first")
    args = parser.parse_args(argv)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    t0 = time.perf_counter()
    print(f"{time.strftime('%Y-%m-%d %H:%M:%S')} server pid {os.getpid()} starting "
          f"(key {args.key})", flush=True)
    from . import cli, driver, runtime

    driver.PROMPT_STOP = False  # a Ctrl-C while compiling must not end the server
    runtime.init()
    with contextlib.suppress(ImportError):
        import h5py  # noqa: F401  (what the commands import, imported once)
        import matplotlib  # noqa: F401
        import scipy.signal  # noqa: F401
    server = Server(Path(args.socket), args.key, args.idle_minutes)
    os.environ[SERVER_VARIABLE] = "off"  # (a command it runs never asks a server)
    _warm_up(args.warm)
    server.listen()
    print(f"ready in {time.perf_counter() - t0:.1f} s", flush=True)
    why = server.serve()
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # (Taichi writes its offline cache at exit)
    server.close()
    server.end_cluster()
    print(f"{time.strftime('%Y-%m-%d %H:%M:%S')} server pid {os.getpid()} ends: {why}",
          flush=True)
    cli._leave(0)


if __name__ == "__main__":
    main()
