//! The robots a viewer knows, and how fresh their data is. Pure: the viewer's clock comes in as
//! `now_ns` (its own monotonic time; a robot's clock is not the viewer's, so freshness is judged
//! by when samples *arrive* and by the robot's liveliness, never by the robot's stamps).

use std::collections::{BTreeMap, BTreeSet};

use serde::Serialize;

/// Topics that flow continuously: data older than [`STREAM_STALE_NS`] is marked stale.
pub const STREAMS: &[&str] = &[
    "pose",
    "odom",
    "scan",
    "tracked_obstacles",
    "local_trajectory",
];

/// A stream with no sample for this long is stale (2 s).
pub const STREAM_STALE_NS: u64 = 2_000_000_000;

/// `health` comes from the supervisor ten times a second; older than this it is stale (3 s).
pub const HEALTH_STALE_NS: u64 = 3_000_000_000;

/// How a robot looks from here.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Presence {
    /// Its bridge's liveliness token is present and its pose is fresh.
    Online,
    /// Its token is present but its pose has not arrived for a while (a slow or cut link).
    Stale,
    /// Its token is gone: the robot's data is the last it sent, shown as offline.
    Offline,
}

/// One topic's freshness.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TopicAge {
    /// Seconds since its last sample arrived.
    pub age_s: f64,
    /// Older than its kind allows.
    pub stale: bool,
}

/// One robot's entry in the fleet report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobotEntry {
    /// Its id.
    pub robot_id: String,
    /// Online, stale or offline.
    pub presence: Presence,
    /// Seconds since its liveliness changed (appeared or vanished), if it did.
    pub since_s: Option<f64>,
    /// Processes whose liveliness token is present.
    pub processes: Vec<String>,
    /// Every topic seen, by name.
    pub topics: BTreeMap<String, TopicAge>,
    /// Samples received from it.
    pub n_samples: u64,
}

/// `/fleet`: every robot the viewer has seen.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FleetReport {
    /// The viewer's own time, seconds since it started.
    pub viewer_time_s: f64,
    /// The robots, by id.
    pub robots: Vec<RobotEntry>,
}

#[derive(Debug, Default)]
struct Robot {
    alive: bool,
    changed_ns: Option<u64>,
    processes: BTreeSet<String>,
    arrivals: BTreeMap<String, u64>,
    n_samples: u64,
}

/// What the viewer knows of every robot.
#[derive(Debug, Default)]
pub struct Fleet {
    robots: BTreeMap<String, Robot>,
}

