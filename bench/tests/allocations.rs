//! The 1 kHz steps allocate nothing: `bench compute` (the real binary, one thread, a counting
//! global allocator) runs each step of plant, observer and controller and each kernel in a
//! loop on every shipped arm and on the free camera, and every count must be 0.

mod common;

use std::process::Command;

#[test]
fn no_step_of_the_loop_allocates_on_any_shipped_arm() {
    for scenario in [
        "paper-ideal",
        "puma-eye-in-hand",
        "ur5-eye-in-hand",
        "panda-eye-in-hand",
        "puma-heavy-payload",
    ] {
        let dir =
            std::env::temp_dir().join(format!("vfx-test-{}-alloc-{scenario}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let path = format!(
            "{}/../scenarios/{scenario}.toml",
            env!("CARGO_MANIFEST_DIR")
        );
        let out = Command::new(common::bin("bench"))
            .args([
                "compute",
                "--scenario",
                &path,
                "--iterations",
                "300",
                "--out",
            ])
            .arg(&dir)
            .output()
            .expect("bench runs");
        assert!(
            out.status.success(),
            "{scenario}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = std::fs::read_to_string(dir.join("compute.json")).unwrap();
        let j: serde_json::Value = serde_json::from_str(&text).unwrap();
        let steps = j["steps"].as_object().expect("compute.json has its steps");
        for want in [
            "controller step",
            "plant step (RK4)",
            "observer step (propagate + correct)",
        ] {
            assert!(steps.contains_key(want), "{scenario}: no {want} in {text}");
        }
        for (name, step) in steps {
            assert_eq!(
                step["allocations"].as_u64(),
                Some(0),
                "{scenario}: {name} allocates: {step}"
            );
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
