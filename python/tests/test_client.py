"""sdm.Client and sdm.Control against a real sdmd."""

import inspect
import pickle
import pydoc
import sys

import numpy as np
import pytest

import sdm

from conftest import demonstration, teach


def joints_arg(joints) -> str:
    """The --joints argument of sdmctl, exact (repr round-trips a float)."""
    return "--joints=" + ",".join(repr(float(v)) for v in joints)


QUERIES = [
    [10.0, 33.0, 88.0, 0.0, 45.0, 10.0],
    [50.2, 45.1, 80.0, 0.5, 45.0, 10.0],
    [0.0, 30.0, 90.0, 0.0, 45.0, 10.0],
    [300.0 / 7.0, 42.0, 82.5, -1.25, 44.0, 9.5],
    # Far from everything: the nearest location's datum (fallback).
    [-150.0, -60.0, -100.0, 90.0, -90.0, 120.0],
]


def test_predict_equals_sdmctl_for_the_same_query(daemon, client):
    teach(client, demonstration(seq_id=1))
    teach(client, demonstration(seq_id=2, offset=40.0))
    for query in QUERIES:
        ours = client.predict(query)
        theirs = daemon.sdmctl_json("predict", "arm", joints_arg(query))
        assert theirs["state"] is not None
        assert ours.joints.tolist() == theirs["state"]["joints"]
        assert ours.pose.tolist() == theirs["state"]["pose"]
        assert ours.seq_id == theirs["state"]["seq_id"]
        assert ours.index == theirs["state"]["index"]
        assert ours.neighbours == theirs["neighbours"]
        assert ours.nearest == theirs["nearest"]
        assert ours.second_nearest == theirs["second_nearest"]
        assert ours.mean_distance == theirs["mean_distance"]
        assert ours.fell_back == theirs["fell_back"]
    # The far query really took the fallback path, on both sides.
    assert ours.fell_back and ours.neighbours == 0
    assert "fell-back" in ours.flags and "no-neighbours" in ours.flags


def test_no_fallback_and_no_mean_distance_equal_sdmctl(daemon, client):
    teach(client, demonstration())
    far = QUERIES[-1]
    ours = client.predict(far, fallback=False, mean_distance=False)
    theirs = daemon.sdmctl_json(
        "predict", "arm", joints_arg(far), "--no-fallback", "--no-mean-distance"
    )
    assert ours.joints is None and theirs["state"] is None
    assert ours.seq_id is None and ours.index is None and ours.pose is None
    assert ours.mean_distance is None and theirs["mean_distance"] is None
    assert ours.nearest == theirs["nearest"]
    assert set(ours.flags) == {"no-neighbours", "no-state"}


def test_joints_accept_lists_tuples_and_numpy_arrays(client):
    teach(client, demonstration())
    query = [12, 34, 87, 0, 45, 10]
    reference = client.predict([float(v) for v in query]).joints.tolist()
    wide = np.zeros((6, 2))
    wide[:, 0] = query
    for form in (
        query,  # ints
        tuple(query),
        np.array(query, dtype=np.float64),
        np.array(query, dtype=np.float32),
        np.array(query, dtype=np.int64),
        wide[:, 0],  # a strided view, not contiguous
        range(3, 9),  # any sequence
    ):
        if isinstance(form, range):
            reference_range = client.predict([float(v) for v in form]).joints.tolist()
            assert client.predict(form).joints.tolist() == reference_range
            continue
        assert client.predict(form).joints.tolist() == reference, type(form)
    # States too.
    client.write(5, 0, np.array(query, dtype=np.float32), pose=tuple([0.0] * 6))
    client.write(5, 1, tuple(v + 1 for v in query))
    assert client.stats()["writes"] == 79 + 1


def test_prediction_is_typed_and_read_only(client):
    teach(client, demonstration())
    p = client.predict(QUERIES[0])
    assert isinstance(p, sdm.Prediction)
    assert p.joints.dtype == np.float64 and p.joints.shape == (6,)
    assert p.pose.dtype == np.float64 and p.pose.shape == (6,)
    with pytest.raises(ValueError):
        p.joints[0] = 1.0
    assert isinstance(p.seq_id, int) and isinstance(p.index, int)
    assert p.neighbours > 0 and not p.fell_back and p.flags == ()
    assert 0.0 < p.engine_time <= p.round_trip
    assert p.nearest <= p.second_nearest <= p.mean_distance
    assert "Prediction(joints=[" in repr(p)