fn seconds(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

impl Fleet {
    /// A sample of `topic` from `robot_id` arrived. True if the robot is new to the viewer.
    pub fn on_sample(&mut self, robot_id: &str, topic: &str, now_ns: u64) -> bool {
        let new = !self.robots.contains_key(robot_id);
        let r = self.robots.entry(robot_id.to_string()).or_default();
        r.arrivals.insert(topic.to_string(), now_ns);
        r.n_samples += 1;
        new
    }

    /// The robot's liveliness token appeared (`alive`) or vanished. True when it appeared
    /// (new, or back after vanishing): the viewer then asks it for its latched state.
    pub fn on_alive(&mut self, robot_id: &str, alive: bool, now_ns: u64) -> bool {
        let r = self.robots.entry(robot_id.to_string()).or_default();
        let appeared = alive && !r.alive;
        if r.alive != alive {
            r.changed_ns = Some(now_ns);
        }
        r.alive = alive;
        if !alive {
            r.processes.clear();
        }
        appeared
    }

    /// A process token of the robot appeared or vanished.
    pub fn on_process(&mut self, robot_id: &str, process: &str, alive: bool) {
        let r = self.robots.entry(robot_id.to_string()).or_default();
        if alive {
            r.processes.insert(process.to_string());
        } else {
            r.processes.remove(process);
        }
    }

    /// The robots whose token is present and that have not yet sent each of `topics`, with the
    /// topics they lack.
    pub fn lacking<'t>(&self, topics: &[&'t str]) -> Vec<(String, Vec<&'t str>)> {
        self.robots
            .iter()
            .filter(|(_, r)| r.alive)
            .filter_map(|(id, r)| {
                let missing: Vec<&'t str> = topics
                    .iter()
                    .copied()
                    .filter(|t| !r.arrivals.contains_key(*t))
                    .collect();
                (!missing.is_empty()).then(|| (id.clone(), missing))
            })
            .collect()
    }

    /// Whether a robot is known.
    pub fn knows(&self, robot_id: &str) -> bool {
        self.robots.contains_key(robot_id)
    }

    /// The robots' ids.
    pub fn ids(&self) -> impl Iterator<Item = &str> {
        self.robots.keys().map(String::as_str)
    }

    /// The report at `now_ns`.
    pub fn report(&self, now_ns: u64) -> FleetReport {
        let robots = self
            .robots
            .iter()
            .map(|(id, r)| {
                let topics: BTreeMap<String, TopicAge> = r
                    .arrivals
                    .iter()
                    .map(|(t, &at)| {
                        let age = now_ns.saturating_sub(at);
                        let limit = match t.as_str() {
                            "health" => Some(HEALTH_STALE_NS),
                            t if STREAMS.contains(&t) => Some(STREAM_STALE_NS),
                            _ => None,
                        };
                        let stale = !r.alive || limit.is_some_and(|l| age > l);
                        (
                            t.clone(),
                            TopicAge {
                                age_s: seconds(age),
                                stale,
                            },
                        )
                    })
                    .collect();
                let presence = if !r.alive {
                    Presence::Offline
                } else if topics.get("pose").is_none_or(|p| p.stale) {
                    Presence::Stale
                } else {
                    Presence::Online
                };
                RobotEntry {
                    robot_id: id.clone(),
                    presence,
                    since_s: r.changed_ns.map(|c| seconds(now_ns.saturating_sub(c))),
                    processes: r.processes.iter().cloned().collect(),
                    topics,
                    n_samples: r.n_samples,
                }
            })
            .collect();
        FleetReport {
            viewer_time_s: seconds(now_ns),
            robots,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    #[test]
    fn a_robot_is_online_while_alive_and_its_pose_arrives() {
        let mut f = Fleet::default();
        assert!(f.on_alive("r1", true, 0));
        assert!(!f.on_sample("r1", "pose", S));
        f.on_sample("r1", "map", S);
        let r = &f.report(2 * S).robots[0];
        assert_eq!(r.presence, Presence::Online);
        assert!(!r.topics["pose"].stale);
        assert_eq!(r.topics["pose"].age_s, 1.0);
    }

    #[test]
    fn a_stream_that_stops_arriving_is_stale_but_latched_state_is_not() {
        let mut f = Fleet::default();
        f.on_alive("r1", true, 0);
        f.on_sample("r1", "pose", 0);
        f.on_sample("r1", "map", 0);
        f.on_sample("r1", "health", 0);
        let r = &f.report(2 * S + 1).robots[0];
        assert_eq!(r.presence, Presence::Stale);
        assert!(r.topics["pose"].stale);
        assert!(!r.topics["map"].stale);
        assert!(!r.topics["health"].stale);
        assert!(f.report(3 * S + 1).robots[0].topics["health"].stale);
    }

    #[test]
    fn a_robot_whose_token_vanishes_is_offline_and_its_return_asks_for_state_again() {
        let mut f = Fleet::default();
        assert!(f.on_alive("r1", true, 0));
        f.on_process("r1", "planner", true);
        f.on_sample("r1", "pose", S);
        assert!(!f.on_alive("r1", false, S));
        let r = &f.report(S).robots[0];
        assert_eq!(r.presence, Presence::Offline);
        assert!(
            r.topics["pose"].stale,
            "an offline robot's data is not live"
        );
        assert!(r.processes.is_empty());
        assert!(
            f.on_alive("r1", true, 5 * S),
            "back: ask for its state again"
        );
        assert!(!f.on_alive("r1", true, 6 * S));
        assert_eq!(f.report(6 * S).robots[0].since_s, Some(1.0));
    }

    #[test]
    fn a_sample_from_an_unknown_robot_adds_it() {
        let mut f = Fleet::default();
        assert!(f.on_sample("r2", "pose", 0));
        f.on_alive("r1", true, 0);
        let ids: Vec<&str> = f.ids().collect();
        assert_eq!(ids, ["r1", "r2"]);
        // Seen but never alive: offline.
        assert_eq!(f.report(0).robots[1].presence, Presence::Offline);
    }

    #[test]
    fn a_live_robot_lacking_latched_topics_is_listed_with_them() {
        let mut f = Fleet::default();
        f.on_alive("a", true, 0);
        f.on_sample("a", "map", 0);
        f.on_alive("gone", false, 0);
        assert_eq!(
            f.lacking(&["map", "path", "health"]),
            vec![("a".to_string(), vec!["path", "health"])]
        );
        f.on_sample("a", "path", 1);
        f.on_sample("a", "health", 1);
        assert!(f.lacking(&["map", "path", "health"]).is_empty());
    }
}
