//! Faults a run can be given (the scenario's `[[faults]]`, `--fault KIND@SECONDS[:ARG]`): one
//! file per kind, each with its command-line arguments, what it takes from a file, its checks,
//! its description for `executive check`, and where it acts. A new kind is a new file and its
//! line in [`FaultKind`] and [`FaultKind::kind`].
//!
//! Where they act: the supervisor (kill, stall: signals to a process), the plant's camera
//! (drop-frames, nan-frame, outliers, freeze-frame: [`CameraFault::on_capture`]), the plant's
//! target (move-target) and the controller (nan-torque, late-torque).

mod drop_frames;
mod freeze_frame;
mod kill;
mod late_torque;
mod move_target;
mod nan_frame;
mod nan_torque;
mod outliers;
mod stall;

use crate::scenario::error::{ScenarioError, err, non_negative};
use model::camera::Features;
use serde::{Deserialize, Serialize};

/// What a fault does (each variant's file says how).
#[cfg_attr(feature = "reference", derive(schemars::JsonSchema))]
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum FaultKind {
    DropFrames,
    NanFrame,
    Outliers,
    NanTorque,
    LateTorque,
    Kill,
    Stall,
    MoveTarget,
    FreezeFrame,
}

impl FaultKind {
    /// Every kind, in the order the help lists them.
    pub const ALL: [FaultKind; 9] = [
        FaultKind::Kill,
        FaultKind::Stall,
        FaultKind::DropFrames,
        FaultKind::NanFrame,
        FaultKind::Outliers,
        FaultKind::FreezeFrame,
        FaultKind::LateTorque,
        FaultKind::NanTorque,
        FaultKind::MoveTarget,
    ];

    /// The kind's definition (its file).
    fn kind(self) -> &'static Kind {
        match self {
            FaultKind::DropFrames => &drop_frames::KIND,
            FaultKind::NanFrame => &nan_frame::KIND,
            FaultKind::Outliers => &outliers::KIND,
            FaultKind::NanTorque => &nan_torque::KIND,
            FaultKind::LateTorque => &late_torque::KIND,
            FaultKind::Kill => &kill::KIND,
            FaultKind::Stall => &stall::KIND,
            FaultKind::MoveTarget => &move_target::KIND,
            FaultKind::FreezeFrame => &freeze_frame::KIND,
        }
    }

    /// The kind as written in a scenario and on the command line.
    pub fn name(self) -> &'static str {
        self.kind().name
    }

    /// Where the fault acts.
    pub fn acts(self) -> Acts {
        self.kind().acts
    }
}

/// Where a fault acts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Acts {
    /// The supervisor signals a process.
    Supervisor,
    /// The plant's camera changes or loses frames ([`CameraFault`]).
    Camera,
    /// The plant moves the target.
    Target,
    /// The controller process changes or delays its torque.
    Controller,
}

impl Acts {
    /// Where, in words (the report's "injected: … (in the …)").
    pub fn place(self) -> &'static str {
        match self {
            Acts::Supervisor => "executive",
            Acts::Camera | Acts::Target => "plant's camera",
            Acts::Controller => "controller",
        }
    }
}

/// A parameter a fault may take besides its kind and time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Param {
    Duration,
    Ticks,
    Magnitude,
    Shift,
    Turn,
    Process,
}

impl Param {
    const ALL: [Param; 6] = [
        Param::Magnitude,
        Param::Shift,
        Param::Turn,
        Param::Process,
        Param::Ticks,
        Param::Duration,
    ];

    /// Its key in a scenario's `[[faults]]`.
    fn key(self) -> &'static str {
        match self {
            Param::Duration => "duration_s",
            Param::Ticks => "ticks",
            Param::Magnitude => "magnitude_px",
            Param::Shift => "shift_m",
            Param::Turn => "turn_deg",
            Param::Process => "process",
        }
    }

    /// What it is, for a command line's error.
    fn what(self) -> &'static str {
        match self {
            Param::Duration => "the duration",
            Param::Ticks => "the tick count",
            Param::Magnitude => "the shift in pixels",
            Param::Shift => "the shift",
            Param::Turn => "the turn",
            Param::Process => "the process",
        }
    }

    /// Given in `f` (a zero duration or tick count is not given).
    fn given(self, f: &FaultSpec) -> bool {
        match self {
            Param::Duration => f.duration_s != 0.0,
            Param::Ticks => f.ticks != 0,
            Param::Magnitude => f.magnitude_px.is_some(),
            Param::Shift => f.shift_m.is_some(),
            Param::Turn => f.turn_deg.is_some(),
            Param::Process => f.process.is_some(),
        }
    }

    /// Sets it in `f` from the command line's text.
    fn set(self, f: &mut FaultSpec, text: &str) -> Result<(), Problem> {
        let number = || {
            text.parse::<f64>()
                .map_err(|_| Problem::NotANumber(self.what()))
        };
        match self {
            Param::Duration => f.duration_s = number()?,
            Param::Ticks => f.ticks = text.parse().map_err(|_| Problem::NotANumber(self.what()))?,
            Param::Magnitude => f.magnitude_px = Some(number()?),
            Param::Shift => f.shift_m = Some(number()?),
            Param::Turn => f.turn_deg = Some(number()?),
            Param::Process => f.process = Some(text.to_string()),
        }
        Ok(())
    }
}

