//! Simulated sensors: encoders, laser, bumpers and contact, the localization stand-in. Pure:
//! randomness comes from the caller's seeded generator.

use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::Deserialize;
use strata_core::robot::MountPose;
use strata_interfaces::msg::{Bumper, LaserScan, Point2D, Pose2D, Twist2D};

use crate::plant::wrap_angle;
use strata_core::world::{DynamicCircle, Trigger, World};

fn gaussian(rng: &mut impl Rng, sigma: f64) -> f64 {
    if sigma > 0.0 {
        Normal::new(0.0, sigma).map_or(0.0, |n| n.sample(rng))
    } else {
        0.0
    }
}

/// Wheel encoders: quantised wheel angles with reading jitter (Gaussian, per reading, not
/// accumulating: an optical encoder miscounts an edge, it does not drift).
#[derive(Debug, Clone, PartialEq)]
pub struct Encoders {
    ticks_per_rev: f64,
    noise_ticks: f64,
}

impl Encoders {
    /// Encoders with `ticks_per_rev` counts per revolution and per-reading noise.
    pub fn new(ticks_per_rev: u32, noise_ticks: f64) -> Self {
        Self {
            ticks_per_rev: f64::from(ticks_per_rev),
            noise_ticks,
        }
    }

    /// Counts (left, right) for cumulative wheel angles.
    pub fn read(&mut self, angles_rad: (f64, f64), rng: &mut impl Rng) -> (i64, i64) {
        let per_rad = self.ticks_per_rev / std::f64::consts::TAU;
        (
            (angles_rad.0 * per_rad + gaussian(rng, self.noise_ticks)).floor() as i64,
            (angles_rad.1 * per_rad + gaussian(rng, self.noise_ticks)).floor() as i64,
        )
    }
}

/// The laser.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LaserConfig {
    /// Beams per scan (at most 1080).
    pub beams: u32,
    /// Field of view, degrees, centred on the sensor's heading.
    pub fov_deg: f64,
    /// Shortest range, metres.
    pub range_min_m: f64,
    /// Longest range, metres.
    pub range_max_m: f64,
    /// Standard deviation of range noise, metres.
    pub noise_m: f64,
    /// Scans per second.
    pub rate_hz: f64,
}

impl Default for LaserConfig {
    fn default() -> Self {
        Self {
            beams: 360,
            fov_deg: 270.0,
            range_min_m: 0.05,
            range_max_m: 8.0,
            noise_m: 0.01,
            rate_hz: 10.0,
        }
    }
}

impl LaserConfig {
    /// Checks the limits.
    pub fn validate(&self) -> Result<(), String> {
        if self.beams < 2 || self.beams as usize > LaserScan::MAX_BEAMS {
            return Err(format!("laser.beams must be 2 to {}", LaserScan::MAX_BEAMS));
        }
        if !(self.fov_deg > 0.0 && self.fov_deg <= 360.0) {
            return Err("laser.fov_deg must be in (0, 360]".into());
        }
        if !(self.range_min_m >= 0.0
            && self.range_max_m > self.range_min_m
            && self.range_max_m.is_finite())
        {
            return Err("laser ranges must satisfy 0 <= range_min_m < range_max_m".into());
        }
        if !(self.noise_m >= 0.0 && self.noise_m.is_finite()) {
            return Err("laser.noise_m must not be negative".into());
        }
        Ok(())
    }

    /// Fills `msg` with a scan from the robot at `pose`.
    pub fn scan(
        &self,
        world: &World,
        pose: Pose2D,
        mount: MountPose,
        dynamic: &[DynamicCircle],
        rng: &mut impl Rng,
        msg: &mut LaserScan,
    ) {
        let sensor = mount.in_map(pose);
        let origin = Point2D {
            x_m: sensor.x_m,
            y_m: sensor.y_m,
        };
        let fov = self.fov_deg.to_radians();
        let n = self.beams as usize;
        let increment = if self.fov_deg >= 360.0 {
            fov / n as f64
        } else {
            fov / (n - 1) as f64
        };
        msg.angle_min_rad = (-fov / 2.0) as f32;
        msg.angle_increment_rad = increment as f32;
        msg.range_min_m = self.range_min_m as f32;
        msg.range_max_m = self.range_max_m as f32;
        msg.ranges_m.clear();
        for i in 0..n {
            let angle = sensor.theta_rad - fov / 2.0 + increment * i as f64;
            let hit = world.cast(origin, angle, self.range_max_m, dynamic);
            let range = if hit >= self.range_max_m {
                self.range_max_m
            } else {
                (hit + gaussian(rng, self.noise_m)).clamp(self.range_min_m, self.range_max_m)
            };
            // Capacity was checked in validate().
            let _ = msg.ranges_m.push(range as f32);
        }
    }
}

