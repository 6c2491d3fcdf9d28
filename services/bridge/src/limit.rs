//! Rate limits per topic and the byte budget per robot. Pure: `now` is an argument.
//!
//! The budget is a one-second window of bytes. When traffic approaches it, large streams
//! ([`Class::Bulk`], the laser scan) are refused first, then ordinary streams, and small state
//! (mission status, health, the path) last: a slow link loses scans before it loses the state
//! an operator needs.

/// How much a topic matters when bytes are short.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Class {
    /// Large streams (scans): dropped first, above 60 % of the budget.
    Bulk,
    /// Ordinary streams (pose, odometry, tracked obstacles): dropped above 85 %.
    Stream,
    /// Small state (mission status, health, path, map): dropped only at 100 %.
    State,
}

impl Class {
    /// The share of the budget this class may fill a window to.
    fn share(self) -> f64 {
        match self {
            Class::Bulk => 0.60,
            Class::Stream => 0.85,
            Class::State => 1.0,
        }
    }
}

/// At most one sample per period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RateLimit {
    period_ns: u64,
    next_ns: u64,
}

impl RateLimit {
    /// At most `rate_hz` samples per second (`None` or non-positive: no limit).
    pub fn new(rate_hz: Option<f64>) -> Self {
        let period_ns = match rate_hz {
            Some(hz) if hz.is_finite() && hz > 0.0 => (1e9 / hz) as u64,
            _ => 0,
        };
        Self {
            period_ns,
            next_ns: 0,
        }
    }

    /// Whether a sample may go at `now_ns` (and if so, the next one waits a period).
    pub fn allow(&mut self, now_ns: u64) -> bool {
        if now_ns < self.next_ns {
            return false;
        }
        // From the due time, not from now, so the average rate holds; after a gap, from now.
        let from = if now_ns - self.next_ns < self.period_ns {
            self.next_ns
        } else {
            now_ns
        };
        self.next_ns = from + self.period_ns;
        true
    }
}

/// Bytes per one-second window, shared by a robot's topics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ByteBudget {
    bytes_per_s: u64,
    window_start_ns: u64,
    used: u64,
    n_refused: u64,
}

impl ByteBudget {
    /// A budget of `bytes_per_s` (0: unlimited).
    pub fn new(bytes_per_s: u64) -> Self {
        Self {
            bytes_per_s,
            window_start_ns: 0,
            used: 0,
            n_refused: 0,
        }
    }

    /// Whether `bytes` of `class` may go at `now_ns`; counts them when they may.
    pub fn allow(&mut self, now_ns: u64, bytes: usize, class: Class) -> bool {
        if self.bytes_per_s == 0 {
            return true;
        }
        if now_ns.saturating_sub(self.window_start_ns) >= 1_000_000_000 {
            self.window_start_ns = now_ns;
            self.used = 0;
        }
        let limit = (self.bytes_per_s as f64 * class.share()) as u64;
        if self.used + bytes as u64 > limit {
            self.n_refused += 1;
            return false;
        }
        self.used += bytes as u64;
        true
    }

    /// Samples refused so far.
    pub fn n_refused(&self) -> u64 {
        self.n_refused
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn a_rate_limit_keeps_the_average_rate() {
        let mut r = RateLimit::new(Some(5.0));
        // Offered at 100 Hz for 2 s: 10 pass (one every 200 ms).
        let passed = (0..200).filter(|k| r.allow(k * 10 * MS)).count();
        assert_eq!(passed, 10);
        let mut free = RateLimit::new(None);
        assert!((0..100).all(|k| free.allow(k)));
    }

    #[test]
    fn over_budget_scans_go_first_and_state_last() {
        // 10 kB/s: bulk may fill 6 kB, streams 8.5 kB, state 10 kB of each second.
        let mut b = ByteBudget::new(10_000);
        let mut sent = [0u64; 3];
        for k in 0..100u64 {
            let t = k * 10 * MS; // one second, offered 1 kB of each class every 10 ms
            for (i, class) in [Class::Bulk, Class::Stream, Class::State]
                .into_iter()
                .enumerate()
            {
                if b.allow(t, 1000, class) {
                    sent[i] += 1000;
                }
            }
        }
        assert!(sent[0] <= 6000, "{sent:?}");
        assert!(sent[0] < sent[1] && sent[1] < sent[2], "{sent:?}");
        assert!(sent.iter().sum::<u64>() <= 10_000, "{sent:?}");
        assert!(b.n_refused() > 0);
        // A new window starts afresh.
        assert!(b.allow(1_000 * MS, 1000, Class::Bulk));
        assert!(
            ByteBudget::new(0).allow(0, usize::MAX / 2, Class::Bulk),
            "0 = unlimited"
        );
    }
}
