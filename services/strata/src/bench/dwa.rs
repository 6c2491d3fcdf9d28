//! `strata bench dwa`: the classic dynamic-window reference scenario
//! ([`strata_behaviors::dwa::reference`]), run in-process in deployment time (each control
//! cycle advances the simulated robot by the control period), once with the cost form
//! evaluated as written ([`dwa::evaluate_cost_plain`]) and once with the fast evaluation the
//! behaviors use ([`dwa::evaluate_cost`]), interleaved three times each.

use anyhow::bail;
use strata_behaviors::dwa::{self, reference};

use strata_runtime::clock::monotonic_ns;

use strata_core::stats::percentile;

/// Options of `strata bench dwa`.
#[derive(Debug, Clone, clap::Args)]
pub struct Options {
    /// Runs of each evaluation (interleaved).
    #[arg(long, default_value_t = 3)]
    pub rounds: usize,
    /// One JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Per-cycle compute times of some runs, microseconds: p50 and p99.
fn figures(runs: &[reference::Run]) -> (f64, f64) {
    let mut us: Vec<f64> = runs
        .iter()
        .flat_map(|r| r.cycles.iter().map(|c| c.compute_ns as f64 / 1000.0))
        .collect();
    us.sort_by(|a, b| a.total_cmp(b));
    (percentile(&us, 50.0), percentile(&us, 99.0))
}

/// Runs `strata bench dwa`.
pub fn run(options: &Options) -> anyhow::Result<()> {
    if options.rounds == 0 {
        bail!("--rounds must be at least 1");
    }
    let (mut plain, mut fast) = (Vec::new(), Vec::new());
    for _ in 0..options.rounds {
        plain.push(reference::run(dwa::evaluate_cost_plain, monotonic_ns));
        fast.push(reference::run(dwa::evaluate_cost, monotonic_ns));
    }
    let (plain_p50, plain_p99) = figures(&plain);
    let (fast_p50, fast_p99) = figures(&fast);
    let ours = &fast[0];
    // The same commands, cycle by cycle, as the evaluation as written.
    let commands = |r: &reference::Run| r.cycles.iter().map(|c| c.command).collect::<Vec<_>>();
    let same = commands(ours) == commands(&plain[0]);
    let steps = ours.cycles.len();
    if options.json {
        println!(
            "{}",
            serde_json::json!({
                "reached": ours.reached,
                "steps": steps,
                "time_to_goal_s": ours.time_s,
                "path_length_m": ours.path_length_m,
                "closest_approach_m": ours.closest_m,
                "cycle_p50_us": fast_p50,
                "cycle_p99_us": fast_p99,
                "plain_cycle_p50_us": plain_p50,
                "plain_cycle_p99_us": plain_p99,
                "speedup_p50": plain_p50 / fast_p50,
                "same_commands_as_plain": same,
                "rounds": options.rounds,
            })
        );
    } else {
        println!("DWA reference scenario (start (0, 0) heading π/8, goal (10, 10), 15 point obstacles, radius 1 m)");
        println!(
            "  {}: {steps} steps, {:.1} s of deployment time, path {:.2} m, closest approach {:.3} m (rim to obstacle point)",
            if ours.reached { "goal reached" } else { "goal NOT reached" },
            ours.time_s,
            ours.path_length_m,
            ours.closest_m
        );
        println!(
            "  compute per cycle: p50 {fast_p50:.1} us, p99 {fast_p99:.1} us; evaluated as written: p50 {plain_p50:.1} us, p99 {plain_p99:.1} us ({:.1}x at p50; {} rounds interleaved)",
            plain_p50 / fast_p50,
            options.rounds
        );
        println!(
            "  commands {} the evaluation as written, cycle by cycle",
            if same { "identical to" } else { "DIFFER from" }
        );
    }
    if !ours.reached {
        bail!(
            "the robot did not reach the goal within {} cycles",
            reference::MAX_CYCLES
        );
    }
    if !same {
        bail!("the fast evaluation chose other commands than the evaluation as written");
    }
    Ok(())
}
