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

A served command is the same command: its arguments, working folder, environment, standard
input and output (the terminal itself: the descriptors are passed over the socket), exit
status and files are the client's. Ctrl-C and SIGTERM go to the server's run (it stops at the
end of the chunk it is stepping, keeping the run in its file, as at any other time: only a
Ctrl-C while the kernels compile, which ends a process of its own at once, waits for them
here); a client that dies (kill -9, a closed terminal) stops its run so. A command runs in the
server only when the server was started by this installation with the same code, Python and
environment variables that steer Taichi or the package (``installation_key``) and is not busy
with another command; otherwise, and with ``TAICHI_OCL_SERVER=off``, it runs in a process of
its own as without a server. ``python -m taichi_ocl.cli`` never uses one.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import signal
import socket
import stat
import sys
import tempfile
import threading
import time
from pathlib import Path

#: "off" (or 0, no, false): every command runs in a process of its own
SERVER_VARIABLE = "TAICHI_OCL_SERVER"
#: the folder of the servers' sockets and logs (default: $XDG_RUNTIME_DIR/taichi-ocl, else a
#: folder of the user's in the temporary folder)
FOLDER_VARIABLE = "TAICHI_OCL_SERVER_DIR"
#: the commands a server runs: all that read a case or a result; a sweep starts its own cluster
SERVED = ("run", "validate", "paper", "plot", "export", "compare", "measured", "elasticity")
IDLE_MINUTES = 30.0  #: a server ends after so long without a command
HANDSHAKE_S = 2.0  #: a server that does not answer within it is passed by
NOTE_AFTER_S = 1.0  #: a stop that takes longer is explained (its kernels compile)
READY_S = 300.0  #: how long ``server start`` waits (a cold cache compiles for 10-60 s)
#: a server ends after a command that leaves it holding more memory than this share of the
#: machine's (every kernel structure it compiled keeps its fields)
MEMORY_SHARE = 0.25
#: the environment variables a server's process depends on beyond its start (Taichi's, the
#: package's, Python's, the locale): a client whose values differ does not use it
_KEY_PREFIXES = ("TI_", "TAICHI_", "ENABLE_TAICHI", "PYTHON", "LC_", "OMP_", "OPENBLAS_",
                 "MKL_")
_KEY_NAMES = ("LANG", "LANGUAGE")
_OFF = ("off", "0", "no", "false")


# ---------------------------------------------------------------- where servers are, and whose


def server_folder() -> Path | None:
    """The user's folder of server sockets and logs (made private if new); None if it is not
    private to the user (nothing is served then: another user could answer in a server's
    place)."""
    given = os.environ.get(FOLDER_VARIABLE)
    if given:
        folder = Path(given)
    elif os.environ.get("XDG_RUNTIME_DIR"):
        folder = Path(os.environ["XDG_RUNTIME_DIR"]) / "taichi-ocl"
    else:
        folder = Path(tempfile.gettempdir()) / f"taichi-ocl-{os.getuid()}"
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
        info = folder.stat()
    except OSError:
        return None
    if info.st_uid != os.getuid() or info.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return None
    return folder


def _key_variables(environ) -> dict[str, str]:
    skip = (SERVER_VARIABLE, FOLDER_VARIABLE)
    return {k: v for k, v in sorted(environ.items())
            if k not in skip and (k.startswith(_KEY_PREFIXES) or k in _KEY_NAMES)}


def installation_key(environ=None) -> str:
    """What a server must share with a client to run its commands: this package's files (path,
    size and modification time of every module), the git state it records as the code's version,
    the Python interpreter, Taichi's installation and the environment variables that steer
    them. A changed module, another checkout or virtual environment, another
    ``TI_OFFLINE_CACHE_FILE_PATH``: another key, so a stale server is never used. About a
    millisecond (stat calls, no imports)."""
    import importlib.util

    environ = os.environ if environ is None else environ
    here = Path(__file__).resolve().parent
    digest = hashlib.sha256()

    def add(*parts) -> None:
        digest.update(repr(parts).encode())

    add(sys.executable, sys.version, str(here))
    for folder, _dirs, files in sorted(os.walk(here)):
        for name in sorted(files):
            if name.endswith(".py"):
                with contextlib.suppress(OSError):
                    info = os.stat(os.path.join(folder, name))
                    add(folder, name, info.st_size, info.st_mtime_ns)
    for name in ("HEAD", "index"):  # the commit and '-dirty' of code_version
        with contextlib.suppress(OSError):
            info = os.stat(here.parent / ".git" / name)
            add(name, info.st_size, info.st_mtime_ns)
    spec = importlib.util.find_spec("taichi")
    if spec is not None and spec.origin:
        with contextlib.suppress(OSError):
            add("taichi", spec.origin, os.stat(spec.origin).st_mtime_ns)
    add(_key_variables(environ))
    return digest.hexdigest()[:24]


