"""The warm server (``taichi-ocl server``): a served command is the command, start-up aside.

Each test talks to one server of its module, started in a private folder of the test's with a
small case's kernels compiled; clients are processes of their own, as the ``taichi-ocl``
command is, so a served command's exit status, output, files and signals are the client's.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import h5py
import pytest

from taichi_ocl import server

from .test_resume import _same_files

LONG_RUN = ('name = "served"\nline = "honam.toml"\nduration_s = DURATION\n[train]\n'
            'speed_km_h = 160.0\nstart_position_m = 30.0\n'
            'pantographs = [{ model = "dsa380.toml" }]\n[solver]\nsteps_per_launch = 20\n'
            '[output]\ncheckpoint_interval_s = 0.1\n[analysis]\nstretch_start_m = 30.0\n'
            'stretch_end_m = 40.0\nstart_transient_expected = true\n')
SHORT = LONG_RUN.replace("DURATION", "0.3")
#: run with the reference backend (some 20 s, chunks of 0.15 s), so a signal comes mid-way
LONG = LONG_RUN.replace("DURATION", "3.0")
SLOWLY = ("--backend", "reference")
CLIENT = "import sys; from taichi_ocl.server import console; sys.argv[0] = 'taichi-ocl'; console()"


def _env(folder, **more) -> dict:
    env = dict(os.environ, TAICHI_OCL_SERVER_DIR=str(folder))
    env.pop("TAICHI_OCL_SERVER", None)
    return {**env, **more}


def _client(folder, cwd, *argv, popen=False, **more):
    """``taichi-ocl ARGV`` as a process of its own (the console script's entry). A client
    started to be stopped (``popen``) is in a process group of its own, as a shell's job is:
    the kernel discards a SIGTSTP in an orphaned group, as the suite's is when it runs in the
    background of a shell that has ended (two tests failed so)."""
    args = ([sys.executable, "-c", CLIENT, *argv],)
    kw = dict(cwd=cwd, env=_env(folder, **more), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
              text=True)
    if popen:
        if sys.version_info >= (3, 11):
            kw["process_group"] = 0
        else:
            kw["preexec_fn"] = os.setpgrp
        return subprocess.Popen(*args, **kw)
    return subprocess.run(*args, timeout=300, **kw)


def _cli(folder, *argv, cwd=None):
    """``taichi-ocl ARGV`` in a process that never uses a server (``python -m taichi_ocl.cli``)."""
    return subprocess.run([sys.executable, "-m", "taichi_ocl.cli", *argv], env=_env(folder),
                          cwd=cwd, capture_output=True, text=True, timeout=300)


def _ping(folder) -> dict | None:
    key = server.installation_key(_env(folder))
    return server._ask(server.socket_path(folder, key), {"ping": True})


def _short_folder() -> Path:
    """A private folder of a short path (a socket's path has at most 107 bytes; pytest's
    temporary folders under xdist come near it)."""
    return Path(tempfile.mkdtemp(prefix="ocl", dir="/tmp" if os.path.isdir("/tmp") else None))


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """A server (its folder, a work folder with short.toml and long.toml), ended afterwards."""
    folder = _short_folder()
    work = tmp_path_factory.mktemp("work")
    (work / "short.toml").write_text(SHORT)
    (work / "long.toml").write_text(LONG)
    start = _cli(folder, "server", "start", "--idle-minutes", "20", "--warm",
                 str(work / "short.toml"))
    assert start.returncode == 0, start.stderr
    assert "server ready in" in start.stdout and "short.toml compiled" in start.stdout
    yield folder, work
    stop = _cli(folder, "server", "stop")
    assert stop.returncode == 0 and "ended (pid" in stop.stdout, stop.stdout + stop.stderr
    assert _ping(folder) is None and not list(folder.glob("*.sock"))
    shutil.rmtree(folder, ignore_errors=True)


def _served_count(folder) -> int:
    answer = _ping(folder)
    assert answer is not None, "the server no longer answers"
    return answer["served"]


def _timing_free(text: str) -> list[str]:
    """Output lines without the run's times and file names."""
    return [ln for ln in text.splitlines() if "stepping" not in ln and "written" not in ln]


def _here(capsys, monkeypatch, cwd, *argv) -> subprocess.CompletedProcess:
    """``taichi-ocl ARGV`` run by this (test) process, as the command line does."""
    from taichi_ocl import cli

    monkeypatch.chdir(cwd)
    capsys.readouterr()
    try:
        code = cli.main(list(argv))
    except SystemExit as exc:  # argparse
        code = exc.code
    out = capsys.readouterr()
    return subprocess.CompletedProcess(argv, code, out.out, out.err)


def test_a_served_run_is_the_same_run_as_in_a_process_of_its_own(served, capsys, monkeypatch):
    folder, work = served
    before = _served_count(folder)
    here = _here(capsys, monkeypatch, work, "run", "short.toml", "-q", "-o", "here.h5")
    there = _client(folder, work, "run", "short.toml", "-q", "-o", "there.h5")
    assert here.returncode == there.returncode == 0, there.stderr
    assert _served_count(folder) == before + 1  # (and 'here' was not served)
    assert _timing_free(there.stdout) == _timing_free(here.stdout)
    assert "written: there.h5" in there.stdout  # relative to the client's folder
    assert there.stderr == here.stderr
    _same_files(work / "here.h5", work / "there.h5")
    with h5py.File(work / "there.h5") as f:
        assert f.attrs["complete"]


def test_a_served_command_fails_as_it_would_and_the_server_stays(served, capsys, monkeypatch):
    folder, work = served
    before = _served_count(folder)
    for argv, expected in ((["run", "missing.toml"], "file not found"),
                           (["run", "--bogus"], "unrecognized arguments: --bogus"),
                           (["export", "missing.h5"], "missing.h5")):
        there = _client(folder, work, *argv)
        here = _here(capsys, monkeypatch, work, *argv)
        assert there.returncode == here.returncode == 2, argv
        assert expected in there.stderr and there.stderr == here.stderr, argv
    assert _served_count(folder) == before + 3


def _stderr_until(proc, text: str, timeout: float = 120.0) -> str:
    """The process's stderr read until ``text`` appears (a progress bar ends no line)."""
    seen = ""
    t0 = time.perf_counter()
    while text not in seen:
        c = proc.stderr.read(1)
        assert c and time.perf_counter() - t0 < timeout, seen
        seen += c
    return seen


def test_ctrl_c_stops_a_served_run_keeping_it_and_a_second_command_runs_beside(served):
    """A Ctrl-C (SIGINT to the client, as the terminal sends it) stops the server's run at the
    end of a chunk with its checkpoint, as in a process of its own, and the resume completes it;
    a command given while the server is busy runs in a process of its own."""
    folder, work = served
    before = _served_count(folder)
    proc = _client(folder, work, "run", "long.toml", "-o", "long.h5", *SLOWLY, popen=True)
    try:
        _stderr_until(proc, "simulating")  # the first chunk stepped: a run mid-way
        assert _ping(folder)["running"] == ["run", "long.toml", "-o", "long.h5", *SLOWLY]
        beside = _client(folder, work, "run", "missing.toml")  # (quick, in its own process)
        assert beside.returncode == 2 and "missing.toml: file not found" in beside.stderr
        assert "taichi-ocl: the server (pid " in beside.stderr and "runs another command " \
            "(taichi-ocl run long.toml -o long.h5 --backend reference); this one runs in a " \
            "process of its own" in beside.stderr
        assert _ping(folder)["running"] is not None
        proc.send_signal(signal.SIGINT)
        err = proc.communicate(timeout=120)[1]
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signal.SIGINT, err
    assert "taichi-ocl: interrupted by SIGINT; long.h5 holds the run up to step" in err
    assert "Traceback" not in err
    assert _served_count(folder) == before + 1  # the run beside was not served
    with h5py.File(work / "long.h5") as f:
        assert not f.attrs["complete"] and f.attrs["message"] == "interrupted by SIGINT"
        assert f["checkpoint"].attrs["step"] > 0
    again = _client(folder, work, "run", "--resume", "long.h5", "-q", "--backend", "taichi")
    assert again.returncode == 0, again.stderr
    with h5py.File(work / "long.h5") as f:
        assert f.attrs["complete"]


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _state(pid: int) -> str:
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]


