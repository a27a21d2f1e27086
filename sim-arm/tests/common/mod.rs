//! Helpers of the tests that run the `sim-arm` binary.
// Each test binary uses its own part of them.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::process::{Command, Output};

pub(crate) fn sim_arm(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sim-arm"))
        .args(args)
        .output()
        .expect("the sim-arm binary runs")
}

pub(crate) fn stdout(o: &Output) -> String {
    String::from_utf8(o.stdout.clone()).unwrap()
}

pub(crate) fn stderr(o: &Output) -> String {
    String::from_utf8(o.stderr.clone()).unwrap()
}

pub(crate) fn ok(args: &[&str]) -> String {
    let o = sim_arm(args);
    assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
    stdout(&o)
}

/// Runs a command that must fail with exit code 2 (bad input) and returns its stderr.
pub(crate) fn bad_input(args: &[&str]) -> String {
    let o = sim_arm(args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert!(o.stdout.is_empty(), "{args:?}: {}", stdout(&o));
    assert!(!err.contains("panicked"), "{err}");
    err
}

/// A private sdmd (the workspace's binary, next to this test's directory: `cargo test
/// --workspace` builds it) for the tests that learn into a daemon.
pub(crate) fn private_daemon() -> sdm_service::launch::Sdmd {
    let sdmd = sdm_service::launch::find_sdmd(None)
        .expect("sdmd is built next to the tests (cargo build --workspace)");
    sdm_service::launch::SdmdBuilder::new(sdmd)
        .env("RUST_LOG", "warn")
        .spawn()
        .expect("a private sdmd starts")
}
