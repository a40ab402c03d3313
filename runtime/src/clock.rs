//! Clocks and real-time set-up: CLOCK_MONOTONIC time, absolute-deadline periodic wake-ups
//! (`clock_nanosleep(TIMER_ABSTIME)`, optional spin tail), SCHED_FIFO, CPU pinning, mlockall
//! and timer slack, each degrading with one clear warning when the privilege is missing.

use std::fmt;

/// CLOCK_MONOTONIC in nanoseconds.
#[inline]
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes a timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until CLOCK_MONOTONIC reaches `t_ns` (absolute), restarting after signals.
#[inline]
pub fn sleep_until(t_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: a valid timespec; no remaining-time output with TIMER_ABSTIME.
        let r = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if r != libc::EINTR {
            return;
        }
    }
}

/// How a process waits for its inputs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Strategy {
    /// Block on the iceoryx2 listener (futex/socket wake-up). The default: with three
    /// processes on two cores, spinning starves someone.
    Event,
    /// Busy-poll the subscriber.
    Spin,
    /// Poll for `spin_ns`, then block.
    Hybrid { spin_ns: u64 },
}

impl Strategy {
    pub fn parse(s: &str) -> Result<Self, UnknownStrategy> {
        match s {
            "event" => Ok(Strategy::Event),
            "spin" => Ok(Strategy::Spin),
            "hybrid" => Ok(Strategy::Hybrid { spin_ns: 50_000 }),
            other => Err(UnknownStrategy(other.chars().take(80).collect())),
        }
    }
}

/// A strategy that is not event, spin or hybrid.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UnknownStrategy(pub String);

impl fmt::Display for UnknownStrategy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "`{}` is not a strategy: use event, spin or hybrid",
            self.0
        )
    }
}

impl std::error::Error for UnknownStrategy {}

/// Why a scheduling or CPU request was not carried out.
#[derive(Debug)]
pub enum CpuError {
    /// The CPU is not one of this machine's.
    NoSuchCpu(usize),
    /// Pinning to the CPU was refused.
    Pin(usize),
    /// A system call failed: which, and the OS error.
    Call {
        call: &'static str,
        source: std::io::Error,
    },
}

impl fmt::Display for CpuError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CpuError::NoSuchCpu(c) => write!(f, "CPU {c} does not exist here"),
            CpuError::Pin(c) => write!(f, "could not pin to CPU {c}"),
            CpuError::Call { call, source } => write!(f, "{call}: {source}"),
        }
    }
}

impl std::error::Error for CpuError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            CpuError::Call { source, .. } => Some(source),
            _ => None,
        }
    }
}

fn last_os_error(call: &'static str) -> CpuError {
    CpuError::Call {
        call,
        source: std::io::Error::last_os_error(),
    }
}

impl fmt::Display for Strategy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Strategy::Event => write!(f, "event"),
            Strategy::Spin => write!(f, "spin"),
            Strategy::Hybrid { .. } => write!(f, "hybrid"),
        }
    }
}

/// What real-time set-up a process asks for.
#[derive(Clone, Copy, Debug, Default)]
pub struct RtRequest {
    /// SCHED_FIFO priority (1–99); None keeps SCHED_OTHER.
    pub priority: Option<u8>,
    /// Pin to this CPU.
    pub cpu: Option<usize>,
    pub lock_memory: bool,
}

/// What the set-up achieved; every step that failed left a warning.
#[derive(Clone, Debug, Default)]
pub struct RtReport {
    pub fifo: bool,
    pub pinned: bool,
    /// SCHED_BATCH (lockstep's set-up, [`batch`]).
    pub batch: bool,
    pub memory_locked: bool,
    pub timer_slack_ns: Option<u64>,
    /// /dev/cpu_dma_latency held at 0 µs (as cyclictest does): the CPUs stay out of deep
    /// idle states while the process runs.
    pub dma_latency_zero: bool,
    pub warnings: Vec<String>,
}

/// The timer slack the realtime set-up asks for (ns): the kernel must not coalesce wake-ups.
pub const TIMER_SLACK_NS: u64 = 1;

/// The wake-up latency (µs) the realtime set-up holds /dev/cpu_dma_latency at.
pub const DMA_LATENCY_US: i32 = 0;

/// Keeps /dev/cpu_dma_latency at [`DMA_LATENCY_US`] for the life of the process (the kernel drops the request
/// when the file is closed, so the file is deliberately kept open).
fn hold_cpu_dma_latency_zero() -> std::io::Result<()> {
    use std::io::Write;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/cpu_dma_latency")?;
    f.write_all(&DMA_LATENCY_US.to_ne_bytes())?;
    std::mem::forget(f);
    Ok(())
}

