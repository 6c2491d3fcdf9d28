//! What a deployment asks of its supervisor beyond supervision: a [`Duty`] runs at every turn
//! of the loop, on the loop's node, and hands in a report at the end. The loop ([`crate::run`])
//! knows duties only through this trait; navigation supervision and the hopper's record are
//! two of them, and a deployment with neither runs with `()`.

/// Whether a duty's work is over.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Progress {
    /// It goes on.
    Going,
    /// Its work is done (a mission ended): with `exit_when_done`, the deployment ends.
    Done,
}

/// A duty of the supervisor's loop, built on the loop's node once the loop starts.
pub trait Duty {
    /// What it hands in when the loop ends.
    type Report;

    /// One turn of the loop, at deployment time `now_s`.
    fn poll(&mut self, now_s: f64) -> Progress;

    /// A process declared the deployment's job done: take what arrived up to now.
    fn on_job_done(&mut self, _now_s: f64) {}

    /// Ends the duty (before the loop's node is dropped) and gives its report.
    fn into_report(self) -> Self::Report;
}

/// No duty.
impl Duty for () {
    type Report = ();

    fn poll(&mut self, _now_s: f64) -> Progress {
        Progress::Going
    }

    fn into_report(self) {}
}

/// A duty the deployment may not need.
impl<D: Duty> Duty for Option<D> {
    type Report = Option<D::Report>;

    fn poll(&mut self, now_s: f64) -> Progress {
        self.as_mut().map_or(Progress::Going, |d| d.poll(now_s))
    }

    fn on_job_done(&mut self, now_s: f64) {
        if let Some(d) = self {
            d.on_job_done(now_s);
        }
    }

    fn into_report(self) -> Self::Report {
        self.map(Duty::into_report)
    }
}

/// Two duties, polled in order; done when either is.
impl<A: Duty, B: Duty> Duty for (A, B) {
    type Report = (A::Report, B::Report);

    fn poll(&mut self, now_s: f64) -> Progress {
        let a = self.0.poll(now_s);
        let b = self.1.poll(now_s);
        if a == Progress::Done || b == Progress::Done {
            Progress::Done
        } else {
            Progress::Going
        }
    }

    fn on_job_done(&mut self, now_s: f64) {
        self.0.on_job_done(now_s);
        self.1.on_job_done(now_s);
    }

    fn into_report(self) -> Self::Report {
        (self.0.into_report(), self.1.into_report())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Done from the given turn on; counts its turns and job-done calls.
    struct Countdown {
        done_at: u32,
        turns: u32,
        job_done: u32,
    }

    impl Duty for Countdown {
        type Report = (u32, u32);

        fn poll(&mut self, _now_s: f64) -> Progress {
            self.turns += 1;
            if self.turns >= self.done_at {
                Progress::Done
            } else {
                Progress::Going
            }
        }

        fn on_job_done(&mut self, _now_s: f64) {
            self.job_done += 1;
        }

        fn into_report(self) -> (u32, u32) {
            (self.turns, self.job_done)
        }
    }

    fn countdown(done_at: u32) -> Countdown {
        Countdown {
            done_at,
            turns: 0,
            job_done: 0,
        }
    }

    #[test]
    fn a_pair_is_done_when_either_is_and_polls_both_every_turn() {
        let mut pair = (countdown(3), Some(countdown(u32::MAX)));
        assert_eq!(pair.poll(0.0), Progress::Going);
        assert_eq!(pair.poll(0.1), Progress::Going);
        assert_eq!(pair.poll(0.2), Progress::Done);
        pair.on_job_done(0.3);
        assert_eq!(pair.into_report(), ((3, 1), Some((3, 1))));
    }

    #[test]
    fn an_absent_duty_goes_on_and_reports_nothing() {
        let mut none: Option<Countdown> = None;
        assert_eq!(none.poll(0.0), Progress::Going);
        none.on_job_done(0.0);
        assert_eq!(none.into_report(), None);
        assert_eq!(().poll(1.0), Progress::Going);
    }
}
