//! sdmctl's command line without a daemon: help, usage errors and an unreachable daemon.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::process::Command;

fn sdmctl(args: &[&str]) -> (Option<i32>, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_sdmctl"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn help_documents_the_commands_and_exit_codes() {
    let (code, out, _) = sdmctl(&["--help"]);
    assert_eq!(code, Some(0));
    for word in [
        "status",
        "stats",
        "predict",
        "snapshot",
        "create",
        "Exit status",
        "3  no daemon",
    ] {
        assert!(out.contains(word), "--help lacks {word:?}:\n{out}");
    }
}

#[test]
fn no_daemon_on_the_domain_is_exit_status_3() {
    let nobody = sdm_service::launch::unique_domain("cli");
    let (code, _, err) = sdmctl(&["--domain", &nobody, "--timeout-ms", "300", "status"]);
    // Even a failed connection leaves the domain's small iceoryx2 management file behind.
    sdm_service::launch::remove_domain_files(&nobody);
    assert_eq!(code, Some(3), "{err}");
    assert!(
        err.contains(&format!("no sdmd is running on domain \"{nobody}\"")),
        "{err}"
    );
}

#[test]
fn bad_usage_is_exit_status_2() {
    assert_eq!(
        sdmctl(&["predict", "arm"]).0,
        Some(2),
        "--joints is required"
    );
    assert_eq!(
        sdmctl(&["predict", "arm", "--joints", "1,two,3"]).0,
        Some(2)
    );
    let (code, _, err) = sdmctl(&["--domain", "no/slashes", "status"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("invalid name"), "{err}");
}
