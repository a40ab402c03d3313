//! docs/vision-loss.md's table of keys states the defaults the code has: each row's number is
//! the value a scenario without the key gets.

use runtime::scenario::Scenario;

#[test]
fn the_vision_page_states_the_defaults_of_the_code() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let page = std::fs::read_to_string(format!("{root}/docs/vision-loss.md")).unwrap();
    let begin = "<!-- vision-defaults:begin -->";
    let at = page.find(begin).expect("the page has the table") + begin.len();
    let end = at + page[at..].find("<!-- vision-defaults:end -->").unwrap();
    // A shipped scenario that sets none of these keys.
    let path = format!("{root}/scenarios/puma-eye-in-hand.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(!text.contains("[vision]") && !text.contains("joint_limit_margin_deg"));
    let s = Scenario::load(std::path::Path::new(&path)).unwrap();
    let (v, c) = (&s.spec.vision, &s.spec.controller);
    let code: Vec<(&str, Option<f64>)> = vec![
        ("vision.lost_after_s", Some(v.lost_after_s)),
        ("vision.safe_stop_after_s", Some(v.safe_stop_after_s)),
        ("vision.settle_frames", Some(f64::from(v.settle_frames))),
        ("vision.reinit_after", Some(f64::from(v.reinit_after))),
        ("vision.correction_hold_s", v.correction_hold_s),
        (
            "controller.joint_limit_margin_deg",
            Some(c.joint_limit_margin_deg),
        ),
        ("controller.posture_hold_gain", Some(c.posture_hold_gain)),
    ];
    let mut rows = 0;
    for line in page[at..end].lines().filter(|l| l.starts_with("| `")) {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        let key = cells[1].trim_matches('`');
        let (_, value) = code
            .iter()
            .find(|(k, _)| *k == key)
            .unwrap_or_else(|| panic!("{key}: not a key this test knows"));
        match value {
            Some(x) => assert_eq!(cells[2].parse::<f64>().ok(), Some(*x), "{key}: {line}"),
            // Derived from K_e when absent.
            None => assert_eq!(cells[2], "1 / max K_e", "{key}"),
        }
        rows += 1;
    }
    assert_eq!(rows, code.len(), "every key has its row");
    // The correction hold derived: 1 / max K_e in ticks.
    let k = s.k_e().max();
    assert_eq!(
        s.vision_ticks().correction_hold,
        (1.0 / k / s.period_s).round() as u64
    );
}

/// The page's two-host figures are those of the result file it names.
#[test]
fn the_vision_pages_link_cut_figures_are_the_result_files() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let page = std::fs::read_to_string(format!("{root}/docs/vision-loss.md")).unwrap();
    let text =
        std::fs::read_to_string(format!("{root}/docs/results/link-cut-rounds.json")).unwrap();
    let r: serde_json::Value = serde_json::from_str(&text).unwrap();
    let growth = r["runs"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|run| run["episodes"].as_array().cloned().unwrap_or_default())
        .map(|e| {
            e["max_position_error_m"].as_f64().unwrap()
                - e["position_error_at_start_m"].as_f64().unwrap()
        })
        .fold(0.0f64, f64::max);
    let limits = match r["at_a_joint_limit"].as_u64().unwrap() {
        0 => "none".to_string(),
        n => n.to_string(),
    };
    let said = format!(
        "{} of {} passed, {limits} at a joint limit, and the pose error grew by\nat most {:.2} mm over a loss.",
        r["passed"],
        r["rounds"],
        growth * 1e3
    );
    assert!(
        page.contains(&said),
        "docs/vision-loss.md should say: {said}"
    );
}
