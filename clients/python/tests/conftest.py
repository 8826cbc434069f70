"""Live servers for the suite: each fixture starts `motioncost serve` on a
free loopback port (`--listen 127.0.0.1:0`, the port read from what it
prints), on a fresh store with the bundled samples (classes soldier,
sneaker, forward), and stops it after the session.

The binary is `$MOTIONCOST_BIN`, else the checkout's
`target/release/motioncost`. The TLS server's certificate and key, and the
CA that signed them, come from the folder `$MOTIONCOST_TEST_TLS` (ca.pem,
server.pem, server.key: `cargo test --release python_package` makes
them). A server that does not start fails the tests that need it; nothing
here skips.
"""

from __future__ import annotations

import os
import queue
import re
import subprocess
import threading
import time
import urllib.request
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]
SAMPLES = REPO / "samples"
START_TIMEOUT_S = 120.0


def binary() -> Path:
    path = Path(os.environ.get("MOTIONCOST_BIN", REPO / "target" / "release" / "motioncost"))
    if not path.is_file():
        pytest.fail(f"no motioncost binary at {path}: run `cargo build --release` or set MOTIONCOST_BIN")
    return path


@dataclass
class Server:
    """A running `motioncost serve`."""

    process: subprocess.Popen
    addr: str  # host:port
    metrics: str | None
    said: list[str]

    def metric(self, name: str, **labels: str) -> float:
        """The value of one Prometheus sample (0 if absent)."""
        assert self.metrics, "this server has no metrics port"
        text = urllib.request.urlopen(f"http://{self.metrics}/metrics", timeout=10).read().decode()
        for line in text.splitlines():
            if not line.startswith(name + "{") and not line.startswith(name + " "):
                continue
            found = dict(re.findall(r'(\w+)="([^"]*)"', line.split(" ")[0]))
            if all(found.get(k) == v for k, v in labels.items()):
                return float(line.rsplit(" ", 1)[1])
        return 0.0


def serve(tmp: Path, *args: str) -> Server:
    """Starts `serve --listen 127.0.0.1:0 --data TMP/data ARGS…` and waits
    until it reports serving."""
    command = [str(binary()), "serve", "--listen", "127.0.0.1:0", "--data", str(tmp / "data"), *args]
    env = {k: v for k, v in os.environ.items() if k != "MOTIONCOST_TOKEN"}
    process = subprocess.Popen(
        command, cwd=tmp, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE, text=True,
    )
    lines: queue.Queue[str | None] = queue.Queue()

    def read() -> None:
        assert process.stderr is not None
        for line in process.stderr:
            lines.put(line.rstrip("\n"))
        lines.put(None)

    threading.Thread(target=read, daemon=True).start()
    said: list[str] = []
    addr = metrics = None
    deadline = time.monotonic() + START_TIMEOUT_S
    while True:
        try:
            line = lines.get(timeout=max(0.0, deadline - time.monotonic()))
        except queue.Empty:
            line = None
        if line is None:
            process.kill()
            pytest.fail(f"`{' '.join(command)}` did not start serving:\n" + "\n".join(said))
        said.append(line)
        if line.startswith("motioncost listening on "):
            addr = line.removeprefix("motioncost listening on ").strip()
        elif line.startswith("motioncost metrics on "):
            metrics = line.removeprefix("motioncost metrics on ").strip()
        elif addr and "serving" in line:
            return Server(process, addr, metrics, said)


def stop(server: Server) -> None:
    server.process.terminate()
    try:
        server.process.wait(timeout=30)
    except subprocess.TimeoutExpired:
        server.process.kill()
        server.process.wait()


@pytest.fixture(scope="session")
def server(tmp_path_factory):
    """A server without auth, with a metrics port."""
    s = serve(tmp_path_factory.mktemp("plain"), "--metrics-listen", "127.0.0.1:0")
    yield s
    stop(s)


@dataclass
class Tokens:
    read: str
    write: str


@pytest.fixture(scope="session")
def auth_server(tmp_path_factory):
    """A server with --tokens, and a read and a write token for it."""
    tmp = tmp_path_factory.mktemp("auth")
    file = tmp / "tokens.txt"

    def add(role: str) -> str:
        out = subprocess.run(
            [str(binary()), "token", "add", "--role", role, "--tokens", str(file), "--label", f"pytest {role}"],
            capture_output=True, text=True, check=True,
        )
        return out.stdout.strip().splitlines()[-1].strip()

    tokens = Tokens(read=add("read"), write=add("write"))
    s = serve(tmp, "--tokens", str(file))
    yield s, tokens
    stop(s)


@pytest.fixture(scope="session")
def tls_server(tmp_path_factory):
    """A TLS server, and the CA file that verifies it."""
    folder = os.environ.get("MOTIONCOST_TEST_TLS")
    if not folder:
        pytest.fail("MOTIONCOST_TEST_TLS must name a folder with ca.pem, server.pem and server.key "
                    "(cargo test --release python_package makes one)")
    pki = Path(folder)
    tmp = tmp_path_factory.mktemp("tls")
    s = serve(tmp, "--tls-cert", str(pki / "server.pem"), "--tls-key", str(pki / "server.key"))
    yield s, pki / "ca.pem"
    stop(s)