def socket_path(folder: Path, key: str) -> Path:
    return folder / f"{key}.sock"


def log_path(folder: Path, key: str) -> Path:
    return folder / f"{key}.log"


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
            except (ConnectionError, OSError):
                return None
            if not data:
                return None
            self.buffer += data
        line, self.buffer = self.buffer.split(b"\n", 1)
        return json.loads(line)


def _send(sock: socket.socket, message: dict) -> None:
    sock.sendall(json.dumps(message).encode() + b"\n")


def _ask(path: Path, message: dict, timeout: float = HANDSHAKE_S) -> dict | None:
    """One question to the server at ``path`` and its answer; None if none answers."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
        sock.settimeout(timeout)
        try:
            sock.connect(str(path))
            _send(sock, message)
            return _Lines(sock).read()
        except (OSError, ValueError):
            return None


# ---------------------------------------------------------------- the client: the `taichi-ocl` command


def command_of(argv: list[str]) -> str | None:
    """The command word of a ``taichi-ocl`` argument list (the first that is not an option)."""
    return next((a for a in argv if not a.startswith("-")), None)


def served(argv: list[str]) -> int | None:
    """Run ``taichi-ocl ARGV`` in this installation's server and return its exit status; None
    if there is none to run it (no server, another installation's, busy, switched off): the
    caller then runs the command itself."""
    if os.environ.get(SERVER_VARIABLE, "").strip().lower() in _OFF:
        return None
    if command_of(argv) not in SERVED or any(a in ("-h", "--help", "--version") for a in argv):
        return None
    folder = server_folder()
    if folder is None:
        return None
    key = installation_key()
    path = socket_path(folder, key)
    if not path.exists():
        return None
    for fd in (0, 1, 2):  # (a closed standard stream: the command runs here, as it would)
        try:
            os.fstat(fd)
        except OSError:
            return None
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    sock.settimeout(HANDSHAKE_S)
    lines = _Lines(sock)
    try:
        sock.connect(str(path))
        _send(sock, {"job": argv, "key": key, "cwd": os.getcwd(), "env": dict(os.environ),
                     "pid": os.getpid()})
        reply = lines.read()
        if not reply or not reply.get("accept"):
            sock.close()
            return None
        socket.send_fds(sock, [b"F"], [0, 1, 2])
    except ConnectionRefusedError:  # a server that was killed left its socket
        sock.close()
        with contextlib.suppress(OSError):
            path.unlink()
        return None
    except (OSError, ValueError):
        sock.close()
        return None
    sock.settimeout(None)
    return _wait_for(sock, lines, reply["pid"], log_path(folder, key))


def _wait_for(sock: socket.socket, lines: _Lines, pid: int, log: Path) -> int:
    """Forward the signals that would end this command to the server's run until it ends."""
    given: list[int] = []
    ended = threading.Event()

    def note() -> None:  # a run whose kernels compile acts on the stop only once they are ready
        if not ended.wait(NOTE_AFTER_S):
            print("taichi-ocl: the server stops the run at the end of the chunk it steps, or "
                  "once its kernels are compiled (a third Ctrl-C leaves it to the server)",
                  file=sys.stderr, flush=True)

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

    for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(s, forward)
    reply = lines.read()
    ended.set()
    sock.close()
    if reply is None or "status" not in reply:
        print(f"taichi-ocl: the server (pid {pid}) ended before the command did (its log: "
              f"{log}); an output file may hold the run so far", file=sys.stderr)
        return 1
    return int(reply["status"])


def console() -> None:
    """The ``taichi-ocl`` command: in this installation's server if one runs, else here."""
    status = served(sys.argv[1:])
    if status is None:
        from .cli import console as here

        here()
        return
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(status)


# ---------------------------------------------------------------- server start / stop / status


def _servers(folder: Path) -> list[tuple[Path, dict | None]]:
    return [(p, _ask(p, {"ping": True})) for p in sorted(folder.glob("*.sock"))]


def start(idle_minutes: float = IDLE_MINUTES, warm: list[str] | None = None) -> int:
    """``taichi-ocl server start``: a server for this installation (none if one runs), ready
    when this returns; ``warm``: run files whose kernels it compiles first (default: the
    bundled default case)."""
    import subprocess

    folder = _folder_or_say()
    if folder is None:
        return 1
    key = installation_key()
    path, log = socket_path(folder, key), log_path(folder, key)
    answer = _ask(path, {"ping": True}) if path.exists() else None
    if answer is not None:
        print(f"taichi-ocl: a server for this installation runs already (pid {answer['pid']}, "
              f"{answer['served']} commands served); taichi-ocl server status tells more")
        return 0
    warm = ["en50318_250.toml"] if warm is None else warm
    warm = [str(Path(w).resolve()) if Path(w).exists() else w for w in warm]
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
        answer = _ask(path, {"ping": True}, timeout=0.5) if path.exists() else None
        if answer is not None:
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
    print(f"taichi-ocl: the server (pid {process.pid}) was not ready after {READY_S:g} s; "
          f"its log: {log}", file=sys.stderr)
    return 1


def stop() -> int:
    """``taichi-ocl server stop``: end every server of this user (each after the command it
    runs)."""
    folder = _folder_or_say()
    if folder is None:
        return 1
    pids = []
    for path, answer in _servers(folder):
        if answer is None:  # a killed server's socket
            with contextlib.suppress(OSError):
                path.unlink()
            continue
        _ask(path, {"stop": True})
        pids.append(answer["pid"])
    if not pids:
        print("taichi-ocl: no server runs")
        return 0
    deadline = time.perf_counter() + 60.0
    while time.perf_counter() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.05)
    left = [p for p in pids if _alive(p)]
    if left:
        print(f"taichi-ocl: asked to end, still running a command: pid {left}")
        return 1
    print(f"taichi-ocl: server{'s' * (len(pids) > 1)} ended (pid {', '.join(map(str, pids))})")
    return 0


