//! The policy's cases, after Erlang/OTP's `supervisor_SUITE`: restart types against exit
//! kinds, the budget and its escalation, startup deadlines, hangs, strategies, stop order.

use super::*;

const MS: u64 = 1_000_000;
const S: u64 = 1_000 * MS;

fn limits() -> Limits {
    Limits {
        startup_timeout_ns: 10 * S,
        heartbeat_timeout_ns: 500 * MS,
        restart_delay_ns: 10 * MS,
        max_restarts: 3,
        max_restarts_total: 6,
        restart_window_ns: 60 * S,
    }
}

fn child(name: &str, restart: RestartPolicy, depends_on: &[usize]) -> ChildSpec {
    ChildSpec {
        name: name.into(),
        restart,
        depends_on: depends_on.to_vec(),
    }
}

/// sim <- motion <- behaviors (each depends on the one before), all permanent.
fn chain(strategy: Option<Strategy>) -> Policy {
    let specs = vec![
        child("sim", RestartPolicy::Permanent, &[]),
        child("motion", RestartPolicy::Permanent, &[0]),
        child("behaviors", RestartPolicy::Permanent, &[1]),
    ];
    let groups = strategy
        .map(|strategy| Group {
            name: "base".into(),
            strategy,
            members: vec![0, 1, 2],
        })
        .into_iter()
        .collect();
    Policy::new(specs, groups, limits())
}

/// Drives a policy: carries spawns out at once and answers kills with a signal exit.
struct Harness {
    p: Policy,
    now: u64,
    spawned: Vec<usize>,
    killed: Vec<(usize, KillReason)>,
    escalated: Vec<(usize, Spent)>,
}

impl Harness {
    fn new(p: Policy) -> Self {
        Self {
            p,
            now: 0,
            spawned: Vec::new(),
            killed: Vec::new(),
            escalated: Vec::new(),
        }
    }

    fn run(&mut self, mut commands: Vec<Command>) {
        while let Some(c) = commands.pop() {
            match c {
                Command::Spawn(i) => {
                    self.spawned.push(i);
                    commands.extend(self.p.on(Event::Spawned(i), self.now));
                }
                Command::Kill { child, reason } => {
                    self.killed.push((child, reason));
                    commands.extend(self.p.on(
                        Event::Exited {
                            child,
                            exit: Exit::Signal,
                        },
                        self.now,
                    ));
                }
                Command::Escalate { child, spent } => self.escalated.push((child, spent)),
            }
        }
    }

    /// Advances time to `t` and ticks.
    fn at(&mut self, t: u64) {
        self.now = t;
        let c = self.p.tick(t);
        self.run(c);
    }

    /// Every live child beats (ready).
    fn beat_all(&mut self) {
        for i in 0..self.p.specs().len() {
            let c = self.p.on(
                Event::Heartbeat {
                    child: i,
                    ready: true,
                },
                self.now,
            );
            self.run(c);
        }
    }

    /// Lets `dur` pass with every child beating every 100 ms.
    fn idle(&mut self, dur: u64) {
        let end = self.now + dur;
        while self.now < end {
            let t = (self.now + 100 * MS).min(end);
            self.at(t);
            self.beat_all();
        }
    }

    fn exit(&mut self, child: usize, exit: Exit) {
        let c = self.p.on(Event::Exited { child, exit }, self.now);
        self.run(c);
    }

    fn state(&self, i: usize) -> SupervisedState {
        self.p.child(i).state
    }

    /// Starts everything: each tick spawns what is due, each beat makes it ready.
    fn start_all(mut self) -> Self {
        for _ in 0..self.p.specs().len() {
            let t = self.now + MS;
            self.at(t);
            self.beat_all();
        }
        for i in 0..self.p.specs().len() {
            assert_eq!(self.state(i), SupervisedState::Running, "child {i}");
        }
        self.spawned.clear();
        self
    }
}

#[test]
fn children_start_in_dependency_order_each_once_its_dependencies_are_ready() {
    let mut h = Harness::new(chain(None));
    h.at(0);
    assert_eq!(h.spawned, vec![0], "only sim: motion waits for it");
    h.at(5 * MS);
    assert_eq!(h.spawned, vec![0], "sim is not ready yet");
    h.beat_all();
    h.at(6 * MS);
    assert_eq!(h.spawned, vec![0, 1]);
    h.beat_all();
    h.at(7 * MS);
    assert_eq!(h.spawned, vec![0, 1, 2]);
}

