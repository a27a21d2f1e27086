"""rosbag2 recordings in (issue 24): bags written at test time by `rosbags` (a real rosbag2
writer, no ROS install), in both storages, learnt by `sim-arm learn --from-bag` into a real
sdmd and followed by `sim-arm run --from-bag`."""

import csv
import subprocess
from pathlib import Path

import numpy as np
import pytest

# .ci/python installs rosbags into the venv it makes.
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

import sdm

from conftest import binary, seven_joint_urdf

TS = get_typestore(Stores.ROS2_HUMBLE)
JOINT_STATE = "sensor_msgs/msg/JointState"
PA10 = ["S1", "S2", "E1", "E2", "W1", "W2"]


def recorded_takes(tmp: Path):
    """Two takes of task C as sim-arm records them at 100 Hz, 3° apart: each a list of six
    joint angles (degrees)."""
    out = tmp / "c.csv"
    subprocess.run([binary("sim-arm"), "record", "--task", "C", "--rate-hz", "100", "--demos", "2",
                    "--variation", "3", "--csv", str(out)], check=True, capture_output=True)
    takes = {}
    with open(out) as f:
        for r in csv.DictReader(f):
            takes.setdefault(r["seq_id"], []).append([float(r[f"j{k}"]) for k in range(1, 7)])
    return list(takes.values())


def one_take(take):
    """(seconds, joints): a rest, the take, a rest."""
    points, t = [], 0.0
    for q in [take[0]] * 10 + take + [take[-1]] * 10:
        points.append((t, q))
        t += 0.01 if 10 <= len(points) <= len(take) + 10 else 0.1
    return points


def timeline(take):
    """(seconds, joints) of one bag: a rest, the take, a 2 s rest, the take backwards, a rest.
    Two demonstrations, split where the arm rests."""
    points, t = [], 0.0

    def rest(q, seconds):
        nonlocal t
        for _ in range(int(seconds / 0.1)):
            points.append((t, q))
            t += 0.1

    rest(take[0], 1.5)
    for q in take:
        points.append((t, q))
        t += 0.01
    rest(take[-1], 2.0)
    for q in reversed(take):
        points.append((t, q))
        t += 0.01
    rest(take[0], 1.5)
    return points


def joint_state(t, names, degrees):
    sec, nanosec = int(t), int(round((t - int(t)) * 1e9))
    header = TS.types["std_msgs/msg/Header"](
        stamp=TS.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id="")
    return TS.types[JOINT_STATE](
        header=header, name=names, position=np.radians(np.array(degrees, dtype=np.float64)),
        velocity=np.array([], dtype=np.float64), effort=np.array([], dtype=np.float64))


def write_bag(path: Path, points, storage, little_endian=True, joints=PA10, gripper=False):
    """A bag with /joint_states (joint names in reverse order, so that they must be picked by
    name) and an unrelated /chatter topic interleaved; with ``gripper``, a gripper's own
    JointState (its two fingers) on /joint_states too, as a robot driver beside a gripper
    driver publishes."""
    names = list(reversed(joints))
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=8, storage_plugin=plugin) as w:
        joints = w.add_connection("/joint_states", JOINT_STATE, typestore=TS)
        chatter = w.add_connection("/chatter", "std_msgs/msg/String", typestore=TS)
        for k, (t, q) in enumerate(points):
            t_ns = int(round(t * 1e9)) + 1
            msg = joint_state(t, names, list(reversed(q)))
            w.write(joints, t_ns, bytes(TS.serialize_cdr(msg, JOINT_STATE, little_endian=little_endian)))
            if gripper and k % 3 == 0:
                fingers = joint_state(t, ["finger_joint1", "finger_joint2"], [1.0, 1.0])
                w.write(joints, t_ns + 1, bytes(TS.serialize_cdr(fingers, JOINT_STATE)))
            if k % 25 == 0:
                text = TS.types["std_msgs/msg/String"](data=f"tick {k}")
                w.write(chatter, t_ns, bytes(TS.serialize_cdr(text, "std_msgs/msg/String")))
    return path