def _stopped(proc) -> None:
    t0 = time.perf_counter()
    while _state(proc.pid) != "T":
        assert time.perf_counter() - t0 < 10, "the client did not stop"
        time.sleep(0.02)


@pytest.mark.parametrize("stopped", [False, True])
def test_a_killed_client_stops_its_served_run_as_sigterm_does(served, stopped):
    """Also one killed while stopped (Ctrl-Z, then kill -9): its run waited while it was."""
    folder, work = served
    proc = _client(folder, work, "run", "long.toml", "-o", f"killed{int(stopped)}.h5", *SLOWLY,
                   popen=True)
    try:
        _stderr_until(proc, "simulating")
        if stopped:
            proc.send_signal(signal.SIGTSTP)
            _stopped(proc)
        proc.kill()
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    t0 = time.perf_counter()
    while _ping(folder)["running"] is not None:
        assert time.perf_counter() - t0 < 60, "the killed client's run went on"
        time.sleep(0.05)
    with h5py.File(work / f"killed{int(stopped)}.h5") as f:
        assert not f.attrs["complete"] and f.attrs["message"] == "interrupted by SIGTERM"
        assert f["checkpoint"].attrs["step"] > 0


def test_ctrl_z_pauses_a_served_run_and_fg_goes_on(served):
    """Ctrl-Z (SIGTSTP to the client) stopped the client alone: the server stepped on, writing
    to the terminal while the shell had it. Now the run waits while its client is stopped and
    goes on when it is continued (fg, bg)."""
    folder, work = served
    pid = _ping(folder)["pid"]
    proc = _client(folder, work, "run", "long.toml", "-o", "paused.h5", *SLOWLY, popen=True)
    try:
        _stderr_until(proc, "simulating")  # (stepping)
        proc.send_signal(signal.SIGTSTP)
        _stopped(proc)
        time.sleep(0.5)  # (the step under way ends)
        before = _cpu_seconds(pid)
        time.sleep(2.0)
        assert _cpu_seconds(pid) - before < 0.3, "the server stepped on"
        proc.send_signal(signal.SIGCONT)
        time.sleep(2.0)
        assert _cpu_seconds(pid) - before > 1.0, "the run did not go on"
        proc.send_signal(signal.SIGINT)  # (it answers as any run does; the rest: not waited for)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signal.SIGINT, err
    with h5py.File(work / "paused.h5") as f:
        assert f.attrs["message"] == "interrupted by SIGINT" and f["checkpoint"].attrs["step"] > 0


