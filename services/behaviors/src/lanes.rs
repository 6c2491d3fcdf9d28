//! Where people walk: the lanes their tracks have covered lately. Pure.
//!
//! Passive safety (`navigator`) must assume a person near the robot may walk towards it at any
//! moment, which freezes the robot whenever anyone is within about 0.8 m — also right behind a
//! walker who is walking away, where a pedestrian would cross. A person cannot turn round on the
//! spot, though, except where they stop or turn: at the ends of their walk. [`Lanes`] remembers
//! each moving person's position every [`LaneParams::sample_s`] for [`LaneParams::memory_s`],
//! with the way they walked, and [`Lanes::walks_on`] says whether a person is on ground people
//! have already walked the same way, far enough on that no end of their walk is within reach:
//! then, and only then, the navigator may predict them along their velocity (with bounded
//! acceleration and an uncertain velocity) instead of in every direction. A walker seen for the
//! first time, one near where walks have ended, one pausing, or a track whose velocity is not a
//! walking speed keeps the all-round assumption.

use std::collections::VecDeque;

use crate::dwa::MovingDisc;

/// Parameters of the lane memory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneParams {
    /// How long a person's trace is remembered, seconds (a slow walker's round trip).
    pub memory_s: f64,
    /// A trace of every moving person every this, seconds.
    pub sample_s: f64,
    /// People slower than this leave no trace and are not predicted (a pause is not a walk),
    /// m/s.
    pub walking_mps: f64,
    /// Tracks faster than this are not believed (a velocity that jumps while a track turns or
    /// is re-associated), m/s.
    pub believable_mps: f64,
    /// A trace was walked the same way where the cosine between the headings is above this.
    pub same_way_cos: f64,
    /// Width of a lane: traces this far apart across the heading are one lane, metres.
    pub lane_width_m: f64,
    /// Most traces kept (oldest dropped first).
    pub max_traces: usize,
}

impl Default for LaneParams {
    fn default() -> Self {
        Self {
            memory_s: 30.0,
            sample_s: 0.2,
            walking_mps: 0.15,
            believable_mps: 0.8,
            same_way_cos: 0.9,
            lane_width_m: 0.6,
            max_traces: 4096,
        }
    }
}

/// Where one person was, walking which way.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Trace {
    at_s: f64,
    position: (f64, f64),
    /// Unit direction of the walk.
    heading: (f64, f64),
}

/// The ground people have walked lately.
#[derive(Debug, Clone, PartialEq)]
pub struct Lanes {
    params: LaneParams,
    traces: VecDeque<Trace>,
    last_sample_s: f64,
}

impl Default for Lanes {
    fn default() -> Self {
        Self::new(LaneParams::default())
    }
}

impl Lanes {
    /// No lanes yet.
    pub fn new(params: LaneParams) -> Self {
        Self {
            params,
            traces: VecDeque::new(),
            last_sample_s: f64::NEG_INFINITY,
        }
    }

    /// Forgets every lane.
    pub fn clear(&mut self) {
        self.traces.clear();
        self.last_sample_s = f64::NEG_INFINITY;
    }

    /// Traces remembered.
    pub fn len(&self) -> usize {
        self.traces.len()
    }

    /// Whether none is.
    pub fn is_empty(&self) -> bool {
        self.traces.is_empty()
    }

    /// Records where `people` walk at `now_s` (every [`LaneParams::sample_s`]) and forgets what
    /// is older than [`LaneParams::memory_s`].
    pub fn observe(&mut self, now_s: f64, people: &[MovingDisc]) {
        let p = self.params;
        if now_s < self.last_sample_s {
            // Time went back (a restarted clock): what was remembered is of another run.
            self.clear();
        }
        if now_s - self.last_sample_s >= p.sample_s - 1e-9 {
            self.last_sample_s = now_s;
            for m in people {
                let speed = m.velocity.0.hypot(m.velocity.1);
                if speed >= p.walking_mps && m.position.0.is_finite() && m.position.1.is_finite() {
                    self.traces.push_back(Trace {
                        at_s: now_s,
                        position: m.position,
                        heading: (m.velocity.0 / speed, m.velocity.1 / speed),
                    });
                }
            }
        }
        while self
            .traces
            .front()
            .is_some_and(|t| now_s - t.at_s > p.memory_s)
            || self.traces.len() > p.max_traces
        {
            self.traces.pop_front();
        }
    }