/// Restart type x exit kind: whether the child comes back, and the state it is left in.
#[test]
fn restart_types_against_exit_kinds() {
    use RestartPolicy::{Permanent, Temporary, Transient};
    use SupervisedState::{Exited, Failed, Restarting};
    // (restart type, how it ends, hang?, expected state right after, expected last exit)
    let cases = [
        (Permanent, Exit::Normal, false, Restarting, ExitKind::Normal),
        (Permanent, Exit::Error, false, Restarting, ExitKind::Error),
        (Permanent, Exit::Signal, false, Restarting, ExitKind::Signal),
        (Permanent, Exit::Signal, true, Restarting, ExitKind::Hung),
        (Transient, Exit::Normal, false, Exited, ExitKind::Normal),
        (Transient, Exit::Error, false, Restarting, ExitKind::Error),
        (Transient, Exit::Signal, false, Restarting, ExitKind::Signal),
        (Transient, Exit::Signal, true, Restarting, ExitKind::Hung),
        (Temporary, Exit::Normal, false, Exited, ExitKind::Normal),
        (Temporary, Exit::Error, false, Failed, ExitKind::Error),
        (Temporary, Exit::Signal, false, Failed, ExitKind::Signal),
        (Temporary, Exit::Signal, true, Failed, ExitKind::Hung),
    ];
    for (restart, exit, hang, want, want_exit) in cases {
        let case = format!("{restart:?} x {exit:?} (hang: {hang})");
        let p = Policy::new(vec![child("a", restart, &[])], Vec::new(), limits());
        let mut h = Harness::new(p).start_all();
        if hang {
            // Silent past the deadline: the policy kills it, the kill's exit is a signal.
            h.at(h.now + 501 * MS);
            assert_eq!(h.killed, vec![(0, KillReason::Hung)], "{case}");
        } else {
            h.exit(0, exit);
        }
        assert_eq!(h.state(0), want, "{case}");
        assert_eq!(h.p.child(0).last_exit, want_exit, "{case}");
        // After the delay it comes back, or stays down.
        h.at(h.now + 10 * MS);
        let back = want == Restarting;
        assert_eq!(h.spawned == vec![0], back, "{case}");
        assert_eq!(h.p.child(0).n_restarts, u32::from(back), "{case}");
        assert_eq!(h.p.child(0).alive, back, "{case}");
        assert!(h.escalated.is_empty(), "{case}");
    }
}

#[test]
fn a_restart_waits_for_its_delay() {
    let mut h = Harness::new(chain(None)).start_all();
    h.exit(1, Exit::Signal);
    h.at(h.now + 9 * MS);
    assert!(h.spawned.is_empty(), "the delay has not passed");
    h.at(h.now + MS);
    assert_eq!(h.spawned, vec![1]);
}

#[test]
fn the_intensity_within_the_period_escalates_when_exceeded() {
    let mut h = Harness::new(chain(None)).start_all();
    // Three restarts of motion within the window are granted, the fourth escalates.
    for k in 0..3 {
        h.exit(1, Exit::Error);
        assert!(h.escalated.is_empty(), "restart {k}");
        h.at(h.now + 10 * MS);
        h.beat_all();
        assert_eq!(h.state(1), SupervisedState::Running);
    }
    h.exit(1, Exit::Error);
    assert_eq!(
        h.escalated,
        vec![(1, Spent::CrashLoop { restarts: 4 })],
        "a crash loop"
    );
    assert_eq!(h.state(1), SupervisedState::Failed);
}

#[test]
fn restarts_spread_wider_than_the_period_never_escalate() {
    let mut h = Harness::new(chain(None)).start_all();
    for _ in 0..20 {
        h.exit(2, Exit::Signal);
        h.idle(21 * S);
    }
    assert!(h.escalated.is_empty());
    assert!(h.killed.is_empty(), "no hang while all beat");
    assert_eq!(h.p.child(2).n_restarts, 20);
}

