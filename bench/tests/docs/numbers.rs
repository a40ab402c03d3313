//! The defaults, limits, codes and settings the manual states, each from where the code keeps
//! it: a constant, the command-line reference the binaries print, or the message the code
//! itself gives for a bad value.

use super::root;

/// The default `--flag` has in `section` of docs/reference/cli.md (what clap prints as
/// `[default: X]`); the page is checked against the binaries by
/// `the_command_line_reference_is_what_the_binaries_print`.
fn cli_default(section: &str, flag: &str) -> String {
    let cli = std::fs::read_to_string(root().join("docs/reference/cli.md")).unwrap();
    let heading = format!("# {section}\n");
    let start = cli
        .find(&heading)
        .unwrap_or_else(|| panic!("cli.md has no section {section}"));
    let body = &cli[start + heading.len()..];
    let body = &body[..body.find("\n#").unwrap_or(body.len())];
    // An option's block: its line and the lines of help under it, up to the next option.
    let is_option = |l: &str| l.trim_start().starts_with('-');
    let lines: Vec<&str> = body.lines().collect();
    let at = lines
        .iter()
        .position(|l| is_option(l) && l.split([',', ' ']).any(|w| w == flag))
        .unwrap_or_else(|| panic!("{section} has no option {flag}"));
    let block: String = std::iter::once(lines[at])
        .chain(
            lines[at + 1..]
                .iter()
                .copied()
                .take_while(|l| !is_option(l)),
        )
        .collect::<Vec<_>>()
        .join(" ");
    let from = block
        .find("[default: ")
        .unwrap_or_else(|| panic!("{section} {flag} has no default"))
        + "[default: ".len();
    block[from..][..block[from..].find(']').unwrap()].to_string()
}

/// The message the code gives for the puma-eye-in-hand scenario with `from` replaced by `to`.
fn refusal(from: &str, to: &str) -> String {
    let text = std::fs::read_to_string(root().join("scenarios/puma-eye-in-hand.toml")).unwrap();
    assert!(text.contains(from), "puma-eye-in-hand.toml has no `{from}`");
    match runtime::scenario::Scenario::from_toml(&text.replacen(from, to, 1)) {
        Ok(_) => panic!("`{to}` is accepted"),
        Err(e) => e.to_string(),
    }
}

/// A small count as the manual writes it in words.
fn in_words(n: usize) -> &'static str {
    [
        "zero", "one", "two", "three", "four", "five", "six", "seven", "eight",
    ][n]
}

/// Command-line defaults the pages state.
pub fn cli_defaults() -> Vec<(&'static str, String)> {
    let priority = cli_default("executive run", "--priority");
    let mut stated = vec![
        (
            "modes.md",
            format!("the plant at `--priority` (default {priority};"),
        ),
        (
            "quickstart.md",
            format!("(`--priority`, default {priority} for the plant)"),
        ),
        (
            "quickstart.md",
            format!("(default `{}`)", cli_default("bench sim", "--out")),
        ),
        (
            "faults.md",
            format!(
                "in realtime for {} s (`--duration`)",
                cli_default("bench soak", "--duration")
            ),
        ),
        (
            "faults.md",
            format!(
                "with a fault every {} s (`--every`, at least {} s)",
                cli_default("bench soak", "--every"),
                bench::soak::MIN_EVERY_S
            ),
        ),
        (
            "benchmarks.md",
            format!(
                "default {} s of puma-eye-in-hand) on a copy of the scenario with the run log in files of {} MiB, the newest {} kept",
                cli_default("bench memory", "--duration"),
                cli_default("bench memory", "--log-file-mb"),
                cli_default("bench memory", "--log-keep-files"),
            ),
        ),
        (
            "benchmarks.md",
            format!(
                "every {} s of wall time (`--every`;",
                cli_default("bench memory", "--every")
            ),
        ),
        (
            "benchmarks.md",
            format!(
                "after the first {} simulated seconds against {} MB",
                bench::memory::SETTLE_S,
                bench::memory::GROWTH_LIMIT_BYTES / 1_000_000
            ),
        ),
        (
            "benchmarks.md",
            format!(
                "sudo ./target/release/bench jitter --interval-us {} --duration {} --priority {} --cpu {}",
                cli_default("bench jitter", "--interval-us"),
                cli_default("bench jitter", "--duration"),
                cli_default("bench jitter", "--priority"),
                cli_default("bench jitter", "--cpu"),
            ),
        ),
    ];
    // "`--out` (default `runs/bench-<name>`)": every benchmark but sim.
    for name in [
        "jitter", "hop", "loop", "lockstep", "link", "soak", "memory", "compute", "all",
    ] {
        let out = cli_default(&format!("bench {name}"), "--out");
        assert_eq!(out, format!("runs/bench-{name}"), "bench {name}'s --out");
    }
    stated.push((
        "benchmarks.md",
        "to `--out` (default `runs/bench-<name>`)".into(),
    ));
    stated
}