/// A command-line argument after the time.
struct Arg {
    param: Param,
    /// Taken when the argument is not given; `None`: the parameter stays unset (the kind's
    /// own default), unless `required`.
    default: Option<&'static str>,
    /// Missing, it is an error with this question.
    required: Option<&'static str>,
}

/// One kind of fault: its file's definition.
struct Kind {
    name: &'static str,
    acts: Acts,
    /// An example of the command line's form.
    example: &'static str,
    /// The command line's arguments after the time, in order.
    args: &'static [Arg],
    /// What it takes from a file besides `at_s`.
    takes: &'static [Param],
    /// The checks of its own parameters' values (`key` names a parameter of this fault).
    check: fn(&FaultSpec, &dyn Fn(&str) -> String) -> Result<(), ScenarioError>,
    /// What it does, for `executive check`.
    describe: fn(&FaultSpec) -> String,
    /// For camera faults: what it does to a frame captured at `k` within its window.
    frame: Option<fn(&mut CameraFault, u64, &mut Features) -> FrameEffect>,
}

/// One fault: what, when (simulated time from the start) and its parameters.
#[cfg_attr(feature = "reference", derive(schemars::JsonSchema))]
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    /// drop-frames, nan-frame, outliers, nan-torque, late-torque, kill, stall, move-target or
    /// freeze-frame (docs/faults.md says what each does and which of the keys below it takes).
    pub kind: FaultKind,
    /// When it begins (simulated seconds from the start).
    pub at_s: f64,
    /// How long it lasts (s), for the kinds with a window.
    #[serde(default)]
    pub duration_s: f64,
    /// How many ticks, for late-torque.
    #[serde(default)]
    pub ticks: u32,
    /// For outliers: the shift (px), 40 if not given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub magnitude_px: Option<f64>,
    /// For move-target: how far (m, along the target's x axis), 0.05 if not given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shift_m: Option<f64>,
    /// For move-target: the turn about the target's z axis (deg), 0 if not given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub turn_deg: Option<f64>,
    /// For kill and stall: plant, observer or controller.
    #[serde(default)]
    pub process: Option<String>,
}

/// A `--fault` the command line cannot take: the argument (its first 200 characters) and
/// what is wrong with it.
#[derive(Clone, Debug, PartialEq)]
pub struct BadFault {
    pub arg: String,
    pub problem: Problem,
}

/// What is wrong with a `--fault`.
#[derive(Clone, Debug, PartialEq)]
pub enum Problem {
    NoAt,
    UnknownKind,
    /// The time, or the named parameter, is not a number.
    NotANumber(&'static str),
    /// A required argument is missing: the question it answers.
    Missing(&'static str),
    /// An argument more than the kind takes.
    TooMany(String),
}

impl std::fmt::Display for BadFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let why = match &self.problem {
            Problem::NoAt => "no @".to_string(),
            Problem::UnknownKind => "unknown kind".to_string(),
            Problem::NotANumber(what) => format!("{what} is not a number"),
            Problem::Missing(question) => question.to_string(),
            Problem::TooMany(extra) => format!("`{extra}` is one argument too many for this kind"),
        };
        let examples: Vec<&str> = FaultKind::ALL.iter().map(|k| k.kind().example).collect();
        write!(
            f,
            "--fault `{}`: {why} (KIND@SECONDS[:ARG], e.g. {})",
            self.arg,
            examples.join(", ")
        )
    }
}

impl std::error::Error for BadFault {}

/// The command line's form with an example of every kind.
pub fn help() -> String {
    let examples: Vec<&str> = FaultKind::ALL.iter().map(|k| k.kind().example).collect();
    format!(
        "Inject a fault, KIND@SECONDS[:ARG]: {}. Repeatable; added to the scenario's [[faults]]",
        examples.join(", ")
    )
}

impl FaultSpec {
    /// Parses the command line's `KIND@SECONDS[:ARG...]` (each kind's file gives its
    /// arguments: [`help`] lists an example of each).
    pub fn parse(s: &str) -> Result<Self, BadFault> {
        let bad = |problem: Problem| BadFault {
            arg: s.chars().take(200).collect(),
            problem,
        };
        let (kind, rest) = s.split_once('@').ok_or_else(|| bad(Problem::NoAt))?;
        let kind = FaultKind::ALL
            .into_iter()
            .find(|k| k.name() == kind)
            .ok_or_else(|| bad(Problem::UnknownKind))?;
        let mut parts = rest.split(':');
        let at_s: f64 = parts
            .next()
            .unwrap_or("")
            .parse()
            .map_err(|_| bad(Problem::NotANumber("the time")))?;
        let mut f = FaultSpec {
            kind,
            at_s,
            duration_s: 0.0,
            ticks: 0,
            magnitude_px: None,
            shift_m: None,
            turn_deg: None,
            process: None,
        };
        let args = kind.kind().args;
        for a in args {
            match (parts.next(), a.default, a.required) {
                (Some(text), _, _) | (None, Some(text), _) => {
                    a.param.set(&mut f, text).map_err(bad)?
                }
                (None, None, Some(question)) => return Err(bad(Problem::Missing(question))),
                (None, None, None) => {}
            }
        }
        if let Some(extra) = parts.next() {
            return Err(bad(Problem::TooMany(extra.chars().take(80).collect())));
        }
        Ok(f)
    }