/// Applies the request to the calling thread. Never fails: each step that cannot be done
/// (not root and no CAP_SYS_NICE, no such CPU, RLIMIT_MEMLOCK too small) becomes one warning.
pub fn setup_realtime(req: &RtRequest) -> RtReport {
    let mut rep = RtReport::default();
    // SAFETY: prctl with PR_SET_TIMERSLACK takes an unsigned long.
    let slack = TIMER_SLACK_NS as libc::c_ulong;
    if unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, slack, 0, 0, 0) } == 0 {
        rep.timer_slack_ns = Some(TIMER_SLACK_NS);
    } else {
        rep.warnings.push(format!(
            "timer slack not set: {}",
            std::io::Error::last_os_error()
        ));
    }
    if req.priority.is_some() {
        match hold_cpu_dma_latency_zero() {
            Ok(()) => rep.dma_latency_zero = true,
            Err(e) => rep.warnings.push(format!(
                "/dev/cpu_dma_latency: {e}: idle states may add wake-up latency"
            )),
        }
    }
    if req.lock_memory {
        // SAFETY: mlockall has no memory-safety preconditions.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
            rep.memory_locked = true;
        } else {
            rep.warnings.push(format!(
                "mlockall failed ({}): pages may fault in the loop; run as root or raise RLIMIT_MEMLOCK",
                std::io::Error::last_os_error()
            ));
        }
    }
    if let Some(cpu) = req.cpu {
        match pin(cpu) {
            Ok(()) => rep.pinned = true,
            Err(e) => rep.warnings.push(format!("{e}; not pinned")),
        }
    }
    if let Some(p) = req.priority {
        use thread_priority::{
            RealtimeThreadSchedulePolicy, ThreadPriority, ThreadPriorityValue, ThreadSchedulePolicy,
        };
        let value = ThreadPriorityValue::try_from(p.clamp(1, 99));
        let result = match value {
            Ok(v) => thread_priority::set_thread_priority_and_policy(
                thread_priority::thread_native_id(),
                ThreadPriority::Crossplatform(v),
                ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
            )
            .map_err(|e| format!("{e:?}")),
            Err(e) => Err(e.to_string()),
        };
        match result {
            Ok(()) => rep.fifo = true,
            Err(e) => rep.warnings.push(format!(
                "SCHED_FIFO priority {p} not set ({e}): running under SCHED_OTHER; run as root or grant CAP_SYS_NICE"
            )),
        }
    }
    rep
}

/// Puts the calling thread under SCHED_BATCH, lockstep's policy: the three processes share
/// one CPU and hand it on in turn (plant → observer → controller → plant), and under
/// SCHED_OTHER each notification made the woken process preempt the notifying one before it
/// had finished its tick, which then ran its rest after another switch: about four context
/// switches a tick instead of three (`perf record -e sched:sched_switch` over 5000 ticks). A SCHED_BATCH process
/// does not preempt on wake-up; it runs when the one before it sleeps. Needs no privilege.
pub fn batch() -> Result<(), CpuError> {
    let p = libc::sched_param { sched_priority: 0 };
    // SAFETY: pid 0 is the calling thread; `p` is a valid sched_param for SCHED_BATCH.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_BATCH, &p) } == 0 {
        Ok(())
    } else {
        Err(last_os_error("SCHED_BATCH"))
    }
}

/// Pins the calling thread (and the threads it starts afterwards) to `cpu`, whatever CPUs it
/// was allowed before (a process started by one kept off `cpu` inherits that mask).
pub fn pin(cpu: usize) -> Result<(), CpuError> {
    if !cpu_exists(cpu) {
        return Err(CpuError::NoSuchCpu(cpu));
    }
    // The CPU by number, not from core_affinity's list of the CPUs allowed now.
    if core_affinity::set_for_current(core_affinity::CoreId { id: cpu }) {
        Ok(())
    } else {
        Err(CpuError::Pin(cpu))
    }
}

/// Whether `cpu` is a CPU of this machine (and fits a cpu_set_t).
pub fn cpu_exists(cpu: usize) -> bool {
    // SAFETY: sysconf has no preconditions.
    let configured = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_CONF) };
    cpu < usize::try_from(configured).unwrap_or(0) && cpu < libc::CPU_SETSIZE as usize
}

