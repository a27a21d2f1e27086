"""A client across daemon restarts, the GIL while waiting, and two Python processes at once."""

import subprocess
import sys
import textwrap
import threading
import time

import pytest

import sdm

from conftest import demonstration, teach

QUERY = [20.0, 36.0, 86.0, 0.0, 45.0, 10.0]


def test_the_daemon_restarting_under_a_client(daemon):
    with sdm.Client(domain=daemon.domain, timeout=1.0) as c:
        teach(c, demonstration())
        before = c.predict(QUERY)

        daemon.restart()
        # The same client, no reconnect by the caller: the memory came back from disk.
        after = c.predict(QUERY)
        assert after.joints.tolist() == before.joints.tolist()
        assert (after.seq_id, after.index, after.neighbours) == (
            before.seq_id,
            before.index,
            before.neighbours,
        )
        assert c.stats()["writes"] == 79

        # While no daemon runs, a call gives up after its timeout …
        assert daemon.stop() == 0
        with pytest.raises(sdm.TimeoutError) as e:
            c.predict(QUERY)
        assert e.value.timeout == pytest.approx(1.0)
        assert isinstance(e.value, TimeoutError)
        # … streaming queues the state at once, and a flush names it as undelivered …
        c.stream(9, 0, QUERY)
        with pytest.raises(sdm.NotDeliveredError) as e:
            c.flush()
        assert (e.value.stream_seq, e.value.count) == (79 + 1, 1)
        daemon.start()
        assert c.predict(QUERY).joints.tolist() == before.joints.tolist()
        # … which arrives once a daemon is back.
        c.flush()
        assert c.stats()["stream_queue"]["unconfirmed"] == 0


def test_the_timeout_can_be_changed_on_a_connected_client(daemon):
    with sdm.Client(domain=daemon.domain, timeout=30.0) as c:
        c.timeout = 0.5
        assert c.timeout == 0.5
        with pytest.raises(sdm.InvalidInputError):
            c.timeout = -1.0
        assert c.timeout == 0.5
        assert daemon.stop() == 0
        with pytest.raises(sdm.TimeoutError) as e:
            c.predict(QUERY)
        assert e.value.timeout == pytest.approx(0.5)
        daemon.start()


def test_a_call_waits_through_a_restart_with_the_gil_released(daemon):
    """The daemon is started by a Python thread while the main thread waits in predict:
    that thread can only run if predict released the GIL."""
    with sdm.Client(domain=daemon.domain, timeout=60.0) as c:
        teach(c, demonstration())
        before = c.predict(QUERY)
        assert daemon.stop() == 0

        started = threading.Event()
        failure = []

        def bring_back():
            try:
                # Busy Python work first: it needs the GIL the whole time.
                sum(i * i for i in range(200_000))
                daemon.start()
                started.set()
            except BaseException as e:  # reported by the main thread
                failure.append(e)

        helper = threading.Thread(target=bring_back)
        helper.start()
        answer = c.predict(QUERY)
        helper.join()
        assert not failure, failure
        assert started.is_set()
        assert answer.joints.tolist() == before.joints.tolist()


def test_other_threads_run_while_a_call_waits(daemon):
    with sdm.Client(domain=daemon.domain, timeout=0.6) as c:
        assert daemon.stop() == 0
        stamps = []
        done = threading.Event()

        def count():
            n = 0
            while not done.is_set():
                n += 1
                if n % 1000 == 0:
                    stamps.append(time.monotonic())

        counter = threading.Thread(target=count)
        counter.start()
        try:
            began = time.monotonic()
            with pytest.raises(sdm.TimeoutError):
                c.predict(QUERY)
            ended = time.monotonic()
        finally:
            done.set()
            counter.join()
        # Had predict held the GIL, the counter could run only in the switch intervals just
        # before and after it (5 ms each), never in the middle of the wait.
        middle = [t for t in stamps if began + 0.1 < t < ended - 0.1]
        assert len(middle) > 20, (len(middle), len(stamps))
        daemon.start()


def test_a_client_refuses_other_threads(daemon):
    with sdm.Client(domain=daemon.domain) as c, sdm.Control(domain=daemon.domain) as control:
        caught = []

        def misuse():
            for call in (c.stats, lambda: c.predict(QUERY), lambda: c.stream(1, 0, QUERY),
                         c.close, control.list):
                try:
                    call()
                    caught.append(None)
                except BaseException as e:  # a PanicException would be caught here too
                    caught.append(e)

        other = threading.Thread(target=misuse)
        other.start()
        other.join()
        assert all(type(e) is sdm.Error for e in caught), caught
        assert all("another thread" in str(e) for e in caught)
        # The owner still uses both, and the refused close() closed nothing.
        assert not c.closed
        assert c.stats()["memory"] == "arm" and control.list() == ["arm"]


WORKER = textwrap.dedent(
    """
    import sys
    import sdm

    domain, seq_id, offset = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
    with sdm.Client(domain=domain, timeout=20.0) as c:
        for i in range(60):
            t = 1.5 * i
            c.stream(seq_id, i, [offset + t, 30.0, 90.0 - 0.2 * t, 0.0, 45.0, 10.0])
        c.flush()
        followed = 0
        joints = [offset, 30.0, 90.0, 0.0, 45.0, 10.0]
        for _ in range(200):
            p = c.predict(joints, mean_distance=False)
            assert p.seq_id == seq_id, (p.seq_id, seq_id)
            joints = p.joints
            followed += 1
            if p.index >= 50:
                break
        print(seq_id, followed, p.index)
    """
)


def test_two_python_processes_at_once(daemon):
    workers = [
        subprocess.Popen(
            [sys.executable, "-c", WORKER, daemon.domain, str(seq_id), str(offset)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for seq_id, offset in ((1, -120.0), (2, 40.0))
    ]
    outputs = [w.communicate() for w in workers]
    for w, (out, err) in zip(workers, outputs):
        assert w.returncode == 0, err
    results = sorted(tuple(int(x) for x in out.split()) for out, _ in outputs)
    assert [r[0] for r in results] == [1, 2]
    # Each followed its own demonstration (the worker asserts every answer's seq_id) most
    # of the way: an arithmetic memory's mean lags near the end, where neighbours are only
    # behind.
    assert all(r[2] >= 50 for r in results), results
    with sdm.Client(domain=daemon.domain) as c:
        stats = c.stats()
    assert stats["writes"] == 2 * 59
    assert stats["stream_samples"] == 2 * 60 and stats["stream_gaps"] == 0
