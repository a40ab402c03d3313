//! The supervision policy as a function: from what happened (an exit, a silence, the user's
//! stop, a failed write) to a typed [`Decision`]. It touches no process; the supervision
//! loop carries the decision out, and the tests below drive it against a fake process table.

use runtime::scenario::{OnFailure, SupervisionSpec};

pub use runtime::contract::Role;

/// What the supervisor saw.
#[derive(Clone, Debug, PartialEq)]
pub enum Happened {
    /// The process exited (code, or minus the signal that killed it).
    Exited { role: Role, code: i32 },
    /// Its heartbeat has been silent for `heartbeat_timeout_ms`.
    Silent { role: Role },
    /// Silent past `hung_after_ms`.
    Hung { role: Role },
    /// Its heartbeat is back after a silence.
    Back { role: Role },
    /// A restarted process reports RUNNING.
    Rejoined { role: Role },
    /// Starting a process again failed.
    RestartFailed { role: Role },
    /// The link that carries the role's part of the run heard nothing from the other host
    /// for its silence limit: that host, or the network to it, is gone.
    PeerGone { role: Role },
    /// SIGINT or SIGTERM to the executive.
    UserStop,
    /// An output file could not be written.
    WriteFailed,
    /// The plant published its final state.
    Final,
}

/// What to do about it.
#[derive(Clone, Debug, PartialEq)]
pub enum Decision {
    /// Start the process again, to rejoin the run under way.
    Restart(Role),
    /// STOP to every process: the controller stops first, the plant holds the robot in its
    /// safe stop, then ends the run.
    StopInOrder { why: String },
    /// RESUME to the plant: it leaves a safe stop a failure caused.
    Resume,
    /// SIGKILL; its exit then comes as [`Happened::Exited`].
    Kill(Role),
    /// Nothing to do (said why, for the report).
    Nothing { why: String },
}

/// The policy and what it has decided so far.
#[derive(Clone, Debug)]
pub struct Policy {
    on_failure: OnFailure,
    max_restarts: u32,
    /// A STOP was sent, the user stopped, or the plant ended the run.
    ending: bool,
    user_stopped: bool,
}

impl Policy {
    pub fn new(spec: &SupervisionSpec) -> Self {
        Self {
            on_failure: spec.on_failure,
            max_restarts: spec.max_restarts,
            ending: false,
            user_stopped: false,
        }
    }

    /// The run is ending: nothing is restarted or resumed any more.
    pub fn ending(&self) -> bool {
        self.ending
    }

    pub fn user_stopped(&self) -> bool {
        self.user_stopped
    }

    /// The restarts a run may make, all processes together.
    pub fn max_restarts(&self) -> u32 {
        self.max_restarts
    }

    fn stop(&mut self, why: String) -> Decision {
        if self.ending {
            return Decision::Nothing {
                why: format!("{why}, but the run is ending"),
            };
        }
        self.ending = true;
        Decision::StopInOrder { why }
    }