def test_empty_memory_answers_without_a_state(client):
    p = client.predict(QUERIES[0])
    assert p.joints is None and p.nearest is None and p.mean_distance is None
    assert p.neighbours == 0
    assert "no-state" in p.flags


def test_stats_have_the_keys_of_sdmctl(daemon, client):
    teach(client, demonstration(n=30))
    ours = client.stats()
    theirs = daemon.sdmctl_json("stats", "arm")
    # The client's own queue is the one key sdmctl, which streams nothing, does not have.
    assert ours.pop("stream_queue") == {"undelivered": 0, "unconfirmed": 0, "limit": sdm.UNCONFIRMED_LIMIT}
    assert set(ours) == set(theirs)
    assert set(ours["settings"]) == set(theirs["settings"])
    for key in (
        "memory",
        "locations",
        "capacity",
        "writes",
        "stream_samples",
        "applied_seq",
        "state",
        "merged",
        "duplicates",
        "stream_refused",
        "snapshot_failures",
        "max_step_limit",
    ):
        assert ours[key] == theirs[key], key
    assert ours["settings"]["min_step"] == theirs["settings"]["min_step"] == 0.0
    assert ours["state"] == "serving" and ours["merged"] == 0
    assert ours["writes"] == 29 and ours["stream_samples"] == 30
    assert ours["settings"]["mode"] == "arithmetic"
    assert client.settings["radius"] == theirs["settings"]["radius"]


def test_stream_last_starts_a_new_pairing(client):
    states = demonstration(n=10)
    for seq_id, i, joints, pose in states[:-1]:
        client.stream(seq_id, i, joints, pose)
    seq_id, i, joints, pose = states[-1]
    client.stream(seq_id, i, joints, pose, last=True)
    # Index 0 again is accepted only because the sequence ended.
    client.write(1, 0, states[0][2])
    client.write(1, 1, states[1][2])
    assert client.flush()["writes"] == 9 + 1


def test_end_sequence_and_snapshot(client):
    teach(client, demonstration(n=5))
    client.end_sequence(1)
    client.write(1, 0, [0.0] * 6)
    stats = client.snapshot()
    assert stats["snapshot_seq"] == stats["applied_seq"] > 0


# --- bad input --------------------------------------------------------------------------


def refused(excinfo, code_name: str, code: int, cls=sdm.RefusedError):
    e = excinfo.value
    assert type(e) is cls, type(e)
    assert e.code_name == code_name and e.code == code
    assert isinstance(e, sdm.RefusedError) and isinstance(e, sdm.Error)


