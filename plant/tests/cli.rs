//! The plant binary's command line: bad input gets one clear error naming the flag, and no
//! iceoryx2 resource is created for it. (This test also makes `cargo test` build the binary
//! that the process-level tests start.)

use std::process::Command;

fn plant() -> Command {
    Command::new(env!("CARGO_BIN_EXE_plant"))
}

#[test]
fn a_missing_flag_is_named() {
    let out = plant().args(["--run-id", "x"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--scenario"));
}

#[test]
fn a_bad_run_id_and_a_missing_file_are_named() {
    let scenario = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/paper-ideal.toml");
    let out = plant()
        .args(["--scenario", scenario, "--run-id", "Bad Id"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("plant: --run-id") && e.contains("Bad Id"), "{e}");
    let id = format!("cli{}", std::process::id());
    let out = plant()
        .args(["--scenario", "/nonexistent.toml", "--run-id", &id])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--scenario /nonexistent.toml"));
    // The refused start leaves no lock of the run behind.
    let lock = runtime::ipc::RunId::new(&id).unwrap().nodes_lock_path();
    assert!(!lock.exists(), "{} left behind", lock.display());
}
