"""Fixtures: a real sdmd per test, on a domain of its own, with a temporary data directory.

The daemon reports readiness the systemd way (READY=1 on $NOTIFY_SOCKET), as the Rust tests'
launcher sees it. At the end it gets SIGTERM, and the domain's iceoryx2 files under /dev/shm
and /tmp/iceoryx2 are removed.

The binaries: $SDM_SDMD, $SDM_SDMCTL and $SDM_SIM_ARM if set, else the workspace's target/debug or
target/release, else $PATH.
"""

import contextlib
import itertools
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Iterator, List, Optional

import pytest

import sdm

REPO = Path(__file__).resolve().parents[2]
READY_TIMEOUT_S = 30.0
STOP_TIMEOUT_S = 30.0
_counter = itertools.count()


def binary(name: str) -> str:
    """Path of an sdm binary (see the module docs for the search order)."""
    explicit = os.environ.get("SDM_" + name.upper().replace("-", "_"))
    if explicit:
        return explicit
    for profile in ("debug", "release"):
        candidate = REPO / "target" / profile / name
        if candidate.is_file():
            return str(candidate)
    found = shutil.which(name)
    if found is None:
        pytest.fail(f"{name} not found: build the workspace or set SDM_{name.upper().replace('-', '_')}")
    return found


def unique_domain(tag: str = "py") -> str:
    """A domain no other process uses (iceoryx2 allows 32 characters)."""
    return f"{tag}{os.getpid()}x{next(_counter)}x{secrets.token_hex(4)}"[:32]


def remove_domain_files(domain: str) -> None:
    """Removes the iceoryx2 files of a domain once none of its processes runs."""
    prefix = f"sdm_{domain}_"
    for directory in (
        Path("/dev/shm"),
        Path("/tmp/iceoryx2"),
        Path("/tmp/iceoryx2/nodes"),
        Path("/tmp/iceoryx2/services"),
    ):
        if not directory.is_dir():
            continue
        for entry in directory.iterdir():
            if entry.name.startswith(prefix):
                if entry.is_dir():
                    shutil.rmtree(entry, ignore_errors=True)
                else:
                    try:
                        entry.unlink()
                    except FileNotFoundError:
                        pass


class Daemon:
    """One sdmd child process on its own domain; restartable on the same data directory."""

    def __init__(self, domain: str, data_dir: Path, scratch: Path, args: List[str]):
        self.domain = domain
        self.data_dir = data_dir
        self.scratch = scratch
        self.args = args
        self.process: Optional[subprocess.Popen] = None
        self.starts = 0

    @property
    def log(self) -> str:
        """Everything the daemon logged so far, over all its starts."""
        text = []
        for path in sorted(self.scratch.glob("sdmd-*.log")):
            text.append(path.read_text(errors="replace"))
        return "\n".join(text)

    def start(self) -> None:
        """Starts sdmd and returns once it has sent READY=1."""
        self.starts += 1
        notify_path = self.scratch / f"notify-{self.starts}"
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        try:
            sock.bind(str(notify_path))
            sock.settimeout(0.05)
            env = dict(os.environ, NOTIFY_SOCKET=str(notify_path))
            env.setdefault("RUST_LOG", "warn")
            with open(self.scratch / f"sdmd-{self.starts}.log", "wb") as log:
                self.process = subprocess.Popen(
                    [
                        binary("sdmd"),
                        "--domain",
                        self.domain,
                        "--data-dir",
                        str(self.data_dir),
                        *self.args,
                    ],
                    stdin=subprocess.DEVNULL,
                    stdout=log,
                    stderr=subprocess.STDOUT,
                    env=env,
                )
            deadline = time.monotonic() + READY_TIMEOUT_S
            while time.monotonic() < deadline:
                if self.process.poll() is not None:
                    pytest.fail(f"sdmd exited ({self.process.returncode}) before READY:\n{self.log}")
                try:
                    message = sock.recv(4096).decode(errors="replace")
                except socket.timeout:
                    continue
                if "READY=1" in message.split("\n"):
                    return
            self.kill()
            pytest.fail(f"sdmd sent no READY=1 within {READY_TIMEOUT_S} s:\n{self.log}")
        finally:
            sock.close()
            notify_path.unlink(missing_ok=True)

    def stop(self) -> int:
        """SIGTERM, then waits for the exit; returns the exit status."""
        if self.process is None:
            return 0
        process, self.process = self.process, None
        if process.poll() is None:
            process.send_signal(signal.SIGTERM)
            try:
                return process.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
                pytest.fail(f"sdmd did not stop on SIGTERM:\n{self.log}")
        return process.returncode

    def kill(self) -> None:
        """SIGKILL (a crash)."""
        if self.process is not None:
            self.process.kill()
            self.process.wait()
            self.process = None

    def restart(self) -> None:
        """Stops cleanly and starts again on the same domain and data directory."""
        status = self.stop()
        assert status == 0, f"sdmd exited {status} on SIGTERM:\n{self.log}"
        self.start()

    def sdmctl(self, *args: str, check: bool = True) -> subprocess.CompletedProcess:
        """Runs `sdmctl --domain D ARGS…` and returns the finished process."""
        done = subprocess.run(
            [binary("sdmctl"), "--domain", self.domain, *args],
            capture_output=True,
            text=True,
            stdin=subprocess.DEVNULL,
        )
        if check and done.returncode != 0:
            pytest.fail(f"sdmctl {' '.join(args)} exited {done.returncode}: {done.stderr}")
        return done

    def sdmctl_json(self, *args: str):
        """`sdmctl --domain D --json ARGS…`, parsed."""
        return json.loads(self.sdmctl("--json", *args).stdout)