/// The localization stand-in: ground truth plus Gaussian noise.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Localization {
    /// Standard deviation of x and y, metres.
    pub sigma_xy_m: f64,
    /// Standard deviation of the heading, radians.
    pub sigma_theta_rad: f64,
    /// Estimates per second.
    pub rate_hz: f64,
}

impl Default for Localization {
    fn default() -> Self {
        Self {
            sigma_xy_m: 0.01,
            sigma_theta_rad: 0.005,
            rate_hz: 20.0,
        }
    }
}

impl Localization {
    /// Checks the limits.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.sigma_xy_m >= 0.0 && self.sigma_theta_rad >= 0.0) {
            return Err("localization sigmas must not be negative".into());
        }
        Ok(())
    }

    /// An estimate of `truth`.
    pub fn estimate(&self, truth: Pose2D, rng: &mut impl Rng) -> Pose2D {
        Pose2D {
            x_m: truth.x_m + gaussian(rng, self.sigma_xy_m),
            y_m: truth.y_m + gaussian(rng, self.sigma_xy_m),
            theta_rad: wrap_angle(truth.theta_rad + gaussian(rng, self.sigma_theta_rad)),
        }
    }
}

/// Whether `trigger` has fired at `t_s` with the robot at `robot`.
pub fn triggered(trigger: &Trigger, t_s: f64, robot: Pose2D) -> bool {
    trigger.at_s.is_some_and(|at| t_s >= at)
        || trigger
            .robot_near
            .is_some_and(|[x, y]| (robot.x_m - x).hypot(robot.y_m - y) <= trigger.within_m)
}

/// Movers at `t_s` plus the appearing obstacles that have appeared.
pub fn dynamic_obstacles(world: &World, t_s: f64, appeared: &[bool]) -> Vec<DynamicCircle> {
    let mut out = world.movers_at(t_s);
    for (a, &on) in world.appearing.iter().zip(appeared) {
        if on {
            out.push(DynamicCircle {
                centre: Point2D {
                    x_m: a.circle.x_m,
                    y_m: a.circle.y_m,
                },
                radius_m: a.circle.radius_m,
                velocity: (0.0, 0.0),
            });
        }
    }
    out
}

/// A new contact between the footprint and an obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// The robot's true pose.
    pub robot: Pose2D,
    /// Its speed, m/s.
    pub speed_mps: f64,
    /// Whether it counts as the robot's collision (it was moving), else a walker's.
    pub robot_moving: bool,
    /// The mover touched (its index in the world file), if the nearest obstacle is one.
    pub mover: Option<usize>,
    /// The nearest dynamic obstacle then (position and velocity), if it was the one touched.
    pub obstacle: Option<DynamicCircle>,
}

/// Tracks contact between the footprint and obstacles: collisions, clearance, bumpers.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactMonitor {
    radius_m: f64,
    /// Collisions while the robot moved.
    pub n_collisions: u32,
    /// Collisions in which a moving obstacle ran into the standing robot.
    pub n_collisions_while_stopped: u32,
    /// Smallest clearance so far, metres.
    pub min_clearance_m: f64,
    /// Smallest clearance from a mover so far, metres.
    pub min_mover_clearance_m: f64,
    /// Clearance at the latest update, metres.
    pub clearance_m: f64,
    /// Whether the footprint overlaps an obstacle now.
    pub in_contact: bool,
    /// Bumper bits now.
    pub bumper_bits: u32,
}

impl ContactMonitor {
    /// The robot's footprint radius, metres.
    pub fn radius_m(&self) -> f64 {
        self.radius_m
    }