/// What `bench all` runs and the targets it checks.
pub fn bench_all() -> Vec<(&'static str, String)> {
    use bench::all::*;
    let [s1, s2, s3] = HOP_STRATEGIES;
    let [small, large] = HOP_PAYLOADS;
    assert_eq!(large % 1024, 0);
    vec![
        (
            "benchmarks.md",
            format!(
                "hop ({s1}, {s2} and {s3}, each at {small} B and {} KiB), loop ({} rounds) and compute in sequence on the last CPU at priority {PRIORITY}",
                large / 1024,
                in_words(LOOP_ROUNDS)
            ),
        ),
        (
            "benchmarks.md",
            format!(
                "| wake-up p99 within {WAKEUP_P99_OVER_CYCLICTEST}× cyclictest's p99 | jitter |"
            ),
        ),
        (
            "benchmarks.md",
            format!("| each hop within {HOP_OVER_RAW}× raw iceoryx2 at p50 and p99 | hop |"),
        ),
        (
            "benchmarks.md",
            format!(
                "| the loop's round trip within {LOOP_P50_OVER_CHAIN}× (p50) and {LOOP_P99_OVER_CHAIN}× (p99) of the raw chain plus the steps | loop |"
            ),
        ),
        (
            "benchmarks.md",
            format!(
                "| controller step p99 ≤ {CONTROLLER_STEP_P99_US} µs; observer step p99 ≤ {OBSERVER_STEP_P99_US} µs; plant step p99 ≤ {PLANT_STEP_P99_US} µs | compute |"
            ),
        ),
    ]
}

/// Constants of the real-time set-up, the exit codes, the link and the base directory.
pub fn constants() -> Vec<(&'static str, String)> {
    use runtime::{clock, exit, ipc, monitor, placement};
    let rust = std::fs::read_to_string(root().join("Cargo.toml")).unwrap();
    let rust = rust
        .lines()
        .find_map(|l| l.strip_prefix("rust-version = "))
        .expect("the workspace states its rust-version")
        .trim_matches('"')
        .to_string();
    vec![
        (
            "modes.md",
            format!("timer slack of {} ns", clock::TIMER_SLACK_NS),
        ),
        (
            "modes.md",
            format!(
                "/dev/cpu_dma_latency held at {} for the life",
                clock::DMA_LATENCY_US
            ),
        ),
        (
            "quickstart.md",
            format!("| /dev/cpu_dma_latency held at {} |", clock::DMA_LATENCY_US),
        ),
        ("quickstart.md", format!("Rust {rust} or newer")),
        (
            "outputs.md",
            format!("| {} | the run passed:", exit::PASSED),
        ),
        (
            "outputs.md",
            format!("| {} | the run ran and did not pass;", exit::FAILED),
        ),
        (
            "outputs.md",
            format!(
                "| {} | the run could not be set up or supervised:",
                exit::ERROR
            ),
        ),
        (
            "outputs.md",
            format!(
                "| {} | an output write failed (EX_IOERR)",
                exit::WRITE_FAILED
            ),
        ),
        (
            "shared-machine.md",
            format!("exits with {} (EX_IOERR)", exit::WRITE_FAILED),
        ),
        (
            "outputs.md",
            format!(
                "HdrHistogram (nanoseconds, {} significant digits",
                monitor::SIGNIFICANT_DIGITS
            ),
        ),
        (
            "two-hosts.md",
            format!(
                "links beat to each other every {} ms",
                placement::LINK_BEAT_EVERY_MS
            ),
        ),
        (
            "two-hosts.md",
            format!(
                "That thread waits at most {} ms at a time",
                placement::LINK_WAKE_RECHECK_MS
            ),
        ),
        (
            "shared-machine.md",
            format!("is at most {} bytes long", ipc::BASE_DIR_MAX),
        ),
        (
            "shared-machine.md",
            format!(
                "the node is made on a thread of its own, and after {} s the process gives up",
                ipc::NODE_WITHIN_S
            ),
        ),
        (
            "shared-machine.md",
            format!(
                "a run needs about {} for its shared-memory segments",
                ipc::SHM_BYTES_NEEDED
            ),
        ),
        (
            "paper.md",
            format!(
                "a frame with fewer than {} such points",
                model::camera::MIN_POINTS
            ),
        ),
        (
            "your-robot.md",
            format!(
                "the camera's six velocities need at least {}",
                in_words(runtime::scenario::MIN_ARM_JOINTS)
            ),
        ),
        (
            "your-robot.md",
            format!(
                "the fewest that keep λ·h/substeps at or below {} (half the bound, a margin for the accuracy RK4 loses near it), at most {};",
                runtime::scenario::stability::AUTO_STEP,
                runtime::scenario::stability::MAX_SUBSTEPS
            ),
        ),
    ]
}