/// The CPUs the calling thread may run on, in order (empty if they cannot be read).
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; the call gets its true size; every
    // index asked is below CPU_SETSIZE.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return vec![];
        }
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect()
    }
}

/// Keeps the calling thread (and the threads it starts afterwards) off `cpu`: on every other
/// CPU it may run on now. Nothing changes when that would leave no CPU.
pub fn keep_off(cpu: usize) -> Result<(), CpuError> {
    if !cpu_exists(cpu) {
        return Err(CpuError::NoSuchCpu(cpu));
    }
    // SAFETY: a zeroed cpu_set_t is a valid empty set; the calls get its true size; cpu is
    // below CPU_SETSIZE.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        let size = std::mem::size_of::<libc::cpu_set_t>();
        if libc::sched_getaffinity(0, size, &mut set) != 0 {
            return Err(last_os_error("sched_getaffinity"));
        }
        if !libc::CPU_ISSET(cpu, &set) || libc::CPU_COUNT(&set) < 2 {
            return Ok(());
        }
        libc::CPU_CLR(cpu, &mut set);
        if libc::sched_setaffinity(0, size, &set) != 0 {
            return Err(last_os_error("sched_setaffinity (keeping off a CPU)"));
        }
    }
    Ok(())
}

/// A periodic clock on absolute deadlines: tick k is due at `start + k·period`.
#[derive(Clone, Copy, Debug)]
pub struct PeriodicClock {
    start_ns: u64,
    period_ns: u64,
    /// Sleep until this long before the deadline, then spin the rest (0: no spin tail).
    spin_tail_ns: u64,
}

impl PeriodicClock {
    pub fn new(start_ns: u64, period_ns: u64, spin_tail_ns: u64) -> Self {
        Self {
            start_ns,
            period_ns,
            spin_tail_ns,
        }
    }

    pub fn deadline(&self, k: u64) -> u64 {
        self.start_ns + k * self.period_ns
    }

    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Waits for tick k's deadline and returns the wake-up lateness (ns, ≥ 0).
    #[inline]
    pub fn wait(&self, k: u64) -> u64 {
        let t = self.deadline(k);
        if self.spin_tail_ns > 0 {
            sleep_until(t.saturating_sub(self.spin_tail_ns));
            while now_ns() < t {
                std::hint::spin_loop();
            }
        } else {
            sleep_until(t);
        }
        now_ns().saturating_sub(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strategies_parse_and_bad_names_are_refused() {
        assert_eq!(Strategy::parse("event"), Ok(Strategy::Event));
        assert_eq!(Strategy::parse("spin"), Ok(Strategy::Spin));
        assert!(matches!(
            Strategy::parse("hybrid"),
            Ok(Strategy::Hybrid { .. })
        ));
        assert!(
            Strategy::parse("poll")
                .unwrap_err()
                .to_string()
                .contains("`poll`")
        );
    }

    #[test]
    fn lockstep_policy_is_sched_batch_for_the_calling_thread_only() {
        // A thread of its own: the policy is per thread, and the test harness's must stay.
        let policies = std::thread::spawn(|| {
            batch().unwrap();
            // SAFETY: sched_getscheduler(0) reads the calling thread's policy.
            let mine = unsafe { libc::sched_getscheduler(0) };
            // SAFETY: as above, in a thread this one started.
            let inherited = std::thread::spawn(|| unsafe { libc::sched_getscheduler(0) })
                .join()
                .unwrap();
            (mine, inherited)
        })
        .join()
        .unwrap();
        assert_eq!(policies, (libc::SCHED_BATCH, libc::SCHED_BATCH));
        // SAFETY: as above.
        assert_eq!(unsafe { libc::sched_getscheduler(0) }, libc::SCHED_OTHER);
    }

    #[test]
    fn sleeping_until_a_deadline_does_not_wake_early() {
        let c = PeriodicClock::new(now_ns(), 200_000, 0);
        for k in 1..20 {
            c.wait(k);
            assert!(now_ns() >= c.deadline(k));
        }
    }

    #[test]
    fn a_cpu_that_does_not_exist_is_a_warning_not_an_error() {
        // A CPU that does not exist is a warning, and the call returns (an unprivileged run as
        // a whole: bench/tests/shared_machine.rs).
        let r = setup_realtime(&RtRequest {
            priority: None,
            cpu: Some(10_000),
            lock_memory: false,
        });
        assert!(!r.pinned);
        assert!(r.warnings.iter().any(|w| w.contains("CPU 10000")));
    }
}
