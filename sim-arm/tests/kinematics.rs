//! Inverse kinematics against forward kinematics on random reachable poses.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use proptest::prelude::*;
use sim_arm::prelude::*;

/// Joints within the limits (with a margin, so the solver is not pinned to a limit), away
/// from the E1 = 0 and W1 = 0 singularities, E2/W2 within ±180°. |W1| ≥ 25°, as the tasks
/// keep it: at 15° the E2 and W2 axes are so nearly aligned that splitting a 4° seed error
/// between them took the default solver more than its 200 iterations (a CI run found
/// E1 −108°, W1 −15°).
fn joints() -> impl Strategy<Value = [f64; 6]> {
    let mag =
        |lo: f64, hi: f64| (lo..hi, any::<bool>()).prop_map(|(m, neg)| if neg { -m } else { m });
    (
        -167.0..167.0f64,
        -81.0..81.0f64,
        mag(15.0, 127.0),
        -180.0..180.0f64,
        mag(25.0, 155.0),
        -180.0..180.0f64,
    )
        .prop_map(|(a, b, c, d, e, f)| [a, b, c, d, e, f])
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(500))]

    #[test]
    fn fk_of_ik_is_identity(q in joints(), delta in prop::array::uniform6(-4.0..4.0f64)) {
        let arm = ArmModel::pa10_6c();
        let target = arm.fk(&q).unwrap();
        let seed: Vec<f64> = q.iter().zip(delta).map(|(a, d)| a + d).collect();
        let sol = arm.ik(&target, &seed, &IkOptions::default());
        let sol = match sol {
            Ok(s) => s,
            Err(e) => return Err(TestCaseError::fail(format!("{q:?} from {seed:?}: {e}"))),
        };
        prop_assert!(arm.within_limits(&sol));
        let (dp, dr) = arm.fk(&sol).unwrap().distance(&target);
        prop_assert!(dp < 1e-4, "position error {} m", dp);
        prop_assert!(dr < 1e-2, "orientation error {} deg", dr);
    }
}

#[test]
fn ik_refuses_bad_input() {
    let arm = ArmModel::pa10_6c();
    let pose = arm.fk(&[0.0, 45.0, 90.0, 0.0, 45.0, 0.0]).unwrap();
    let opts = IkOptions::default();
    assert!(matches!(
        arm.ik(&pose, &[0.0; 5], &opts),
        Err(sim_arm::IkError::Dof(_))
    ));
    assert!(matches!(
        arm.ik(&Pose::new([f64::NAN, 0.0, 0.0], [0.0; 3]), &[1.0; 6], &opts),
        Err(sim_arm::IkError::NonFinite)
    ));
}