def status() -> int:
    """``taichi-ocl server status``: every server of this user, which installation it serves;
    exit status 0 if one serves this installation."""
    folder = _folder_or_say()
    if folder is None:
        return 1
    key = installation_key()
    ours = False
    found = False
    for path, answer in _servers(folder):
        if answer is None:
            continue
        found = True
        mine = answer.get("key") == key
        ours |= mine
        runs = f"running: taichi-ocl {' '.join(answer['running'])}" if answer.get("running") \
            else "idle"
        idle = f", ends after {answer['idle_minutes']:g} min idle" if answer["idle_minutes"] > 0 \
            else ""
        whose = "this installation" if mine else \
            "another installation (or this one before its code or environment changed)"
        print(f"pid {answer['pid']}: {whose}; up "
              f"{answer['up_s'] / 60:.1f} min, {answer['served']} commands served, {runs}; "
              f"{answer['structures']} kernel structures compiled, {answer['rss_mb']:.0f} MB"
              f"{idle}; log {path.with_suffix('.log')}")
    if not found:
        print("taichi-ocl: no server runs (taichi-ocl server start starts one)")
    return 0 if ours else 1


def _folder_or_say() -> Path | None:
    folder = server_folder()
    if folder is None:
        print(f"taichi-ocl: no private folder for the server's socket (set {FOLDER_VARIABLE} "
              "to a folder only you can write)", file=sys.stderr)
    return folder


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


class _Idle(Exception):
    """A SIGTERM while no command runs: the server ends."""