def test_bad_queries_raise_the_contracts_codes(client):
    teach(client, demonstration(n=10))
    with pytest.raises(sdm.RefusedError) as e:
        client.predict([1.0, 2.0, 3.0])
    refused(e, "wrong-dimension", 5)
    with pytest.raises(sdm.RefusedError) as e:
        client.predict([1.0, float("nan"), 3.0, 0.0, 0.0, 0.0])
    refused(e, "invalid-number", 3)
    with pytest.raises(sdm.RefusedError) as e:
        client.predict([1.0, float("inf"), 3.0, 0.0, 0.0, 0.0])
    refused(e, "invalid-number", 3)
    with pytest.raises(sdm.RefusedError) as e:
        client.predict([200.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    refused(e, "out-of-range", 4)
    with pytest.raises(sdm.InvalidInputError) as e:
        client.predict([0.0] * (sdm.MAX_JOINTS + 1))
    refused(e, "wrong-dimension", 5, sdm.InvalidInputError)
    assert isinstance(e.value, ValueError)
    with pytest.raises(sdm.InvalidInputError) as e:
        client.predict([0.0] * 16)
    assert "16 values" in str(e.value), "the true length is named"
    # Only sequences and 1-D arrays of numbers: everything else is an sdm.Error too.
    for bad in (
        ["a"] * 6,
        42,
        np.zeros((6, 2)),
        {0: 1.0, 1: 2.0, 2: 3.0, 3: 4.0, 4: 5.0, 5: 6.0},
        "123456",
        (float(v) for v in range(6)),
        {1.0, 2.0, 3.0, 4.0, 5.0, 6.0},
    ):
        with pytest.raises(sdm.InvalidInputError):
            client.predict(bad)
    # Wrong types of other arguments, too.
    with pytest.raises(sdm.InvalidInputError):
        client.stream(-1, 0, [0.0] * 6)
    with pytest.raises(sdm.InvalidInputError):
        client.stream("one", 0, [0.0] * 6)
    with pytest.raises(sdm.InvalidInputError):
        client.predict([0.0] * 6, fallback="yes")
    with pytest.raises(sdm.InvalidInputError):
        client.timeout = "slow"
    with pytest.raises(sdm.InvalidInputError):
        sdm.Client(timeout="long")
    # Refusals changed nothing, and the daemon counted each one it saw.
    stats = client.stats()
    assert stats["writes"] == 9 and stats["errors_refused"] == 4


def test_bad_states_raise_and_change_nothing(client):
    teach(client, demonstration(n=10))
    before = client.stats()
    with pytest.raises(sdm.InvalidInputError) as e:
        client.stream(1, 10, [0.0] * 5)
    refused(e, "wrong-dimension", 5, sdm.InvalidInputError)
    with pytest.raises(sdm.InvalidInputError) as e:
        client.stream(1, 10, [0.0] * 6, pose=[0.0] * 7)
    refused(e, "wrong-dimension", 5, sdm.InvalidInputError)
    with pytest.raises(sdm.InvalidInputError) as e:
        client.stream(1, 10, [0.0, float("nan"), 0.0, 0.0, 0.0, 0.0])
    refused(e, "invalid-number", 3, sdm.InvalidInputError)
    with pytest.raises(sdm.InvalidInputError) as e:
        client.stream(1, 10, [0.0] * 6, pose=[float("-inf")] + [0.0] * 5)
    refused(e, "invalid-number", 3, sdm.InvalidInputError)
    with pytest.raises(sdm.RefusedError) as e:
        client.write(1, 10, [400.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    refused(e, "out-of-range", 4)
    with pytest.raises(sdm.RefusedError) as e:
        client.write(1, 10, [0.0, float("nan"), 0.0, 0.0, 0.0, 0.0])
    refused(e, "invalid-number", 3)
    with pytest.raises(sdm.RefusedError) as e:
        client.write(1, 3, [0.0] * 6)
    refused(e, "sequence-not-increasing", 8)
    with pytest.raises(sdm.InvalidInputError):
        client.write(-1, 0, [0.0] * 6)
    after = client.flush()
    for key in ("writes", "locations", "stream_samples", "applied_seq"):
        assert after[key] == before[key], key


def test_connecting_to_nothing_raises(daemon, free_domain):
    with pytest.raises(sdm.NoDaemonError) as e:
        sdm.Client(domain=free_domain, timeout=1.0)
    assert e.value.domain == free_domain
    assert isinstance(e.value, ConnectionError)
    with pytest.raises(sdm.NoDaemonError):
        sdm.Control(domain=free_domain, timeout=1.0)
    with pytest.raises(sdm.RefusedError) as e:
        sdm.Client(domain=daemon.domain, memory="nope")
    refused(e, "unknown-memory", 2)
    with pytest.raises(sdm.InvalidInputError) as e:
        sdm.Client(domain=daemon.domain, memory="not a valid name!")
    refused(e, "invalid-request", 6, sdm.InvalidInputError)
    with pytest.raises(sdm.InvalidInputError):
        sdm.Client(domain=daemon.domain, timeout=-1.0)
    with pytest.raises(sdm.InvalidInputError):
        sdm.Client(domain=daemon.domain, poll="sometimes")


def test_a_closed_client_raises(daemon):
    c = sdm.Client(domain=daemon.domain)
    with c:
        assert not c.closed
    assert c.closed
    with pytest.raises(sdm.Error, match="closed"):
        c.predict(QUERIES[0])
    assert "[closed]" in repr(c)


def test_exceptions_pickle_with_their_attributes():
    for e in (
        sdm.RefusedError("m", 4, "out-of-range"),
        sdm.InvalidInputError("m", 5, "wrong-dimension"),
        sdm.TimeoutError("t", 1.5),
        sdm.NoDaemonError("n", "dom"),
        sdm.NotDeliveredError("s", 7),
        sdm.StreamError("g", 13, "stream-gap", {"missing": 2, "missing_ranges": [(3, 4)]}),
        sdm.ShuttingDownError("d", 12, "shutting-down"),
        sdm.BacklogError("b", 65536),
        sdm.PermissionDeniedError("p", "dom", 0, 1000),
        sdm.LimitReachedError("l", 15, "limit-reached"),
    ):
        back = pickle.loads(pickle.dumps(e))
        assert type(back) is type(e) and str(back) == str(e)
        assert back.__dict__ == e.__dict__
    assert issubclass(sdm.TimeoutError, TimeoutError)
    assert issubclass(sdm.PermissionDeniedError, PermissionError)
    assert issubclass(sdm.StreamError, sdm.RefusedError)
    assert issubclass(sdm.ShuttingDownError, sdm.RefusedError)
    assert issubclass(sdm.LimitReachedError, sdm.RefusedError)
    assert sdm.TimeoutError.__module__ == "sdm"


# --- control ----------------------------------------------------------------------------


def test_control_creates_lists_and_drops_memories(daemon):
    with sdm.Control(domain=daemon.domain) as control:
        status = control.status()
        assert status["state"] == "ready" and status["memories"] == 1
        assert status["pid"] == daemon.process.pid
        created = control.create(
            "sc",
            mode="sum-code",
            radius=60.0,
            min_step=20.0,
            capacity=500,
            storage="counters",
            read="majority",
            fallback="none",
            reallocation="least-recently-used",
            seed=7,
            joint_range=(-180.0, 180.0, 0.5),
        )
        s = created["settings"]
        assert created["memory"] == "sc" and created["capacity"] == 500
        assert (s["mode"], s["radius"], s["storage"], s["read"]) == (
            "sum-code",
            60.0,
            "counters",
            "majority",
        )
        assert (s["fallback"], s["reallocation"], s["seed"]) == ("none", "least-recently-used", 7)
        assert s["joint_range"] == (-180.0, 180.0, 0.5)
        assert sorted(control.list()) == ["arm", "sc"]
        assert daemon.sdmctl_json("list") == control.list()

        with sdm.Client(domain=daemon.domain, memory="sc") as c:
            assert c.settings["mode"] == "sum-code"
            teach(c, demonstration(n=20))
            assert c.predict(QUERIES[0]).joints is not None

        with pytest.raises(sdm.RefusedError) as e:
            control.create("sc")
        refused(e, "already-exists", 7)
        with pytest.raises(sdm.InvalidInputError) as e:
            control.create("bad", mode="quantum")
        assert "arithmetic, binary, sum-code" in str(e.value)
        control.drop("sc")
        assert control.list() == ["arm"]
        with pytest.raises(sdm.RefusedError) as e:
            control.drop("sc")
        refused(e, "unknown-memory", 2)


# --- documentation ----------------------------------------------------------------------


def test_help_describes_the_api():
    text = pydoc.render_doc(sdm.Client, renderer=pydoc.plaintext)
    for needle in ("stream(", "predict(", "flush(", "GIL", "sdm.TimeoutError"):
        assert needle in text, needle
    predict = inspect.signature(sdm.Client.predict)
    assert predict.parameters["mean_distance"].kind is inspect.Parameter.KEYWORD_ONLY
    assert 'Client(domain="sdm", memory="arm", timeout=5.0, *, poll="blocking")' in text
    # Under the stable ABI a class carries its text signature only from Python 3.10 on.
    if sys.version_info >= (3, 10):
        assert (
            "Client(domain='sdm', memory='arm', timeout=5.0, *, poll='blocking', zenoh_connect=None, stream_wait=0.001)"
            in text
        )
        client = inspect.signature(sdm.Client).parameters
        assert list(client)[:3] == ["domain", "memory", "timeout"]
        assert client["domain"].default == "sdm" and client["memory"].default == "arm"
        assert inspect.signature(sdm.Control).parameters["domain"].default == "sdm"
    assert "code_name" in (sdm.RefusedError.__doc__ or "")


def test_the_documented_defaults_are_the_daemons(daemon):
    """What help(sdm.Control.create) says the daemon's defaults are is what a memory created
    with no settings gets, in every mode."""
    import re

    doc = " ".join((sdm.Control.create.__doc__ or "").split())
    gain = re.search(r"daemon default ([0-9.]+)\)", doc)
    steps = re.search(
        r"daemon defaults ([0-9.]+)°, ([0-9.]+) binary levels, ([0-9.]+) sum-code levels", doc
    )
    assert gain and steps, doc
    want = {
        "arithmetic": float(steps.group(1)),
        "binary": float(steps.group(2)),
        "sum-code": float(steps.group(3)),
    }
    with sdm.Control(daemon.domain) as control:
        for mode, min_step in want.items():
            created = control.create(f"d{mode.replace('-', '')}", mode=mode)
            settings = created["settings"]
            assert settings["read_gain"] == float(gain.group(1)), mode
            # Left unset, the step follows the data: provisional until the first take ends.
            assert settings["min_step"] is None, mode
            step = created["effective"]["min_step"]
            assert step == {"value": min_step, "source": "provisional"}, mode
            assert created["effective"]["radius"]["source"] == "provisional", mode
            assert created["effective"]["scale"] is None, mode


def test_the_stubs_name_what_the_module_has():
    """sdm.pyi ships with the package and declares exactly the module's public names, and
    each class's public members."""
    import ast
    from pathlib import Path

    stub_path = Path(sdm.__file__).with_name("__init__.pyi")
    assert stub_path.is_file() and stub_path.with_name("py.typed").is_file()
    tree = ast.parse(stub_path.read_text())
    declared = {}
    for node in tree.body:
        if isinstance(node, ast.ClassDef):
            declared[node.name] = {
                n.name for n in node.body if isinstance(n, ast.FunctionDef)
            } | {n.target.id for n in node.body if isinstance(n, ast.AnnAssign)}
        elif isinstance(node, ast.AnnAssign):
            declared[node.target.id] = None
        elif isinstance(node, ast.FunctionDef):
            declared[node.name] = None
    public = {
        n for n in dir(sdm) if not n.startswith("_") and not inspect.ismodule(getattr(sdm, n))
    }
    assert public == set(declared) - {"Vector", "Poll", "__version__"}
    assert isinstance(sdm.__version__, str)
    for cls in (sdm.Client, sdm.Control, sdm.Prediction):
        members = {n for n in dir(cls) if not n.startswith("_")}
        assert members == {n for n in declared[cls.__name__] if not n.startswith("_")}, cls


def test_a_seven_joint_memory_learns_and_answers_seven_joints(daemon):
    """DESIGN §16: a memory of seven joints, created, taught and read from Python."""
    with sdm.Control(domain=daemon.domain) as control:
        created = control.create("seven", mode="sum-code", joints=7)
        assert created["settings"]["joints"] == 7
    try:
        with sdm.Client(domain=daemon.domain, memory="seven") as c:
            assert c.settings["joints"] == 7
            take = [
                (1, i, [1.5 * i, 30.0, -20.0 + 0.5 * i, 0.0, 45.0, 10.0, -5.0 + i], [0.1, -0.6, 0.2, 180.0, 0.0, 90.0])
                for i in range(40)
            ]
            teach(c, take)
            c.end_sequence(1)
            p = c.predict(take[5][2])
            assert p.joints is not None and len(p.joints) == 7
            # Six joints are the wrong dimension for this memory, and nothing changes.
            before = c.stats()["writes"]
            with pytest.raises(sdm.RefusedError) as e:
                c.predict(take[5][2][:6])
            refused(e, "wrong-dimension", 5)
            with pytest.raises(sdm.RefusedError):
                c.write(2, 0, take[5][2][:6])
            assert c.stats()["writes"] == before
    finally:
        with sdm.Control(domain=daemon.domain) as control:
            control.drop("seven")


def test_a_memory_takes_each_joints_own_range(daemon):
    """DESIGN §16: joint limits feed the quantisation, joint by joint (``per_joint``)."""
    limits = [(-166.0, 166.0, 0.1), (-101.0, 101.0, 0.1), None]
    with sdm.Control(domain=daemon.domain) as control:
        created = control.create("limits", mode="sum-code", joints=3, per_joint=limits)
        s = created["settings"]
        # The third joint keeps the common range, the default ±185°.
        assert s["per_joint"] == [(-166.0, 166.0, 0.1), (-101.0, 101.0, 0.1), (-185.0, 185.0, 0.1)]
        # More ranges than joints would be dropped unseen, and a str is not a list of ranges.
        with pytest.raises(sdm.InvalidInputError) as e:
            control.create("too-many", joints=2, per_joint=limits)
        assert "3 ranges for a memory of 2 joints" in str(e.value)
        with pytest.raises(sdm.InvalidInputError):
            control.create("text", joints=3, per_joint="(-1, 1, 0.1)")
        assert "too-many" not in control.list() and "text" not in control.list()
    try:
        with sdm.Client(domain=daemon.domain, memory="limits") as c:
            take = [(1, i, [2.0 * i, 50.0 - i, 170.0], [0.1, -0.6, 0.2, 180.0, 0.0, 90.0]) for i in range(30)]
            teach(c, take)
            c.end_sequence(1)
            assert c.predict(take[3][2]).joints is not None
            # Joint 2 keeps the common ±185°, joint 1 its ±101°: 120° is out of its range.
            with pytest.raises(sdm.RefusedError) as e:
                c.predict([0.0, 120.0, 170.0])
            refused(e, "out-of-range", 4)
    finally:
        with sdm.Control(domain=daemon.domain) as control:
            control.drop("limits")
