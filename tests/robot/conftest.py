"""A franky-sim FR3 (MuJoCo) on 127.0.0.1 for the tests of ``mocapwhip play``.

franky-sim implements libfranka's network protocol (version 10, libfranka 0.21). The fixture
starts it embedded in the test process, bound to 127.0.0.1 only, and stops it by its own handle.

Loopback only, both ends:

* the simulator binds its TCP server to 127.0.0.1 (``hostname_candidates``) and, once a client
  connects, a UDP state socket that franky-sim 1.0.4 binds to 0.0.0.0; the fixture replaces
  the socket class franky-sim's server module uses by one that binds to 127.0.0.1 and refuses
  any other address;
* libfranka (inside pylibfranka) binds its UDP socket to 0.0.0.0 too, in C++. The client runs
  as ``python -m mocapwhip play`` in a subprocess with a small preloaded library
  (compiled here with the system's C compiler) whose ``bind`` turns 0.0.0.0 into 127.0.0.1 and
  whose ``bind``, ``connect`` and ``sendto`` refuse every address that is not 127.0.0.1.

Tests using these fixtures are skipped, with the reason, when pylibfranka, franky-sim or a C
compiler is missing.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import types
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
HOST = "127.0.0.1"
FCI_PORT = 1337  # libfranka's fixed command port

_GUARD_C = r"""
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <string.h>
#include <sys/types.h>
#include <sys/socket.h>
#include <netinet/in.h>

/* 1: loopback (or not an internet address); 2: the IPv4 wildcard; 0: anything else */
static int kind(const struct sockaddr *addr) {
  if (addr == NULL) return 1;
  if (addr->sa_family == AF_INET) {
    unsigned int a = ntohl(((const struct sockaddr_in *)addr)->sin_addr.s_addr);
    if (a == INADDR_LOOPBACK) return 1;
    return a == INADDR_ANY ? 2 : 0;
  }
  return addr->sa_family == AF_INET6 ? 0 : 1;
}

int bind(int fd, const struct sockaddr *addr, socklen_t len) {
  static int (*next)(int, const struct sockaddr *, socklen_t);
  if (!next) next = (int (*)(int, const struct sockaddr *, socklen_t))dlsym(RTLD_NEXT, "bind");
  int k = kind(addr);
  if (k == 0) { errno = EADDRNOTAVAIL; return -1; }
  if (k == 2) {
    struct sockaddr_in lo;
    memcpy(&lo, addr, sizeof lo);
    lo.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    return next(fd, (const struct sockaddr *)&lo, sizeof lo);
  }
  return next(fd, addr, len);
}

int connect(int fd, const struct sockaddr *addr, socklen_t len) {
  static int (*next)(int, const struct sockaddr *, socklen_t);
  if (!next) next = (int (*)(int, const struct sockaddr *, socklen_t))dlsym(RTLD_NEXT, "connect");
  if (kind(addr) != 1) { errno = ENETUNREACH; return -1; }
  return next(fd, addr, len);
}

ssize_t sendto(int fd, const void *buf, size_t n, int flags, const struct sockaddr *addr,
               socklen_t len) {
  static ssize_t (*next)(int, const void *, size_t, int, const struct sockaddr *, socklen_t);
  if (!next) next = (ssize_t (*)(int, const void *, size_t, int, const struct sockaddr *,
                                 socklen_t))dlsym(RTLD_NEXT, "sendto");
  if (kind(addr) != 1) { errno = ENETUNREACH; return -1; }
  return next(fd, buf, n, flags, addr, len);
}
"""


@pytest.fixture(scope="session")
def loopback_guard(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A preloadable library keeping a process's sockets on 127.0.0.1 (see the module doc)."""
    if not sys.platform.startswith("linux"):
        pytest.skip("the loopback guard is built for Linux")
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler (cc) to build the loopback guard for libfranka's sockets")
    folder = tmp_path_factory.mktemp("loopback_guard")
    src, lib = folder / "guard.c", folder / "guard.so"
    src.write_text(_GUARD_C)
    subprocess.run([cc, "-shared", "-fPIC", "-O2", "-o", str(lib), str(src), "-ldl"],
                   check=True, capture_output=True)
    return lib


@dataclass
class CliRun:
    returncode: int
    stdout: str
    stderr: str


@pytest.fixture
def play_cli(loopback_guard: Path, tmp_path: Path) -> Any:
    """Run ``python -m mocapwhip play ARGS...`` with libfranka's sockets kept on loopback."""
    pytest.importorskip("pylibfranka", reason="pylibfranka (mocapwhip[robot]) is not installed")
    env = dict(os.environ)
    env["LD_PRELOAD"] = str(loopback_guard)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + ([env["PYTHONPATH"]]
                                                       if env.get("PYTHONPATH") else []))
    env.setdefault("MOCAPWHIP_CACHE_DIR", str(tmp_path / "cache"))

    def command(args: Sequence[str]) -> list[str]:
        return [sys.executable, "-m", "mocapwhip", "play", *map(str, args)]

    def run(args: Sequence[str], *, timeout: float = 300.0) -> CliRun:
        proc = subprocess.run(command(args), env=env, capture_output=True, text=True,
                              timeout=timeout, stdin=subprocess.DEVNULL)
        return CliRun(proc.returncode, proc.stdout, proc.stderr)

    def start(args: Sequence[str]) -> subprocess.Popen:
        """The same, started in the background (``communicate()`` it)."""
        return subprocess.Popen(command(args), env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)

    run.start = start  # type: ignore[attr-defined]
    return run


