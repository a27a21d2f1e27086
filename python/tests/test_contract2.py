"""What contract version 2 added: stream conditioning, the settings beyond the paper, sequence
ids, k-fold history, jumps, and the errors of flushes, backlogs and stopping daemons."""

import socket
import time

import numpy as np
import pytest

import sdm

from conftest import demonstration, started_daemon, teach

QUERY = [20.0, 36.0, 86.0, 0.0, 45.0, 10.0]


def answer(p: sdm.Prediction):
    """Everything a prediction says about the memory (not its timings)."""
    joints = None if p.joints is None else p.joints.tolist()
    return (joints, p.seq_id, p.index, p.neighbours, p.nearest, p.second_nearest, p.jump)


def test_a_memory_merges_states_closer_than_min_step(daemon):
    """demonstration() moves 1.6° a state: with a step of 6° (the provisional default, given
    here so that states are conditioned as they stream) every fourth state is kept
    (4 × 1.6° ≥ 6°), the others are merged; the last one is kept when the sequence ends."""
    with sdm.Control(domain=daemon.domain) as control:
        created = control.create("conditioned", radius=10.0, min_step=6.0)
        assert created["settings"]["min_step"] == 6.0
        assert created["effective"]["min_step"]["source"] == "set"
        assert created["settings"]["read_gain"] == 0.8
        control.create("unconditioned", radius=10.0, min_step=0.0)
    with sdm.Client(domain=daemon.domain, memory="conditioned") as c:
        stats = teach(c, demonstration(n=80))
        # Kept: 0, 4, …, 76 (19 writes); merged: every state superseded by a later one.
        assert stats["stream_samples"] == 80
        assert (stats["writes"], stats["merged"]) == (19, 59)
        c.end_sequence(1)
        stats = c.stats()
        # The held-back state 79 is the sequence's last: written, not merged, and written
        # once more as its own successor (a conditioned sequence ends at rest).
        assert (stats["writes"], stats["merged"]) == (21, 59)
    with sdm.Client(domain=daemon.domain, memory="unconditioned") as c:
        stats = teach(c, demonstration(n=80))
        assert (stats["writes"], stats["merged"]) == (79, 0)


def test_create_takes_the_settings_beyond_the_paper(daemon):
    with sdm.Control(domain=daemon.domain) as control:
        created = control.create(
            "k", folds=3, read_gain=0.0, min_step=1.0, max_step=30.0, jump="clamp", seed=None
        )
        s = created["settings"]
        assert (s["folds"], s["read_gain"], s["min_step"], s["max_step"], s["jump"]) == (
            3,
            0.0,
            1.0,
            30.0,
            "clamp",
        )
        assert daemon.sdmctl_json("stats", "k")["settings"] == {
            k: list(v) if isinstance(v, tuple) else v for k, v in s.items()
        }
        assert created["state"] == "serving" and created["max_step_limit"] == 30.0
        with pytest.raises(sdm.InvalidInputError) as e:
            control.create("bad", jump="teleport")
        assert "flag, clamp, refuse" in str(e.value)
        assert "bad" not in control.list()


def test_new_sequence_hands_out_ids_no_demonstration_uses(client):
    first = client.new_sequence()
    second = client.new_sequence()
    assert first != second
    teach(client, demonstration(seq_id=first, n=10))
    teach(client, demonstration(seq_id=second, n=10, offset=40.0))
    assert client.new_sequence() not in (first, second)
    assert client.stats()["writes"] == 2 * 9
    assert client.predict(demonstration(n=10)[3][2]).seq_id == first


def test_predict_next_keeps_the_history_of_a_k_fold_memory(daemon):
    with sdm.Control(domain=daemon.domain) as control:
        # The paper's read (κ 0): its answer is the mean of the neighbourhood's members that
        # hold the continuation the folds voted for, so a history that reaches fold 2 changes
        # it. The default read (κ 0.8) of one demonstration is its nearest member's
        # continuation, which fold 2 only confirms: the same answer with or without it.
        control.create("folded", folds=2, radius=10.0, min_step=0.0, read_gain=0.0)
    states = [s[2] for s in demonstration(n=40)]
    # A history that is not where the arm came from: fold 2 is addressed far from the path.
    elsewhere = [v + 30.0 for v in states[10]]
    with sdm.Client(domain=daemon.domain, memory="folded") as c:
        assert c.settings["folds"] == 2
        teach(c, demonstration(n=40))
        q0, q1 = states[10], states[11]
        with_history = answer(c.predict_with_history(q1, [q0]))
        assert answer(c.predict_with_history(q1, [elsewhere])) != with_history
        # The first call has no history yet; the second one uses the first's query.
        assert answer(c.predict_next(q0)) == answer(c.predict_with_history(q0, []))
        assert answer(c.predict_next(q1)) == with_history
        c.reset_history()
        assert answer(c.predict_next(q1)) == answer(c.predict_with_history(q1, []))
        c.seed_history([elsewhere])
        assert answer(c.predict_next(q1)) == answer(c.predict_with_history(q1, [elsewhere]))
        c.seed_history([np.array(q0)])
        assert answer(c.predict_next(q1)) == with_history
        with pytest.raises(sdm.InvalidInputError):
            c.seed_history([[0.0] * 5])
        with pytest.raises(sdm.InvalidInputError):
            c.predict_with_history(q1, [[float("nan")] * 6])