def test_a_server_of_another_installation_or_environment_is_passed_by(served, monkeypatch,
                                                                      capsys):
    """A client whose key differs (here an environment variable of the package's) or that
    switched the server off runs the command itself: ``served`` says so before any work, and
    what differs."""
    folder, _work = served
    before = _served_count(folder)
    monkeypatch.setenv("TAICHI_OCL_SERVER_DIR", str(folder))
    monkeypatch.setenv("TAICHI_OCL_KEY_TEST", "1")
    assert server.served(["run", "short.toml"]) is None
    assert "was started with other environment variables (TAICHI_OCL_KEY_TEST unset there, " \
        "'1' here); this command runs in a process of its own" in capsys.readouterr().err
    status = _cli(folder, "server", "status")
    assert status.returncode == 1 and "this installation, started with other environment " \
        "variables (TAICHI_OCL_KEY_TEST unset there, '1' here)" in status.stdout
    monkeypatch.delenv("TAICHI_OCL_KEY_TEST")
    traits = server.process_traits()
    monkeypatch.setattr(server, "process_traits", lambda: dict(traits, nice=traits["nice"] + 5))
    assert server.served(["run", "short.toml", "-v"]) is None  # (nice taichi-ocl run ...)
    assert "its process differs from the server's: nice" in capsys.readouterr().err
    monkeypatch.undo()
    monkeypatch.setenv("TAICHI_OCL_SERVER_DIR", str(folder))
    monkeypatch.setenv("TAICHI_OCL_SERVER", "off")
    assert server.served(["run", "short.toml"]) is None
    assert capsys.readouterr().err == ""
    assert _served_count(folder) == before
    env = _env(folder)
    assert server.installation_key(env) == server.installation_key(dict(env))
    assert server.installation_key(env) != server.installation_key(dict(env, TI_X="1"))
    assert server.installation_key(env) == \
        server.installation_key(dict(env, TAICHI_OCL_SERVER="off", COLUMNS="40"))
    for job in ("SLURM_JOB_ID", "PBS_JOBID", "LSB_JOBID"):  # a batch job's commands: no server
        # started outside it (its work would escape the job's accounting: a newcomer's note)
        assert server.installation_key(env) != server.installation_key(dict(env, **{job: "7"}))