    /// What to do about `h`, with `restarts_used` restarts made so far (all processes).
    pub fn decide(&mut self, h: &Happened, restarts_used: u32) -> Decision {
        match *h {
            Happened::Exited { code: 0, .. } if self.ending => Decision::Nothing {
                why: "exited at the end of the run".into(),
            },
            Happened::Exited { role, .. } => {
                if self.ending {
                    Decision::Nothing {
                        why: "the run is ending".into(),
                    }
                } else if self.on_failure == OnFailure::Stop {
                    self.stop("restart policy `stop`".into())
                } else if role == Role::Plant {
                    self.stop(
                        "the plant is never restarted (the robot's state died with it)".into(),
                    )
                } else if restarts_used >= self.max_restarts {
                    self.stop(format!(
                        "no restart left ({restarts_used} of {} used)",
                        self.max_restarts
                    ))
                } else {
                    Decision::Restart(role)
                }
            }
            Happened::RestartFailed { role } => {
                self.stop(format!("restarting {} failed", role.name()))
            }
            // A new link would wait for the other host forever: this host's part is over.
            Happened::PeerGone { .. } => self.stop("the other host is gone".into()),
            Happened::Silent { .. } => Decision::Nothing {
                why: "silent: reported; hung_after_ms decides".into(),
            },
            Happened::Hung { role } => Decision::Kill(role),
            // Under `restart` the loop is to resume: a process that was only silent is back,
            // so the plant may leave a safe stop the silence caused.
            Happened::Back { .. } if self.on_failure == OnFailure::Restart && !self.ending => {
                Decision::Resume
            }
            Happened::Back { .. } => Decision::Nothing {
                why: "back, but the safe stop stays (policy `stop`, or the run is ending)".into(),
            },
            Happened::Rejoined { .. } if !self.ending => Decision::Resume,
            Happened::Rejoined { .. } => Decision::Nothing {
                why: "the run is stopping".into(),
            },
            Happened::UserStop => {
                self.user_stopped = true;
                self.stop("stopped by the user (SIGINT/SIGTERM)".into())
            }
            Happened::WriteFailed => self.stop("an output write failed".into()),
            Happened::Final => {
                self.ending = true;
                Decision::Nothing {
                    why: "the plant's final state".into(),
                }
            }
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn spec(on_failure: OnFailure, max_restarts: u32) -> SupervisionSpec {
        SupervisionSpec {
            on_failure,
            max_restarts,
            heartbeat_timeout_ms: 300,
            hung_after_ms: 2000,
            stop_hold_ms: 250,
        }
    }

    /// A process table that carries the decisions out: restarts make new incarnations, kills
    /// become exits, a STOP makes every live process exit 0.
    struct FakeTable {
        policy: Policy,
        alive: [bool; 3],
        restarts: u32,
        stopped: u32,
        resumed: u32,
        log: Vec<Decision>,
        spawn_fails: bool,
    }

    impl FakeTable {
        fn new(on_failure: OnFailure, max_restarts: u32) -> Self {
            Self {
                policy: Policy::new(&spec(on_failure, max_restarts)),
                alive: [true; 3],
                restarts: 0,
                stopped: 0,
                resumed: 0,
                log: vec![],
                spawn_fails: false,
            }
        }

        fn happen(&mut self, h: Happened) -> Decision {
            if let Happened::Exited { role, .. } = h {
                self.alive[role.index()] = false;
            }
            let d = self.policy.decide(&h, self.restarts);
            self.log.push(d.clone());
            match &d {
                Decision::Restart(role) if self.spawn_fails => {
                    self.happen(Happened::RestartFailed { role: *role });
                }
                Decision::Restart(role) => {
                    self.restarts += 1;
                    self.alive[role.index()] = true;
                }
                Decision::Kill(role) => {
                    self.happen(Happened::Exited {
                        role: *role,
                        code: -9,
                    });
                }
                Decision::StopInOrder { .. } => {
                    self.stopped += 1;
                    for role in Role::ALL {
                        if self.alive[role.index()] {
                            self.happen(Happened::Exited { role, code: 0 });
                        }
                    }
                }
                Decision::Resume => self.resumed += 1,
                Decision::Nothing { .. } => {}
            }
            d
        }
    }

    fn killed(role: Role) -> Happened {
        Happened::Exited { role, code: -9 }
    }

    #[test]
    fn under_stop_any_death_stops_the_rest_once_and_restarts_nothing() {
        for role in Role::ALL {
            let mut t = FakeTable::new(OnFailure::Stop, 3);
            let d = t.happen(killed(role));
            assert_eq!(
                d,
                Decision::StopInOrder {
                    why: "restart policy `stop`".into()
                }
            );
            assert_eq!((t.stopped, t.restarts), (1, 0), "{role:?}");
            assert!(t.alive.iter().all(|a| !a));
            // The others' exits after the STOP are not failures.
            assert!(
                t.log[1..]
                    .iter()
                    .all(|d| matches!(d, Decision::Nothing { .. }))
            );
        }
    }

    #[test]
    fn under_restart_observer_and_controller_come_back_until_the_bound() {
        let mut t = FakeTable::new(OnFailure::Restart, 3);
        for (n, role) in [Role::Observer, Role::Controller, Role::Observer]
            .into_iter()
            .enumerate()
        {
            assert_eq!(t.happen(killed(role)), Decision::Restart(role), "kill {n}");
            assert_eq!(t.happen(Happened::Rejoined { role }), Decision::Resume);
        }
        assert_eq!(t.restarts, 3);
        let d = t.happen(killed(Role::Controller));
        assert_eq!(
            d,
            Decision::StopInOrder {
                why: "no restart left (3 of 3 used)".into()
            }
        );
        assert_eq!((t.restarts, t.stopped, t.resumed), (3, 1, 3));
    }

    #[test]
    fn the_plant_is_never_restarted() {
        let mut t = FakeTable::new(OnFailure::Restart, 3);
        let d = t.happen(killed(Role::Plant));
        assert!(
            matches!(&d, Decision::StopInOrder { why } if why.contains("the plant is never restarted")),
            "{d:?}"
        );
        assert_eq!(t.restarts, 0);
    }

    #[test]
    fn a_hung_process_is_killed_and_then_handled_as_dead() {
        let mut t = FakeTable::new(OnFailure::Restart, 3);
        assert!(matches!(
            t.happen(Happened::Silent {
                role: Role::Observer
            }),
            Decision::Nothing { .. }
        ));
        assert_eq!(
            t.happen(Happened::Hung {
                role: Role::Observer
            }),
            Decision::Kill(Role::Observer)
        );
        // The kill's exit came back through the policy: a restart.
        assert_eq!(t.log[2], Decision::Restart(Role::Observer));
        assert_eq!(t.restarts, 1);
    }

    #[test]
    fn a_stalled_process_that_comes_back_resumes_only_under_restart() {
        let mut t = FakeTable::new(OnFailure::Restart, 3);
        assert_eq!(
            t.happen(Happened::Back {
                role: Role::Controller
            }),
            Decision::Resume
        );
        let mut t = FakeTable::new(OnFailure::Stop, 3);
        assert!(matches!(
            t.happen(Happened::Back {
                role: Role::Controller
            }),
            Decision::Nothing { .. }
        ));
    }

    #[test]
    fn a_stop_during_a_restart_is_not_undone_by_the_rejoin() {
        let mut t = FakeTable::new(OnFailure::Restart, 3);
        assert_eq!(
            t.happen(killed(Role::Observer)),
            Decision::Restart(Role::Observer)
        );
        // The user stops while the new observer is starting.
        assert!(matches!(
            t.happen(Happened::UserStop),
            Decision::StopInOrder { .. }
        ));
        let d = t.happen(Happened::Rejoined {
            role: Role::Observer,
        });
        assert!(matches!(d, Decision::Nothing { .. }), "{d:?}");
        assert_eq!(t.resumed, 0);
        assert!(t.policy.user_stopped());
    }

    #[test]
    fn after_the_users_stop_an_exit_is_no_failure_and_nothing_restarts() {
        let mut t = FakeTable::new(OnFailure::Restart, 3);
        t.happen(Happened::UserStop);
        // Ctrl-C reaches every process, which may exit with any code.
        let d = t.policy.decide(
            &Happened::Exited {
                role: Role::Controller,
                code: 130,
            },
            0,
        );
        assert!(matches!(d, Decision::Nothing { .. }), "{d:?}");
        assert_eq!(t.restarts, 0);
        assert_eq!(t.stopped, 1);
    }

    #[test]
    fn a_failed_restart_or_write_stops_in_order() {
        let mut t = FakeTable::new(OnFailure::Restart, 3);
        t.spawn_fails = true;
        t.happen(killed(Role::Controller));
        assert!(t.log.iter().any(|d| matches!(d,
            Decision::StopInOrder { why } if why == "restarting controller failed")));
        assert_eq!(t.stopped, 1);
        let mut t = FakeTable::new(OnFailure::Restart, 3);
        assert!(matches!(
            t.happen(Happened::WriteFailed),
            Decision::StopInOrder { .. }
        ));
        // Whatever happens next, no second STOP.
        t.happen(Happened::WriteFailed);
        assert_eq!(t.stopped, 1);
    }

    #[test]
    fn exits_after_the_final_state_are_the_normal_end() {
        let mut t = FakeTable::new(OnFailure::Restart, 3);
        t.happen(Happened::Final);
        for role in Role::ALL {
            let d = t.happen(Happened::Exited { role, code: 0 });
            assert!(matches!(d, Decision::Nothing { .. }), "{d:?}");
        }
        assert_eq!((t.stopped, t.restarts), (0, 0));
    }
}