@pytest.fixture(scope="module")
def takes(tmp_path_factory):
    return recorded_takes(tmp_path_factory.mktemp("takes"))


@pytest.fixture
def take(takes):
    return takes[0]


def sim_arm(*args):
    return subprocess.run([binary("sim-arm"), *args], capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("storage,little", [("mcap", True), ("sqlite3", True), ("mcap", False)],
                         ids=["mcap", "sqlite3", "mcap-big-endian"])
def test_learn_and_follow_from_bags(daemon, takes, tmp_path, storage, little):
    """One bag per take, both learnt; the run from the first take's start follows it to its
    end."""
    bags = [write_bag(tmp_path / f"bag{k}", one_take(t), storage, little_endian=little)
            for k, t in enumerate(takes)]
    memory = f"bag{storage[:4]}{int(little)}"
    args = [a for b in bags for a in ("--from-bag", str(b))]
    learnt = sim_arm("learn", *args, "--domain", daemon.domain, "--memory", memory)
    assert learnt.returncode == 0, learnt.stderr
    said = learnt.stdout + learnt.stderr
    assert "bag0 (take 1 of 1) as seq_id 1" in said and "bag1 (take 1 of 1) as seq_id 2" in said, said
    with sdm.Client(domain=daemon.domain, memory=memory, timeout=10.0) as c:
        assert c.stats()["writes"] > 0
    followed = sim_arm("run", *args, "--domain", daemon.domain, "--memory", memory, "--max-steps", "2000")
    out = followed.stdout + followed.stderr
    assert followed.returncode == 0, out
    assert "end reached" in out and "NOT reached" not in out, out


def test_several_demonstrations_in_one_bag_are_split_at_rests(daemon, take, tmp_path):
    bag = write_bag(tmp_path / "bag", timeline(take), "mcap")
    learnt = sim_arm("learn", "--from-bag", str(bag), "--domain", daemon.domain, "--memory", "split")
    said = learnt.stdout + learnt.stderr
    assert learnt.returncode == 0, said
    assert "take 1 of 2" in said and "take 2 of 2" in said, said
    # A rest shorter than the setting is no split: with --rest-s 3 the 2 s rest stays inside.
    learnt = sim_arm("learn", "--from-bag", str(bag), "--rest-s", "3", "--domain", daemon.domain,
                     "--memory", "unsplit")
    said = learnt.stdout + learnt.stderr
    assert learnt.returncode == 0, said
    assert "take 1 of 1" in said, said


def test_a_bag_file_alone_is_read_as_a_bag(daemon, take, tmp_path):
    bag = write_bag(tmp_path / "bag", timeline(take), "mcap")
    (data,) = bag.glob("*.mcap")
    learnt = sim_arm("learn", "--from-bag", str(data), "--domain", daemon.domain, "--memory", "single")
    assert learnt.returncode == 0, learnt.stderr


def test_bad_bags_are_clear_errors_not_panics(daemon, take, tmp_path):
    bag = write_bag(tmp_path / "bag", timeline(take), "mcap")
    (data,) = bag.glob("*.mcap")
    cases = {
        "missing joint": (["--from-bag", str(bag), "--joints", "S1,S2,E1,E2,W1,XX"], "has no joint XX"),
        "wrong type": (["--from-bag", str(bag), "--topic", "/chatter"], "carries std_msgs/msg/String"),
        "no topic": (["--from-bag", str(bag), "--topic", "/nothere"], "no topic /nothere"),
    }
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(data.read_bytes()[: data.stat().st_size * 6 // 10])
    cases["truncated"] = (["--from-bag", str(truncated)], "corrupt or truncated MCAP")
    garbage = tmp_path / "garbage.db3"
    garbage.write_bytes(b"not a database" * 100)
    cases["not sqlite"] = (["--from-bag", str(garbage)], "not a readable rosbag2 SQLite3 file")
    errors = {}
    for case, (args, needle) in cases.items():
        r = sim_arm("learn", *args, "--domain", daemon.domain, "--memory", "bad")
        assert r.returncode == 2, (case, r.returncode, r.stderr)
        assert needle in r.stderr, (case, r.stderr)
        assert "panicked" not in r.stderr, (case, r.stderr)
        errors[case] = r.stderr
    # The errors say where: the byte offset of the message's record, or of the chunk that
    # holds it (opcode 0x05 and 0x06 of the MCAP spec), or the record that could not be read.
    import re
    found = re.search(r"\((at byte|in the chunk at byte) (\d+)\)", errors["missing joint"])
    assert found, errors["missing joint"]
    opcode = data.read_bytes()[int(found.group(2))]
    assert opcode == (0x05 if found.group(1) == "at byte" else 0x06), (found.group(0), opcode)
    found = re.search(r"corrupt or truncated MCAP at byte (\d+)", errors["truncated"])
    assert found and int(found.group(1)) < truncated.stat().st_size, errors["truncated"]
    # In SQLite3, the row of the messages table.
    db = write_bag(tmp_path / "dbbag", timeline(take), "sqlite3")
    r = sim_arm("learn", "--from-bag", str(db), "--joints", "S1,S2,E1,E2,W1,XX",
                "--domain", daemon.domain, "--memory", "bad")
    assert r.returncode == 2 and re.search(r"message 0 of /joint_states \(row \d+ of messages\)", r.stderr), r.stderr


@pytest.mark.parametrize("storage,little", [("mcap", True), ("sqlite3", True), ("mcap", False)],
                         ids=["mcap", "sqlite3", "mcap-big-endian"])
def test_read_bag_splits_as_sim_arm_does_and_its_takes_teach_a_memory(daemon, take, tmp_path, storage, little):
    bag = write_bag(tmp_path / "bag", timeline(take), storage, little_endian=little)
    takes = sdm.read_bag(bag, PA10)
    assert len(takes) == 2
    learnt = sim_arm("learn", "--from-bag", str(bag), "--domain", daemon.domain, "--memory", "rust")
    said = learnt.stdout + learnt.stderr
    assert f"learned {sum(len(t) for t in takes)} samples" in said, said
    # The joints come back as recorded, in the arm's order, in degrees.
    assert takes[0][-1][1] == pytest.approx(take[-1], abs=1e-9)
    assert takes[1][-1][1] == pytest.approx(take[0], abs=1e-9)
    assert takes[0][0][0] == 0.0 and takes[0][-1][0] > 1.0
    with sdm.Client(domain=daemon.domain, timeout=10.0) as c:
        for seq_id, t in enumerate(takes, start=1):
            for i, (_, q) in enumerate(t):
                c.stream(seq_id, i, q, last=(i == len(t) - 1))
        assert c.flush()["writes"] > 0


def test_a_grippers_joint_states_on_the_same_topic_are_skipped(daemon, take, tmp_path):
    """A gripper's JointState messages on /joint_states name none of the arm's joints: they
    are skipped, by sim-arm and by read_bag, and the takes are those of the bag without
    them."""
    plain = sdm.read_bag(write_bag(tmp_path / "plain", timeline(take), "mcap"), PA10)
    bag = write_bag(tmp_path / "gripper", timeline(take), "mcap", gripper=True)
    assert sdm.read_bag(bag, PA10) == plain
    learnt = sim_arm("learn", "--from-bag", str(bag), "--domain", daemon.domain, "--memory", "grip")
    said = learnt.stdout + learnt.stderr
    assert learnt.returncode == 0, said
    assert f"learned {sum(len(t) for t in plain)} samples" in said, said
    # A message that names some of the joints but not all is still an error.
    with pytest.raises(sdm.InvalidInputError, match="has no joint XX"):
        sdm.read_bag(bag, PA10[:5] + ["XX"])


def test_read_bag_errors_are_invalid_input(take, tmp_path):
    bag = write_bag(tmp_path / "bag", timeline(take), "mcap")
    # The same reader as sim-arm's: the message's place in the file.
    with pytest.raises(sdm.InvalidInputError, match=r"message 0 of /joint_states \((in the chunk )?at byte \d+\) has no joint XX"):
        sdm.read_bag(bag, PA10[:5] + ["XX"])
    with pytest.raises(sdm.InvalidInputError, match="expected a list of str, got a str"):
        sdm.read_bag(bag, "S1")
    with pytest.raises(sdm.InvalidInputError, match="rest_s = -1 is not a non-negative number"):
        sdm.read_bag(bag, PA10, rest_s=-1.0)
    with pytest.raises(sdm.InvalidInputError, match="prismatic names XX"):
        sdm.read_bag(bag, PA10, prismatic=["XX"])
    with pytest.raises(sdm.InvalidInputError, match="name at least one"):
        sdm.read_bag(bag, [])
    with pytest.raises(sdm.InvalidInputError, match="carries std_msgs/msg/String"):
        sdm.read_bag(bag, PA10, topic="/chatter")
    with pytest.raises(sdm.InvalidInputError, match="no topic /nothere"):
        sdm.read_bag(bag, PA10, topic="/nothere")
    (data,) = bag.glob("*.mcap")
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(data.read_bytes()[: data.stat().st_size * 6 // 10])
    with pytest.raises(sdm.InvalidInputError, match=r"corrupt or truncated MCAP at byte \d+"):
        sdm.read_bag(truncated, PA10)
    db = write_bag(tmp_path / "dbbag", timeline(take), "sqlite3")
    with pytest.raises(sdm.InvalidInputError, match=r"message 0 of /joint_states \(row \d+ of messages\) has no joint XX"):
        sdm.read_bag(db, PA10[:5] + ["XX"])


SEVEN = [f"a{k}" for k in range(1, 8)]  # the joints of seven_joint_urdf


def test_a_seven_joint_arm_learns_from_a_bag_and_follows(daemon, tmp_path):
    """DESIGN §16: a 7-joint URDF arm, its takes recorded in a bag, learnt into a memory of
    seven joints and followed from a perturbed start to the end."""
    urdf = seven_joint_urdf(tmp_path / "seven.urdf")
    start = np.array([-40.0, 10.0, 20.0, -30.0, 15.0, 40.0, -10.0])
    goal = np.array([35.0, 55.0, -25.0, 40.0, -20.0, -15.0, 30.0])
    bags = []
    for k, shift in enumerate([0.0, 3.0]):
        take = []
        for i in range(120):
            s = i / 119
            p = s ** 3 * (10 - 15 * s + 6 * s * s)
            signs = np.array([1 if j % 2 == 0 else -1 for j in range(7)])
            take.append(list(start + p * (goal - start) + shift * (1 - p) * signs))
        bags.append(write_bag(tmp_path / f"seven{k}", one_take(take), "mcap", joints=SEVEN))
    args = [a for b in bags for a in ("--from-bag", str(b))]
    learnt = sim_arm("learn", "--arm", str(urdf), *args, "--domain", daemon.domain,
                     "--memory", "bag7")
    assert learnt.returncode == 0, learnt.stderr
    with sdm.Client(domain=daemon.domain, memory="bag7", timeout=10.0) as c:
        assert c.settings["joints"] == 7
        assert c.stats()["writes"] > 0
    followed = sim_arm("run", "--arm", str(urdf), *args, "--domain", daemon.domain,
                       "--memory", "bag7", "--start-index", "3", "--offset-deg", "2")
    out = followed.stdout + followed.stderr
    assert followed.returncode == 0, out
    assert "end reached" in out and "NOT reached" not in out, out
