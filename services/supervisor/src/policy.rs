//! The supervisor's policy, without processes: events in (a child was spawned, beat, exited),
//! commands out (spawn, kill, escalate), with the time as an argument. The process layer
//! ([`crate::deployment`]) carries the commands out and reports what happened.
//!
//! In Erlang/OTP's terms, one supervisor with the deployment's processes as children:
//! - children start in dependency order, each once its dependencies are running (ready), and
//!   must report ready within the startup deadline;
//! - a child whose heartbeats stop for the heartbeat timeout is hung, and is killed;
//! - a child that ended is restarted or not by its restart type: `permanent` always,
//!   `transient` unless it exited normally, `temporary` never;
//! - a restart spends the [`RestartBudget`]; a spent budget escalates (the process layer
//!   engages the emergency stop and shuts the deployment down);
//! - a restart group's strategy says what restarts with a failed member: only it
//!   (`one_for_one`), it and the members started after it (`rest_for_one`), or all members
//!   (`one_for_all`). Members taken down with it do not spend the budget;
//! - a restarted child waits until its dependencies are back, so a group comes back up in
//!   start order;
//! - the deployment stops last started first.
//!
//! Times are wall-clock nanoseconds from any fixed origin.

use strata_core::supervision::{RestartPolicy, Strategy};
use strata_interfaces::msg::{ExitKind, SupervisedState};

use crate::budget::{RestartBudget, Spent};

/// A child, as the policy sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct ChildSpec {
    /// Its name, for logs and the budget.
    pub name: String,
    /// When it is restarted.
    pub restart: RestartPolicy,
    /// The children that must be running before it starts (indices, all before it).
    pub depends_on: Vec<usize>,
}

/// A restart group: members restart together as its strategy says.
#[derive(Debug, Clone, PartialEq)]
pub struct Group {
    /// Its name, for logs.
    pub name: String,
    /// What restarts with a failed member.
    pub strategy: Strategy,
    /// Its members, in start order.
    pub members: Vec<usize>,
}

/// Deadlines and limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// A spawned child must report ready within this.
    pub startup_timeout_ns: u64,
    /// A running child silent this long is hung.
    pub heartbeat_timeout_ns: u64,
    /// Wait between a child's end and its restart.
    pub restart_delay_ns: u64,
    /// Restarts of one child within the window before it counts as a crash loop.
    pub max_restarts: u32,
    /// Restarts of all children within the window before it counts as a systemic fault.
    pub max_restarts_total: u32,
    /// The budget's window.
    pub restart_window_ns: u64,
}

/// How a child ended, as `waitpid` tells it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// Status 0.
    Normal,
    /// A non-zero status.
    Error,
    /// Killed by a signal.
    Signal,
}

/// Why the policy wants a child killed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KillReason {
    /// It missed its heartbeat deadline.
    Hung,
    /// It did not report ready within the startup deadline.
    StartupDeadline,
    /// A member of its restart group failed, and the strategy restarts it too.
    Sibling {
        /// The member that failed.
        failed: usize,
    },
}

/// What the process layer must do.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// Start the child (then report [`Event::Spawned`] or [`Event::SpawnFailed`]).
    Spawn(usize),
    /// Kill the child at once (SIGKILL) and report its [`Event::Exited`].
    Kill {
        /// The child.
        child: usize,
        /// Why.
        reason: KillReason,
    },
    /// The restart budget is spent: engage the emergency stop and stop the deployment.
    Escalate {
        /// The child whose restart spent it.
        child: usize,
        /// How it was spent.
        spent: Spent,
    },
}

/// What happened to a child.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Event {
    /// A [`Command::Spawn`] succeeded.
    Spawned(usize),
    /// A [`Command::Spawn`] failed; treated as an exit with an error.
    SpawnFailed(usize),
    /// The child beat; `ready` when it reports ready or degraded.
    Heartbeat {
        /// The child.
        child: usize,
        /// Whether it reports ready (or degraded, which still works).
        ready: bool,
    },
    /// The child ended (reaped).
    Exited {
        /// The child.
        child: usize,
        /// How.
        exit: Exit,
    },
}

/// One child's supervision state.
#[derive(Debug, Clone, PartialEq)]
pub struct ChildState {
    /// Where it is in its life.
    pub state: SupervisedState,
    /// Whether a process of it is alive (spawned, not reaped yet).
    pub alive: bool,
    /// Restarts so far.
    pub n_restarts: u32,
    /// How it last ended.
    pub last_exit: ExitKind,
    /// When it was last spawned.
    pub started_ns: u64,
    /// When it last beat (0: not since it was spawned).
    pub last_heartbeat_ns: u64,
    /// When it is due to be restarted.
    pub restart_at_ns: Option<u64>,
    /// Why the policy asked for it to be killed, until its exit arrives.
    pub killing: Option<KillReason>,
}

