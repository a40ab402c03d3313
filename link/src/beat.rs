//! The links' beat. Each link publishes one to the other every 100 ms: that it is alive, and
//! the stamps from which the two hosts' clocks are compared as NTP compares them (RFC 5905's
//! on-wire calculation: four stamps, two on each clock, give the offset and the round trip,
//! and the offset is off by at most half the round trip). CLOCK_MONOTONIC counts from each
//! host's boot, so two hosts' stamps differ by an arbitrary offset; with it, a sample stamped
//! on the other host (`publish_ns`) can be timed on this one.

use iceoryx2::prelude::ZeroCopySend;

/// One beat, as it crosses.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("vfx::LinkBeat::v1")]
pub struct LinkBeat {
    pub seq: u64,
    /// The sender's clock when it sent this beat.
    pub sent_ns: u64,
    /// The newest beat the sender had heard from the receiver: the receiver's `sent_ns` of
    /// it (0: none yet) ...
    pub echo_sent_ns: u64,
    /// ... and the sender's clock when it heard it.
    pub echo_heard_ns: u64,
    /// [`FINAL`]: the sender has seen the run's final joint state.
    pub flags: u64,
}

/// The sender has seen the run's final joint state. Every beat after it says so, so the other
/// link learns that the run is over even when the final state itself was lost on the way.
pub const FINAL: u64 = 1;

/// One exchange: the other clock minus ours, and the round trip without the other side's
/// holding time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Exchange {
    pub offset_ns: i64,
    pub rtt_ns: u64,
}

/// The on-wire calculation: `t1` our send, `t2` their receipt (their clock), `t3` their send
/// (their clock), `t4` our receipt. None for stamps that cannot be one exchange (a negative
/// round trip).
pub fn exchange(t1: u64, t2: u64, t3: u64, t4: u64) -> Option<Exchange> {
    let (t1, t2, t3, t4) = (
        i128::from(t1),
        i128::from(t2),
        i128::from(t3),
        i128::from(t4),
    );
    let rtt = (t4 - t1) - (t3 - t2);
    if rtt < 0 || t3 < t2 || t4 < t1 {
        return None;
    }
    let offset = ((t2 - t1) + (t3 - t4)) / 2;
    Some(Exchange {
        offset_ns: i64::try_from(offset).ok()?,
        rtt_ns: u64::try_from(rtt).ok()?,
    })
}

/// Exchanges kept: 64 beats, 6.4 s.
pub const WINDOW: usize = 64;

/// The offset from the exchange with the shortest round trip among the last [`WINDOW`] (its
/// error is the smallest bound, half that round trip; the window follows a drifting clock).
#[derive(Debug)]
pub struct ClockOffset {
    ring: [Option<Exchange>; WINDOW],
    next: usize,
    pub exchanges: u64,
}

impl Default for ClockOffset {
    fn default() -> Self {
        Self {
            ring: [None; WINDOW],
            next: 0,
            exchanges: 0,
        }
    }
}

impl ClockOffset {
    pub fn push(&mut self, e: Exchange) {
        self.ring[self.next] = Some(e);
        self.next = (self.next + 1) % WINDOW;
        self.exchanges += 1;
    }

    /// The best exchange of the window, None before the first.
    pub fn best(&self) -> Option<Exchange> {
        self.ring.iter().flatten().copied().min_by_key(|e| e.rtt_ns)
    }
}

/// What this link heard of the other's beats: when the newest came (our clock) and what it
/// said, for the echo in ours.
#[derive(Debug, Default)]
pub struct Beats {
    pub sent: u64,
    pub heard: u64,
    /// The newest heard: its `sent_ns` (their clock) and our clock when it came.
    pub newest: Option<(u64, u64)>,
    pub clock: ClockOffset,
}

impl Beats {
    /// The next beat to send at `now`; `final_seen`: this link has seen the final state.
    pub fn next(&mut self, now: u64, final_seen: bool) -> LinkBeat {
        self.sent += 1;
        let (echo_sent_ns, echo_heard_ns) = self.newest.unwrap_or((0, 0));
        LinkBeat {
            seq: self.sent,
            sent_ns: now,
            echo_sent_ns,
            echo_heard_ns,
            flags: if final_seen { FINAL } else { 0 },
        }
    }