    /// Whether `person` walks a lane people have walked on, the same way, for at least
    /// `ahead_m` beyond where they are now: away from a lane's end, where a walker may turn
    /// round or stop, and at a believable walking speed (a track's velocity jumps while it
    /// turns or is re-associated).
    pub fn walks_on(&self, person: &MovingDisc, ahead_m: f64) -> bool {
        let p = self.params;
        let speed = person.velocity.0.hypot(person.velocity.1);
        if !(p.walking_mps..=p.believable_mps).contains(&speed) {
            return false;
        }
        let h = (person.velocity.0 / speed, person.velocity.1 / speed);
        self.traces.iter().any(|t| {
            let (dx, dy) = (
                t.position.0 - person.position.0,
                t.position.1 - person.position.1,
            );
            let along = dx * h.0 + dy * h.1;
            let aside = (dy * h.0 - dx * h.1).abs();
            t.heading.0 * h.0 + t.heading.1 * h.1 > p.same_way_cos
                && along >= ahead_m
                && aside <= p.lane_width_m / 2.0
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn walker(x: f64, y: f64, vx: f64, vy: f64) -> MovingDisc {
        MovingDisc {
            position: (x, y),
            velocity: (vx, vy),
            radius_m: 0.2,
        }
    }

    /// A walker has walked the lane x = 2 from y = −1.5 to 1.5 at 0.5 m/s.
    fn walked() -> Lanes {
        let mut lanes = Lanes::default();
        for k in 0..=30 {
            let y = -1.5 + 0.1 * f64::from(k);
            lanes.observe(0.2 * f64::from(k), &[walker(2.0, y, 0.0, 0.5)]);
        }
        lanes
    }

    #[test]
    fn a_walker_on_a_walked_lane_is_predictable_until_near_its_end() {
        let lanes = walked();
        assert_eq!(lanes.len(), 31);
        let ahead = 0.8;
        // On the lane, the same way, the walk going on for 1.5 m more.
        assert!(lanes.walks_on(&walker(2.0, 0.0, 0.0, 0.5), ahead));
        assert!(lanes.walks_on(&walker(2.1, 0.0, 0.05, 0.45), ahead));
        // Within 0.8 m of where the walk ended: it may turn or stop there.
        assert!(!lanes.walks_on(&walker(2.0, 0.8, 0.0, 0.5), ahead));
        // The other way: where that walk began is its end.
        assert!(!lanes.walks_on(&walker(2.0, -1.0, 0.0, -0.5), ahead));
        // Beside the lane, across it, paused, or at no walking speed.
        assert!(!lanes.walks_on(&walker(2.5, 0.0, 0.0, 0.5), ahead));
        assert!(!lanes.walks_on(&walker(2.0, 0.0, 0.5, 0.0), ahead));
        assert!(!lanes.walks_on(&walker(2.0, 0.0, 0.0, 0.05), ahead));
        assert!(!lanes.walks_on(&walker(2.0, 0.0, 0.0, 1.2), ahead));
        // A lane never walked: nothing is known ahead of anyone.
        assert!(!Lanes::default().walks_on(&walker(2.0, 0.0, 0.0, 0.5), ahead));
    }

    #[test]
    fn lanes_are_forgotten_and_a_pause_leaves_no_trace() {
        let mut lanes = walked();
        lanes.observe(40.0, &[walker(5.0, 0.0, 0.0, 0.0)]);
        assert!(lanes.is_empty());
        assert!(!lanes.walks_on(&walker(2.0, 0.0, 0.0, 0.5), 0.8));
        // Time going back forgets everything too.
        let mut lanes = walked();
        lanes.observe(1.0, &[]);
        assert!(lanes.is_empty());
    }
}