def test_no_server_costs_a_command_nothing_and_an_idle_server_ends(monkeypatch):
    tmp_path = _short_folder()
    monkeypatch.setenv("TAICHI_OCL_SERVER_DIR", str(tmp_path))
    t0 = time.perf_counter()
    assert server.served(["run", "short.toml"]) is None  # no socket: no connection tried
    assert time.perf_counter() - t0 < 0.5
    assert server.served(["sweep", "x.toml"]) is None and server.served(["run", "-h"]) is None
    start = _cli(tmp_path, "server", "start", "--idle-minutes", "0.02", "--warm")
    assert start.returncode == 0 and "ends after 0.02 minutes" in start.stdout, start.stderr
    pid = _ping(tmp_path)["pid"]
    status = _cli(tmp_path, "server", "status")
    assert status.returncode == 0 and f"pid {pid}: this installation" in status.stdout
    t0 = time.perf_counter()
    while server._alive(pid) or list(tmp_path.glob("*.sock")):
        assert time.perf_counter() - t0 < 30, "the idle server did not end"
        time.sleep(0.1)
    log = next(tmp_path.glob("*.log")).read_text()
    assert "ends: 0.02 minutes without a command" in log
    assert _cli(tmp_path, "server", "status").returncode == 1
    shutil.rmtree(tmp_path, ignore_errors=True)
    long = Path(tempfile.mkdtemp()) / ("x" * 90)
    long.mkdir(mode=0o700)
    refused = _cli(long, "server", "start")
    assert refused.returncode == 1 and "too long a path for a server's socket" in refused.stderr
    shutil.rmtree(long.parent, ignore_errors=True)


def test_a_client_whose_streams_are_gone_does_not_end_the_server_and_umask_holds(served):
    """A command whose output nobody reads any more (a closed pipe: its messages cannot be
    written) ends; the server goes on. A served run's files are made with the client's umask."""
    folder, work = served
    before = _served_count(folder)
    read, write = os.pipe()
    os.close(read)
    try:
        gone = subprocess.run([sys.executable, "-c", CLIENT, "export", "missing.h5"], cwd=work,
                              env=_env(folder), stdout=write, stderr=write, timeout=60)
    finally:
        os.close(write)
    assert gone.returncode != 0
    assert _served_count(folder) == before + 1  # it was served, and the server answers
    private = subprocess.run([sys.executable, "-c", CLIENT, "run", "short.toml", "-q", "-o",
                              "private.h5"], cwd=work, env=_env(folder), capture_output=True,
                             text=True, timeout=120, preexec_fn=lambda: os.umask(0o077))
    assert private.returncode == 0, private.stderr
    assert _served_count(folder) == before + 2
    assert (work / "private.h5").stat().st_mode & 0o777 == 0o600


def test_sigterm_outside_a_run_is_said_as_sigterm(capsys):
    """A served command that a SIGTERM ends outside a run (plot, export...) ends as a process
    of its own would: 143, 'interrupted by SIGTERM' (it said SIGINT, 130: a review)."""
    from taichi_ocl.driver import Interrupted

    def main(_argv):
        raise Interrupted(signal.SIGTERM)

    assert server._command(main, ["plot", "x.h5"]) == 128 + signal.SIGTERM
    assert capsys.readouterr().err == "taichi-ocl: interrupted by SIGTERM\n"


def test_only_a_private_folder_of_the_users_holds_servers(tmp_path, monkeypatch):
    private = tmp_path / "private"
    private.mkdir(mode=0o700)
    link = tmp_path / "link"
    link.symlink_to(private)
    shared = tmp_path / "shared"
    shared.mkdir(mode=0o755)
    shared.chmod(0o755)
    for folder, expected in ((private, private), (link, None), (shared, None),
                             (tmp_path / "missing", None)):
        monkeypatch.setenv("TAICHI_OCL_SERVER_DIR", str(folder))
        assert server.server_folder() == expected, folder
    assert server.server_folder(create=True) == tmp_path / "missing"
    assert (tmp_path / "missing").stat().st_mode & 0o777 == 0o700