/// What the pages say of the shipped scenario files.
pub fn shipped() -> Vec<(&'static str, String)> {
    let load = |name: &str| {
        runtime::scenario::Scenario::load(&root().join(format!("scenarios/{name}.toml")))
            .unwrap_or_else(|e| panic!("{name}: {e}"))
            .spec
    };
    let (puma, paper) = (load("puma-eye-in-hand"), load("paper-ideal"));
    let (ur5, panda) = (load("ur5-eye-in-hand"), load("panda-eye-in-hand"));
    let one = |v: &[f64], what: &str| {
        assert!(
            v.iter().all(|x| *x == v[0]),
            "{what} is not one value: {v:?}"
        );
        v[0]
    };
    let ur5_xi = ur5.controller.k_xi.clone().expect("the UR5's k_xi");
    let puma_xi = puma.controller.k_xi.clone().expect("the Puma's k_xi");
    assert!(ur5_xi[3] > puma_xi[3], "the UR5's wrist K_ξ is not raised");
    let mut stated = vec![
        (
            "quickstart.md",
            format!(
                "runs {} s of the scenario in realtime at {} kHz",
                puma.duration_s,
                1000.0 / f64::from(puma.plant.period_us)
            ),
        ),
        (
            "quickstart.md",
            format!(
                "`paper-ideal` (a {} kHz camera",
                paper.camera.rate_hz / 1000.0
            ),
        ),
        (
            "quickstart.md",
            format!("`puma-eye-in-hand` ({} Hz camera", puma.camera.rate_hz),
        ),
        (
            "your-robot.md",
            format!(
                "The shipped files raise K_c ({} for the UR5, {} for the Panda) and the UR5's wrist K_ξ ({})",
                one(&ur5.controller.k_c, "the UR5's K_c"),
                one(&panda.controller.k_c, "the Panda's K_c"),
                one(&ur5_xi[3..], "the UR5's wrist K_ξ")
            ),
        ),
    ];
    for name in [
        "ur5-eye-in-hand",
        "ur5-ideal",
        "panda-eye-in-hand",
        "panda-ideal",
    ] {
        let s = load(name);
        let c = &s.convergence;
        let eps = s.controller.epsilon.expect("an epsilon");
        if name.starts_with("ur5") {
            stated.push(("your-robot.md", format!("`ur5-*` use ε = {eps}")));
        } else {
            stated.push((
                "your-robot.md",
                format!("The shipped Panda files keep {eps}"),
            ));
        }
        stated.push((
            "your-robot.md",
            format!(
                "`[convergence]`** is {} mm / {}°, not paper-ideal's {} mm / {}°",
                c.position_m * 1e3,
                c.rotation_deg,
                paper.convergence.position_m * 1e3,
                paper.convergence.rotation_deg
            ),
        ));
    }
    stated
}