def _loopback_socket_module() -> types.SimpleNamespace:
    """The ``socket`` module as franky-sim's server sees it, with binds kept on 127.0.0.1."""

    class LoopbackSocket(socket.socket):
        def bind(self, address: Any) -> None:
            host, port = address[0], address[1]
            if host in ("", "0.0.0.0"):
                host = HOST
            if host != HOST:
                raise OSError(f"the test simulator binds only {HOST}, not {host}")
            super().bind((host, port))

    names = {k: getattr(socket, k) for k in dir(socket) if not k.startswith("__")}
    names["socket"] = LoopbackSocket
    return types.SimpleNamespace(**names)


def _fci_port_free() -> bool:
    """True when nothing listens on 127.0.0.1:1337."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(1.0)
        return s.connect_ex((HOST, FCI_PORT)) != 0


@pytest.fixture
def fci_port() -> Any:
    """Hold 127.0.0.1:1337 for this test: one simulator test at a time on this machine.

    libfranka's command port is fixed, so the tests that start a simulator, or that need
    nothing listening there, take an exclusive lock on a file in the temporary folder (shared
    by the test workers) for their whole run.
    """
    import fcntl

    lock_path = Path(tempfile.gettempdir()) / "mocapwhip-fr3-sim-127.0.0.1-1337.lock"
    with open(lock_path, "a") as fh:
        deadline = time.monotonic() + 600.0
        while True:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    pytest.fail(f"{lock_path} stayed locked for 10 minutes")
                time.sleep(0.2)
        try:
            yield _fci_port_free
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


@pytest.fixture
def nothing_listening(fci_port: Any) -> str:
    """127.0.0.1, with nothing listening on libfranka's port (the test is skipped otherwise)."""
    if not fci_port():
        pytest.skip(f"something listens on {HOST}:{FCI_PORT}; this test needs nothing there")
    return HOST


@dataclass
class SimRobot:
    """The running simulator: its robot's joint positions and whether a client is connected."""

    host: str
    sim: Any
    robot: Any
    server: Any

    def q(self) -> np.ndarray:
        return np.array(self.robot.inner_state.q, dtype=float)

    def settled_q(self, wait_s: float = 1.0) -> np.ndarray:
        """The joint positions after ``wait_s`` (s): the simulated arm sags by about 3e-5 rad
        under gravity in its first few tenths of a second."""
        time.sleep(wait_s)
        return self.q()

    def client_connected(self) -> bool:
        return any(rs.tcp_connected for rs in self.server.robot_servers)

    def halt(self) -> None:
        """Stop stepping and sending states (as a robot that went silent); the sockets stay
        open until the fixture stops the simulator."""
        self.server.running = False
        if self.server.async_thread is not None:
            self.server.async_thread.join()


@pytest.fixture
def franky_sim(monkeypatch: pytest.MonkeyPatch, request: pytest.FixtureRequest,
               fci_port: Any) -> Any:
    """``start(initial_q) -> SimRobot``: franky-sim's MuJoCo FR3 standing at ``initial_q``
    (rad) on 127.0.0.1, running in real time; stopped by its own handle after the test."""
    pytest.importorskip("pylibfranka", reason="pylibfranka (mocapwhip[robot]) is not installed")
    pytest.importorskip("mujoco", reason="mujoco (for franky-sim) is not installed")
    fs = pytest.importorskip("franky_sim", reason="franky-sim is not installed")
    server_mod = pytest.importorskip("franky_sim.franka_server")
    from franky_sim.mujoco_simulator import MujocoSimulator

    monkeypatch.setattr(server_mod, "socket", _loopback_socket_module())

    def start(initial_q: Sequence[float]) -> SimRobot:
        sim = MujocoSimulator()
        sim.init()
        robot = sim.add_robot(initial_q=tuple(float(v) for v in initial_q))
        server = fs.SimulationServer(sim, hostname_candidates=[HOST])
        deadline = time.monotonic() + 60.0
        while True:  # another simulator on this machine may hold the port for a while
            try:
                server.init()
                break
            except OSError:
                if time.monotonic() > deadline:
                    sim.cleanup()
                    pytest.fail(f"{HOST}:{FCI_PORT} stayed busy for 60 s; is another FR3 "
                                "simulator running?")
                time.sleep(1.0)

        def stop() -> None:
            server.cleanup()
            for rs in server.robot_servers:
                rs.reset_state()
            sim.cleanup()

        request.addfinalizer(stop)
        server.run_async(realtime=True)
        return SimRobot(HOST, sim, robot, server)

    return start
