//! The observer binary's command line: a bad strategy or mode is named. (This test also makes
//! `cargo test` build the binary that the process-level tests start.)

use std::process::Command;

#[test]
fn a_bad_strategy_and_a_bad_mode_are_named() {
    let scenario = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/paper-ideal.toml");
    let out = Command::new(env!("CARGO_BIN_EXE_observer"))
        .args([
            "--scenario",
            scenario,
            "--run-id",
            "x",
            "--strategy",
            "poll",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("`poll` is not a strategy"));
    let out = Command::new(env!("CARGO_BIN_EXE_observer"))
        .args(["--scenario", scenario, "--run-id", "x", "--mode", "fast"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--mode"));
}
