//! `strata bench dwa`: the classic dynamic-window reference scenario, run in-process in
//! deployment time (each control cycle advances the simulated robot by the control period).

use anyhow::bail;
use strata_behaviors::dwa::{self, DwaLimits, Objective};
use strata_core::robot::MotionLimits;
use strata_interfaces::msg::Pose2D;
use strata_runtime::clock::monotonic_ns;

use crate::bench_ipc::percentile;

/// Options of `strata bench dwa`.
#[derive(Debug, Clone, clap::Args)]
pub struct Options {
    /// One JSON object.
    #[arg(long)]
    pub json: bool,
}

const OBSTACLES: [(f64, f64); 15] = [
    (-1.0, -1.0),
    (0.0, 2.0),
    (4.0, 2.0),
    (5.0, 4.0),
    (5.0, 5.0),
    (5.0, 6.0),
    (5.0, 9.0),
    (8.0, 9.0),
    (7.0, 9.0),
    (8.0, 10.0),
    (9.0, 11.0),
    (12.0, 13.0),
    (12.0, 12.0),
    (15.0, 15.0),
    (13.0, 13.0),
];

/// Runs `strata bench dwa`.
pub fn run(options: &Options) -> anyhow::Result<()> {
    let limits = DwaLimits {
        motion: MotionLimits {
            max_speed_mps: 1.0,
            max_reverse_speed_mps: 0.5,
            max_yaw_rate_radps: 40f64.to_radians(),
            max_accel_mps2: 0.2,
            max_decel_mps2: 0.2,
            max_yaw_accel_radps2: 40f64.to_radians(),
        },
        dt_s: 0.1,
        v_resolution_mps: 0.01,
        omega_resolution_radps: 0.1f64.to_radians(),
        horizon_s: 3.0,
        radius_m: 1.0,
    };
    let objective = Objective::Cost {
        goal: 0.15,
        speed: 1.0,
        obstacle: 1.0,
    };
    let goal = (10.0, 10.0);
    let mut pose = Pose2D {
        x_m: 0.0,
        y_m: 0.0,
        theta_rad: std::f64::consts::FRAC_PI_8,
    };
    let (mut v, mut w) = (0.0f64, 0.0f64);
    let (mut t_s, mut length_m, mut closest_m) = (0.0f64, 0.0f64, f64::INFINITY);
    let mut cycle_us = Vec::new();
    let max_cycles = 2000; // 200 s of deployment time
    let mut reached = false;
    for _ in 0..max_cycles {
        let t0 = monotonic_ns();
        let candidates = dwa::evaluate(&limits, &objective, pose, v, w, goal, &OBSTACLES);
        let best = dwa::choose(&candidates);
        cycle_us.push((monotonic_ns() - t0) as f64 / 1000.0);
        (v, w) = match best {
            // The reference's rule against standing still facing an obstacle: turn.
            Some(c) if c.v_mps.abs() < 1e-3 && v.abs() < 1e-3 => {
                (c.v_mps, -limits.motion.max_yaw_accel_radps2 * limits.dt_s)
            }
            Some(c) => (c.v_mps, c.omega_radps),
            None => (0.0, 0.0),
        };
        pose.theta_rad += w * limits.dt_s;
        let (dx, dy) = (
            v * pose.theta_rad.cos() * limits.dt_s,
            v * pose.theta_rad.sin() * limits.dt_s,
        );
        pose.x_m += dx;
        pose.y_m += dy;
        length_m += dx.hypot(dy);
        t_s += limits.dt_s;
        for &(ox, oy) in &OBSTACLES {
            closest_m = closest_m.min((ox - pose.x_m).hypot(oy - pose.y_m) - limits.radius_m);
        }
        if (goal.0 - pose.x_m).hypot(goal.1 - pose.y_m) <= 1.0 {
            reached = true;
            break;
        }
    }
    let n = cycle_us.len();
    cycle_us.sort_by(|a, b| a.total_cmp(b));
    let (p50, p99) = (percentile(&cycle_us, 50.0), percentile(&cycle_us, 99.0));
    if options.json {
        println!(
            "{}",
            serde_json::json!({
                "reached": reached,
                "cycles": n,
                "cycle_p50_us": p50,
                "cycle_p99_us": p99,
                "time_to_goal_s": t_s,
                "path_length_m": length_m,
                "closest_approach_m": closest_m,
            })
        );
    } else {
        println!("DWA reference scenario (start (0, 0) heading π/8, goal (10, 10), 15 point obstacles, radius 1 m)");
        println!("  compute per cycle: p50 {p50:.1} us, p99 {p99:.1} us ({n} cycles)");
        println!(
            "  {}: {t_s:.1} s of deployment time, path {length_m:.2} m, closest approach {closest_m:.3} m (surface to obstacle point)",
            if reached { "goal reached" } else { "goal NOT reached" }
        );
    }
    if !reached {
        bail!("the robot did not reach the goal within {max_cycles} cycles");
    }
    Ok(())
}