def test_a_jump_is_reported_with_its_action(daemon):
    """With a jump limit of 0.5°, the next state of a 1.6° demonstration is a jump."""
    with sdm.Control(domain=daemon.domain) as control:
        for policy in ("flag", "clamp", "refuse"):
            control.create(
                policy, radius=10.0, min_step=0.0, read_gain=0.0, max_step=0.5, jump=policy
            )
    answers = {}
    for policy in ("flag", "clamp", "refuse"):
        with sdm.Client(domain=daemon.domain, memory=policy) as c:
            teach(c, demonstration())
            answers[policy] = c.predict(QUERY)
    for policy, p in answers.items():
        assert p.jump is not None, policy
        assert p.jump["action"] == policy and p.jump["limit"] == 0.5
        assert "jumped" in p.flags
    flagged, clamped, refused = answers["flag"], answers["clamp"], answers["refuse"]
    # The step is the distance the memory read: flag answers it as read.
    assert flagged.jump["step"] == pytest.approx(np.linalg.norm(flagged.joints - QUERY))
    assert flagged.jump["step"] > 0.5
    assert np.linalg.norm(clamped.joints - QUERY) == pytest.approx(0.5)
    assert refused.joints is None and "no-state" in refused.flags


def test_a_prediction_within_the_limit_is_no_jump(client):
    teach(client, demonstration())
    p = client.predict(QUERY)
    assert p.joints is not None and p.jump is None and "jumped" not in p.flags


