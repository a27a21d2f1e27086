#!/usr/bin/env python3
"""Teach a simulated PA10-6C in MuJoCo by demonstration through sdmd, then let the memory
drive it from a perturbed start.

1. A PA10-6C model is written as MJCF from its DH table and joint limits (the same table as
   sim-arm/arms/pa10-6c.toml): primitive geoms, plausible masses, position servos on every
   joint, the implicit-fast integrator with armature, 1 kHz simulation rate.
2. Demonstration: the servos follow a minimum-jerk path through a few waypoints (reach above a
   table, lower, push sideways, lift and park, rest). The simulated arm's measured joints and
   its tool pose are recorded at 1 kHz; a state is streamed to the daemon whenever the arm
   has moved --step-deg since the last streamed one (and a few during the final rest).
3. Following: the arm starts --offset-deg away from the demonstration's start. At every
   control tick (--tick-ms) the memory is asked where to go from the arm's measured joints,
   and the servo targets ramp there until the next tick.
4. Printed: tracking error against the demonstrated path (joints and tool position), the
   paper's error count (predictions that do not move forward along the demonstration), and
   whether the arm reached the end. With matplotlib present, a plot of demonstrated vs
   followed joints and tool path is written.

Run a daemon first (``sdmd --domain demo --data-dir /tmp/sdm-demo``), then
``python mujoco_follow.py --domain demo``. Headless: nothing is rendered.

``--arm robot.urdf`` simulates your own arm instead: MuJoCo reads the URDF (links without an
inertial get a small mass; meshes must be where the URDF says), the example adds a position
servo on each of its revolute joints (1 to 8: the memory is created with the arm's count),
gravity compensation and a tool site on the last moving link, and plans its waypoints inside
the joint limits.
"""

import argparse
import json
import math
import sys
from typing import List, Optional, Sequence

import mujoco
import numpy as np

import sdm

#: Standard DH rows of the PA10-6C (T_i = Rz(q_i + offset)·Tz(d)·Tx(a)·Rx(alpha)), the joint
#: limits, and for the model: each link's mass and the radius of its primitive geoms.
#: name, theta offset (deg), d (m), a (m), alpha (deg), min (deg), max (deg), mass (kg), radius (m)
DH = [
    ("S1", 90.0, 0.317, 0.000, 90.0, -177.0, 177.0, 10.0, 0.085),
    ("S2", 90.0, 0.000, 0.450, 0.0, -91.0, 91.0, 8.0, 0.070),
    ("E1", 90.0, 0.000, 0.000, 90.0, -137.0, 137.0, 3.5, 0.065),
    ("E2", 0.0, 0.480, 0.000, -90.0, -255.0, 255.0, 4.0, 0.055),
    ("W1", 0.0, 0.000, 0.000, 90.0, -165.0, 165.0, 1.5, 0.045),
    ("W2", 0.0, 0.070, 0.000, 0.0, -255.0, 255.0, 0.6, 0.040),
]
#: The tool frame is DH frame 6 turned by Rz(+90°), so that at zero it is aligned with the base.
TOOL_YAW_DEG = 90.0
#: Position servo gains (N·m/rad, N·m·s/rad) and rotor armature (kg·m²): stiff enough that
#: gravity sags the heavy joints by well under a degree.
KP = [3000.0, 3000.0, 1500.0, 300.0, 300.0, 100.0]
KV = [120.0, 120.0, 60.0, 12.0, 12.0, 4.0]
ARMATURE = [0.5, 0.5, 0.3, 0.05, 0.05, 0.02]
TIMESTEP_S = 0.001

#: Demonstration waypoints in degrees: above the table, reach forward and down to an object,
#: push it sideways along the table, lift away and park. The path turns gently: where it
#: doubles back within the radius, a one-fold memory averages both legs (issue 10's k-fold
#: memory is the cure), which is not what this example is about.
WAYPOINTS = [
    (0.0, 20.0, 80.0, 0.0, 60.0, 0.0),
    (30.0, 45.0, 85.0, 10.0, 45.0, 20.0),
    (-25.0, 55.0, 80.0, -10.0, 40.0, -20.0),
    (-45.0, 30.0, 70.0, -10.0, 60.0, -20.0),
]


