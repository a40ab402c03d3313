//! The controller binary's command line: an invalid scenario override is refused with the
//! key named. (This test also makes `cargo test` build the binary that the process-level
//! tests start.)

use std::process::Command;

#[test]
fn a_bad_duration_is_refused_with_the_key() {
    let scenario = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/paper-ideal.toml");
    let out = Command::new(env!("CARGO_BIN_EXE_controller"))
        .args(["--scenario", scenario, "--run-id", "x", "--duration=-1"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("--duration -1") && e.contains("`duration_s`"),
        "{e}"
    );
}
