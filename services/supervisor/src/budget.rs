//! The restart budget: how many restarts the supervisor grants before it decides that
//! restarting does not help, engages the emergency stop and shuts the deployment down. Pure:
//! restarts and `now` in, a verdict out.
//!
//! Erlang/OTP gives each supervisor an intensity (restarts) within a period, and nests
//! supervisors so that a crash loop in one subtree does not spend the budget of the others.
//! Strata's processes are one level deep, so the budget is kept the same way one level down:
//! - **per process**: `max_restarts` within `restart_window_s`. A process that keeps dying is a
//!   crash loop, and restarting it again will not mend it;
//! - **for the whole deployment**: `max_restarts_total` within the same window (three per-process
//!   budgets by default). Many processes failing at once is a systemic fault (the machine, the
//!   shared memory), not bad luck.
//!
//! Independent faults in different processes — one kill each here and there — spend neither,
//! and cost the mission only the restarts' time.

use std::collections::{HashMap, VecDeque};

/// The budget's state.
#[derive(Debug, Clone, PartialEq)]
pub struct RestartBudget {
    per_process: u32,
    total: u32,
    window_ns: u64,
    by_process: HashMap<String, VecDeque<u64>>,
    all: VecDeque<u64>,
}

/// Why the budget is spent.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Spent {
    /// One process restarted more than its share within the window: a crash loop.
    CrashLoop {
        /// Its restarts within the window, this one included.
        restarts: u32,
    },
    /// The deployment as a whole restarted more than its share within the window.
    Systemic {
        /// All restarts within the window, this one included.
        restarts: u32,
    },
}

impl RestartBudget {
    /// `per_process` restarts per process and `total` for the deployment, within `window_ns`.
    pub fn new(per_process: u32, total: u32, window_ns: u64) -> Self {
        Self {
            per_process,
            total,
            window_ns,
            by_process: HashMap::new(),
            all: VecDeque::new(),
        }
    }

    /// Records a restart of `process` at `now_ns`; `Err` when it spends the budget.
    pub fn spend(&mut self, process: &str, now_ns: u64) -> Result<(), Spent> {
        let window = self.window_ns;
        let forget = |times: &mut VecDeque<u64>| {
            while times
                .front()
                .is_some_and(|&t| now_ns.saturating_sub(t) > window)
            {
                times.pop_front();
            }
        };
        let mine = self.by_process.entry(process.to_string()).or_default();
        forget(mine);
        mine.push_back(now_ns);
        let restarts = mine.len() as u32;
        forget(&mut self.all);
        self.all.push_back(now_ns);
        if restarts > self.per_process {
            return Err(Spent::CrashLoop { restarts });
        }
        let all = self.all.len() as u32;
        if all > self.total {
            return Err(Spent::Systemic { restarts: all });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    #[test]
    fn independent_faults_in_different_processes_spend_nothing() {
        // The case: six kills within 20 s, spread over the processes.
        let mut b = RestartBudget::new(5, 15, 60 * S);
        for (k, p) in ["behaviors", "sim", "executive", "motion", "planner", "sim"]
            .iter()
            .enumerate()
        {
            assert_eq!(b.spend(p, k as u64 * 3 * S), Ok(()), "kill {k} of {p}");
        }
    }

    #[test]
    fn one_process_dying_again_and_again_is_a_crash_loop() {
        let mut b = RestartBudget::new(2, 15, 600 * S);
        assert_eq!(b.spend("sim", 0), Ok(()));
        assert_eq!(b.spend("sim", S), Ok(()));
        assert_eq!(b.spend("sim", 2 * S), Err(Spent::CrashLoop { restarts: 3 }));
    }

    #[test]
    fn restarts_older_than_the_window_are_forgotten() {
        let mut b = RestartBudget::new(2, 15, 60 * S);
        assert_eq!(b.spend("sim", 0), Ok(()));
        assert_eq!(b.spend("sim", 30 * S), Ok(()));
        // The first is 61 s old now.
        assert_eq!(b.spend("sim", 61 * S), Ok(()));
        assert_eq!(
            b.spend("sim", 62 * S),
            Err(Spent::CrashLoop { restarts: 3 })
        );
    }

    #[test]
    fn many_processes_failing_together_is_systemic() {
        let mut b = RestartBudget::new(5, 4, 60 * S);
        for (k, p) in ["a", "b", "c", "d"].iter().enumerate() {
            assert_eq!(b.spend(p, k as u64 * S), Ok(()));
        }
        assert_eq!(b.spend("e", 5 * S), Err(Spent::Systemic { restarts: 5 }));
    }
}