#[test]
fn many_children_failing_together_escalate_as_systemic() {
    let specs = (0..8)
        .map(|k| child(&format!("p{k}"), RestartPolicy::Permanent, &[]))
        .collect();
    let mut h = Harness::new(Policy::new(specs, Vec::new(), limits())).start_all();
    for k in 0..6 {
        h.exit(k, Exit::Signal);
    }
    assert!(h.escalated.is_empty(), "six in the window are granted");
    h.exit(6, Exit::Signal);
    assert_eq!(h.escalated, vec![(6, Spent::Systemic { restarts: 7 })]);
}

#[test]
fn a_child_not_ready_by_its_startup_deadline_is_killed_and_restarted() {
    let p = Policy::new(
        vec![child("a", RestartPolicy::Permanent, &[])],
        Vec::new(),
        limits(),
    );
    let mut h = Harness::new(p);
    h.at(0);
    h.at(10 * S);
    assert!(h.killed.is_empty(), "at the deadline, not past it");
    h.at(10 * S + 1);
    assert_eq!(h.killed, vec![(0, KillReason::StartupDeadline)]);
    assert_eq!(h.p.child(0).last_exit, ExitKind::StartupDeadline);
    assert_eq!(h.state(0), SupervisedState::Restarting);
}

#[test]
fn a_hang_is_seen_after_the_heartbeat_timeout_and_not_before() {
    let mut h = Harness::new(chain(None)).start_all();
    let t0 = h.now;
    h.at(t0 + 500 * MS);
    assert!(h.killed.is_empty());
    // Motion stops beating; the others go on.
    for k in 1..=5 {
        h.now = t0 + 500 * MS + k * 100 * MS;
        for i in [0, 2] {
            let c = h.p.on(
                Event::Heartbeat {
                    child: i,
                    ready: true,
                },
                h.now,
            );
            h.run(c);
        }
        let c = h.p.tick(h.now);
        h.run(c);
    }
    assert_eq!(h.killed, vec![(1, KillReason::Hung)]);
    assert_eq!(h.p.child(1).last_exit, ExitKind::Hung);
}

#[test]
fn a_child_being_killed_is_killed_once_and_its_late_beats_change_nothing() {
    let mut h = Harness::new(chain(None)).start_all();
    let t = h.now + 501 * MS;
    // Everything fell silent: each is killed once; the exits have not arrived yet.
    let kills = h.p.tick(t);
    assert_eq!(kills.len(), 3);
    let late = h.p.on(
        Event::Heartbeat {
            child: 1,
            ready: true,
        },
        t,
    );
    assert!(late.is_empty());
    assert!(
        h.p.tick(t + MS).is_empty(),
        "no second kill while the first is under way"
    );
    h.now = t + MS;
    h.exit(1, Exit::Signal);
    assert_eq!(
        h.p.child(1).last_exit,
        ExitKind::Hung,
        "killed for the hang"
    );
}

#[test]
fn one_for_one_restarts_only_the_failed_child() {
    let mut h = Harness::new(chain(Some(Strategy::OneForOne))).start_all();
    h.exit(0, Exit::Signal);
    assert!(h.killed.is_empty());
    h.at(h.now + 10 * MS);
    assert_eq!(h.spawned, vec![0]);
    assert_eq!(h.state(1), SupervisedState::Running);
    assert_eq!(h.state(2), SupervisedState::Running);
}

#[test]
fn rest_for_one_restarts_the_children_started_after_the_failed_one_in_order() {
    let mut h = Harness::new(chain(Some(Strategy::RestForOne))).start_all();
    h.exit(1, Exit::Signal);
    assert_eq!(h.killed, vec![(2, KillReason::Sibling { failed: 1 })]);
    assert_eq!(h.state(0), SupervisedState::Running, "sim is untouched");
    // Motion comes back first; behaviors waits for it to be ready.
    h.at(h.now + 10 * MS);
    assert_eq!(h.spawned, vec![1]);
    h.at(h.now + MS);
    assert_eq!(h.spawned, vec![1], "behaviors waits for motion");
    h.beat_all();
    h.at(h.now + MS);
    assert_eq!(h.spawned, vec![1, 2]);
    // Only the failed child spent budget and counts the restart as its own failure.
    assert_eq!(h.p.child(1).last_exit, ExitKind::Signal);
    assert_eq!(h.p.child(2).n_restarts, 1);
}