    /// The checks of a scenario's fault `i` in a run of `duration_s`: the time within the run,
    /// no parameter the kind does not take, then the kind's own.
    pub(crate) fn validate(&self, i: usize, duration_s: f64) -> Result<(), ScenarioError> {
        let f = self;
        let key = |k: &str| format!("faults[{i}].{k}");
        if !(f.at_s.is_finite() && f.at_s >= 0.0 && f.at_s <= duration_s) {
            return Err(err(
                key("at_s"),
                format!(
                    "must be within the run, 0..={} s, got {}",
                    duration_s, f.at_s
                ),
            ));
        }
        non_negative(&key("duration_s"), f.duration_s)?;
        let kind = f.kind.kind();
        for p in Param::ALL {
            if p.given(f) && !kind.takes.contains(&p) {
                let takers: Vec<&str> = FaultKind::ALL
                    .iter()
                    .map(|k| k.kind())
                    .filter(|k| k.takes.contains(&p))
                    .map(|k| k.name)
                    .collect();
                return Err(err(key(p.key()), format!("only for {}", in_words(&takers))));
            }
        }
        (kind.check)(f, &key)
    }

    /// What it does, in words (`executive check`).
    pub fn describe(&self) -> String {
        (self.kind.kind().describe)(self)
    }

    /// The outliers' shift (px).
    pub fn magnitude(&self) -> f64 {
        self.magnitude_px.unwrap_or(outliers::DEFAULT_PX)
    }

    /// move-target's shift (m).
    pub fn shift(&self) -> f64 {
        self.shift_m.unwrap_or(move_target::DEFAULT_SHIFT_M)
    }

    /// move-target's turn (deg).
    pub fn turn(&self) -> f64 {
        self.turn_deg.unwrap_or(0.0)
    }

    /// The tick the fault starts at.
    pub fn tick(&self, period_s: f64) -> u64 {
        (self.at_s / period_s).round() as u64
    }

    /// The tick it ends at (exclusive).
    pub fn end_tick(&self, period_s: f64) -> u64 {
        self.tick(period_s) + (self.duration_s / period_s).round() as u64
    }
}

/// `a`, `a and b`, `a, b and c`.
fn in_words(names: &[&str]) -> String {
    match names {
        [] => String::new(),
        [one] => one.to_string(),
        [rest @ .., last] => format!("{} and {last}", rest.join(", ")),
    }
}

/// A positive duration: the check of the kinds that last.
fn lasting(f: &FaultSpec, key: &dyn Fn(&str) -> String) -> Result<(), ScenarioError> {
    if f.duration_s > 0.0 {
        Ok(())
    } else {
        Err(err(
            key("duration_s"),
            format!("must be positive for {}", f.kind.name()),
        ))
    }
}

/// What a camera fault does to a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameEffect {
    /// The frame goes out (perhaps changed).
    Keep,
    /// The frame is lost.
    Lose,
    /// The camera sends its last frame again in its place: its capture time and features.
    Repeat,
}

/// A camera fault of a run, by capture tick, with what it has done so far.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraFault {
    pub spec: FaultSpec,
    /// The capture ticks it acts on, [from, to) (`to = from` for a single frame).
    pub from: u64,
    pub to: u64,
    /// A single-frame fault already acted.
    pub fired: bool,
}

impl CameraFault {
    /// The camera faults among `faults`, at a tick period of `period_s`.
    pub fn of(faults: &[FaultSpec], period_s: f64) -> Vec<CameraFault> {
        faults
            .iter()
            .filter(|f| f.kind.kind().frame.is_some())
            .map(|f| CameraFault {
                spec: f.clone(),
                from: f.tick(period_s),
                to: f.end_tick(period_s),
                fired: false,
            })
            .collect()
    }

    /// Within [from, to).
    pub fn covers(&self, k: u64) -> bool {
        (self.from..self.to).contains(&k)
    }

    /// What it does to the frame captured at tick `k` (changed in place, lost, or repeated).
    pub fn on_capture(&mut self, k: u64, features: &mut Features) -> FrameEffect {
        match self.spec.kind.kind().frame {
            Some(frame) => frame(self, k, features),
            None => FrameEffect::Keep,
        }
    }
}
