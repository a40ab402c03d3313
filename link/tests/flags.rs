//! vfx-link refuses what it cannot carry, by name, before it touches iceoryx2 or the network.
//! (Its integration test also makes `cargo test --workspace` build the binary that the
//! two-host tests start.)

use std::process::Command;

fn link(args: &[&str]) -> (i32, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_vfx-link"))
        .args(args)
        .output()
        .expect("vfx-link runs");
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn what_the_link_cannot_carry_is_refused_by_name() {
    let ends = ["--listen", "tcp/127.0.0.1:1"];
    for (args, says) in [
        (
            vec!["--inbound", "torque_command"],
            "the torque loop never crosses hosts",
        ),
        (
            vec!["--outbound", "vfx/torque_command"],
            "the torque loop never crosses hosts",
        ),
        (
            vec!["--inbound", "camera"],
            "--inbound camera: not a topic the link carries",
        ),
        (
            vec!["--inbound", "joint_state", "--outbound", "joint_state"],
            "named twice",
        ),
        (vec![], "give the topics to carry"),
        (
            vec!["--outbound", "pose_estimate", "--until-final", "1"],
            "joint_state is not carried",
        ),
        (
            vec!["--inbound", "joint_state", "--silence", "0.1"],
            "--silence 0.1: must be 0.5 to 3600 s",
        ),
        (
            vec!["--outbound", "joint_state", "--silence", "3"],
            "--silence: nothing is carried in",
        ),
        (
            vec!["--read-only", "--inbound", "joint_state"],
            "--read-only: nothing comes in through this link",
        ),
        (
            vec!["--monitor", "--outbound", "joint_state"],
            "--monitor: this link only receives",
        ),
        (
            vec!["--monitor", "--read-only", "--inbound", "joint_state"],
            "cannot be used with",
        ),
    ] {
        let mut all = vec!["--run-id", "flags"];
        all.extend(&args);
        all.extend(ends);
        let (code, err) = link(&all);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
    let (code, err) = link(&["--run-id", "flags", "--inbound", "joint_state"]);
    assert_eq!(code, 2);
    assert!(err.contains("give --listen or --connect"), "{err}");
    let (code, err) = link(&[
        "--run-id",
        "Bad-Id",
        "--inbound",
        "joint_state",
        "--listen",
        "tcp/127.0.0.1:1",
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("--run-id"), "{err}");
}
