//! `executive replay`: a recorded lockstep run replayed into the real observer and controller
//! binaries. The same build and scenario give the recorded estimates and torques bit for bit;
//! a changed gain shows where it first matters.

mod common;
use common::{ExecutiveRun, bin};

use std::path::{Path, PathBuf};
use std::process::Command;

fn replay(run_dir: &Path, out: &Path, scenario: Option<&Path>) -> (i32, serde_json::Value, String) {
    let mut c = Command::new(bin("executive"));
    c.arg("replay").arg(run_dir).arg("--out").arg(out);
    if let Some(s) = scenario {
        c.arg("--scenario").arg(s);
    }
    let o = c.output().unwrap();
    let said = String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr);
    let j = std::fs::read_to_string(out.join("replay.json"))
        .map(|t| serde_json::from_str(&t).unwrap())
        .unwrap_or(serde_json::Value::Null);
    (o.status.code().unwrap_or(-1), j, said)
}

/// The offset of the first byte of the first message's payload in the first chunk of an MCAP
/// file (uncompressed chunks, as the run log writes them): a bit flipped there damages a
/// sample and nothing of the file's structure, so only the chunk's CRC can tell.
fn first_message_payload(mcap: &[u8]) -> usize {
    let u64_at = |i: usize| u64::from_le_bytes(mcap[i..i + 8].try_into().unwrap()) as usize;
    let u32_at = |i: usize| u32::from_le_bytes(mcap[i..i + 4].try_into().unwrap()) as usize;
    let mut i = 8; // the magic
    while mcap[i] != 0x06 {
        i += 9 + u64_at(i + 1); // opcode, length, body
    }
    // Chunk: start and end time, uncompressed size (u64 each), CRC (u32), compression
    // (a string: u32 length, bytes), the records' length (u64), the records.
    let body = i + 9;
    let compression = u32_at(body + 28);
    assert_eq!(compression, 0, "the run log's chunks are uncompressed");
    let mut r = body + 32 + 8;
    while mcap[r] != 0x05 {
        r += 9 + u64_at(r + 1);
    }
    // Message: channel id (u16), sequence (u32), log and publish time (u64 each), the data.
    r + 9 + 2 + 4 + 8 + 8
}

/// The run's scenario with one line changed.
fn changed(run_dir: &Path, from: &str, to: &str, name: &str) -> PathBuf {
    let text = std::fs::read_to_string(run_dir.join("scenario.toml")).unwrap();
    assert!(text.contains(from), "{from}");
    let p = run_dir.with_file_name(name);
    std::fs::write(&p, text.replace(from, to)).unwrap();
    p
}

#[test]
fn a_replay_is_identical_with_the_same_build_and_diverges_where_a_changed_gain_first_acts() {
    let scenario = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/puma-eye-in-hand.toml"
    ));
    let rec = ExecutiveRun::new(&scenario, "lockstep", "replayrec")
        .duration(2.0)
        .output();
    assert!(rec.code <= 1, "{}", rec.stderr);
    let run_dir = rec.dir.clone();

    // Same build, same scenario: every estimate and torque of the 2000 answered ticks.
    let (code, j, said) = replay(&run_dir, &run_dir.join("same"), None);
    assert_eq!(code, 0, "{said}");
    assert_eq!(j["identical"], true, "{j}");
    assert_eq!(j["ticks_compared"], 2000, "{j}");
    assert_eq!(j["unrecorded_ticks"], 0, "{j}");
    assert!(said.contains("identical"), "{said}");
    common::nothing_of_the_run_left(j["run_id"].as_str().unwrap(), "replay");
    assert!(run_dir.join("same/replay.svg").exists());

    // One bit flipped inside the run log's chunks: refused as damaged (its chunk CRC), not
    // replayed and reported as a divergence.
    let damaged = run_dir.with_file_name("replayrec-damaged");
    let _ = std::fs::remove_dir_all(&damaged);
    std::fs::create_dir_all(&damaged).unwrap();
    for f in ["scenario.toml", "run.mcap"] {
        std::fs::copy(run_dir.join(f), damaged.join(f)).unwrap();
    }
    let mut bytes = std::fs::read(damaged.join("run.mcap")).unwrap();
    let at = first_message_payload(&bytes);
    bytes[at] ^= 0x10;
    std::fs::write(damaged.join("run.mcap"), &bytes).unwrap();
    let (code, _, said) = replay(&damaged, &damaged.join("out"), None);
    assert_eq!(code, 2, "{said}");
    assert!(said.to_lowercase().contains("crc"), "{said}");
    assert!(
        !said.contains("identical") && !said.contains("diverge"),
        "{said}"
    );

    // The observer's gain K_e acts only when a frame is fused: the first frame is captured at
    // tick 0 and published after the camera's latency, 17 ticks (0.0167 s rounded up). Until
    // then the estimate is propagated alone, identical; from then on it differs, and so does
    // the torque computed from it at that same tick.
    let ke = changed(
        &run_dir,
        "k_e = [10.0, 10.0, 10.0, 10.0, 10.0, 10.0]",
        "k_e = [11.0, 10.0, 10.0, 10.0, 10.0, 10.0]",
        "replay-ke.toml",
    );
    let (code, j, said) = replay(&run_dir, &run_dir.join("ke"), Some(&ke));
    assert_eq!(code, 1, "{said}");
    let first = &j["first_divergence_by_topic"];
    assert_eq!(first["pose_estimate"]["tick"], 17, "{j}");
    assert_eq!(first["torque_command"]["tick"], 17, "{j}");
    assert_eq!(j["first_divergence"]["tick"], 17, "{j}");
    assert!(said.contains("first divergence at tick 17"), "{said}");

    // The controller's gain K_c acts on the torque at once; this scenario's observer uses the
    // measured joint velocities, not u_c, so its estimates stay identical.
    let kc = changed(
        &run_dir,
        "k_c = [1.5, 1.5, 1.5, 1.5, 1.5, 1.5]",
        "k_c = [1.6, 1.5, 1.5, 1.5, 1.5, 1.5]",
        "replay-kc.toml",
    );
    let (code, j, said) = replay(&run_dir, &run_dir.join("kc"), Some(&kc));
    assert_eq!(code, 1, "{said}");
    let first = &j["first_divergence_by_topic"];
    assert_eq!(first["torque_command"]["tick"], 0, "{j}");
    assert!(first["pose_estimate"].is_null(), "{j}");
    assert!(
        j["largest_difference"]["torque_command.tau"]
            .as_f64()
            .unwrap()
            > 0.0
    );
}

#[test]
fn a_folder_without_a_run_log_is_refused_by_name() {
    let dir = std::env::temp_dir().join(format!("vfx-test-{}-replaynone", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(
        concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/paper-ideal.toml"),
        dir.join("scenario.toml"),
    )
    .unwrap();
    let (code, _, said) = replay(&dir, &dir.join("out"), None);
    assert_eq!(code, 2, "{said}");
    assert!(
        said.contains(&format!("{}: no run.mcap", dir.display())),
        "{said}"
    );
}