# The memory `arm` of the tests' daemon: the daemon's defaults, but every streamed state is
# kept (min_step = 0), so that a demonstration of n states is n − 1 writes and the tests can
# count them; the radius is given too, so that the memory learns each state as it streams
# (one deriving its settings from the data holds its first take until it ends). The default conditioning (6° in arithmetic mode) has tests of its own, on
# memories created with the defaults.
ARM_CONFIG = """\
[[memory]]
name = "arm"
mode = "arithmetic"
radius = 10.0
min_step = 0.0
"""


@contextlib.contextmanager
def started_daemon(tag: str = "py", *args: str, arm: bool = True) -> Iterator[Daemon]:
    """A running sdmd on a fresh domain with the memory `arm` (ARM_CONFIG; none with
    `arm=False`, as a follower needs) and the extra command-line `args`; stopped (if still
    running) and its files removed afterwards. Yields the Daemon; its exit status on SIGTERM is
    `stop()`'s, for the caller to check."""
    domain = unique_domain(tag)
    with tempfile.TemporaryDirectory(prefix="sdm-py-") as scratch:
        scratch_path = Path(scratch)
        config = scratch_path / "sdmd.toml"
        config.write_text(ARM_CONFIG if arm else "")
        d = Daemon(domain, scratch_path / "data", scratch_path, ["--config", str(config), *args])
        try:
            d.start()
            yield d
        finally:
            d.stop()
            remove_domain_files(domain)


@pytest.fixture
def daemon() -> Iterator[Daemon]:
    """A running sdmd on a fresh domain with the memory `arm` (arithmetic, r = 10, the
    daemon's defaults but min_step = 0: see ARM_CONFIG)."""
    domain = unique_domain()
    with tempfile.TemporaryDirectory(prefix="sdm-py-") as scratch:
        scratch_path = Path(scratch)
        data_dir = scratch_path / "data"
        config = scratch_path / "sdmd.toml"
        config.write_text(ARM_CONFIG)
        d = Daemon(domain, data_dir, scratch_path, ["--config", str(config)])
        try:
            d.start()
            yield d
        finally:
            status = d.stop()
            remove_domain_files(domain)
        assert status == 0, f"sdmd exited {status} on SIGTERM:\n{d.log}"


@pytest.fixture
def client(daemon: Daemon) -> Iterator[sdm.Client]:
    """A client of the daemon's memory `arm`."""
    with sdm.Client(domain=daemon.domain, memory="arm", timeout=10.0) as c:
        yield c


@pytest.fixture
def free_domain() -> Iterator[str]:
    """A domain on which no daemon runs; its leftovers are removed afterwards."""
    domain = unique_domain("none")
    yield domain
    remove_domain_files(domain)


def demonstration(seq_id: int = 1, n: int = 80, offset: float = 0.0):
    """A smooth demonstration: (seq_id, index, joints, pose) tuples, 1.5° apart."""
    states = []
    for i in range(n):
        t = i * 1.5
        joints = [offset + t, 30.0 + 0.3 * t, 90.0 - 0.2 * t, 0.0, 45.0, 10.0]
        pose = [0.1, -0.6, 0.2 + 0.001 * i, 180.0, 0.0, 90.0]
        states.append((seq_id, i, joints, pose))
    return states


def teach(c: sdm.Client, states) -> dict:
    """Streams states and waits until they are applied and durable."""
    for seq_id, i, joints, pose in states:
        c.stream(seq_id, i, joints, pose)
    return c.flush()


def seven_joint_urdf(path):
    """A 7-joint arm written to `path`: joints a1..a7 on alternating z and y axes, 0.2 m
    apart, limits ±2.9 rad, no inertials."""
    links = "".join(f'<link name="l{k}"/>' for k in range(8))
    joints = "".join(
        f'<joint name="a{k + 1}" type="revolute"><parent link="l{k}"/><child link="l{k + 1}"/>'
        f'<origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="{"0 0 1" if k % 2 == 0 else "0 1 0"}"/>'
        '<limit lower="-2.9" upper="2.9" effort="80" velocity="2.0"/></joint>'
        for k in range(7))
    path.write_text(f'<?xml version="1.0"?><robot name="seven">{links}{joints}</robot>')
    return path
