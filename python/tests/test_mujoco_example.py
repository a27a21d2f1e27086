"""The MuJoCo example: its PA10-6C is sim-arm's arm, its servos hold, and it follows."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import sdm

from conftest import binary, seven_joint_urdf

mujoco = pytest.importorskip("mujoco")

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
sys.path.insert(0, str(EXAMPLES))
import mujoco_follow  # noqa: E402

CONFIGS = [
    (0.0, 45.0, 90.0, 0.0, 45.0, 0.0),
    (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    (30.0, -20.0, 110.0, 45.0, -60.0, 120.0),
    (-150.0, 80.0, -130.0, -200.0, 150.0, -250.0),
]


def angle_gap(a, b):
    return np.abs((np.asarray(a) - np.asarray(b) + 180.0) % 360.0 - 180.0)


@pytest.mark.parametrize("joints", CONFIGS)
def test_the_mjcf_arm_has_sim_arms_kinematics(joints):
    arm = mujoco_follow.Arm()
    ours = arm.pose_at(joints)
    done = subprocess.run(
        [binary("sim-arm"), "fk", "--joints-deg=" + ",".join(repr(v) for v in joints)],
        capture_output=True,
        text=True,
        check=True,
    )
    theirs = json.loads(done.stdout)
    np.testing.assert_allclose(ours[:3], theirs["xyz_m"], atol=1e-9)
    # Roll and yaw are ill-defined at pitch ±90°; none of these poses is there.
    assert np.all(angle_gap(ours[3:], theirs["rpy_deg"]) < 1e-6), (ours[3:], theirs["rpy_deg"])


def test_the_model_has_limits_masses_and_servos():
    arm = mujoco_follow.Arm()
    m = arm.model
    assert m.nu == 6 and m.njnt == 6
    np.testing.assert_allclose(np.degrees(m.jnt_range), [row[5:7] for row in mujoco_follow.DH])
    assert 20.0 < m.body_mass.sum() < 40.0
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.opt.timestep == pytest.approx(0.001)


def test_the_servos_hold_a_pose():
    arm = mujoco_follow.Arm()
    pose = np.array(CONFIGS[0])
    arm.reset(pose)
    for _ in range(1000):
        arm.step(pose)
    assert np.max(np.abs(arm.joints() - pose)) < 0.1


def test_the_example_follows_its_demonstration(daemon):
    done = subprocess.run(
        [
            sys.executable,
            str(EXAMPLES / "mujoco_follow.py"),
            "--domain",
            daemon.domain,
            "--no-plot",
            "--json",
        ],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    summary = json.loads(done.stdout)
    assert summary["reached_end"] is True
    assert summary["start_offset_deg"] == pytest.approx(6.0)
    assert summary["end_distance_mm"] < 10.0
    assert summary["joint_error_mean_deg"] < 1.0
    assert summary["tcp_error_mean_mm"] < 5.0
    assert summary["paper_errors"] <= 5
    assert summary["demonstration_steps_1khz"] == 8001
    # The example's memory is gone again; the daemon's default one is untouched.
    with sdm.Control(domain=daemon.domain) as control:
        assert control.list() == ["arm"]


PA10_URDF = Path(__file__).resolve().parents[2] / "sim-arm" / "urdf" / "pa10_6c.urdf"


def test_a_urdf_arm_has_sim_arms_kinematics(joints=CONFIGS[2]):
    """--arm robot.urdf: MuJoCo's reading of the PA10-6C URDF puts the tool where sim-arm's
    URDF reader does."""
    arm = mujoco_follow.Arm(str(PA10_URDF))
    pose = arm.pose_at(joints)
    done = subprocess.run(
        [binary("sim-arm"), "fk", "--arm", str(PA10_URDF),
         "--joints-deg=" + ",".join(repr(v) for v in joints)],
        capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    np.testing.assert_allclose(pose[:3], json.loads(done.stdout)["xyz_m"], atol=1e-9)


def test_the_example_follows_with_a_urdf_arm(daemon):
    done = subprocess.run(
        [sys.executable, str(EXAMPLES / "mujoco_follow.py"), "--domain", daemon.domain,
         "--no-plot", "--json", "--arm", str(PA10_URDF)],
        capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    summary = json.loads(done.stdout)
    assert summary["reached_end"] is True
    assert summary["joint_error_mean_deg"] < 1.5
    assert summary["tcp_error_mean_mm"] < 5.0


def test_the_example_follows_with_a_seven_joint_urdf_arm(daemon, tmp_path):
    """DESIGN §16: the memory is created with the arm's seven joints and followed."""
    done = subprocess.run(
        [sys.executable, str(EXAMPLES / "mujoco_follow.py"), "--domain", daemon.domain,
         "--no-plot", "--json", "--arm", str(seven_joint_urdf(tmp_path / "seven.urdf"))],
        capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    summary = json.loads(done.stdout)
    assert summary["reached_end"] is True
    assert summary["joint_error_mean_deg"] < 1.5


def test_a_urdf_arm_the_example_cannot_drive_is_refused(daemon, tmp_path):
    two = tmp_path / "slide.urdf"
    two.write_text("""<robot name="slide">
  <link name="base"/><link name="a"/><link name="b"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="j2" type="prismatic"><parent link="a"/><child link="b"/><origin xyz="0 0 0.3"/>
    <axis xyz="0 0 1"/><limit lower="0" upper="0.2" effort="1" velocity="1"/></joint>
</robot>""")
    done = subprocess.run(
        [sys.executable, str(EXAMPLES / "mujoco_follow.py"), "--domain", daemon.domain,
         "--no-plot", "--arm", str(two)],
        capture_output=True, text=True)
    assert done.returncode == 2, done.stdout + done.stderr
    assert "1 to 8 revolute joints" in done.stderr, done.stderr
    assert "has 1 revolute and 1 other" in done.stderr, done.stderr