class Server:
    """One process that runs the served commands one at a time, in its main thread (Taichi's
    runtime belongs to the thread that started it); a thread answers each connection."""

    def __init__(self, path: Path, key: str, idle_minutes: float) -> None:
        self.path, self.key, self.idle_minutes = path, key, idle_minutes
        self.lock = threading.Lock()
        self.jobs: list = []
        self.ready = threading.Condition(self.lock)
        self.running: list[str] | None = None  #: the command that runs (None: idle)
        self.busy = False  #: a command accepted and not yet answered
        self.ending = False
        self.served = 0
        self.started = time.time()
        self.sock: socket.socket | None = None
        self.inode: int | None = None  #: the socket file's (unlinked at the end if still ours)

    # the listening side, in threads

    def listen(self) -> None:
        if self.path.exists():
            if _ask(self.path, {"ping": True}) is not None:
                raise SystemExit(f"a server answers at {self.path} already")
            self.path.unlink()
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.sock.bind(str(self.path))
        os.chmod(self.path, 0o600)
        self.inode = os.stat(self.path).st_ino
        self.sock.listen(16)
        threading.Thread(target=self._accept, name="accept", daemon=True).start()

    def _accept(self) -> None:
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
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
                with self.lock:
                    self.ending = True
                    self.ready.notify()
                _send(conn, {"stopping": True})
            elif "job" in request:
                self._take(conn, lines, request)
                return
        except (OSError, ValueError):
            pass
        conn.close()

    def _take(self, conn: socket.socket, lines: _Lines, request: dict) -> None:
        with self.lock:
            why = "another installation" if request.get("key") != self.key else \
                "ending" if self.ending else "busy" if self.busy else None
            if why is None:
                self.busy = True
        if why is not None:
            _send(conn, {"accept": False, "why": why})
            conn.close()
            return
        try:
            _send(conn, {"accept": True, "pid": os.getpid()})
            _msg, fds, _flags, _addr = socket.recv_fds(conn, 1, 3)
            if len(fds) != 3 or lines.buffer:
                raise OSError("no standard streams came with the command")
        except (OSError, ValueError):
            conn.close()
            with self.lock:
                self.busy = False
            return
        conn.settimeout(None)
        with self.lock:
            self.jobs.append((conn, lines, request, fds))
            self.ready.notify()

    def describe(self) -> dict:
        from .solvers.fast import solver

        return {"pid": os.getpid(), "key": self.key, "served": self.served,
                "running": self.running, "idle_minutes": self.idle_minutes,
                "up_s": time.time() - self.started, "structures": len(solver._SOLVERS),
                "rss_mb": _resident_bytes() / 2**20}

    # the commands, in the main thread

    def serve(self) -> str:
        """Run commands until stopped or idle; returns why it ended."""
        idle_s = self.idle_minutes * 60.0 if self.idle_minutes > 0 else None
        _idle_signals()
        while True:
            with self.lock:
                if not self.jobs and not self.ending:
                    self.ready.wait(idle_s)
                if self.ending:
                    return "asked to stop"
                if not self.jobs:
                    if self.busy:  # accepted, its streams on their way
                        continue
                    self.ending = True
                    return f"{self.idle_minutes:g} minutes without a command"
                job = self.jobs.pop(0)
            self.run(*job)
            if _resident_bytes() > MEMORY_SHARE * _machine_bytes():
                with self.lock:
                    self.ending = True
                return (f"holding {_resident_bytes() / 2**30:.1f} GiB, more than "
                        f"{MEMORY_SHARE:.0%} of the machine's memory")

    def run(self, conn: socket.socket, lines: _Lines, request: dict, fds: list[int]) -> None:
        """One command, as its client's process would run it."""
        import gc
        import logging
        import warnings

        from . import cli

        argv = [str(a) for a in request["job"]]
        t0 = time.perf_counter()
        active = threading.Event()
        active.set()
        monitor = threading.Thread(target=_forward_signals, args=(lines, active),
                                   name="client", daemon=True)
        saved = _swap_process(request, fds)
        root = logging.getLogger()
        for h in list(root.handlers):  # the previous command's basicConfig
            root.removeHandler(h)
        root.setLevel(logging.WARNING)
        self.running = argv
        status = 1
        try:
            _job_signals()
            monitor.start()
            with warnings.catch_warnings():  # (and each 'once' warning shown anew)
                try:
                    status = cli.main(argv)
                except SystemExit as exc:  # argparse
                    status = exc.code if isinstance(exc.code, int) else (exc.code is not None)
                except KeyboardInterrupt:
                    print("taichi-ocl: interrupted by SIGINT", file=sys.stderr)
                    status = 128 + signal.SIGINT
                except Exception:  # what would end the client's own process with a traceback
                    import traceback

                    traceback.print_exc()
                    status = 1
        finally:
            active.clear()
            _idle_signals()
            with contextlib.suppress(Exception):
                cli._flush_open_hdf5()
            _restore_process(saved)
            gc.collect()
            self.served += 1
            self.running = None
            with contextlib.suppress(OSError):
                _send(conn, {"status": int(status)})
                conn.shutdown(socket.SHUT_RDWR)  # (wakes the thread reading it)
            conn.close()
            with self.lock:
                self.busy = False
        print(f"{time.strftime('%H:%M:%S')} taichi-ocl {' '.join(argv)}: exit status {status}, "
              f"{time.perf_counter() - t0:.2f} s (client pid {request.get('pid')})", flush=True)

    def close(self) -> None:
        if self.sock is not None:
            with contextlib.suppress(OSError):
                if os.stat(self.path).st_ino == self.inode:  # (not a successor's)
                    self.path.unlink()
            self.sock.close()