def test_in_a_server_signals_while_the_kernels_compile_are_requests(monkeypatch):
    """In a server a Ctrl-C while the kernels compile neither ends the process (it would end
    the server) nor raises inside Taichi's front end (a second one did, leaving what it built
    half done): each is a stop request, acted on once the kernels are ready."""
    from taichi_ocl import driver

    monkeypatch.setattr(driver, "PROMPT_STOP", False)
    with driver.stop_on_signals() as stop:
        with driver._prompt_stop(stop):
            for signum in (signal.SIGINT, signal.SIGINT, signal.SIGTERM):
                os.kill(os.getpid(), signum)
                time.sleep(0.01)  # (its handler runs)
        assert stop.signum == signal.SIGINT and not driver.SETUP_INTERRUPTED
        with pytest.raises(driver.Interrupted):  # a request made before the set-up
            with driver._prompt_stop(stop):
                pass


def test_auto_starts_a_server_once_a_command_has_ended(tmp_path, monkeypatch):
    """``TAICHI_OCL_SERVER=auto``: a command that finds no server runs as without one, then a
    server starts (after it: they do not share the cores) and serves the next; a run's case is
    compiled in it."""
    folder = _short_folder()
    try:
        first = _client(folder, tmp_path, "export", "missing.h5", TAICHI_OCL_SERVER="auto")
        assert first.returncode == 2 and "missing.h5" in first.stderr
        t0 = time.perf_counter()
        while _ping(folder) is None:
            assert time.perf_counter() - t0 < 120, "no server started"
            time.sleep(0.1)
        assert _served_count(folder) == 0
        second = _client(folder, tmp_path, "export", "missing.h5", TAICHI_OCL_SERVER="auto")
        assert second.returncode == 2 and second.stderr == first.stderr
        assert _served_count(folder) == 1
    finally:
        _cli(folder, "server", "stop")
        shutil.rmtree(folder, ignore_errors=True)
    (tmp_path / "mine.toml").write_text(SHORT)
    monkeypatch.chdir(tmp_path)
    assert server.warm_for(["run", "mine.toml", "-o", "x.h5", "-q"]) == [str(tmp_path / "mine.toml")]
    assert server.warm_for(["-v", "run", "-o", "x.h5"]) == ["en50318_250.toml"]
    assert server.warm_for(["run", "--backend", "taichi", "honam_dsa380_160.toml"]) == \
        ["honam_dsa380_160.toml"]
    assert server.warm_for(["run", "--resume", "x.h5"]) == [] == server.warm_for(["plot", "x"])
    for argv in (["run", "--out", "x.h5", "C.toml"], ["run", "-qo", "x.h5", "C.toml"],
                 ["run", "--back", "reference", "C.toml"], ["run", "--overwrite", "C.toml"]):
        assert server.warm_for(argv) == ["C.toml"], argv  # (argparse's abbreviations)
    assert server.warm_for(["run", "--resume=x.h5"]) == []


def test_a_killed_servers_socket_is_removed_by_the_next_command(monkeypatch):
    import socket

    folder = _short_folder()
    monkeypatch.setenv("TAICHI_OCL_SERVER_DIR", str(folder))
    path = server.socket_path(folder, server.installation_key())
    dead = socket.socket(socket.AF_UNIX)
    dead.bind(str(path))  # (bound, never listening: as a killed server leaves it)
    dead.close()
    assert path.exists()
    assert server.served(["export", "missing.h5"]) is None and not path.exists()
    shutil.rmtree(folder, ignore_errors=True)


def test_a_command_whose_streams_cannot_be_taken_leaves_the_server_as_it_was(monkeypatch):
    """A failure part-way through taking a client's streams (no descriptor left) restores the
    server's folder, streams and descriptors; the client then runs the command itself."""
    here, streams = os.getcwd(), (sys.stdin, sys.stdout, sys.stderr)
    before = len(os.listdir("/proc/self/fd"))
    folder = os.open(tempfile.gettempdir(), os.O_RDONLY)
    fds = [os.dup(0), os.dup(1), os.dup(2), folder]
    calls = []
    real_dup = os.dup

    def failing_dup(fd):
        calls.append(fd)
        if len(calls) == 5:
            raise OSError(24, "Too many open files")
        return real_dup(fd)

    monkeypatch.setattr(os, "dup", failing_dup)
    with pytest.raises(OSError):
        server._swap_process({"job": ["run"], "env": {}, "umask": 0o022}, fds)
    monkeypatch.undo()
    assert os.getcwd() == here and (sys.stdin, sys.stdout, sys.stderr) == streams
    server._close_all(fds)
    assert len(os.listdir("/proc/self/fd")) == before