impl ChildState {
    fn new() -> Self {
        Self {
            state: SupervisedState::Pending,
            alive: false,
            n_restarts: 0,
            last_exit: ExitKind::None,
            started_ns: 0,
            last_heartbeat_ns: 0,
            restart_at_ns: None,
            killing: None,
        }
    }
}

/// The policy's state: every child's, the budget, the start order.
#[derive(Debug, Clone)]
pub struct Policy {
    specs: Vec<ChildSpec>,
    group_of: Vec<Option<usize>>,
    groups: Vec<Group>,
    limits: Limits,
    budget: RestartBudget,
    children: Vec<ChildState>,
    /// Children in the order they were last spawned.
    start_order: Vec<usize>,
    stopping: bool,
}

impl Policy {
    /// A policy for `specs` (in start order) and `groups`.
    ///
    /// # Panics
    /// When a dependency or a group member is not an earlier child: the manifest's validation
    /// guarantees both.
    pub fn new(specs: Vec<ChildSpec>, groups: Vec<Group>, limits: Limits) -> Self {
        let mut group_of = vec![None; specs.len()];
        for (g, group) in groups.iter().enumerate() {
            for &m in &group.members {
                assert!(m < specs.len(), "group member {m} out of range");
                group_of[m] = Some(g);
            }
        }
        for (i, spec) in specs.iter().enumerate() {
            assert!(
                spec.depends_on.iter().all(|&d| d < i),
                "`{}` depends on a later child",
                spec.name
            );
        }
        Self {
            children: vec![ChildState::new(); specs.len()],
            group_of,
            groups,
            budget: RestartBudget::new(
                limits.max_restarts,
                limits.max_restarts_total,
                limits.restart_window_ns,
            ),
            limits,
            specs,
            start_order: Vec::new(),
            stopping: false,
        }
    }

    /// The children's specifications.
    pub fn specs(&self) -> &[ChildSpec] {
        &self.specs
    }

    /// Child `i`'s state.
    pub fn child(&self, i: usize) -> &ChildState {
        &self.children[i]
    }

    /// The restart group child `i` belongs to.
    pub fn group_of(&self, i: usize) -> Option<&Group> {
        self.group_of[i].map(|g| &self.groups[g])
    }

    /// Checks the deadlines and starts what is due: pending children whose dependencies
    /// run, restarts whose delay passed and whose dependencies are back.
    pub fn tick(&mut self, now_ns: u64) -> Vec<Command> {
        let mut commands = Vec::new();
        if self.stopping {
            return commands;
        }
        for i in 0..self.children.len() {
            let c = &mut self.children[i];
            if !c.alive || c.killing.is_some() {
                continue;
            }
            let reason = match c.state {
                SupervisedState::Running
                    if now_ns.saturating_sub(c.last_heartbeat_ns)
                        > self.limits.heartbeat_timeout_ns =>
                {
                    Some(KillReason::Hung)
                }
                SupervisedState::Starting
                    if now_ns.saturating_sub(c.started_ns) > self.limits.startup_timeout_ns =>
                {
                    Some(KillReason::StartupDeadline)
                }
                _ => None,
            };
            if let Some(reason) = reason {
                c.killing = Some(reason);
                commands.push(Command::Kill { child: i, reason });
            }
        }
        for i in 0..self.children.len() {
            let due = match self.children[i].state {
                SupervisedState::Pending => self.deps_running(i),
                SupervisedState::Restarting => {
                    self.children[i].restart_at_ns.is_some_and(|t| now_ns >= t)
                        && self.deps_settled(i)
                }
                _ => false,
            };
            if due {
                let c = &mut self.children[i];
                if c.state == SupervisedState::Restarting {
                    c.n_restarts += 1;
                }
                c.state = SupervisedState::Starting;
                c.alive = true;
                c.started_ns = now_ns;
                c.last_heartbeat_ns = 0;
                c.restart_at_ns = None;
                self.start_order.retain(|&s| s != i);
                self.start_order.push(i);
                commands.push(Command::Spawn(i));
            }
        }
        commands
    }

    /// Takes in what happened to a child; returns what to do about it.
    pub fn on(&mut self, event: Event, now_ns: u64) -> Vec<Command> {
        match event {
            Event::Spawned(_) => Vec::new(),
            Event::SpawnFailed(child) => self.ended(child, Exit::Error, now_ns),
            Event::Heartbeat { child, ready } => {
                let c = &mut self.children[child];
                if c.alive && c.killing.is_none() {
                    c.last_heartbeat_ns = now_ns;
                    if ready && c.state == SupervisedState::Starting {
                        c.state = SupervisedState::Running;
                    }
                }
                Vec::new()
            }
            Event::Exited { child, exit } => self.ended(child, exit, now_ns),
        }
    }