    /// A monitor for a footprint of radius `radius_m`.
    pub fn new(radius_m: f64) -> Self {
        Self {
            radius_m,
            n_collisions: 0,
            n_collisions_while_stopped: 0,
            min_clearance_m: f64::INFINITY,
            min_mover_clearance_m: f64::INFINITY,
            clearance_m: f64::INFINITY,
            in_contact: false,
            bumper_bits: 0,
        }
    }

    /// Above this speed at contact the robot ran into something, m/s (crowd-navigation
    /// benchmarks count a walker running into a standing robot apart).
    pub const MOVING_MPS: f64 = 0.05;

    /// Updates with the robot at `pose` moving with `twist`; a new contact is returned.
    pub fn update(
        &mut self,
        world: &World,
        pose: Pose2D,
        twist: Twist2D,
        dynamic: &[DynamicCircle],
    ) -> Option<Contact> {
        let centre = Point2D {
            x_m: pose.x_m,
            y_m: pose.y_m,
        };
        let static_d = world.static_distance(centre);
        let (dyn_d, nearest) = dynamic
            .iter()
            .enumerate()
            .map(|(k, c)| {
                let d = (centre.x_m - c.centre.x_m).hypot(centre.y_m - c.centre.y_m) - c.radius_m;
                (d, Some(k))
            })
            .fold(
                (f64::INFINITY, None),
                |best, x| if x.0 < best.0 { x } else { best },
            );
        let dyn_moving = nearest.is_some_and(|k| {
            let v = dynamic[k].velocity;
            v.0 != 0.0 || v.1 != 0.0
        });
        let clearance = static_d.min(dyn_d) - self.radius_m;
        self.min_clearance_m = self.min_clearance_m.min(clearance);
        // The movers come first in `dynamic` (see [`dynamic_obstacles`]).
        let mover_d = dynamic
            .iter()
            .take(world.movers.len())
            .map(|c| (centre.x_m - c.centre.x_m).hypot(centre.y_m - c.centre.y_m) - c.radius_m)
            .fold(f64::INFINITY, f64::min);
        self.min_mover_clearance_m = self.min_mover_clearance_m.min(mover_d - self.radius_m);
        self.clearance_m = clearance;
        let touching = clearance < 0.0;
        let mut contact = None;
        if touching && !self.in_contact {
            // A round footprint turning in place sweeps nothing: only its speed counts.
            let robot_still = twist.v_mps.abs() <= Self::MOVING_MPS;
            let dynamic_hit = dyn_d <= static_d;
            let walked_into = robot_still && dynamic_hit && dyn_moving;
            if walked_into {
                self.n_collisions_while_stopped += 1;
            } else {
                self.n_collisions += 1;
            }
            let hit = nearest.filter(|_| dynamic_hit);
            contact = Some(Contact {
                robot: pose,
                speed_mps: twist.v_mps,
                robot_moving: !walked_into,
                mover: hit.filter(|&k| k < world.movers.len()),
                obstacle: hit.map(|k| dynamic[k]),
            });
        }
        self.in_contact = touching;
        self.bumper_bits = 0;
        if touching {
            // Which sides touch: probe points just outside the footprint's rim.
            for k in 0..16 {
                let a = k as f64 * std::f64::consts::TAU / 16.0;
                let p = Point2D {
                    x_m: centre.x_m + (self.radius_m + 1e-3) * (pose.theta_rad + a).cos(),
                    y_m: centre.y_m + (self.radius_m + 1e-3) * (pose.theta_rad + a).sin(),
                };
                let inside_dynamic = dynamic
                    .iter()
                    .any(|c| (p.x_m - c.centre.x_m).hypot(p.y_m - c.centre.y_m) < c.radius_m);
                if world.static_distance(p) < 0.0 || inside_dynamic {
                    let deg = wrap_angle(a).to_degrees();
                    self.bumper_bits |= if deg.abs() <= 45.0 {
                        Bumper::FRONT
                    } else if deg > 45.0 && deg < 135.0 {
                        Bumper::LEFT
                    } else if deg < -45.0 && deg > -135.0 {
                        Bumper::RIGHT
                    } else {
                        Bumper::REAR
                    };
                }
            }
        }
        contact
    }
}