def test_unset_means_auto_at_a_terminal_and_manual_elsewhere(tmp_path, capsys):
    """With ``TAICHI_OCL_SERVER`` unset a command whose errors reach a terminal starts a server
    after it (so a session's second command is quick), one whose errors go to a pipe (a script,
    CI) does not; an unknown value is named and taken as manual."""
    assert server.mode({}, at_terminal=True) == "auto"
    assert server.mode({}, at_terminal=False) == "manual"
    assert server.mode({"TAICHI_OCL_SERVER": " "}, at_terminal=True) == "auto"
    for value, expected in (("auto", "auto"), ("Manual", "manual"), ("off", "off"), ("0", "off"),
                            ("false", "off")):
        for terminal in (True, False):
            assert server.mode({"TAICHI_OCL_SERVER": value}, at_terminal=terminal) == expected
    assert capsys.readouterr().err == ""
    assert server.mode({"TAICHI_OCL_SERVER": "yes"}, at_terminal=True) == "manual"
    assert "TAICHI_OCL_SERVER='yes' is none of auto, manual, off; taken as manual" in \
        capsys.readouterr().err

    import pty

    folder = _short_folder()
    try:
        piped = _client(folder, tmp_path, "export", "missing.h5")  # (stderr: a pipe)
        assert piped.returncode == 2 and "no server runs" not in piped.stderr
        time.sleep(2.0)
        assert _ping(folder) is None and not list(folder.glob("*.starter"))
        main, terminal = pty.openpty()
        try:
            at = subprocess.run([sys.executable, "-c", CLIENT, "export", "missing.h5"],
                                cwd=tmp_path, env=_env(folder), stdout=subprocess.PIPE,
                                stderr=terminal, timeout=300)
            said = os.read(main, 4096).decode()
        finally:
            os.close(terminal)
            os.close(main)
        assert at.returncode == 2 and "missing.h5" in said
        assert "no server runs, so this command pays its start-up" in said
        t0 = time.perf_counter()
        while _ping(folder) is None:
            assert time.perf_counter() - t0 < 120, "no server started"
            time.sleep(0.1)
        again = _client(folder, tmp_path, "export", "missing.h5")  # (a pipe: served all the same)
        assert again.returncode == 2 and _served_count(folder) == 1
        status = _cli(folder, "server", "status")
        assert "commands from here: manual (TAICHI_OCL_SERVER unset, standard error no " \
            "terminal)" in status.stdout
    finally:
        _cli(folder, "server", "stop")
        shutil.rmtree(folder, ignore_errors=True)


@pytest.mark.slow
def test_a_sweep_uses_the_cluster_the_server_keeps(tmp_path):
    """``taichi-ocl sweep`` (not served: a process of its own) runs on a Dask cluster the
    server starts at the first sweep and keeps, its workers warm for the next; the results are
    those of a cluster of its own; the cluster ends with the server."""
    import csv

    from .test_sweep import LINE, RUN, SWEEP

    for name, text in (("line.toml", LINE), ("run.toml", RUN), ("sweep.toml", SWEEP)):
        (tmp_path / name).write_text(text)
    folder = _short_folder()
    try:
        start = _cli(folder, "server", "start", "--warm")
        assert start.returncode == 0, start.stderr
        tables = {}
        for out, more in (("own", {"TAICHI_OCL_SERVER": "off"}), ("kept1", {}), ("kept2", {})):
            done = _client(folder, tmp_path, "sweep", "sweep.toml", "-o", out, **more)
            assert done.returncode == 0, done.stderr
            assert ("(the cluster the server keeps)" in done.stderr) == (out != "own"), out
            assert "Scheduler at" not in done.stderr  # (Dask's INFO lines kept out)
            with open(tmp_path / out / "summary.csv") as fh:
                tables[out] = [{k: v for k, v in row.items() if k != "file"}
                               for row in csv.DictReader(fh)]
        assert tables["kept1"] == tables["own"] == tables["kept2"]
        cluster = _ping(folder)["cluster"]
        assert cluster["workers"] == (os.cpu_count() or 1) and cluster["sweeps"] == 0
        assert "a cluster of" in _cli(folder, "server", "status").stdout
    finally:
        _cli(folder, "server", "stop")
        shutil.rmtree(folder, ignore_errors=True)
    t0 = time.perf_counter()
    while server._alive(cluster["pid"]):
        assert time.perf_counter() - t0 < 30, "the kept cluster outlived its server"
        time.sleep(0.1)