def _forward_signals(lines: _Lines, active: threading.Event) -> None:
    """The client's signals, raised in this process while its command runs; a client gone
    before its command ended (killed, its terminal closed) stops the command as SIGTERM does."""
    while True:
        message = lines.read()
        if not active.is_set():
            return
        if message is None:
            os.kill(os.getpid(), signal.SIGTERM)
            return
        if "signal" in message and message["signal"] in (signal.SIGINT, signal.SIGTERM):
            os.kill(os.getpid(), int(message["signal"]))


def _idle_signals() -> None:
    """Between commands a Ctrl-C (a late forward) does nothing, a SIGTERM ends the server."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def end(_signum, _frame):
        raise _Idle

    signal.signal(signal.SIGTERM, end)


def _job_signals() -> None:
    """During a command, what a process of its own does with a Ctrl-C (KeyboardInterrupt; a run
    installs its own stop); a SIGTERM outside a run ends the command, not the server."""
    from .driver import Interrupted

    signal.signal(signal.SIGINT, signal.default_int_handler)

    def term(signum, _frame):
        raise Interrupted(signum)

    signal.signal(signal.SIGTERM, term)


def _swap_process(request: dict, fds: list[int]) -> dict:
    """The client's standard streams, environment, working folder and argv, in place of ours."""
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    saved = {"fds": [os.dup(i) for i in (0, 1, 2)], "env": dict(os.environ),
             "cwd": os.getcwd(), "argv": sys.argv}
    for i, fd in enumerate(fds):
        os.dup2(fd, i)
        os.close(fd)
    sys.stdout.reconfigure(line_buffering=os.isatty(1))  # a terminal sees each line at once
    os.environ.clear()
    os.environ.update(request["env"])
    sys.argv = ["taichi-ocl", *request["job"]]
    try:
        os.chdir(request["cwd"])
    except OSError as exc:
        print(f"taichi-ocl: the server cannot enter the working folder {request['cwd']}: "
              f"{exc.strerror}; running in {os.getcwd()}", file=sys.stderr)
    return saved


def _restore_process(saved: dict) -> None:
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    for i, fd in enumerate(saved["fds"]):
        os.dup2(fd, i)
        os.close(fd)
    sys.stdout.reconfigure(line_buffering=False)
    os.environ.clear()
    os.environ.update(saved["env"])
    os.chdir(saved["cwd"])
    sys.argv = saved["argv"]


def _resident_bytes() -> int:
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError):
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def _machine_bytes() -> int:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (OSError, ValueError):
        return 1 << 34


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
                status = cli.main(["run", config, "-q", "-o", os.path.join(scratch, f"{i}.h5")])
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
    os.environ[SERVER_VARIABLE] = "off"  # (a command it runs never asks a server)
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
    _warm_up(args.warm)
    server = Server(Path(args.socket), args.key, args.idle_minutes)
    server.listen()
    print(f"ready in {time.perf_counter() - t0:.1f} s", flush=True)
    try:
        why = server.serve()
    except _Idle:
        why = "SIGTERM"
    server.close()
    print(f"{time.strftime('%Y-%m-%d %H:%M:%S')} server pid {os.getpid()} ends: {why}",
          flush=True)
    cli._leave(0)


if __name__ == "__main__":
    main()
