//! `strata bench`: what Strata measures about itself, one module per benchmark. They print
//! figures (medians and p99, with `--json` too) and assert nothing; `args` holds the flags of
//! the benches that measure a running deployment, and `core::stats` their percentiles.

pub mod args;
pub mod bridge;
pub mod crowd;
pub mod dwa;
pub mod hopper;
pub mod ipc;
pub mod isolation;
pub mod localization;
pub mod missions;
pub mod motion;
pub mod paths;
pub mod record;
pub mod updown;

use clap::Subcommand;

/// The benchmarks.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Cross-process ping-pong latency: Strata topics, raw iceoryx2, Zenoh over TCP, a Unix socket.
    Ipc(ipc::Options),
    /// The dynamic window approach on the classic reference scenario: compute per cycle, time
    /// to the goal, path length, closest approach.
    Dwa(dwa::Options),
    /// Grid search per query and map: the jump point search and our A* against the
    /// `pathfinding` crate's A*, same grids and rules.
    Planner(crate::plan::BenchOptions),
    /// The planner process's planning step on a world, per planner (A*, NF1, Theta*, Voronoi,
    /// the visibility graph): compute per query (p50 / p99), paths found, mean length and
    /// clearance.
    Paths(paths::Options),
    /// The motion-control loop's period across processes (p50 / p99 / max, overruns).
    Motion(motion::Options),
    /// What recording costs and writes: the motion loop's period with the recorder off and on
    /// (per compression), the recorder's CPU, MB/s, MB per minute, drops.
    Record(record::Options),
    /// The Zenoh leg of the remote side: N synthetic robots (the bridge's default topic set,
    /// encoded and put as the bridge does) into one viewer: latency p50 / p99 of pose and scan,
    /// delivered and dropped samples, bytes per second per robot, CPU.
    Bridge(bridge::Options),
    /// Whether the robot's loops notice the remote side: the motion period and the behaviors
    /// cycle with no bridge, with a viewer, with the viewer SIGSTOPped and with its link cut
    /// (network namespaces: needs root), and how soon the viewer is live after the link is back.
    Isolation(isolation::Options),
    /// Start a deployment until every process is ready and stop it, N times: time to ready,
    /// to stop and per cycle (p50 / p99 / max), and processes and shared memory left behind.
    Updown(updown::Options),
    /// The hopper's 1 kHz loop across processes (with and without real-time scheduling)
    /// against the same controller in one process: loop latency, missed deadlines, apex error.
    Hopper(hopper::Options),
    /// Navigation among walkers over seeded halls and corridors, with the real processes:
    /// success, collisions (robot moving / standing), closest approach, time and path
    /// efficiency against the same route alone, replans.
    Crowd(crowd::Options),
    /// Whole missions with the localizer in the loop on paired seeds, against the simulator's
    /// oracle pose: success, collisions, position and heading errors against the ground truth;
    /// the filter's CPU per update at fixed particle counts.
    Localization(localization::Options),
    /// One manifest's mission over a seeded set of runs (plain, or under `strata chaos`):
    /// success, and collisions with the robot moving and standing, with each contact.
    Missions(missions::Options),
    /// The echo side of `bench ipc` (started by it).
    #[command(hide = true)]
    IpcPeer(ipc::Options),
}

/// Runs one benchmark.
pub fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Ipc(options) => ipc::run(&options),
        Command::IpcPeer(options) => ipc::peer(&options),
        Command::Motion(options) => motion::run(&options),
        Command::Record(options) => record::run(&options),
        Command::Bridge(options) => bridge::run(&options),
        Command::Isolation(options) => isolation::run(&options),
        Command::Updown(options) => updown::run(&options),
        Command::Hopper(options) => hopper::run(&options),
        Command::Planner(options) => crate::plan::bench(&options),
        Command::Paths(options) => paths::run(&options),
        Command::Dwa(options) => dwa::run(&options),
        Command::Crowd(options) => crowd::run(&options),
        Command::Localization(options) => localization::run(&options),
        Command::Missions(options) => missions::run(&options),
    }
}
