//! Arms from URDF: forward kinematics against chains composed by hand, the PA10-6C's URDF
//! against its DH model, and every refused feature.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sim_arm::eval::MemorySpec;
use sim_arm::prelude::*;
use sim_arm::{ChainEnds, InvalidArmError, JointKind, LinkRole, UrdfError};

fn pa10_urdf_path() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("urdf/pa10_6c.urdf")
}

fn load(text: &str) -> Result<ArmModel, UrdfError> {
    ArmModel::from_urdf_str(text, &ChainEnds::default())
}

/// A joint element; `extra` goes inside it (axis, limit, mimic).
fn joint(name: &str, kind: &str, parent: &str, child: &str, origin: &str, extra: &str) -> String {
    format!(
        r#"<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>
           <origin {origin}/>{extra}</joint>"#
    )
}

fn robot(links: &[&str], joints: &[String]) -> String {
    let links: String = links
        .iter()
        .map(|l| format!(r#"<link name="{l}"/>"#))
        .collect();
    format!(
        r#"<?xml version="1.0"?><robot name="test">{links}{}</robot>"#,
        joints.concat()
    )
}

const LIMIT: &str = r#"<limit lower="-2.5" upper="2.5" effort="10" velocity="1.5"/>"#;

/// One joint of the hand-composed reference: origin xyz, rpy, axis (not normalised), kind.
struct Ref {
    xyz: [f64; 3],
    rpy: [f64; 3],
    axis: [f64; 3],
    prismatic: bool,
}

/// The tilted test arm: rpy offsets on every joint, axes off the coordinate axes, a fixed
/// joint between two moving ones, a prismatic and a continuous joint, a fixed tip, and
/// elements that must be ignored (visual with a mesh, collision, inertial, transmission,
/// gazebo, an unknown element).
/// A fixed joint's origin: xyz, rpy.
type Fixed = [[f64; 3]; 2];

fn tilted() -> (String, Vec<Ref>, Fixed, Fixed) {
    let refs = vec![
        Ref {
            xyz: [0.0, 0.0, 0.3],
            rpy: [0.1, -0.2, 0.3],
            axis: [0.0, 0.0, 1.0],
            prismatic: false,
        },
        Ref {
            xyz: [0.05, 0.02, 0.1],
            rpy: [1.2, 0.4, -0.7],
            axis: [0.3, 0.4, 0.866_025_403_784_438_6],
            prismatic: false,
        },
        Ref {
            xyz: [0.4, -0.03, 0.0],
            rpy: [-0.5, 0.25, 1.0],
            axis: [1.0, 1.0, 0.0],
            prismatic: true,
        },
        Ref {
            xyz: [0.0, 0.1, 0.35],
            rpy: [0.0, 1.5, 0.2],
            axis: [0.0, -1.0, 0.2],
            prismatic: false,
        },
    ];
    // The fixed joint between joints 2 and 3, and the fixed tip.
    let mid = [[0.01, 0.2, -0.05], [0.3, -0.3, 0.6]];
    let tip = [[0.0, 0.0, 0.12], [3.0, -0.1, 0.5]];
    let xyz = |v: [f64; 3]| format!("{} {} {}", v[0], v[1], v[2]);
    let origin = |r: &Ref| format!(r#"xyz="{}" rpy="{}""#, xyz(r.xyz), xyz(r.rpy));
    let axis = |r: &Ref| format!(r#"<axis xyz="{}"/>"#, xyz(r.axis));
    let prism = r#"<limit lower="-0.1" upper="0.25" effort="10" velocity="0.5"/>"#;
    let joints = vec![
        joint(
            "j_base",
            "revolute",
            "base",
            "l1",
            &origin(&refs[0]),
            &(axis(&refs[0]) + LIMIT),
        ),
        joint(
            "j_tilt",
            "revolute",
            "l1",
            "l2",
            &origin(&refs[1]),
            &(axis(&refs[1]) + LIMIT),
        ),
        joint(
            "fixed_mid",
            "fixed",
            "l2",
            "l2b",
            &format!(r#"xyz="{}" rpy="{}""#, xyz(mid[0]), xyz(mid[1])),
            "",
        ),
        joint(
            "slide",
            "prismatic",
            "l2b",
            "l3",
            &origin(&refs[2]),
            &(axis(&refs[2]) + prism),
        ),
        joint(
            "spin",
            "continuous",
            "l3",
            "l4",
            &origin(&refs[3]),
            &(axis(&refs[3]) + r#"<limit effort="5" velocity="3.0"/>"#),
        ),
        joint(
            "tool",
            "fixed",
            "l4",
            "tcp",
            &format!(r#"xyz="{}" rpy="{}""#, xyz(tip[0]), xyz(tip[1])),
            "",
        ),
    ];
    let mut text = robot(&["base", "l1", "l2", "l2b", "l3", "l4", "tcp"], &joints);
    let decorated = r#"
      <link name="l1">
        <visual><origin xyz="0 0 0.1"/><geometry><mesh filename="package://x/meshes/a.dae" scale="1 1 1"/></geometry>
          <material name="grey"><color rgba="0.5 0.5 0.5 1"/></material></visual>
        <collision><geometry><cylinder radius="0.05" length="0.2"/></geometry></collision>
        <inertial><mass value="2.0"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
      </link>"#;
    text = text.replace(r#"<link name="l1"/>"#, decorated);
    let ignored = r#"
      <transmission name="t1"><type>transmission_interface/SimpleTransmission</type>
        <joint name="j_base"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
        <actuator name="m1"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
      <gazebo reference="l1"><material>Gazebo/Orange</material></gazebo>
      <sdm_unknown_element answer="42"><nested/></sdm_unknown_element>
    </robot>"#;
    text = text.replace("</robot>", ignored);
    (text, refs, mid, tip)
}

fn iso(xyz: [f64; 3], rpy: [f64; 3]) -> Isometry3<f64> {
    // R = Rz(yaw)·Ry(pitch)·Rx(roll), composed here from single-axis rotations.
    let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rpy[2])
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), rpy[1])
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), rpy[0]);
    Isometry3::from_parts(Translation3::new(xyz[0], xyz[1], xyz[2]), r)
}

/// The tilted arm's tool pose, composed by hand; `q` in degrees and millimetres.
fn by_hand(refs: &[Ref], mid: Fixed, tip: Fixed, q: &[f64]) -> Isometry3<f64> {
    let mut t = Isometry3::identity();
    for (k, (r, &v)) in refs.iter().zip(q).enumerate() {
        if k == 2 {
            t *= iso(mid[0], mid[1]);
        }
        t *= iso(r.xyz, r.rpy);
        let axis = Unit::new_normalize(Vector3::from(r.axis));
        t *= if r.prismatic {
            Isometry3::translation(
                axis.x * v / 1000.0,
                axis.y * v / 1000.0,
                axis.z * v / 1000.0,
            )
        } else {
            Isometry3::rotation(axis.into_inner() * v.to_radians())
        };
    }
    t * iso(tip[0], tip[1])
}

#[test]
fn fk_of_a_tilted_urdf_equals_the_chain_composed_by_hand() {
    let (text, refs, mid, tip) = tilted();
    let arm = load(&text).unwrap();
    assert_eq!(arm.name(), "test");
    assert_eq!(arm.joint_names(), ["j_base", "j_tilt", "slide", "spin"]);
    assert_eq!(
        arm.joint_kinds(),
        [
            JointKind::Revolute,
            JointKind::Revolute,
            JointKind::Prismatic,
            JointKind::Revolute
        ]
    );
    let chain = arm.chain().unwrap();
    assert_eq!(chain.links, ("base".to_owned(), "tcp".to_owned()));
    // Limits in the arm's units: degrees, millimetres; a continuous joint gets ±180°.
    let j = arm.joints();
    assert!((j[0].max_deg - 2.5_f64.to_degrees()).abs() < 1e-9);
    assert!((j[2].min_deg + 100.0).abs() < 1e-9 && (j[2].max_deg - 250.0).abs() < 1e-9);
    assert!((j[2].max_speed_deg_s - 500.0).abs() < 1e-9);
    assert_eq!((j[3].min_deg, j[3].max_deg), (-180.0, 180.0));

    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..500 {
        let q: Vec<f64> = j
            .iter()
            .map(|j| rng.random_range(j.min_deg..=j.max_deg))
            .collect();
        let a = arm.fk_isometry(&q).unwrap();
        let b = by_hand(&refs, mid, tip, &q);
        let dp = (a.translation.vector - b.translation.vector).norm();
        assert!(dp < 1e-12, "{q:?}: {dp} m");
        let dr = a.rotation.angle_to(&b.rotation);
        assert!(dr < 1e-12, "{q:?}: {dr} rad");
    }
}

#[test]
fn jacobian_of_a_urdf_arm_matches_finite_differences_and_ik_converges() {
    let (text, ..) = tilted();
    let arm = load(&text).unwrap();
    let q = [20.0, -35.0, 80.0, 40.0];
    let jac = arm.jacobian(&q).unwrap();
    let t0 = arm.fk_isometry(&q).unwrap();
    for i in 0..4 {
        // A step of 1e-6 rad or 1e-6 m in the arm's units.
        let h = if i == 2 { 1e-3 } else { 1e-6_f64.to_degrees() };
        let mut qp = q;
        qp[i] += h;
        let t1 = arm.fk_isometry(&qp).unwrap();
        let dp = (t1.translation.vector - t0.translation.vector) / 1e-6;
        let dr = (t1.rotation * t0.rotation.inverse()).scaled_axis() / 1e-6;
        let col = jac.column(i);
        assert!(
            (dp - col.fixed_rows::<3>(0)).norm() < 1e-5,
            "column {i}: {dp} vs {col}"
        );
        assert!(
            (dr - col.fixed_rows::<3>(3)).norm() < 1e-5,
            "column {i}: {dr} vs {col}"
        );
    }
    // Four joints cannot reach an arbitrary 6-D pose, but they can reach one of their own.
    let target = arm.fk(&q).unwrap();
    let sol = arm
        .ik(&target, &[15.0, -30.0, 60.0, 35.0], &IkOptions::default())
        .unwrap();
    let (dp, dr) = arm.fk(&sol).unwrap().distance(&target);
    assert!(dp < 1e-6 && dr < 1e-4, "{dp} m, {dr} deg");
}

#[test]
fn the_pa10_urdf_equals_the_dh_model_over_1000_configurations() {
    let urdf = ArmModel::from_urdf_file(pa10_urdf_path(), &ChainEnds::default()).unwrap();
    let dh = ArmModel::pa10_6c();
    assert_eq!(urdf.dof(), 6);
    assert_eq!(urdf.chain().unwrap().links.1, "flange");
    for (u, d) in urdf.joints().iter().zip(dh.joints()) {
        assert_eq!(u.name, d.name);
        assert_eq!((u.min_deg, u.max_deg), (d.min_deg, d.max_deg));
        assert!((u.max_speed_deg_s - d.max_speed_deg_s).abs() < 1e-9);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(1000);
    let mut worst = (0.0_f64, 0.0_f64);
    for _ in 0..1000 {
        let q: Vec<f64> = dh
            .joints()
            .iter()
            .map(|j| rng.random_range(j.min_deg..=j.max_deg))
            .collect();
        let a = urdf.fk_isometry(&q).unwrap();
        let b = dh.fk_isometry(&q).unwrap();
        worst.0 = worst
            .0
            .max((a.translation.vector - b.translation.vector).norm());
        worst.1 = worst.1.max(a.rotation.angle_to(&b.rotation));
    }
    assert!(worst.0 < 1e-9 && worst.1 < 1e-9, "{worst:?}");
}

#[test]
fn the_pa10_urdf_records_the_same_task_and_its_limits_give_the_memory_range() {
    let urdf = ArmModel::from_urdf_file(pa10_urdf_path(), &ChainEnds::default()).unwrap();
    let dh = ArmModel::pa10_6c();
    // The URDF has the PA10-6C's kinematics, so the task is planned on it, not carried over.
    assert!(sim_arm::has_pa10_kinematics(&urdf));
    let a = TaskSpec::new(TaskId::C).generate(&urdf).unwrap();
    let b = TaskSpec::new(TaskId::C).generate(&dh).unwrap();
    assert_eq!(a.samples.len(), b.samples.len());
    for (x, y) in a.samples.iter().zip(&b.samples) {
        assert!(joint_distance(&x.joints_deg, &y.joints_deg) < 1e-6);
    }
    // The DH arm keeps the engine's default range; each joint of the URDF gets its own
    // limits, widened to whole degrees.
    let spec = MemorySpec::new(sdm_service::engine::Mode::SumCode, 10.0);
    assert_eq!(spec.for_arm(&dh).joint_range, None);
    assert!(spec.for_arm(&dh).per_joint.iter().all(Option::is_none));
    assert_eq!(
        spec.for_arm(&dh).config().unwrap().fields,
        spec.config().unwrap().fields
    );
    let urdf_spec = spec.for_arm(&urdf);
    let config = urdf_spec.config().unwrap();
    let limits = [177.0, 91.0, 137.0, 255.0, 165.0, 255.0];
    for (j, limit) in limits.into_iter().enumerate() {
        // The range from the limits; the level left to the data (resolution 0), so 0.1° in
        // the configuration until a take says otherwise (here the radius fixes it).
        let r = urdf_spec.per_joint[j].unwrap();
        assert_eq!(
            (r.min, r.max, r.resolution),
            (-limit, limit, 0.0),
            "joint {j}"
        );
        assert_eq!(config.fields[j], r.resolved());
        assert!(
            (config.fields[j].resolution - 0.1).abs() < 1e-12,
            "joint {j}"
        );
    }
    assert!(
        !config.derive.resolution,
        "a radius in bits fixes the level"
    );
    let derived = MemorySpec::defaults(sdm_service::engine::Mode::SumCode).for_arm(&urdf);
    assert!(derived.config().unwrap().derive.resolution);
    assert!(urdf_spec.per_joint[6..].iter().all(Option::is_none));
}

#[test]
fn a_seven_joint_urdf_runs_kinematics() {
    let links = ["l0", "l1", "l2", "l3", "l4", "l5", "l6", "l7", "hand"];
    let mut joints: Vec<String> = (0..7)
        .map(|k| {
            let axis = if k % 2 == 0 { "0 0 1" } else { "0 1 0" };
            joint(
                &format!("a{}", k + 1),
                "revolute",
                links[k],
                links[k + 1],
                r#"xyz="0 0 0.2" rpy="0 0 0""#,
                &format!(r#"<axis xyz="{axis}"/>{LIMIT}"#),
            )
        })
        .collect();
    joints.push(joint(
        "hand_joint",
        "fixed",
        "l7",
        "hand",
        r#"xyz="0 0 0.1""#,
        "",
    ));
    let arm = load(&robot(&links, &joints)).unwrap();
    assert_eq!(arm.dof(), 7);
    let p = arm.fk(&[0.0; 7]).unwrap();
    assert!((p.xyz_m[2] - 1.5).abs() < 1e-12, "{p:?}");
    let q = [10.0, 30.0, -20.0, 45.0, 15.0, -30.0, 5.0];
    let target = arm.fk(&q).unwrap();
    let sol = arm
        .ik(
            &target,
            &[12.0, 28.0, -15.0, 40.0, 10.0, -25.0, 0.0],
            &IkOptions::default(),
        )
        .unwrap();
    let (dp, dr) = arm.fk(&sol).unwrap().distance(&target);
    assert!(dp < 1e-6 && dr < 1e-4);
    // The tasks are carried over to the seven joints, within their limits.
    let take = TaskSpec::new(TaskId::A).generate(&arm).unwrap();
    assert!(take.samples.len() > 20);
    assert!(
        take.samples
            .iter()
            .all(|s| arm.within_limits(&s.joints_deg))
    );
}

/// A hand with two fingers on a side branch: the default tip is the hand (where the chain
/// branches), so the mimic finger joint is never part of the chain; asking for a finger
/// as the tip takes it in and is refused.
#[test]
fn the_default_tip_stops_where_the_chain_branches() {
    let axis = format!(r#"<axis xyz="0 0 1"/>{LIMIT}"#);
    let finger = r#"<axis xyz="0 1 0"/><limit lower="0" upper="0.04" effort="1" velocity="0.2"/>"#;
    let joints = vec![
        joint("a1", "revolute", "base", "l1", r#"xyz="0 0 0.3""#, &axis),
        joint(
            "a2",
            "revolute",
            "l1",
            "l2",
            r#"xyz="0 0 0.3" rpy="1.5707963267948966 0 0""#,
            &axis,
        ),
        joint("to_hand", "fixed", "l2", "hand", r#"xyz="0 0 0.1""#, ""),
        joint(
            "left",
            "prismatic",
            "hand",
            "left_finger",
            r#"xyz="0 0 0.05""#,
            finger,
        ),
        joint(
            "right",
            "prismatic",
            "hand",
            "right_finger",
            r#"xyz="0 0 0.05""#,
            &format!(r#"{finger}<mimic joint="left" multiplier="-1"/>"#),
        ),
    ];
    let text = robot(
        &["base", "l1", "l2", "hand", "left_finger", "right_finger"],
        &joints,
    );
    let arm = load(&text).unwrap();
    assert_eq!(arm.joint_names(), ["a1", "a2"]);
    assert_eq!(arm.chain().unwrap().links.1, "hand");

    let to_left = ChainEnds {
        base: None,
        tip: Some("left_finger".into()),
    };
    let arm = ArmModel::from_urdf_str(&text, &to_left).unwrap();
    assert_eq!(arm.joint_names(), ["a1", "a2", "left"]);
    let to_right = ChainEnds {
        base: Some("l1".into()),
        tip: Some("right_finger".into()),
    };
    match ArmModel::from_urdf_str(&text, &to_right) {
        Err(UrdfError::Mimic { joint, of }) => {
            assert_eq!((joint.as_str(), of.as_str()), ("right", "left"));
        }
        other => panic!("{other:?}"),
    }
    // A base further out: the chain starts there.
    let from_l1 = ChainEnds {
        base: Some("l1".into()),
        tip: None,
    };
    let arm = ArmModel::from_urdf_str(&text, &from_l1).unwrap();
    assert_eq!(arm.joint_names(), ["a2"]);
}

fn refused(text: &str) -> UrdfError {
    match load(text) {
        Err(e) => e,
        Ok(arm) => panic!("loaded {arm:?}"),
    }
}

fn two_joints(second_kind: &str, second_extra: &str) -> String {
    let axis = format!(r#"<axis xyz="0 0 1"/>{LIMIT}"#);
    robot(
        &["base", "l1", "l2"],
        &[
            joint("a1", "revolute", "base", "l1", r#"xyz="0 0 0.3""#, &axis),
            joint(
                "a2",
                second_kind,
                "l1",
                "l2",
                r#"xyz="0 0 0.3""#,
                second_extra,
            ),
        ],
    )
}

#[test]
fn mimic_floating_and_planar_joints_are_refused() {
    let mimic = format!(r#"<axis xyz="0 0 1"/>{LIMIT}<mimic joint="a1"/>"#);
    assert!(matches!(
        refused(&two_joints("revolute", &mimic)),
        UrdfError::Mimic { joint, of } if joint == "a2" && of == "a1"
    ));
    for kind in ["floating", "planar"] {
        match refused(&two_joints(kind, "")) {
            UrdfError::UnsupportedJoint { joint, kind: k } => {
                assert_eq!((joint.as_str(), k), ("a2", kind));
            }
            other => panic!("{kind}: {other:?}"),
        }
    }
    let e = refused(&two_joints("planar", ""));
    assert!(e.to_string().contains("planar"), "{e}");
}

#[test]
fn xacro_is_refused_and_said_so() {
    let text = two_joints("revolute", &format!(r#"<axis xyz="0 0 1"/>{LIMIT}"#)).replace(
        "<robot name=\"test\">",
        r#"<robot name="test" xmlns:xacro="http://www.ros.org/wiki/xacro"><xacro:property name="l" value="0.3"/>"#,
    );
    let e = refused(&text);
    assert!(matches!(e, UrdfError::Xacro));
    assert!(
        e.to_string()
            .contains("xacro robot.urdf.xacro > robot.urdf"),
        "{e}"
    );
}

#[test]
fn bad_limits_axes_and_numbers_are_refused() {
    // No <limit> on a revolute joint reads as lower = upper = 0.
    assert!(matches!(
        refused(&two_joints("revolute", r#"<axis xyz="0 0 1"/>"#)),
        UrdfError::Limits { joint, .. } if joint == "a2"
    ));
    let backwards = r#"<axis xyz="0 0 1"/><limit lower="1" upper="-1" effort="1" velocity="1"/>"#;
    assert!(matches!(
        refused(&two_joints("revolute", backwards)),
        UrdfError::Limits { lower, upper, .. } if lower == 1.0 && upper == -1.0
    ));
    let still = r#"<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="0"/>"#;
    assert!(matches!(
        refused(&two_joints("revolute", still)),
        UrdfError::Velocity { joint, .. } if joint == "a2"
    ));
    let no_axis = format!(r#"<axis xyz="0 0 0"/>{LIMIT}"#);
    assert!(matches!(
        refused(&two_joints("prismatic", &no_axis)),
        UrdfError::ZeroAxis { joint } if joint == "a2"
    ));
    let nan = format!(r#"<axis xyz="0 nan 1"/>{LIMIT}"#);
    assert!(matches!(
        refused(&two_joints("revolute", &nan)),
        UrdfError::NonFinite { joint, field: "axis" } if joint == "a2"
    ));
}

#[test]
fn chains_that_do_not_exist_are_refused() {
    let ok = two_joints("revolute", &format!(r#"<axis xyz="0 0 1"/>{LIMIT}"#));
    let with = |base: Option<&str>, tip: Option<&str>| {
        ArmModel::from_urdf_str(
            &ok,
            &ChainEnds {
                base: base.map(Into::into),
                tip: tip.map(Into::into),
            },
        )
    };
    assert!(matches!(
        with(Some("nowhere"), None),
        Err(UrdfError::UnknownLink { role: LinkRole::Base, link }) if link == "nowhere"
    ));
    assert!(matches!(
        with(None, Some("nowhere")),
        Err(UrdfError::UnknownLink {
            role: LinkRole::Tip,
            ..
        })
    ));
    assert!(matches!(
        with(Some("l2"), Some("base")),
        Err(UrdfError::TipNotBelowBase { .. })
    ));
    assert!(matches!(
        with(Some("l1"), Some("l1")),
        Err(UrdfError::NoMovingJoints { .. })
    ));
    // Two roots.
    let two_roots = ok.replace(
        "<link name=\"base\"/>",
        "<link name=\"base\"/><link name=\"stray\"/>",
    );
    assert!(matches!(refused(&two_roots), UrdfError::SeveralRoots(_)));
    // Nine moving joints.
    let links: Vec<String> = (0..10).map(|k| format!("l{k}")).collect();
    let link_refs: Vec<&str> = links.iter().map(String::as_str).collect();
    let joints: Vec<String> = (0..9)
        .map(|k| {
            joint(
                &format!("j{k}"),
                "revolute",
                &links[k],
                &links[k + 1],
                r#"xyz="0 0 0.1""#,
                &format!(r#"<axis xyz="0 0 1"/>{LIMIT}"#),
            )
        })
        .collect();
    assert!(matches!(
        refused(&robot(&link_refs, &joints)),
        UrdfError::TooManyJoints { found: 9, .. }
    ));
    // Not URDF at all.
    assert!(matches!(
        refused("<robot name=\"x\"><link></robot>"),
        UrdfError::Parse(_)
    ));
    assert!(matches!(
        ArmModel::from_urdf_file("/nonexistent/robot.urdf", &ChainEnds::default()),
        Err(UrdfError::Io { .. })
    ));
}

#[test]
fn a_urdf_arm_has_no_toml_and_too_many_dh_joints_are_refused() {
    let urdf = ArmModel::from_urdf_file(pa10_urdf_path(), &ChainEnds::default()).unwrap();
    assert!(matches!(
        urdf.to_toml_string(),
        Err(sim_arm::ArmToTomlError::NotDh(_))
    ));
    let nine = vec![ArmModel::pa10_6c().joints()[0].clone(); 9];
    assert!(matches!(
        ArmModel::new("nine", Pose::IDENTITY, Pose::IDENTITY, nine),
        Err(InvalidArmError::TooManyJoints { found: 9 })
    ));
}
