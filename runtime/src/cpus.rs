//! Where plant, observer and controller run: `--cpus`, parsed once into [`Cpus`], and the rule
//! `auto` follows.

use crate::clock::{allowed_cpus, cpu_exists};
use crate::driver::Mode;

/// The CPUs of plant, observer and controller.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cpus {
    /// The rule of [`auto`] for the run's mode.
    Auto,
    /// No pinning.
    Unpinned,
    /// Plant, observer and controller on these CPUs.
    Each([usize; 3]),
}

/// Why a `--cpus` value is refused.
#[derive(Debug, PartialEq, Eq)]
pub enum CpusError {
    NotACpuNumber(String),
    NoSuchCpu(usize),
    /// Not three CPUs (plant, observer, controller).
    Count(usize),
}

impl std::fmt::Display for CpusError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NotACpuNumber(c) => write!(f, "`{c}` is not a CPU number"),
            Self::NoSuchCpu(n) => write!(f, "CPU {n} does not exist here"),
            Self::Count(n) => write!(f, "give three CPUs (plant,observer,controller), got {n}"),
        }
    }
}

impl std::error::Error for CpusError {}

impl Cpus {
    /// `auto`, `none` (or empty), or three CPU numbers `P,O,C` that exist here.
    pub fn parse(text: &str) -> Result<Self, CpusError> {
        match text {
            "auto" => return Ok(Self::Auto),
            "none" | "" => return Ok(Self::Unpinned),
            _ => {}
        }
        let cpus = text
            .split(',')
            .map(|c| {
                let n = c
                    .trim()
                    .parse::<usize>()
                    .map_err(|_| CpusError::NotACpuNumber(c.to_string()))?;
                if cpu_exists(n) {
                    Ok(n)
                } else {
                    Err(CpusError::NoSuchCpu(n))
                }
            })
            .collect::<Result<Vec<_>, _>>()?;
        let each =
            <[usize; 3]>::try_from(cpus.as_slice()).map_err(|_| CpusError::Count(cpus.len()))?;
        Ok(Self::Each(each))
    }

    /// The CPUs of plant, observer and controller in `mode` (empty: no pinning).
    pub fn of(self, mode: Mode) -> Vec<usize> {
        match self {
            Self::Auto => auto(mode),
            Self::Unpinned => vec![],
            Self::Each(each) => each.to_vec(),
        }
    }
}

impl std::fmt::Display for Cpus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Auto => f.write_str("auto"),
            Self::Unpinned => f.write_str("none"),
            Self::Each([p, o, c]) => write!(f, "{p},{o},{c}"),
        }
    }
}

/// Where `--cpus auto` puts plant, observer and controller, from the CPUs this process may
/// run on (empty: fewer than two, no pinning). Realtime: the plant alone on the last, the
/// others on the first. Lockstep: all three on the last (its processes take turns: on one
/// CPU each hop is a context switch, where a wake-up on another CPU costs several times that
/// on a virtual machine, see `bench lockstep`); the executive records on the others.
pub fn auto(mode: Mode) -> Vec<usize> {
    auto_among(&allowed_cpus(), mode)
}

/// [`auto`] for the CPUs `allowed` (ascending).
fn auto_among(allowed: &[usize], mode: Mode) -> Vec<usize> {
    match (allowed.first(), allowed.last()) {
        (Some(&first), Some(&last)) if first != last => match mode {
            Mode::Lockstep => vec![last; 3],
            Mode::Realtime => vec![last, first, first],
        },
        _ => vec![],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// modes.md's rule for `--cpus auto`: realtime puts the plant alone on the last CPU and
    /// the others on the first; lockstep puts all three on the last; fewer than two CPUs, no
    /// pinning.
    #[test]
    fn auto_is_the_rule_the_manual_states() {
        assert_eq!(auto_among(&[0, 1], Mode::Realtime), [1, 0, 0]);
        assert_eq!(auto_among(&[2, 3, 5], Mode::Realtime), [5, 2, 2]);
        assert_eq!(auto_among(&[0, 1], Mode::Lockstep), [1, 1, 1]);
        assert_eq!(auto_among(&[2, 3, 5], Mode::Lockstep), [5, 5, 5]);
        assert_eq!(auto_among(&[3], Mode::Realtime), Vec::<usize>::new());
        assert_eq!(auto_among(&[3], Mode::Lockstep), Vec::<usize>::new());
        assert_eq!(auto_among(&[], Mode::Realtime), Vec::<usize>::new());
        let page = include_str!("../../docs/modes.md");
        let flat = page.split_whitespace().collect::<Vec<_>>().join(" ");
        for said in [
            "realtime: the plant alone on the last CPU, the observer and the controller on the first",
            "lockstep: all three on the last CPU",
            "With fewer than two CPUs, `auto` pins nothing.",
        ] {
            assert!(flat.contains(said), "modes.md no longer says \"{said}\"");
        }
    }

    #[test]
    fn cpus_are_auto_none_or_three_numbers_that_exist() {
        assert_eq!(Cpus::parse("auto"), Ok(Cpus::Auto));
        assert_eq!(Cpus::parse("none"), Ok(Cpus::Unpinned));
        assert_eq!(Cpus::parse("0, 0,0"), Ok(Cpus::Each([0, 0, 0])));
        assert_eq!(Cpus::parse("0,0"), Err(CpusError::Count(2)));
        assert_eq!(
            Cpus::parse("0,x,0"),
            Err(CpusError::NotACpuNumber("x".into()))
        );
        assert_eq!(Cpus::parse("0,0,100000"), Err(CpusError::NoSuchCpu(100000)));
        assert_eq!(Cpus::Each([1, 0, 0]).to_string(), "1,0,0");
        assert_eq!(Cpus::Unpinned.of(Mode::Realtime), Vec::<usize>::new());
        assert_eq!(Cpus::Each([1, 0, 0]).of(Mode::Lockstep), [1, 0, 0]);
    }
}
