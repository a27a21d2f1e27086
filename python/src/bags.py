"""sdm.read_bag: demonstrations from a rosbag2 recording, for streaming into a memory.

The same reading as ``sim-arm learn --from-bag`` (README, "rosbag2 in"): the
sensor_msgs/msg/JointState messages of one topic, MCAP or SQLite3, joints picked by name,
radians to degrees (metres to millimetres for the joints named in ``prismatic``), split where
the arm rests. It needs the ``rosbags`` package (``pip install rosbags``), which reads both
storages and both CDR byte orders without a ROS installation.
"""

import math

JOINT_STATE = "sensor_msgs/msg/JointState"


def read_bag(path, joints, *, topic="/joint_states", rest_s=1.0, rest_band=0.05, prismatic=()):
    """The demonstrations of the bag at ``path`` (a rosbag2 directory or one data file).

    Args:
        path: the bag directory (with metadata.yaml) or a single ``.mcap`` / ``.db3`` file.
        joints: the bag's names of the arm's joints, in the arm's order.
        topic: the JointState topic.
        rest_s: a rest longer than this (seconds) separates two demonstrations.
        rest_band: the arm rests while every joint stays within this (degrees or mm).
        prismatic: names among ``joints`` whose positions are metres (given in mm).

    Returns:
        A list of takes, each a list of ``(t_s, [q1, …])``: seconds from the take's start and
        the joints in degrees (mm for prismatic ones), in order.

    Raises:
        sdm.InvalidInputError: no such topic, another message type on it, a missing joint,
            a corrupt file, or rosbags not installed.
    """
    from sdm import InvalidInputError

    try:
        from rosbags.highlevel import AnyReader
    except ImportError as e:
        raise InvalidInputError("sdm.read_bag needs the rosbags package: pip install rosbags") from e
    from pathlib import Path

    joints = list(joints)
    prismatic = set(prismatic)
    points = []
    try:
        with AnyReader([Path(path)]) as reader:
            found = [c for c in reader.connections if c.topic == topic]
            if not found:
                topics = sorted({c.topic for c in reader.connections})
                raise InvalidInputError(f"{path}: no topic {topic} (topics: {', '.join(topics)})")
            for c in found:
                if c.msgtype != JOINT_STATE:
                    raise InvalidInputError(f"{path}: topic {topic} carries {c.msgtype}, not {JOINT_STATE}")
            for n, (connection, t_ns, raw) in enumerate(reader.messages(connections=found)):
                m = reader.deserialize(raw, connection.msgtype)
                names = list(m.name)
                q = []
                for j in joints:
                    if j not in names:
                        raise InvalidInputError(
                            f"{path}: message {n} of {topic} (logged at {t_ns} ns) has no joint {j} "
                            f"(it has: {', '.join(names)})")
                    v = float(m.position[names.index(j)])
                    q.append(v * 1000.0 if j in prismatic else math.degrees(v))
                stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
                points.append(((stamp if stamp > 0 else t_ns) * 1e-9, q))
    except InvalidInputError:
        raise
    except Exception as e:  # rosbags raises its own errors for corrupt or unknown files
        raise InvalidInputError(f"{path}: not a readable rosbag2 recording: {e}") from e
    points.sort(key=lambda p: p[0])
    return [[(t - take[0][0], q) for t, q in take] for take in _split(points, rest_s, rest_band)]


def _split(points, rest_s, band):
    def near(a, b):
        return all(abs(x - y) <= band for x, y in zip(a, b))

    rests, start = [], 0
    for i in range(1, len(points) + 1):
        if i == len(points) or not near(points[start][1], points[i][1]):
            if points[i - 1][0] - points[start][0] >= rest_s:
                rests.append((start, i - 1))
            start = i
    takes, frm = [], 0
    for s, e in rests:
        if s > frm:
            takes.append(points[frm:s + 1])
        frm = e
    if frm + 1 < len(points):
        takes.append(points[frm:])
    return [t for t in takes if len(t) >= 2 and any(not near(q, t[0][1]) for _, q in t)]
