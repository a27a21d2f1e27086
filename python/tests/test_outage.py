"""A client across daemon outages (issue 26): an orderly stop, a crash and a pause with states
streamed meanwhile; stream() never stalls; NoDaemonError whatever other clients exist; Ctrl-C
interrupts a blocked call."""

import os
import signal
import threading
import time

import pytest

import sdm

# Far above stream_wait (1 ms), far below the client timeout it used to block for.
STREAM_BOUND_S = 0.25


def states(seq_id, n):
    """A demonstration going back and forth (so that any length stays within the joint
    ranges), each step a write in the arm memory (min_step 0)."""
    out = []
    for i in range(n):
        k = i % 60
        out.append((seq_id, i, [-40.0 + 2.5 * k, 20.0 + 1.5 * k, 60.0 - k, 5.0, 45.0 + 0.5 * k, -10.0]))
    return out


def stream_all(client, demo, lo, hi):
    for k in range(lo, hi):
        seq_id, index, joints = demo[k]
        started = time.monotonic()
        client.stream(seq_id, index, joints, last=(k == len(demo) - 1))
        took = time.monotonic() - started
        assert took < STREAM_BOUND_S, f"stream() took {took:.3f} s while the daemon was away"


def reference_writes(daemon, demo):
    control = sdm.Control(daemon.domain)
    control.create("reference", mode="arithmetic", radius=10.0, min_step=0.0)
    with sdm.Client(daemon.domain, "reference", timeout=10) as r:
        stream_all(r, demo, 0, len(demo))
        r.flush()
        return r.stats()["writes"], [r.predict(j).joints.tolist() for (_, _, j) in demo]


def stopped(pid, within_s=5.0):
    """Waits until every thread of `pid` is stopped (SIGSTOP stops the threads as each next
    enters the kernel: kill() returns before the last of them has)."""
    deadline = time.monotonic() + within_s
    while time.monotonic() < deadline:
        states = []
        for task in os.listdir(f"/proc/{pid}/task"):
            try:
                with open(f"/proc/{pid}/task/{task}/stat") as f:
                    # The state follows the command name, which is in parentheses.
                    states.append(f.read().rsplit(")", 1)[1].split()[0])
            except (FileNotFoundError, IndexError):
                continue
        if states and all(s in ("T", "t") for s in states):
            return
        time.sleep(0.001)
    pytest.fail(f"sdmd ({pid}) did not stop within {within_s} s of SIGSTOP")


@pytest.mark.parametrize("outage", ["term", "kill", "stop"])
def test_states_streamed_through_an_outage_are_applied_exactly_once(daemon, outage):
    demo = states(4, 30)
    timeout = 3.0
    with sdm.Client(daemon.domain, timeout=timeout) as c:
        stream_all(c, demo, 0, 5)
        c.flush()
        pid = daemon.process.pid
        if outage == "term":
            assert daemon.stop() == 0
        elif outage == "kill":
            daemon.kill()
        else:
            os.kill(pid, signal.SIGSTOP)
            stopped(pid)
        try:
            stream_all(c, demo, 5, 20)
            started = time.monotonic()
            with pytest.raises((sdm.NotDeliveredError, sdm.TimeoutError)) as away:
                c.flush()
            assert time.monotonic() - started < timeout + 1.0, "flush answers within its timeout"
        finally:
            if outage == "stop":
                # Also when the test fails: a stopped daemon cannot take the fixture's SIGTERM.
                os.kill(pid, signal.SIGCONT)
        if outage == "term":
            assert isinstance(away.value, sdm.NotDeliveredError)
            assert away.value.count == 15 and away.value.stream_seq == 5
        if outage != "stop":
            daemon.start()
        stream_all(c, demo, 20, 30)
        started = time.monotonic()
        stats = c.flush()
        assert time.monotonic() - started < timeout + 1.0
        assert c.stats()["stream_queue"]["unconfirmed"] == 0
        writes, answers = reference_writes(daemon, demo)
        assert stats["writes"] == writes, "the memory holds what an uninterrupted run writes"
        for (_, _, joints), want in zip(demo, answers):
            assert c.predict(joints).joints.tolist() == want


def test_a_thousand_streams_return_at_once_while_no_daemon_runs(daemon):
    demo = states(2, 1000)
    with sdm.Client(daemon.domain, timeout=5) as c:
        assert daemon.stop() == 0
        stream_all(c, demo, 0, 1000)
        daemon.start()
        writes = c.flush()["writes"]
        assert writes == reference_writes(daemon, demo)[0], "every state applied exactly once"


def test_no_daemon_error_while_another_client_holds_the_domain(daemon):
    other = sdm.Client(daemon.domain, timeout=5)
    other_control = sdm.Control(daemon.domain, timeout=5)
    assert daemon.stop() == 0
    started = time.monotonic()
    with pytest.raises(sdm.NoDaemonError):
        sdm.Client(daemon.domain, timeout=5)
    with pytest.raises(sdm.NoDaemonError):
        sdm.Control(daemon.domain, timeout=5)
    assert time.monotonic() - started < 4.0, "told at once, not after the timeout"
    other.close()
    del other_control


def test_ctrl_c_interrupts_a_blocked_flush_and_predict(daemon):
    # Python raises KeyboardInterrupt only if SIGINT has its default handler. A shell starts
    # background jobs with SIGINT ignored, and Python then leaves it ignored, so the handler
    # is set here for the test's duration.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        _ctrl_c_interrupts(daemon)
    finally:
        signal.signal(signal.SIGINT, previous)


def _ctrl_c_interrupts(daemon):
    with sdm.Client(daemon.domain, timeout=20) as c:
        c.stream(1, 0, [0.0] * 6)
        c.flush()
        pid = daemon.process.pid
        os.kill(pid, signal.SIGSTOP)
        try:
            stopped(pid)
            for call in (lambda: c.predict([0.0] * 6), lambda: (c.stream(1, 1, [1.0] * 6), c.flush())):
                timer = threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT))
                started = time.monotonic()
                timer.start()
                with pytest.raises(KeyboardInterrupt):
                    call()
                took = time.monotonic() - started
                timer.join()
                # Interrupted within 100 ms of the signal (0.5 s), with room for a busy CI.
                assert took < 0.5 + 1.0, f"KeyboardInterrupt came after {took:.2f} s"
        finally:
            os.kill(pid, signal.SIGCONT)
