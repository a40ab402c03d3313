//! The manual's contract section (docs/contract.md) is what `executive contract --format md` prints, and the
//! JSON form carries the same layouts.

use std::process::Command;

fn contract(format: &str) -> String {
    executive(&["contract", "--format", format])
}

fn executive(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_executive"))
        .args(args)
        .output()
        .expect("the executive runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn the_manuals_contract_section_is_the_generated_one() {
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/contract.md"))
            .unwrap();
    let begin = "<!-- contract:begin -->\n";
    let at = readme
        .find(begin)
        .expect("docs/contract.md has the contract section")
        + begin.len();
    let end = at + readme[at..].find("<!-- contract:end -->").unwrap();
    assert!(
        readme[at..end] == contract("md"),
        "docs/contract.md's contract section differs from `executive contract --format md`: paste its output between the markers"
    );
}

#[test]
fn the_json_form_gives_every_layout_and_code() {
    let v: serde_json::Value = serde_json::from_str(&contract("json")).unwrap();
    assert_eq!(v["contract_version"], 6);
    let samples = v["samples"].as_array().unwrap();
    let names: Vec<&str> = samples
        .iter()
        .map(|s| s["type_name"].as_str().unwrap())
        .collect();
    for t in [
        "JointState",
        "TorqueCommand",
        "RunControl",
        "NodeStatus",
        "CameraFrame",
    ] {
        assert!(
            names.contains(&format!("vfx::{t}::v6").as_str()),
            "{names:?}"
        );
    }
    let tc = samples
        .iter()
        .find(|s| s["service"] == "vfx/torque_command")
        .unwrap();
    assert_eq!(tc["size"], 88);
    let n = tc["fields"]
        .as_array()
        .unwrap()
        .iter()
        .find(|f| f["name"] == "n")
        .unwrap();
    assert_eq!(
        (n["offset"].as_u64(), n["ty"].as_str()),
        (Some(76), Some("u32"))
    );
    let stop = v["codes"]["Command"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["ident"] == "STOP")
        .unwrap();
    assert_eq!(
        (&stop["code"], &stop["meaning"]),
        (&2.into(), &"stop".into())
    );
    let hold = &v["codes"]["ControllerMode"][1];
    assert_eq!(hold["ident"], "SINGULAR_HOLD");
    assert_eq!(tc["limits"]["max_publishers"], 4);
    assert_eq!(tc["limits"]["max_subscribers"], 6);
    assert_eq!(tc["limits"]["event_id_max_value"], 0);
    assert_eq!(tc["limits"]["history_size"], 0);
    let rc = samples
        .iter()
        .find(|s| s["service"] == "vfx/run_control")
        .unwrap();
    assert_eq!(rc["limits"]["history_size"], 1);
    let bad = Command::new(env!("CARGO_BIN_EXE_executive"))
        .args(["contract", "--format", "yaml"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("yaml"));
}

/// The Python package (`python/`) carries the contract it builds its samples from: the
/// generated JSON, current.
#[test]
fn the_python_packages_contract_is_the_generated_one() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../python/src/vfx/contract.json"
    );
    let bundled: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let generated: serde_json::Value = serde_json::from_str(&contract("json")).unwrap();
    assert!(
        bundled == generated,
        "{path} differs from `executive contract --format json`: write its output there"
    );
}

/// `executive contract | head`: a reader that has gone ends the output quietly, exit 0, with
/// no panic. The pipe's read end is closed before the executive starts, so every write fails.
#[test]
fn a_closed_stdout_ends_the_contract_quietly() {
    use std::os::fd::{FromRawFd, OwnedFd};
    let mut fds = [0; 2];
    // SAFETY: pipe(2) writes two descriptors into the array it is given.
    assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0);
    // SAFETY: both are fresh descriptors owned by nobody else.
    let (read, write) = unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) };
    drop(read);
    for format in ["md", "json"] {
        let out = Command::new(env!("CARGO_BIN_EXE_executive"))
            .args(["contract", "--format", format])
            .stdout(write.try_clone().unwrap())
            .stderr(std::process::Stdio::piped())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            out.status.success() && err.is_empty(),
            "{format}: {:?} {err}",
            out.status
        );
    }
}

#[test]
fn the_scenario_reference_is_the_generated_one() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/reference/scenario.md");
    let committed = std::fs::read_to_string(path).unwrap();
    assert!(
        committed == executive(&["schema", "--format", "md"]),
        "docs/reference/scenario.md differs from `executive schema --format md`: write its output there"
    );
}

/// Every key of every shipped scenario is in the reference, under its section: a key the
/// generator lost (a flattened or renamed field) would be missing here.
#[test]
fn the_scenario_reference_lists_every_key_the_shipped_scenarios_use() {
    let page = executive(&["schema", "--format", "md"]);
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios");
    let mut checked = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let value: toml::Value = toml::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let mut keys = Vec::new();
        collect_keys(&value, "", &mut keys);
        for (section, key) in keys {
            let row = format!("| `{key}` |");
            // A tagged table (`[controller.rho] mode = "box"`) has a section per variant.
            let listed = page
                .split("\n## ")
                .skip(1)
                .any(|part| format!("## {part}").starts_with(&section) && part.contains(&row));
            assert!(
                listed,
                "{}: key `{key}` is not listed under {section}",
                path.display()
            );
            checked += 1;
        }
    }
    assert!(checked > 100, "only {checked} keys checked");
}

/// (section heading as the reference writes it, key) for every key of a scenario file.
fn collect_keys(value: &toml::Value, path: &str, out: &mut Vec<(String, String)>) {
    let Some(table) = value.as_table() else {
        return;
    };
    let heading = if path.is_empty() {
        "## `(top level)`".to_string()
    } else {
        format!("## `[{path}]")
    };
    for (key, v) in table {
        out.push((heading.clone(), key.clone()));
        let child = if path.is_empty() {
            key.clone()
        } else {
            format!("{path}.{key}")
        };
        match v {
            toml::Value::Table(_) => collect_keys(v, &child, out),
            toml::Value::Array(items)
                if items.iter().all(toml::Value::is_table) && !items.is_empty() =>
            {
                for item in items {
                    let inner = format!("## `[[{child}]]`");
                    for (k, _) in item.as_table().unwrap() {
                        out.push((inner.clone(), k.clone()));
                    }
                }
            }
            _ => {}
        }
    }
}