def _rz(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rx(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _quat(r: np.ndarray) -> str:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, r.reshape(-1))
    return " ".join(f"{v:.12g}" for v in q)


def _vec(v: Sequence[float]) -> str:
    return " ".join(f"{x:.12g}" for x in v)


def mjcf() -> str:
    """The PA10-6C as MJCF, one body per DH row.

    Body i sits at DH frame i−1 and turns about its z axis (joint i). What it carries up to
    frame i is fixed in it: Rz(offset_i)·Tz(d_i)·Tx(a_i)·Rx(alpha_i), which is where body
    i+1 is placed. Each link is a capsule from its joint to the next, plus a cylinder housing
    the joint's motor; its mass is spread over them.
    """
    xml: List[str] = []
    depth = 2
    for i, (name, offset, d, a, alpha, lo, hi, mass, radius) in enumerate(DH):
        rot = _rz(offset) @ _rx(alpha)
        end = _rz(offset) @ np.array([a, 0.0, d])
        link = np.linalg.norm(end)
        pad = "  " * depth
        xml.append(
            f'{pad}<joint name="j{i + 1}" axis="0 0 1" range="{math.radians(lo):.12g} '
            f'{math.radians(hi):.12g}" armature="{ARMATURE[i]}" damping="0.5"/>'
        )
        housing = 0.4 if link > 0 else 1.0
        xml.append(
            f'{pad}<geom type="cylinder" size="{radius:.4g} {radius:.4g}" '
            f'mass="{mass * housing:.4g}" rgba="0.9 0.9 0.92 1"/>'
        )
        if link > 0:
            xml.append(
                f'{pad}<geom type="capsule" fromto="0 0 0 {_vec(end)}" size="{radius * 0.8:.4g}" '
                f'mass="{mass * (1 - housing):.4g}" rgba="0.2 0.4 0.8 1"/>'
            )
        if i + 1 < len(DH):
            xml.append(f'{pad}<body name="{DH[i + 1][0]}" pos="{_vec(end)}" quat="{_quat(rot)}" '
                       'gravcomp="1">')
            depth += 1
        else:
            tool = rot @ _rz(TOOL_YAW_DEG)
            xml.append(f'{pad}<site name="tcp" pos="{_vec(end)}" quat="{_quat(tool)}" size="0.01"/>')
    for _ in range(depth - 2):
        depth -= 1
        xml.append("  " * depth + "</body>")
    actuators = "\n".join(
        f'    <position name="a{i + 1}" joint="j{i + 1}" kp="{KP[i]}" kv="{KV[i]}" '
        f'ctrlrange="{math.radians(row[5]):.12g} {math.radians(row[6]):.12g}"/>'
        for i, row in enumerate(DH)
    )
    body = "\n".join(xml)
    return f"""<mujoco model="PA10-6C">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{TIMESTEP_S}" integrator="implicitfast" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.01" rgba="0.8 0.8 0.8 1"/>
    <geom name="table" type="box" pos="0 -0.65 0.1" size="0.4 0.3 0.1" rgba="0.6 0.45 0.3 1"/>
    <body name="S1" gravcomp="1">
{body}
    </body>
  </worldbody>
  <actuator>
{actuators}
  </actuator>
</mujoco>
"""


def rpy_deg(xmat: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw in degrees with R = Rz(yaw)·Ry(pitch)·Rx(roll)."""
    r = xmat.reshape(3, 3)
    pitch = -math.asin(max(-1.0, min(1.0, r[2, 0])))
    roll = math.atan2(r[2, 1], r[2, 2])
    yaw = math.atan2(r[1, 0], r[0, 0])
    return np.degrees([roll, pitch, yaw])


#: A URDF arm's servos (N·m/rad, N·m·s/rad), rotor armature (kg·m²) and the mass (kg) and
#: inertia (kg·m²) given to links that have none: one setting for any arm, stiff and damped
#: enough with gravity compensated.
URDF_KP, URDF_KV, URDF_ARMATURE = 2000.0, 80.0, 0.3
URDF_MIN_MASS, URDF_MIN_INERTIA = 0.5, 0.01
#: Waypoints of a URDF arm, as fractions of each joint's half range about the middle of its
#: limits (at most 40° either way): four poses that turn every joint, as WAYPOINTS do.
URDF_WAYPOINTS = [
    (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    (0.35, 0.25, 0.2, 0.3, -0.25, 0.3),
    (-0.3, 0.4, 0.1, -0.3, -0.35, -0.3),
    (-0.5, 0.15, -0.1, -0.3, 0.1, -0.3),
]


class ArmError(Exception):
    """The URDF cannot be simulated by this example."""


def urdf_model(path: str) -> mujoco.MjModel:
    """A URDF arm as the example simulates it (see the module docs)."""
    spec = mujoco.MjSpec.from_file(path)
    spec.compiler.boundmass = URDF_MIN_MASS
    spec.compiler.boundinertia = URDF_MIN_INERTIA
    spec.option.timestep = TIMESTEP_S
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    joints = [j for j in spec.joints if j.type == mujoco.mjtJoint.mjJNT_HINGE]
    others = [j.name for j in spec.joints if j.type != mujoco.mjtJoint.mjJNT_HINGE]
    if others or not 1 <= len(joints) <= sdm.MAX_JOINTS:
        raise ArmError(f"{path}: the example drives 1 to {sdm.MAX_JOINTS} revolute joints; "
                       f"this arm has {len(joints)} revolute and {len(others)} other joint(s)")
    for body in spec.bodies:
        body.gravcomp = 1.0
    for j in joints:
        j.armature = URDF_ARMATURE
        # MuJoCo 4 takes damping as (linear, and two higher orders).
        j.damping = [0.5, 0.0, 0.0]
        a = spec.add_actuator(name=f"a_{j.name}", target=j.name,
                              trntype=mujoco.mjtTrn.mjTRN_JOINT)
        a.set_to_position(kp=URDF_KP, kv=URDF_KV)
        if j.range[0] < j.range[1]:
            a.ctrlrange = j.range
            a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    # The tool: the end of the chain past the last joint (fixed links such as a flange, which
    # MuJoCo fuses into the moving link, keeping the site where the chain ends), as sim-arm
    # takes it; where it branches (fingers), the link the last joint moves.
    tip = [b for b in spec.bodies if any(j.name == joints[-1].name for j in b.joints)][0]
    while len(tip.bodies) == 1 and not tip.bodies[0].joints:
        tip = tip.bodies[0]
    tip.add_site(name="tcp", size=[0.01, 0.01, 0.01])
    return spec.compile()


def urdf_waypoints(model: mujoco.MjModel) -> List[Sequence[float]]:
    """URDF_WAYPOINTS in degrees inside this arm's limits."""
    lo, hi = np.degrees(model.jnt_range[:, 0]), np.degrees(model.jnt_range[:, 1])
    # A continuous joint has no range: ±180°.
    free = lo >= hi
    lo[free], hi[free] = -180.0, 180.0
    mid, half = (lo + hi) / 2, np.minimum((hi - lo) / 2, 40.0)
    # The six fractions repeat over an arm of more joints, and the first ones serve fewer.
    n = len(lo)
    return [tuple(mid + half * np.array([f[j % len(f)] for j in range(n)]))
            for f in URDF_WAYPOINTS]


class Arm:
    """The simulated arm: joints and servo targets in degrees, the tool pose as sdm has it."""

    def __init__(self, urdf: Optional[str] = None) -> None:
        if urdf is None:
            self.model = mujoco.MjModel.from_xml_string(mjcf())
            self.waypoints = WAYPOINTS
        else:
            self.model = urdf_model(urdf)
            self.waypoints = urdf_waypoints(self.model)
        self.data = mujoco.MjData(self.model)
        self.tcp = self.model.site("tcp").id

    def reset(self, joints_deg: Sequence[float]) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = np.radians(joints_deg)
        self.data.ctrl[:] = self.data.qpos
        mujoco.mj_forward(self.model, self.data)

    def step(self, target_deg: np.ndarray) -> None:
        self.data.ctrl[:] = np.radians(target_deg)
        mujoco.mj_step(self.model, self.data)

    def joints(self) -> np.ndarray:
        return np.degrees(self.data.qpos)

    def pose(self) -> np.ndarray:
        """x, y, z (m), roll, pitch, yaw (°) of the tool frame."""
        xyz = self.data.site_xpos[self.tcp]
        return np.concatenate([xyz, rpy_deg(self.data.site_xmat[self.tcp])])

    def pose_at(self, joints_deg: Sequence[float]) -> np.ndarray:
        """Forward kinematics only (no dynamics): the tool pose at these joints."""
        self.data.qpos[:] = np.radians(joints_deg)
        mujoco.mj_kinematics(self.model, self.data)
        return self.pose()


def reference(duration_s: float, rest_s: float, waypoints=WAYPOINTS) -> np.ndarray:
    """A smooth path through `waypoints` (Catmull-Rom in joint space) timed by one
    minimum-jerk profile, so the arm starts and ends at rest and never stops in between;
    then a rest at the end. One row (degrees) per 1 kHz step."""
    points = np.array(waypoints)
    tangents = np.gradient(points, axis=0)
    steps = max(2, round(duration_s / TIMESTEP_S))
    tau = np.arange(steps + 1) / steps
    u = (10 * tau**3 - 15 * tau**4 + 6 * tau**5) * (len(points) - 1)
    seg = np.minimum(u.astype(int), len(points) - 2)
    t = (u - seg)[:, None]
    h00, h10 = 2 * t**3 - 3 * t**2 + 1, t**3 - 2 * t**2 + t
    h01, h11 = -2 * t**3 + 3 * t**2, t**3 - t**2
    path = (h00 * points[seg] + h10 * tangents[seg] + h01 * points[seg + 1]
            + h11 * tangents[seg + 1])
    rest = np.tile(points[-1], (max(1, round(rest_s / TIMESTEP_S)), 1))
    return np.vstack([path, rest])


def record(arm: Arm, ref: np.ndarray):
    """Drives the servos along `ref` at 1 kHz; returns the measured joints and poses."""
    arm.reset(ref[0])
    for _ in range(500):  # settle against gravity at the start
        arm.step(ref[0])
    joints, poses = [], []
    for target in ref:
        arm.step(target)
        joints.append(arm.joints())
        poses.append(arm.pose())
    return np.array(joints), np.array(poses)


def keyframes(joints: np.ndarray, step_deg: float, rest_from: int, rest_gap_s: float):
    """Which 1 kHz samples to stream: while the arm moves, one whenever it has moved
    `step_deg` since the last one; during the final rest (from sample `rest_from`), one every
    `rest_gap_s`, so that the memory learns that the motion ends there.

    Evenly spaced states suit an arithmetic memory: its answer is the mean of the
    neighbours' next states, which lags wherever states crowd (slow phases sampled by time).
    """
    chosen = [0]
    gap = max(1, round(rest_gap_s / TIMESTEP_S))
    for k in range(1, len(joints)):
        if k >= rest_from:
            if k - chosen[-1] >= gap:
                chosen.append(k)
        elif np.linalg.norm(joints[k] - joints[chosen[-1]]) >= step_deg:
            chosen.append(k)
    return np.array(chosen)


def nearest(path: np.ndarray, points: np.ndarray) -> np.ndarray:
    """For each point, the index of the closest row of `path` (Euclidean)."""
    d = ((points[:, None, :] - path[None, :, :]) ** 2).sum(axis=2)
    return d.argmin(axis=1)


def follow(arm: Arm, client: sdm.Client, start: np.ndarray, every: int, max_ticks: int):
    """Closed loop: one prediction per `every` steps from the measured joints; the servo
    targets ramp from the previous prediction to the new one over the tick. Ends when the
    memory has brought the arm to rest (ten answers in a row within 0.02°) or after
    `max_ticks`."""
    arm.reset(start)
    target = start.copy()
    joints, poses, queries, answers, indices = [], [], [], [], []
    still = 0
    for _ in range(max_ticks):
        here = arm.joints()
        p = client.predict(here, mean_distance=False)
        if p.joints is None:
            break
        queries.append(here)
        answers.append(np.array(p.joints))
        indices.append(p.index)
        previous, target = target, np.array(p.joints)
        for k in range(1, every + 1):
            arm.step(previous + (target - previous) * (k / every))
            joints.append(arm.joints())
            poses.append(arm.pose())
        still = still + 1 if np.linalg.norm(target - previous) < 0.02 else 0
        if still >= 10:
            break
    return (np.array(joints), np.array(poses), np.array(queries), np.array(answers),
            indices)


def main(argv: Optional[List[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--domain", default=sdm.DEFAULT_DOMAIN, help="the daemon's domain")
    parser.add_argument("--memory", default="mujoco",
                        help="memory to create for the run (dropped first if it exists)")
    parser.add_argument("--radius", type=float, default=6.0,
                        help="activation radius (deg); with 10 the path's closest passes "
                             "(about 10 deg apart) fall into one neighbourhood")
    parser.add_argument("--duration-s", type=float, default=6.0,
                        help="duration of the demonstrated motion")
    parser.add_argument("--step-deg", type=float, default=2.0,
                        help="stream a demonstrated state whenever the arm moved this far")
    parser.add_argument("--tick-ms", type=float, default=50.0,
                        help="control period of the follower: one prediction per tick")
    parser.add_argument("--offset-deg", type=float, default=6.0,
                        help="distance of the perturbed start from the demonstrated one")
    parser.add_argument("--seed", type=int, default=1, help="direction of the perturbation")
    parser.add_argument("--end-tolerance-mm", type=float, default=10.0,
                        help="how close the tool must come to the demonstrated end")
    parser.add_argument("--plot", default="mujoco_follow.png",
                        help="plot file, written when matplotlib is installed")
    parser.add_argument("--no-plot", action="store_true", help="write no plot")
    parser.add_argument("--keep", action="store_true", help="keep the memory afterwards")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument("--arm", metavar="ROBOT.urdf",
                        help="simulate this URDF arm (1 to 8 revolute joints) instead of the PA10-6C")
    args = parser.parse_args(argv)

    try:
        arm = Arm(args.arm)
    except (ArmError, ValueError) as e:
        print(f"mujoco_follow: {e}", file=sys.stderr)
        return 2
    every = max(1, round(args.tick_ms / 1000 / TIMESTEP_S))
    rest_from = round(args.duration_s / TIMESTEP_S) + 1
    demo_joints, demo_poses = record(arm, reference(args.duration_s, rest_s=2.0,
                                                    waypoints=arm.waypoints))
    streamed = keyframes(demo_joints, args.step_deg, rest_from, rest_gap_s=0.2)
    last_index = len(streamed) - 1

    with sdm.Control(domain=args.domain) as control:
        if args.memory in control.list():
            control.drop(args.memory)
        # min_step=0: the example keyframes the demonstration itself (--step-deg, 2° by
        # default), and the daemon's default conditioning (6°) would merge most keyframes.
        control.create(args.memory, mode="arithmetic", radius=args.radius, min_step=0.0,
                       joints=arm.model.njnt)
    try:
        with sdm.Client(domain=args.domain, memory=args.memory, timeout=10.0) as client:
            for i, k in enumerate(streamed):
                client.stream(1, i, demo_joints[k], demo_poses[k], last=(i == last_index))
            taught = client.flush()

            rng = np.random.default_rng(args.seed)
            direction = rng.normal(size=arm.model.njnt)
            start = demo_joints[0] + direction / np.linalg.norm(direction) * args.offset_deg
            max_ticks = 3 * len(streamed)
            joints, poses, queries, answers, indices = follow(arm, client, start, every,
                                                              max_ticks)
    finally:
        if not args.keep:
            with sdm.Control(domain=args.domain) as control:
                control.drop(args.memory)

    # Tracking error: each followed sample against the closest demonstrated one (1 kHz).
    near = nearest(demo_joints, joints[::10])
    joint_err = np.linalg.norm(joints[::10] - demo_joints[near], axis=1)
    near_tcp = nearest(demo_poses[:, :3], poses[::10, :3])
    tcp_err_mm = 1000 * np.linalg.norm(poses[::10, :3] - demo_poses[near_tcp, :3], axis=1)
    # The paper's error: a prediction whose closest demonstrated sample is not after the
    # current state's closest one (stuck or backwards), before the final rest is reached
    # (its states are all alike: there is no "forward" there).
    demo_streamed = demo_joints[streamed]
    rest_index = int(np.argmax(streamed >= rest_from))
    from_idx = nearest(demo_streamed, queries)
    to_idx = nearest(demo_streamed, answers)
    errors = int(np.sum((to_idx <= from_idx) & (from_idx < rest_index)))
    end_mm = 1000 * float(np.linalg.norm(poses[-1, :3] - demo_poses[-1, :3]))
    reached = bool(end_mm <= args.end_tolerance_mm)
    settled = joint_err[len(joint_err) // 5:]
    summary = {
        "demonstration_states": int(len(streamed)),
        "demonstration_steps_1khz": int(len(demo_joints)),
        "memory_locations": taught["locations"],
        "predictions": len(indices),
        "start_offset_deg": float(np.linalg.norm(start - demo_joints[0])),
        "joint_error_mean_deg": float(joint_err.mean()),
        "joint_error_max_deg": float(joint_err.max()),
        "joint_error_max_after_first_fifth_deg": float(settled.max()),
        "tcp_error_mean_mm": float(tcp_err_mm.mean()),
        "tcp_error_max_mm": float(tcp_err_mm.max()),
        "paper_errors": errors,
        "last_index": int(indices[-1]) if indices else None,
        "end_distance_mm": end_mm,
        "reached_end": reached,
    }
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"demonstration: {len(demo_joints)} steps at 1 kHz, {len(streamed)} states "
              f"streamed (every {args.step_deg:g} deg; {taught['locations']} locations)")
        print(f"followed from {summary['start_offset_deg']:.1f} deg off the start: "
              f"{len(indices)} predictions, {errors} errors (not moving forward)")
        print(f"tracking error: joints mean {summary['joint_error_mean_deg']:.2f} deg, "
              f"max {summary['joint_error_max_deg']:.2f} deg; tool mean "
              f"{summary['tcp_error_mean_mm']:.1f} mm, max {summary['tcp_error_max_mm']:.1f} mm")
        print(f"reached the end: {'yes' if reached else 'no'} "
              f"(last sample {summary['last_index']} of {last_index}, "
              f"tool {end_mm:.1f} mm from the demonstrated end)")
    if not args.no_plot:
        plot(args.plot, demo_joints, joints, demo_poses, poses)
    return 0 if reached else 1


def plot(path: str, demo_joints, joints, demo_poses, poses) -> None:
    """Demonstrated vs followed joints over time and the tool path seen from above."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("(matplotlib is not installed: no plot)", file=sys.stderr)
        return
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))

    def travelled(path):
        # The follower keeps its own pace, so both are drawn over the joint-space distance
        # travelled instead of over time.
        steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
        return np.concatenate([[0.0], np.cumsum(steps)])

    s_demo, s_follow = travelled(demo_joints), travelled(joints)
    for j in range(demo_joints.shape[1]):
        line, = axes[0].plot(s_demo, demo_joints[:, j], lw=1, alpha=0.6)
        axes[0].plot(s_follow, joints[:, j], "--", color=line.get_color(), lw=1.5,
                     label=f"j{j + 1}")
    axes[0].set(xlabel="joint-space distance travelled (deg)", ylabel="joint angle (deg)",
                title="demonstrated (solid) vs followed (dashed)")
    axes[0].legend(ncol=3, fontsize=8)
    axes[1].plot(demo_poses[:, 0], demo_poses[:, 1], label="demonstrated")
    axes[1].plot(poses[:, 0], poses[:, 1], "--", label="followed")
    axes[1].set(xlabel="x (m)", ylabel="y (m)", title="tool path from above", aspect="equal")
    axes[1].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print(f"plot: {path}")


if __name__ == "__main__":
    try:
        sys.exit(main())
    except sdm.NoDaemonError as e:
        sys.exit(f"{e}: start one first, e.g. sdmd --domain {e.domain} --data-dir /tmp/sdm-demo")