/// The wire codes the pages' prose quotes (the tables between the contract markers are
/// generated).
pub fn codes() -> Vec<(&'static str, String)> {
    use runtime::contract::{Command, ControllerMode as Mode, NodeState, Role};
    vec![
        (
            "contract.md",
            format!(
                "published `state = {}` (READY) with `role = {}` (observer) and `role = {}` (controller)",
                NodeState::Ready.code(),
                Role::Observer.code(),
                Role::Controller.code()
            ),
        ),
        (
            "contract.md",
            format!("`command = {}` (START)", Command::Start.code()),
        ),
        (
            "contract.md",
            format!(
                "count `VISION_HOLD` ({}) answers in a row",
                Mode::VisionHold.code()
            ),
        ),
        ("contract.md", format!("`TRACK` ({})", Mode::Track.code())),
        (
            "faults.md",
            format!(
                "says so in its mode ({} and {})",
                Mode::SingularHold.code(),
                Mode::InvalidInput.code()
            ),
        ),
        (
            "faults.md",
            format!("(`LIMIT_HOLD`, {})", Mode::LimitHold.code()),
        ),
        (
            "faults.md",
            format!("holds the posture (`mode = {}`)", Mode::StaleHold.code()),
        ),
        (
            "modes.md",
            format!(
                "holds the arm's posture (`mode = {}`, stale estimate;",
                Mode::StaleHold.code()
            ),
        ),
    ]
}

/// The run log's and the live view's settings.
pub fn viewers() -> Vec<(&'static str, String)> {
    use executive::supervisor::{live, metrics};
    let cli = std::fs::read_to_string(root().join("docs/reference/cli.md")).unwrap();
    let said = format!("`--live` at ws://{}", live::DEFAULT_ADDR);
    assert!(
        cli.contains(&said),
        "`executive run --help` does not say {said}"
    );
    let quantiles: Vec<String> = metrics::QUANTILES.iter().map(f64::to_string).collect();
    vec![
        ("run-log.md", format!("default `{}`,", live::DEFAULT_ADDR)),
        (
            "run-log.md",
            format!(
                "on `{}` with the same `vfx_msgs/msg/RunControl` schema",
                executive::supervisor::ports::OTHERS_CONTROL_TOPIC
            ),
        ),
        (
            "run-log.md",
            format!("| summary | quantiles {} |", quantiles.join(", ")),
        ),
        (
            "run-log.md",
            format!("the subscribers' {}-sample", runtime::ipc::RECORDER_BUFFER),
        ),
    ]
}

/// Refusals the pages quote or paraphrase, made by the code from a changed shipped scenario.
pub fn refusals() -> Vec<(&'static str, String)> {
    let rate = refusal("rate_hz = 60.0", "rate_hz = 2000.0");
    let probability = refusal("frame_dropout = 0.0", "frame_dropout = 1.0");
    assert!(
        probability.contains("[0, 1)"),
        "a probability of 1 is refused with: {probability}"
    );
    let gain = refusal("k_e = [10.0, 10.0", "k_e = [200.0, 10.0");
    let said = gain
        .split("; ")
        .last()
        .expect("the K_e message says what to keep it below")
        .to_string();
    let below = runtime::scenario::MAX_KE_TIMES_FRAME_PERIOD;
    vec![
        ("scenarios.md", format!("```\n{rate}\n```")),
        ("scenarios.md", "probabilities in [0, 1)".into()),
        ("scenarios.md", format!("\"... {said}\")")),
        (
            "scenarios.md",
            format!("each K_e times the camera's frame period is below {below}"),
        ),
    ]
}

/// What the pages say about how a test was made, against the test's source.
pub fn how_tested() -> Vec<(&'static str, String)> {
    let shared = std::fs::read_to_string(root().join("bench/tests/shared_machine.rs")).unwrap();
    let mut stated = vec![];
    for (size, said) in [
        (
            "1m",
            "Tested in a private mount namespace with a 1 MiB tmpfs over /dev/shm.",
        ),
        ("512m", "Tested with `--out` on a 512 MiB tmpfs"),
    ] {
        assert!(
            shared.contains(&format!("-o size={size} tmpfs")),
            "shared_machine.rs mounts no {size} tmpfs"
        );
        stated.push(("shared-machine.md", said.to_string()));
    }
    assert!(shared.contains("for round in 0..20 {"));
    stated.push((
        "shared-machine.md",
        "exactly one runs (tested 20 times)".into(),
    ));
    stated
}
