"""sdm.Client and sdm.Control over Zenoh (zenoh_connect=...): a real sdmd serving on a
loopback TCP port of its own, multicast scouting off (the daemon's default)."""

import socket
import tempfile
from pathlib import Path

import pytest

import sdm

from conftest import ARM_CONFIG, Daemon, demonstration, remove_domain_files, teach, unique_domain


def free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


@pytest.fixture
def serving():
    """A daemon with the memory `arm`, serving over Zenoh too; yields (daemon, endpoint)."""
    domain = unique_domain("pyz")
    endpoint = free_endpoint()
    with tempfile.TemporaryDirectory(prefix="sdm-pyz-") as scratch:
        scratch_path = Path(scratch)
        config = scratch_path / "sdmd.toml"
        config.write_text(ARM_CONFIG)
        d = Daemon(domain, scratch_path / "data", scratch_path,
                   ["--config", str(config), "--zenoh-listen", endpoint])
        try:
            d.start()
            yield d, endpoint
        finally:
            status = d.stop()
            remove_domain_files(domain)
        assert status == 0, f"sdmd exited {status} on SIGTERM:\n{d.log}"


def test_a_remote_client_learns_and_predicts_as_a_local_one(serving):
    daemon, endpoint = serving
    with sdm.Client(domain=daemon.domain, memory="arm", timeout=10.0,
                    zenoh_connect=endpoint) as remote:
        stats = teach(remote, demonstration(1, 40))
        assert stats["writes"] == 39
        with sdm.Client(domain=daemon.domain, memory="arm", timeout=10.0) as local:
            for _, _, joints, _ in demonstration(1, 40)[::7]:
                a, b = remote.predict(joints), local.predict(joints)
                assert list(a.joints) == list(b.joints)
                assert (a.neighbours, a.nearest) == (b.neighbours, b.nearest)


def test_remote_control_and_its_errors_equal_shared_memory(serving):
    daemon, endpoint = serving
    with sdm.Control(domain=daemon.domain, timeout=10.0, zenoh_connect=endpoint) as remote:
        assert remote.list() == ["arm"]
        assert remote.status()["pid"] == sdm.Control(domain=daemon.domain).status()["pid"]
        with pytest.raises(sdm.RefusedError) as e:
            sdm.Client(domain=daemon.domain, memory="nothere", timeout=5.0,
                       zenoh_connect=endpoint)
        assert e.value.code_name == "unknown-memory"


def test_nobody_listening_is_no_daemon():
    with pytest.raises(sdm.NoDaemonError):
        sdm.Control(domain=unique_domain("pyzn"), timeout=0.5, zenoh_connect=free_endpoint())


def test_a_zenoh_writer_across_a_kill_and_restart_keeps_every_state(serving):
    """The report: a Python writer over Zenoh kept 12 of 59 writes across a daemon restart.
    States streamed before, during (no daemon) and after a kill -9 and restart are applied
    exactly once: the memory holds what an uninterrupted run writes, prediction for
    prediction."""
    from test_outage import reference_writes, states, stream_all

    daemon, endpoint = serving
    demo = states(6, 45)
    with sdm.Client(domain=daemon.domain, memory="arm", timeout=5.0,
                    zenoh_connect=endpoint) as c:
        stream_all(c, demo, 0, 15)
        c.flush()
        daemon.kill()
        stream_all(c, demo, 15, 30)
        daemon.start()
        stream_all(c, demo, 30, 45)
        stats = c.flush()
        writes, answers = reference_writes(daemon, demo)
        assert stats["writes"] == writes, "every state applied exactly once"
        for (_, _, joints), want in zip(demo, answers):
            assert c.predict(joints).joints.tolist() == want
