"""`sim-arm record|run --mcap`, read back with the Python packages `mcap` and
`mcap-ros2-support` (tools nobody here wrote): topics, schemas, message counts and values
equal what the recording and the run produced."""

import csv
import json
import math
import subprocess
from pathlib import Path

import pytest

from conftest import binary

mcap_reader = pytest.importorskip("mcap.reader")
mcap_ros2_decoder = pytest.importorskip("mcap_ros2.decoder")

JOINT_STATE = "sensor_msgs/msg/JointState"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
FLAGS = ["error", "skip", "jump", "fell_back", "neighbours", "current_index", "predicted_index"]


def sim_arm(*args: str) -> str:
    done = subprocess.run(
        [binary("sim-arm"), *args], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    return done.stdout


def read(path: Path):
    """(header profile, {topic: (schema name, schema encoding, message encoding)},
    {topic: [(log_time, decoded message)]})."""
    with open(path, "rb") as f:
        reader = mcap_reader.make_reader(f, decoder_factories=[mcap_ros2_decoder.DecoderFactory()])
        profile = reader.get_header().profile
        channels = {}
        messages = {}
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            channels[channel.topic] = (schema.name, schema.encoding, channel.message_encoding)
            messages.setdefault(channel.topic, []).append((message.log_time, decoded))
    return profile, channels, messages


def close(a, b, tol=1e-12):
    assert len(a) == len(b), (a, b)
    for x, y in zip(a, b):
        assert abs(x - y) <= tol, (a, b)


def test_record_and_run_read_back_with_the_mcap_packages(tmp_path: Path) -> None:
    demo_csv = tmp_path / "demo.csv"
    demo_mcap = tmp_path / "demo.mcap"
    sim_arm("record", "--task", "C", "--csv", str(demo_csv), "--mcap", str(demo_mcap))
    with open(demo_csv) as f:
        rows = list(csv.DictReader(f))
    joints = [[float(r[f"j{k}"]) for k in range(1, 7)] for r in rows]
    tcp = [[float(r[c]) for c in ("x", "y", "z")] for r in rows]

    profile, channels, messages = read(demo_mcap)
    assert profile == "ros2"
    assert channels == {
        "/demonstration/joint_states": (JOINT_STATE, "ros2msg", "cdr"),
        "/demonstration/tool_pose": (POSE_STAMPED, "ros2msg", "cdr"),
    }
    states = messages["/demonstration/joint_states"]
    poses = messages["/demonstration/tool_pose"]
    assert len(states) == len(rows) == len(poses)
    for (t, m), q in zip(states, joints):
        assert list(m.name) == ["S1", "S2", "E1", "E2", "W1", "W2"]
        close(list(m.position), [math.radians(v) for v in q])
        assert m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec == t
    for (_, m), p in zip(poses, tcp):
        assert m.header.frame_id == "base"
        close([m.pose.position.x, m.pose.position.y, m.pose.position.z], p)
        o = m.pose.orientation
        assert abs(o.x**2 + o.y**2 + o.z**2 + o.w**2 - 1.0) < 1e-12
    times = [t for t, _ in states]
    assert times == sorted(times)

    run_mcap = tmp_path / "run.mcap"
    report = json.loads(
        sim_arm(
            "run", "--in-process", "--from-csv", str(demo_csv), "--start-index", "2",
            "--offset-deg", "3", "--json", "--mcap", str(run_mcap),
        )
    )["report"]
    profile, channels, messages = read(run_mcap)
    assert profile == "ros2"
    assert set(channels) == {
        "/demonstration/joint_states",
        "/demonstration/tool_pose",
        "/followed/joint_states",
        "/followed/tool_pose",
        "/prediction/joint_states",
    }
    for topic, (schema, encoding, message_encoding) in channels.items():
        assert schema == (POSE_STAMPED if topic.endswith("tool_pose") else JOINT_STATE)
        assert (encoding, message_encoding) == ("ros2msg", "cdr")
    assert len(messages["/demonstration/joint_states"]) == len(rows)
    followed = messages["/followed/joint_states"]
    assert len(followed) == len(report["followed"]) == len(messages["/followed/tool_pose"])
    for (_, m), q in zip(followed, report["followed"]):
        close(list(m.position), [math.radians(v) for v in q])
    for (_, m), p in zip(messages["/followed/tool_pose"], report["followed_tcp_m"]):
        close([m.pose.position.x, m.pose.position.y, m.pose.position.z], p)
    predictions = messages["/prediction/joint_states"]
    assert len(predictions) == len(report["trace"])
    for (_, m), step in zip(predictions, report["trace"]):
        want = [] if step["predicted"] is None else [math.radians(v) for v in step["predicted"]]
        close(list(m.position), want)
        flags = dict(zip(FLAGS, m.effort))
        for flag in ("error", "skip", "jump", "fell_back"):
            assert flags[flag] == float(step[flag]), (flag, step)
        assert flags["neighbours"] == step["neighbours"]
        assert flags["current_index"] == step["current_index"]
        pi = step["predicted_index"]
        assert flags["predicted_index"] == (-1 if pi is None else pi)