def test_flush_reports_refused_samples_once(client):
    teach(client, demonstration(n=10))
    # Finite, so it is sent; out of range, so the daemon refuses it.
    client.stream(1, 10, [400.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    with pytest.raises(sdm.StreamError) as e:
        client.flush()
    err = e.value
    assert isinstance(err, sdm.RefusedError)
    assert (err.code_name, err.code) == ("samples-refused", 16)
    report = err.report
    assert (report["refused"], report["refused_samples"]) == (1, [10])
    assert (report["missing"], report["missing_ranges"]) == (0, [])
    assert report["message"] and report["message"] in str(err)
    # Reported once: the next flush is clean, and the stats kept the count.
    stats = client.flush()
    assert stats["stream_refused"] == 1 and stats["writes"] == 9


def test_streaming_past_the_backlog_raises_until_a_flush(daemon):
    with sdm.Control(domain=daemon.domain) as control:
        control.create("still")  # default conditioning: a resting arm costs no writes
    with sdm.Client(domain=daemon.domain, memory="still", timeout=30.0) as c:
        for i in range(sdm.UNCONFIRMED_LIMIT):
            c.stream(1, i, QUERY)
        with pytest.raises(sdm.BacklogError) as e:
            c.stream(1, sdm.UNCONFIRMED_LIMIT, QUERY)
        assert e.value.limit == sdm.UNCONFIRMED_LIMIT
        stats = c.flush()
        # The refused state was not sent: no gap, and streaming goes on after the flush.
        assert stats["stream_samples"] == sdm.UNCONFIRMED_LIMIT and stats["stream_gaps"] == 0
        c.stream(1, sdm.UNCONFIRMED_LIMIT, QUERY)
        assert c.flush()["stream_samples"] == sdm.UNCONFIRMED_LIMIT + 1


def test_a_stopping_daemon_answers_shutting_down():
    with started_daemon("stop", "--shutdown-grace-ms", "3000") as d:
        with sdm.Client(domain=d.domain, timeout=10.0) as c:
            c.write(1, 0, QUERY)
            d.process.send_signal(15)
            # Until the daemon has seen the signal it still answers normally.
            while True:
                try:
                    c.stats()
                except sdm.ShuttingDownError as e:
                    caught = e
                    break
            assert isinstance(caught, sdm.RefusedError)
            assert (caught.code_name, caught.code) == ("shutting-down", 12)
        assert d.process.wait() == 0
        d.process = None


def test_a_default_memory_derives_its_settings_from_its_first_take(daemon):
    """DESIGN §14: without radius and min_step the memory holds its first take until it ends,
    then sizes both to it; stats() says where each value came from."""
    with sdm.Control(domain=daemon.domain) as control:
        control.create("sized")
    states = list(demonstration(1, 40))
    with sdm.Client(domain=daemon.domain, memory="sized") as c:
        stats = teach(c, states)
        assert stats["stream_samples"] == 40
        assert stats["writes"] == 0, "the first take is held until it ends"
        c.end_sequence(1)
        stats = c.stats()
        e = stats["effective"]
        assert e["radius"]["source"] == "derived"
        assert e["min_step"]["source"] == "derived"
        # A derived radius is the read's: the memory writes each state at its own address.
        assert e["write"] == "local"
        assert stats["settings"]["radius"] is None
        assert e["scale"]["seq_id"] == 1 and e["scale"]["states"] == 40
        joints = [j for _, _, j, _ in states]
        want = [max(q[k] for q in joints) - min(q[k] for q in joints) for k in range(6)]
        assert e["scale"]["extent_deg"] == pytest.approx(want)
        assert stats["writes"] > 0
        # Arithmetic addresses are not quantised: their fields are as given.
        assert e["resolution"] == {"value": 0.1, "source": "set"}


def test_a_quantised_memory_derives_its_level_unless_a_level_setting_is_given(daemon):
    """DESIGN §14: a sum-code memory at its defaults derives its joints' quantisation from its
    first take (never coarser than 0.1°); one given a radius in bits keeps 0.1°."""
    with sdm.Control(domain=daemon.domain) as control:
        created = control.create("levels", mode="sum-code")
        assert created["effective"]["resolution"] == {"value": 0.1, "source": "provisional"}
        fixed = control.create("fixed", mode="sum-code", radius=10.0)
        assert fixed["effective"]["resolution"] == {"value": 0.1, "source": "set"}
        assert fixed["effective"]["write"] == "radius"
        assert created["effective"]["write"] == "local"
    # A small motion: 0.05° a state over 40 states in one joint, 2° in all.
    states = [(1, i, [10.0 + 0.05 * i, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0] * 6) for i in range(40)]
    with sdm.Client(domain=daemon.domain, memory="levels") as c:
        teach(c, states)
        c.end_sequence(1)
        e = c.stats()["effective"]
        assert e["resolution"]["source"] == "derived"
        # 1.95° over 1600 levels is finer than ±185° holds in 65535: the finest level.
        assert e["resolution"]["value"] == pytest.approx(370.0 / 65535)


def test_one_client_more_than_the_limit_is_limit_reached():
    """Every client holds a slot on its memory and on control; with --max-clients 2 the third
    client is refused with LimitReachedError naming the limit and the setting."""
    with started_daemon("limit", "--max-clients", "2") as d:
        with sdm.Client(domain=d.domain, timeout=10.0) as first, sdm.Client(
            domain=d.domain, timeout=10.0
        ) as second:
            with pytest.raises(sdm.LimitReachedError) as e:
                sdm.Client(domain=d.domain, timeout=10.0)
            assert isinstance(e.value, sdm.RefusedError)
            assert (e.value.code_name, e.value.code) == ("limit-reached", 15)
            assert "admits 2 clients" in str(e.value)
            assert "--max-clients" in str(e.value)
            assert "Exceeds" not in str(e.value)
            # The two that are in keep working.
            first.predict(QUERY)
            second.predict(QUERY)
        # Their slots are given back.
        with sdm.Client(domain=d.domain, timeout=10.0) as third:
            third.predict(QUERY)


def test_a_follower_that_cannot_reach_its_leader_is_not_connected():
    """A follower aimed at a port nothing listens on says so in status(): state
    not-connected and how long its leader has been silent, growing."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with started_daemon("nc", "--follow", f"tcp/127.0.0.1:{port}", arm=False) as d:
        with sdm.Control(domain=d.domain) as control:
            first = control.status()
            assert first["state"] == "not-connected", first
            time.sleep(0.3)
            later = control.status()
            assert later["state"] == "not-connected", later
            assert later["leader_silent_ms"] > first["leader_silent_ms"], (first, later)