def test_the_kept_cluster_ends_when_idle_and_not_while_a_sweep_holds_it(tmp_path):
    """After ``CLUSTER_IDLE_MINUTES`` without a sweep or command the kept cluster's processes
    end (the server goes on); not while a sweep holds it."""
    keeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"],
                              start_new_session=True)
    try:
        s = server.Server(tmp_path / "x.sock", "k", 30.0)
        s.keeper = {"process": keeper, "address": "tcp://127.0.0.1:1", "workers": 2}
        s._end_idle_cluster()  # (just used)
        assert keeper.poll() is None and s.keeper is not None
        s.last_end -= server.CLUSTER_IDLE_MINUTES * 60.0 + 1.0
        s.cluster_users = 1
        s._end_idle_cluster()  # (a sweep holds it)
        assert keeper.poll() is None
        s.cluster_users = 0
        s._end_idle_cluster()
        assert keeper.poll() is not None and s.keeper is None
    finally:
        if keeper.poll() is None:
            keeper.kill()


def test_a_folder_open_to_others_is_said_where_a_server_would_start(tmp_path, monkeypatch,
                                                                      capsys):
    """A server's folder made by hand (mkdir: mode 755) kept every server from starting at a
    terminal without a word (a newcomer's trial): said, and nothing started."""
    folder = tmp_path / "servers"
    folder.mkdir(mode=0o755)
    folder.chmod(0o755)
    monkeypatch.setenv(server.FOLDER_VARIABLE, str(folder))
    server._start_afterwards(["run"], "auto")
    err = capsys.readouterr().err
    assert f"taichi-ocl: no server can start: {folder} is no folder of yours alone" in err
    assert "chmod 700 it" in err and not list(folder.iterdir())
    server._start_afterwards(["run"], "manual")  # (a script's: it starts none, says nothing)
    assert capsys.readouterr().err == ""


def test_the_kept_cluster_restarts_only_idle_workers_grown_too_large():
    """Each structure a kept worker compiles stays in it; one grown past its share of the
    memory is restarted, but only while the cluster runs no task (Dask's own limit kills a
    worker in the middle of its task)."""
    class Client:
        def __init__(self, busy, memory):
            self.busy, self.memory, self.restarted = busy, memory, []

        def run_on_scheduler(self, f):
            from types import SimpleNamespace
            tasks = {i: SimpleNamespace(state="processing") for i in range(self.busy)}
            tasks["done"] = SimpleNamespace(state="memory")
            return f(SimpleNamespace(tasks=tasks))

        def scheduler_info(self):
            return {"workers": {a: {"metrics": {"memory": m}} for a, m in self.memory.items()}}

        def restart_workers(self, workers):
            self.restarted += workers

    idle = Client(0, {"tcp://a": 5e9, "tcp://b": 1e9})
    assert server.trim_workers(idle, 3e9) == ["tcp://a"] and idle.restarted == ["tcp://a"]
    busy = Client(1, {"tcp://a": 5e9})
    assert server.trim_workers(busy, 3e9) == [] and busy.restarted == []
    small = Client(0, {"tcp://a": 1e9})
    assert server.trim_workers(small, 3e9) == [] and small.restarted == []


def test_a_sweep_is_told_when_the_kept_cluster_runs_another(tmp_path):
    """A sweep that gets the kept cluster while another sweep holds it hears that its
    scenarios wait for the other's workers (it printed nothing until its first one ended)."""
    import threading

    keeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"],
                              start_new_session=True)
    s = server.Server(tmp_path / "x.sock", "k", 30.0)
    s.keeper = {"process": keeper, "address": "tcp://127.0.0.1:1", "workers": 2}
    ends, replies, threads = [], [], []
    try:
        for n in range(3):
            conn, end = socket.socketpair()
            request = {"cluster": 2, "key": "k", "traits": s.traits, "pid": 1, "sweep": str(n)}
            threads.append(threading.Thread(target=s._lend_cluster,
                                            args=(conn, server._Lines(conn), request)))
            threads[-1].start()
            ends.append(end)
            replies.append(server._Lines(end).read())
        assert [r["others"] for r in replies] == [0, 1, 2] and s.cluster_users == 3
        assert [server.cluster_reply_said(r) for r in replies] == [
            None,
            "the server's cluster is running another sweep as well: this one's scenarios "
            "start as its workers come free",
            "the server's cluster is running 2 other sweeps as well: this one's scenarios "
            "start as its workers come free"]
        for end in ends:
            server._send(end, {"done": True})
            end.close()
        for t in threads:
            t.join(10)
        assert s.cluster_users == 0
    finally:
        keeper.kill()
    assert server.cluster_reply_said({"address": None, "why": "ending"}) == \
        "the server keeps no cluster for this sweep (ending): it starts one of its own"
    assert server.cluster_reply_said({"address": None}) is None