    /// A beat from the other link, heard at `now`; the exchange it completes, if any.
    pub fn heard(&mut self, b: &LinkBeat, now: u64) -> Option<Exchange> {
        self.heard += 1;
        self.newest = Some((b.sent_ns, now));
        if b.echo_sent_ns == 0 {
            return None;
        }
        let e = exchange(b.echo_sent_ns, b.echo_heard_ns, b.sent_ns, now)?;
        self.clock.push(e);
        Some(e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two simulated hosts, the other's clock `theta` ahead of ours, the way there taking
    /// `there`, the way back `back`, the other side holding the beat `hold`.
    fn one_exchange(theta: i64, there: u64, back: u64, hold: u64) -> Exchange {
        let t1 = 10_000_000_000u64;
        let t2 = (t1 + there).checked_add_signed(theta).unwrap();
        let t3 = t2 + hold;
        let t4 = (t3.checked_add_signed(-theta).unwrap()) + back;
        exchange(t1, t2, t3, t4).unwrap()
    }

    #[test]
    fn symmetric_ways_give_the_offset_exactly_and_the_round_trip_without_the_hold() {
        for theta in [0, 5_000_000_000, -3_000_000_000, 17] {
            let e = one_exchange(theta, 400_000, 400_000, 90_000_000);
            assert_eq!(e.offset_ns, theta);
            assert_eq!(e.rtt_ns, 800_000);
        }
    }

    #[test]
    fn asymmetric_ways_err_by_half_their_difference_within_half_the_round_trip() {
        let theta = 2_500_000_000;
        let e = one_exchange(theta, 900_000, 100_000, 50_000_000);
        assert_eq!(e.offset_ns - theta, (900_000 - 100_000) / 2);
        assert!((e.offset_ns - theta).unsigned_abs() <= e.rtt_ns / 2);
        assert_eq!(e.rtt_ns, 1_000_000);
    }

    #[test]
    fn stamps_that_are_not_one_exchange_are_refused() {
        // Their send before their receipt, our receipt before our send.
        assert!(exchange(10, 20, 15, 30).is_none());
        assert!(exchange(30, 20, 25, 10).is_none());
    }

    #[test]
    fn the_shortest_round_trip_of_the_window_wins_and_old_ones_leave_it() {
        let mut c = ClockOffset::default();
        assert!(c.best().is_none());
        c.push(Exchange {
            offset_ns: 7,
            rtt_ns: 100,
        });
        for i in 0..WINDOW as i64 - 1 {
            c.push(Exchange {
                offset_ns: i,
                rtt_ns: 1000 + i as u64,
            });
        }
        assert_eq!(c.best().unwrap().offset_ns, 7);
        // One more pushes the shortest out of the window.
        c.push(Exchange {
            offset_ns: -1,
            rtt_ns: 5000,
        });
        assert_eq!(c.best().unwrap().offset_ns, 0);
        assert_eq!(c.exchanges, WINDOW as u64 + 1);
    }

    #[test]
    fn two_links_beating_find_the_offset_between_their_clocks() {
        // Host b's clock is 4 s ahead; 300 µs each way; b answers 100 ms later.
        let theta = 4_000_000_000i64;
        let (mut a, mut b) = (Beats::default(), Beats::default());
        let mut t = 10_000_000_000u64; // a's clock
        let to_b = |t: u64| t.checked_add_signed(theta).unwrap();
        let mut found = None;
        for _ in 0..3 {
            let ba = a.next(t, false);
            t += 300_000;
            b.heard(&ba, to_b(t));
            t += 100_000_000;
            let bb = b.next(to_b(t), false);
            t += 300_000;
            found = a.heard(&bb, t).or(found);
        }
        let e = found.expect("an exchange after the first echo");
        assert_eq!(e.offset_ns, theta);
        assert_eq!(e.rtt_ns, 600_000);
        assert_eq!(a.clock.best().unwrap().offset_ns, theta);
        // b measures the same offset the other way round.
        assert_eq!(b.clock.best().unwrap().offset_ns, -theta);
        assert_eq!((a.sent, a.heard), (3, 3));
    }
}