#[test]
fn one_for_all_restarts_every_member() {
    let mut h = Harness::new(chain(Some(Strategy::OneForAll))).start_all();
    h.exit(1, Exit::Error);
    let mut killed: Vec<usize> = h.killed.iter().map(|(c, _)| *c).collect();
    killed.sort_unstable();
    assert_eq!(killed, vec![0, 2]);
    for _ in 0..3 {
        h.at(h.now + 10 * MS);
        h.beat_all();
    }
    assert_eq!(h.spawned, vec![0, 1, 2], "back in start order");
    for i in 0..3 {
        assert_eq!(h.state(i), SupervisedState::Running);
    }
}

#[test]
fn members_taken_down_with_a_sibling_do_not_spend_the_budget() {
    // Budget of 3 per child and 6 in all; 5 failures of sim take motion and behaviors down
    // 5 times each, which would be 15 restarts if siblings counted.
    let mut l = limits();
    l.max_restarts = 5;
    let specs = vec![
        child("sim", RestartPolicy::Permanent, &[]),
        child("motion", RestartPolicy::Permanent, &[0]),
        child("behaviors", RestartPolicy::Permanent, &[1]),
    ];
    let groups = vec![Group {
        name: "base".into(),
        strategy: Strategy::OneForAll,
        members: vec![0, 1, 2],
    }];
    let mut h = Harness::new(Policy::new(specs, groups, l)).start_all();
    for _ in 0..5 {
        h.exit(0, Exit::Signal);
        for _ in 0..3 {
            h.at(h.now + 10 * MS);
            h.beat_all();
        }
    }
    assert!(h.escalated.is_empty());
    assert_eq!(h.state(2), SupervisedState::Running);
}

#[test]
fn a_temporary_member_that_ends_takes_nobody_down() {
    let specs = vec![
        child("sim", RestartPolicy::Temporary, &[]),
        child("motion", RestartPolicy::Permanent, &[0]),
    ];
    let groups = vec![Group {
        name: "base".into(),
        strategy: Strategy::OneForAll,
        members: vec![0, 1],
    }];
    let mut h = Harness::new(Policy::new(specs, groups, limits())).start_all();
    h.exit(0, Exit::Error);
    assert!(h.killed.is_empty());
    assert_eq!(h.state(0), SupervisedState::Failed);
    assert_eq!(h.state(1), SupervisedState::Running);
}

#[test]
fn stop_goes_last_started_first_and_restarts_nothing() {
    let mut h = Harness::new(chain(None)).start_all();
    // behaviors restarted: it is the last started either way; restart motion to reorder.
    h.exit(1, Exit::Signal);
    h.at(h.now + 10 * MS);
    h.beat_all();
    assert_eq!(h.p.stop(), vec![1, 2, 0]);
    for i in [1, 2, 0] {
        h.exit(i, Exit::Normal);
        assert_eq!(h.state(i), SupervisedState::Stopped);
    }
    h.at(h.now + S);
    assert_eq!(h.spawned, vec![1], "nothing after the stop");
}

#[test]
fn stop_cancels_a_pending_restart() {
    let mut h = Harness::new(chain(None)).start_all();
    h.exit(2, Exit::Signal);
    assert_eq!(h.p.stop(), vec![1, 0]);
    assert_eq!(h.state(2), SupervisedState::Stopped);
    h.at(h.now + S);
    assert!(h.spawned.is_empty());
}

#[test]
fn the_deployment_is_finished_when_every_child_ended_for_good() {
    let specs = vec![
        child("a", RestartPolicy::Transient, &[]),
        child("b", RestartPolicy::Temporary, &[]),
    ];
    let mut h = Harness::new(Policy::new(specs, Vec::new(), limits())).start_all();
    assert_eq!(h.p.finished(), None);
    h.exit(0, Exit::Normal);
    assert_eq!(h.p.finished(), None);
    h.exit(1, Exit::Error);
    assert_eq!(h.p.finished(), Some(false), "b failed");
}

#[test]
fn a_spawn_that_fails_counts_as_a_failed_exit() {
    let p = Policy::new(
        vec![child("a", RestartPolicy::Permanent, &[])],
        Vec::new(),
        limits(),
    );
    let mut h = Harness::new(p);
    h.now = 0;
    let c = h.p.tick(0);
    assert_eq!(c, vec![Command::Spawn(0)]);
    let c = h.p.on(Event::SpawnFailed(0), 0);
    h.run(c);
    assert_eq!(h.p.child(0).last_exit, ExitKind::Error);
    assert_eq!(h.state(0), SupervisedState::Restarting);
}
