//! The scenario parser against arbitrary input: mutated shipped files and random TOML values
//! in every key. It must return Ok or a named error, never panic: 9 000 inputs, all of which
//! reach the parser.

use proptest::prelude::*;
use runtime::scenario::Scenario;

fn shipped() -> Vec<String> {
    ["paper-ideal", "puma-eye-in-hand", "free-camera"]
        .iter()
        .map(|n| {
            std::fs::read_to_string(format!(
                "{}/../scenarios/{n}.toml",
                env!("CARGO_MANIFEST_DIR")
            ))
            .unwrap()
        })
        .collect()
}

fn value() -> impl Strategy<Value = String> {
    prop_oneof![
        any::<f64>().prop_map(|x| format!("{x:?}")),
        any::<i64>().prop_map(|x| x.to_string()),
        Just("nan".to_string()),
        Just("-inf".to_string()),
        Just("\"\"".to_string()),
        Just("[]".to_string()),
        Just("[1.0, 2.0]".to_string()),
        Just("{}".to_string()),
        Just("true".to_string()),
        "[a-z\\-]{0,12}".prop_map(|s| format!("\"{s}\"")),
        prop::collection::vec(-1e3..1e3f64, 0..8).prop_map(|v| format!("{v:?}")),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 3000, ..ProptestConfig::default() })]

    #[test]
    fn any_value_in_any_key_is_refused_or_accepted_without_panic(file in 0..3usize, line in 0..200usize, v in value()) {
        let text = &shipped()[file];
        let lines: Vec<&str> = text.lines().collect();
        let i = line % lines.len();
        let mut out = lines.clone();
        let replaced;
        if let Some((key, _)) = lines[i].split_once('=') {
            replaced = format!("{}= {v}", key);
            out[i] = &replaced;
        }
        // Every generated value is valid TOML, so the error (if any) is the scenario's: it
        // names the key it is about (the one replaced, or one that depends on it).
        if let Err(e) = Scenario::from_toml(&out.join("\n")) {
            prop_assert!(!e.key.is_empty(), "line {i} = {v}: `{e}` names no key");
        }
    }

    #[test]
    fn byte_level_mutations_never_panic(file in 0..3usize, edits in prop::collection::vec((any::<usize>(), any::<u8>()), 1..8)) {
        let mut bytes = shipped()[file].clone().into_bytes();
        for (pos, b) in edits {
            let n = bytes.len();
            bytes[pos % n] = b;
        }
        // Every mutation reaches the parser: bytes that are not UTF-8 become U+FFFD (a file
        // that is not UTF-8 at all is refused by `Scenario::load`, tested below).
        let text = String::from_utf8_lossy(&bytes);
        let _ = Scenario::from_toml(&text);
    }

    #[test]
    fn arbitrary_text_never_panics(text in "\\PC{0,400}") {
        let _ = Scenario::from_toml(&text);
    }
}

#[test]
fn a_file_that_is_not_utf8_is_refused_naming_it() {
    let path = std::env::temp_dir().join(format!("vfx-fuzz-{}.toml", std::process::id()));
    std::fs::write(&path, b"name = \"x\xff\"\n").unwrap();
    let e = Scenario::load(&path).unwrap_err();
    let _ = std::fs::remove_file(&path);
    assert!(e.to_string().contains(&path.display().to_string()), "{e}");
}