    fn ended(&mut self, i: usize, exit: Exit, now_ns: u64) -> Vec<Command> {
        let c = &mut self.children[i];
        if !c.alive {
            return Vec::new();
        }
        c.alive = false;
        let killing = c.killing.take();
        c.last_exit = match (killing, exit) {
            (Some(KillReason::Hung), _) => ExitKind::Hung,
            (Some(KillReason::StartupDeadline), _) => ExitKind::StartupDeadline,
            (_, Exit::Normal) => ExitKind::Normal,
            (_, Exit::Error) => ExitKind::Error,
            (_, Exit::Signal) => ExitKind::Signal,
        };
        if self.stopping {
            c.state = SupervisedState::Stopped;
            return Vec::new();
        }
        // Taken down with a failed sibling: back once the sibling is, without spending budget.
        if let Some(KillReason::Sibling { .. }) = killing {
            c.state = SupervisedState::Restarting;
            c.restart_at_ns = Some(now_ns + self.limits.restart_delay_ns);
            return Vec::new();
        }
        let normal = c.last_exit == ExitKind::Normal;
        let restart = match self.specs[i].restart {
            RestartPolicy::Permanent => true,
            RestartPolicy::Transient => !normal,
            RestartPolicy::Temporary => false,
        };
        if !restart {
            c.state = if normal {
                SupervisedState::Exited
            } else {
                SupervisedState::Failed
            };
            return Vec::new();
        }
        if let Err(spent) = self.budget.spend(&self.specs[i].name, now_ns) {
            self.children[i].state = SupervisedState::Failed;
            return vec![Command::Escalate { child: i, spent }];
        }
        let c = &mut self.children[i];
        c.state = SupervisedState::Restarting;
        c.restart_at_ns = Some(now_ns + self.limits.restart_delay_ns);
        let mut commands = Vec::new();
        for s in self.restarted_with(i) {
            let sib = &mut self.children[s];
            if sib.alive {
                if sib.killing.is_none() {
                    let reason = KillReason::Sibling { failed: i };
                    sib.killing = Some(reason);
                    commands.push(Command::Kill { child: s, reason });
                }
            } else if sib.state == SupervisedState::Restarting {
                // Already coming back; it waits for `i` through its dependencies or delay.
            }
        }
        commands
    }

    /// The members of `i`'s group that its strategy restarts with it.
    fn restarted_with(&self, i: usize) -> Vec<usize> {
        let Some(group) = self.group_of(i) else {
            return Vec::new();
        };
        match group.strategy {
            Strategy::OneForOne => Vec::new(),
            Strategy::RestForOne => group.members.iter().copied().filter(|&m| m > i).collect(),
            Strategy::OneForAll => group.members.iter().copied().filter(|&m| m != i).collect(),
        }
    }

    fn deps_running(&self, i: usize) -> bool {
        self.specs[i]
            .depends_on
            .iter()
            .all(|&d| self.children[d].state == SupervisedState::Running)
    }

    /// No dependency is on its way up or down: a restart goes ahead once they are.
    fn deps_settled(&self, i: usize) -> bool {
        self.specs[i].depends_on.iter().all(|&d| {
            let c = &self.children[d];
            c.killing.is_none()
                && !matches!(
                    c.state,
                    SupervisedState::Pending
                        | SupervisedState::Starting
                        | SupervisedState::Restarting
                )
        })
    }

    /// Stops supervising: no more spawns or restarts. Returns the live children in the order
    /// to stop them, last started first; each one's exit is then reported as usual.
    pub fn stop(&mut self) -> Vec<usize> {
        self.stopping = true;
        for c in &mut self.children {
            if !c.alive {
                c.restart_at_ns = None;
                if matches!(
                    c.state,
                    SupervisedState::Pending | SupervisedState::Restarting
                ) {
                    c.state = SupervisedState::Stopped;
                }
            }
        }
        self.start_order
            .iter()
            .rev()
            .copied()
            .filter(|&i| self.children[i].alive)
            .collect()
    }

    /// `Some(success)` once every child has ended for good: whether all exited normally.
    pub fn finished(&self) -> Option<bool> {
        let done = self
            .children
            .iter()
            .all(|c| matches!(c.state, SupervisedState::Exited | SupervisedState::Failed));
        done.then(|| {
            self.children
                .iter()
                .all(|c| c.state == SupervisedState::Exited)
        })
    }
}

#[cfg(test)]
mod tests;