@pytest.mark.slow
def test_a_sweep_killed_or_left_by_its_cluster_on_the_kept_cluster(tmp_path):
    """A sweep on the kept cluster whose process is killed has its scenarios stopped there
    (they stepped on for a minute, holding their files: a review); a sweep whose server (and
    so cluster) is killed under it says so and that the same command continues it, exit 1 (a
    Dask traceback before); a sweep stopped by a Ctrl-C brings back its workers' warnings."""
    import h5py

    from .test_sweep import LINE, RUN, SWEEP

    slow = RUN.replace("[analysis]", '[solver]\nbackend = "reference"\n[analysis]')
    for name, text in (("line.toml", LINE), ("run.toml", slow), ("sweep.toml", SWEEP)):
        (tmp_path / name).write_text(text)
    folder = _short_folder()
    try:
        assert _cli(folder, "server", "start", "--warm").returncode == 0

        def started(out):
            proc = _client(folder, tmp_path, "sweep", "sweep.toml", "-o", out, popen=True)
            _stderr_until(proc, "(the cluster the server keeps)")
            t0 = time.perf_counter()
            while not list((tmp_path / out).glob("*.h5")):  # (its scenarios step)
                assert time.perf_counter() - t0 < 120, "no scenario started"
                time.sleep(0.2)
            time.sleep(1.0)
            return proc

        proc = started("killed")
        proc.kill()
        proc.wait(timeout=30)
        t0 = time.perf_counter()
        while True:
            messages = []
            for f in (tmp_path / "killed").glob("*.h5"):
                with contextlib.suppress(OSError), h5py.File(f) as h:
                    messages.append(str(h.attrs["message"]))
            if messages and all(m == "interrupted by SIGTERM" for m in messages):
                break
            assert time.perf_counter() - t0 < 90, f"the killed sweep's scenarios ran on: {messages}"
            time.sleep(0.5)
        # a Ctrl-C: what the stopped scenarios' workers said comes back (a low contact
        # stiffness's warning went to the server's log only: a newcomer's trial)
        (tmp_path / "sweep.toml").write_text(SWEEP + '"contact.stiffness_N_m" = [4000.0]\n')
        proc = started("stopped")
        proc.send_signal(signal.SIGINT)
        err = proc.communicate(timeout=120)[1]
        assert proc.returncode == 128 + signal.SIGINT, err
        assert "'contact.stiffness_N_m' = 4000" in err and "is it in kN/m?" in err, err
        (tmp_path / "sweep.toml").write_text(SWEEP)
        proc = started("left")
        os.kill(_ping(folder)["pid"], signal.SIGKILL)
        err = proc.communicate(timeout=120)[1]
        assert proc.returncode == 1, err
        assert "taichi-ocl: the cluster the server kept for sweeps ended under this one" in err
        assert "the same command continues it" in err and "Traceback" not in err
    finally:
        _cli(folder, "server", "stop")
        shutil.rmtree(folder, ignore_errors=True)


def test_stop_of_a_server_that_closes_as_it_is_asked_says_it_ended(monkeypatch, tmp_path, capsys):
    """A server that took the stop request and closed before answering, gone when asked again,
    was said not to run ('no server runs') while its log said it was asked to stop (the
    README's check of a fresh clone)."""
    from taichi_ocl import server

    answers = iter([(server.SILENT, None), (server.NONE, None)])
    monkeypatch.setattr(server, "_folder_or_say", lambda: tmp_path)
    monkeypatch.setattr(server, "_sockets", lambda folder: [tmp_path / "a.sock"])
    monkeypatch.setattr(server, "_probe", lambda path, ask, timeout: next(answers))
    monkeypatch.setattr(server.time, "sleep", lambda s: None)
    assert server.stop() == 0
    assert capsys.readouterr().out == "taichi-ocl: server ended (it closed as it was asked)\n"
    monkeypatch.setattr(server, "_sockets", lambda folder: [])
    assert server.stop() == 0 and capsys.readouterr().out == "taichi-ocl: no server runs\n"
