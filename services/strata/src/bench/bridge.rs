//! `strata bench bridge`: the Zenoh leg of the remote side, for a fleet of synthetic robots.
//!
//! One viewer session listens on a loopback TCP port; N robot sessions connect to it, each
//! putting the bridge's default topic set at its default rates, encoded as the bridge encodes
//! them (`strata_wire`) and put as it puts them (congestion control `Drop`, the same
//! priorities). Every sample carries its send time (monotonic) in `header.stamp_ns`, so the
//! viewer side measures robot → viewer latency (encode, put, TCP loopback, receive, decode).
//! The iceoryx2 leg into the bridge is `strata bench ipc`'s. Reports, per fleet size: samples
//! sent, delivered and dropped, pose and scan latency p50 / p99, bytes per second per robot, and
//! this process's CPU (robots and viewer together).
//!
//! Before the fleets, the cost of the two encodings the bridge writes, in the same run: the
//! Strata wire's JSON and ROS 2's CDR (`wire::ros2`, as with a `ros2` table), µs per message
//! and bytes per message for a scan, an odometry sample, a pose and a `tf` message, and bytes
//! per second per robot at each encoding's default rates.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::bail;
use serde::Serialize;
use strata_interfaces::fields::{Bounded, Name};
use strata_interfaces::msg::{
    DeploymentHealth, Header, LaserScan, LocalTrajectory, MissionStatus, Odometry, Pose2D,
    PoseEstimate, ProcessHealth, TrackedObstacle, TrackedObstacles,
};
use strata_runtime::clock::{monotonic_ns, pause, wait_until, Stopwatch};
use strata_wire as wire;
use zenoh::Wait;

use strata_core::stats::percentile;

/// Options of `strata bench bridge`.
#[derive(Debug, Clone, clap::Args)]
pub struct Options {
    /// Fleet sizes to measure, one run each.
    #[arg(long, value_delimiter = ',', default_value = "1,10,50")]
    pub robots: Vec<usize>,
    /// Sending time per fleet, wall seconds.
    #[arg(long, default_value_t = 5.0)]
    pub seconds: f64,
    /// Beams per scan.
    #[arg(long, default_value_t = 360)]
    pub beams: usize,
    /// One JSON object per fleet size.
    #[arg(long)]
    pub json: bool,
}

/// One fleet size's figures.
#[derive(Debug, Clone, Serialize)]
pub struct FleetRun {
    /// Synthetic robots.
    pub robots: usize,
    /// Samples put by all robots.
    pub sent: u64,
    /// Samples the viewer received.
    pub delivered: u64,
    /// Sent but not received (dropped under congestion, or in flight at the end).
    pub dropped: u64,
    /// Pose latency, µs: median and 99th percentile.
    pub pose_p50_us: f64,
    /// Pose latency p99, µs.
    pub pose_p99_us: f64,
    /// Scan latency, µs: median.
    pub scan_p50_us: f64,
    /// Scan latency p99, µs.
    pub scan_p99_us: f64,
    /// Payload bytes received per second per robot.
    pub bytes_per_s_per_robot: f64,
    /// This process's CPU over the sending time, percent of one core.
    pub cpu_percent: f64,
}

/// One message kind's encoding cost, JSON wire beside ROS 2 CDR.
#[derive(Debug, Clone, Serialize)]
pub struct EncodingCost {
    /// What is encoded.
    pub message: &'static str,
    /// JSON: µs per message, median.
    pub json_p50_us: f64,
    /// JSON: µs per message, 99th percentile.
    pub json_p99_us: f64,
    /// JSON: bytes per message.
    pub json_bytes: usize,
    /// ROS 2 CDR (conversion included): µs per message, median.
    pub cdr_p50_us: f64,
    /// ROS 2 CDR: µs per message, 99th percentile.
    pub cdr_p99_us: f64,
    /// ROS 2 CDR: bytes per message (encapsulation header included).
    pub cdr_bytes: usize,
}

/// The encodings' costs, and each wire's bytes per second per robot at its default rates
/// (JSON: scan 5 Hz, odom and pose 10 Hz; ROS 2, as `deploy/robot-ros2.toml`: scan 10 Hz, odom
/// and tf 20 Hz, pose 10 Hz).
#[derive(Debug, Clone, Serialize)]
pub struct Encodings {
    /// Per message kind.
    pub messages: Vec<EncodingCost>,
    /// JSON wire, bytes per second per robot for scan, odom and pose.
    pub json_bytes_per_s: f64,
    /// ROS 2, bytes per second per robot for scan, odom, amcl_pose and tf.
    pub ros2_bytes_per_s: f64,
}

/// Times `encode` over `n` runs: median and p99 µs, and the size of one message.
fn time_encoding(n: usize, encode: &dyn Fn(u64) -> Vec<u8>) -> (f64, f64, usize) {
    let mut us = Vec::with_capacity(n);
    let mut bytes = 0;
    for i in 0..n {
        let watch = Stopwatch::start();
        let out = encode(i as u64);
        us.push(watch.elapsed().as_secs_f64() * 1e6);
        bytes = std::hint::black_box(out).len();
    }
    us.sort_by(f64::total_cmp);
    (percentile(&us, 50.0), percentile(&us, 99.0), bytes)
}

fn encodings(beams: usize) -> Encodings {
    use strata_wire::ros2::{self, convert};
    let stamps = convert::Stamps {
        start_unix_ns: 1_798_000_000_000_000_000,
    };
    let frames = convert::Frames::with_prefix("");
    let ranges: Vec<f32> = (0..beams.min(LaserScan::MAX_BEAMS))
        .map(|i| 1.0 + (i % 97) as f32 * 0.0371)
        .collect();
    let scan = LaserScan {
        header: header(1),
        angle_min_rad: -std::f32::consts::PI,
        angle_increment_rad: std::f32::consts::TAU / ranges.len().max(1) as f32,
        range_min_m: 0.05,
        range_max_m: 8.0,
        ranges_m: Bounded::from_slice(&ranges).unwrap_or_default(),
    };
    let odom = Odometry {
        header: header(1),
        pose: Pose2D {
            x_m: 3.217,
            y_m: 1.904,
            theta_rad: 0.6523,
        },
        ..Default::default()
    };
    let pose = PoseEstimate {
        header: header(1),
        pose: odom.pose,
        covariance: PoseEstimate::diagonal(0.02, 0.01),
    };
    let correction = Pose2D {
        x_m: 0.1,
        y_m: -0.05,
        theta_rad: 0.01,
    };
    type Encode<'a> = Box<dyn Fn(u64) -> Vec<u8> + 'a>;
    // Each message restamped per run (not built with `..base`, which trips rustc 1.95 on a
    // const-generic field inside a closure).
    let scan_at = |t: u64| {
        let mut s = scan;
        s.header = header(t);
        s
    };
    let odom_at = |t: u64| {
        let mut o = odom;
        o.header = header(t);
        o
    };
    let pose_at = |t: u64| {
        let mut p = pose;
        p.header = header(t);
        p
    };
    let kinds: Vec<(&'static str, Encode, Encode)> = vec![
        (
            "scan",
            Box::new(|t| wire::encode(&scan_at(t))),
            Box::new(|t| ros2::encode(&convert::laser_scan(&scan_at(t), &stamps, &frames))),
        ),
        (
            "odom",
            Box::new(|t| wire::encode(&odom_at(t))),
            Box::new(|t| ros2::encode(&convert::odometry(&odom_at(t), &stamps, &frames))),
        ),
        (
            "pose",
            Box::new(|t| wire::encode(&pose_at(t))),
            Box::new(|t| ros2::encode(&convert::pose_estimate(&pose_at(t), &stamps, &frames))),
        ),
        (
            // The Strata wire has no tf: its JSON column is the odometry it comes from.
            "tf",
            Box::new(|t| wire::encode(&odom_at(t))),
            Box::new(|t| {
                ros2::encode(&convert::tf(
                    &odom_at(t),
                    Some(&correction),
                    &stamps,
                    &frames,
                ))
            }),
        ),
    ];
    let messages: Vec<EncodingCost> = kinds
        .iter()
        .map(|(message, json, cdr)| {
            let (json_p50_us, json_p99_us, json_bytes) = time_encoding(2000, json);
            let (cdr_p50_us, cdr_p99_us, cdr_bytes) = time_encoding(2000, cdr);
            EncodingCost {
                message,
                json_p50_us,
                json_p99_us,
                json_bytes,
                cdr_p50_us,
                cdr_p99_us,
                cdr_bytes,
            }
        })
        .collect();
    let size = |i: usize, cdr: bool| {
        let m = &messages[i];
        (if cdr { m.cdr_bytes } else { m.json_bytes }) as f64
    };
    Encodings {
        json_bytes_per_s: 5.0 * size(0, false) + 10.0 * size(1, false) + 10.0 * size(2, false),
        ros2_bytes_per_s: 10.0 * size(0, true)
            + 20.0 * size(1, true)
            + 10.0 * size(2, true)
            + 20.0 * size(3, true),
        messages,
    }
}

fn print_encodings(e: &Encodings) {
    println!("message   JSON p50/p99 µs   bytes   ROS 2 CDR p50/p99 µs   bytes");
    for m in &e.messages {
        println!(
            "{:<8}  {:>6.2} / {:<7.2}  {:>6}  {:>9.2} / {:<9.2}  {:>6}",
            m.message,
            m.json_p50_us,
            m.json_p99_us,
            m.json_bytes,
            m.cdr_p50_us,
            m.cdr_p99_us,
            m.cdr_bytes
        );
    }
    println!(
        "bytes/s per robot at the default rates: JSON wire {:.0}, ROS 2 {:.0}\n",
        e.json_bytes_per_s, e.ros2_bytes_per_s
    );
}

/// The default topic set of one robot: key chunk, rate, priority, and a sample with `stamp`.
struct TopicLoad {
    topic: &'static str,
    type_name: &'static str,
    rate_hz: f64,
    priority: zenoh::qos::Priority,
    sample: Box<dyn Fn(u64) -> Vec<u8> + Send + Sync>,
}

fn header(stamp_ns: u64) -> Header {
    Header { stamp_ns, seq: 0 }
}

fn load(beams: usize) -> Vec<TopicLoad> {
    use zenoh::qos::Priority::{Data, DataLow, InteractiveHigh};
    let pose = |t| {
        wire::encode(&PoseEstimate {
            header: header(t),
            pose: Pose2D {
                x_m: 3.217,
                y_m: 1.904,
                theta_rad: 0.6523,
            },
            covariance: PoseEstimate::diagonal(0.02, 0.01),
        })
    };
    let odom = |t| {
        wire::encode(&Odometry {
            header: header(t),
            ..Default::default()
        })
    };
    let ranges: Vec<f32> = (0..beams.min(LaserScan::MAX_BEAMS))
        .map(|i| 1.0 + (i % 97) as f32 * 0.0371)
        .collect();
    let scan = move |t| {
        wire::encode(&LaserScan {
            header: header(t),
            angle_min_rad: -std::f32::consts::PI,
            angle_increment_rad: std::f32::consts::TAU / ranges.len().max(1) as f32,
            range_min_m: 0.05,
            range_max_m: 8.0,
            ranges_m: Bounded::from_slice(&ranges).unwrap_or_default(),
        })
    };
    let obstacles = |t| {
        let o = TrackedObstacle {
            track_id: 3,
            radius_m: 0.25,
            vx_mps: 1.2,
            ..Default::default()
        };
        wire::encode(&TrackedObstacles {
            header: header(t),
            obstacles: Bounded::from_slice(&[o, o, o]).unwrap_or_default(),
        })
    };
    let mission = |t| {
        wire::encode(&MissionStatus {
            header: header(t),
            ..Default::default()
        })
    };
    let topic =
        |topic, type_name, rate_hz, priority, sample: Box<dyn Fn(u64) -> Vec<u8> + Send + Sync>| {
            TopicLoad {
                topic,
                type_name,
                rate_hz,
                priority,
                sample,
            }
        };
    vec![
        topic("pose", "strata/PoseEstimate/v2", 10.0, Data, Box::new(pose)),
        topic("odom", "strata/Odometry/v1", 10.0, Data, Box::new(odom)),
        topic("scan", "strata/LaserScan/v1", 5.0, DataLow, Box::new(scan)),
        topic(
            "tracked_obstacles",
            "strata/TrackedObstacles/v2",
            10.0,
            Data,
            Box::new(obstacles),
        ),
        topic(
            "local_trajectory",
            "strata/LocalTrajectory/v1",
            10.0,
            Data,
            Box::new(trajectory_sample),
        ),
        // Health changes every 100 ms (its stamps), so the bridge carries it at 10 Hz.
        topic(
            "health",
            "strata/DeploymentHealth/v3",
            10.0,
            InteractiveHigh,
            Box::new(health_sample),
        ),
        topic(
            "mission_status",
            "strata/MissionStatus/v1",
            1.0,
            InteractiveHigh,
            Box::new(mission),
        ),
    ]
}

/// A behaviors cycle's arc: 20 poses over 2 s, as the bridge carries it.
fn trajectory_sample(t: u64) -> Vec<u8> {
    let poses: Vec<Pose2D> = (0..20)
        .map(|i| Pose2D {
            x_m: 0.1 * f64::from(i),
            y_m: 0.01 * f64::from(i),
            theta_rad: 0.05,
        })
        .collect();
    wire::encode(&LocalTrajectory {
        header: header(t),
        goal_id: 1,
        horizon_s: 2.0,
        poses: Bounded::from_slice(&poses).unwrap_or_default(),
        ..Default::default()
    })
}

/// The default deployment's health: six processes, as the bridge carries it.
fn health_sample(t: u64) -> Vec<u8> {
    let processes: Vec<ProcessHealth> = [
        "sim",
        "motion",
        "planner",
        "behaviors",
        "executive",
        "bridge",
    ]
    .iter()
    .map(|p| ProcessHealth {
        process: Name::truncated(p),
        pid: 4242,
        last_heartbeat_ns: t,
        ..Default::default()
    })
    .collect();
    wire::encode(&DeploymentHealth {
        header: header(t),
        deployment: Name::truncated("robot"),
        processes: Bounded::from_slice(&processes).unwrap_or_default(),
        ..Default::default()
    })
}

/// This process's user + system CPU time, seconds (from `/proc/self/stat`).
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // Fields after the command name (which may hold spaces) start at the state, field 3.
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = [11, 12]
        .iter()
        .filter_map(|&i| fields.get(i).and_then(|f| f.parse::<f64>().ok()))
        .sum();
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    ticks / hz
}

fn z(e: zenoh::Error) -> anyhow::Error {
    anyhow::anyhow!("zenoh: {e}")
}

/// A session as the viewer opens one (scouting off: every session here names an endpoint).
fn session(listen: &[String], connect: &[String]) -> anyhow::Result<zenoh::Session> {
    strata_viewer::service::open_session(connect, listen, None)
}

#[derive(Default)]
struct Received {
    pose_us: Vec<f64>,
    scan_us: Vec<f64>,
    n: u64,
    bytes: u64,
}

fn run_fleet(n: usize, seconds: f64, beams: usize) -> anyhow::Result<FleetRun> {
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let viewer = session(std::slice::from_ref(&endpoint), &[])?;
    let received = Arc::new(Mutex::new(Received::default()));
    let measuring = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let _sub = {
        let (received, measuring) = (Arc::clone(&received), Arc::clone(&measuring));
        viewer
            .declare_subscriber("strata/*/*")
            .callback(move |sample| {
                let now = monotonic_ns();
                if !measuring.load(std::sync::atomic::Ordering::Relaxed) {
                    return;
                }
                let payload = sample.payload().to_bytes();
                let stamp = serde_json::from_slice::<serde_json::Value>(&payload)
                    .ok()
                    .and_then(|v| v["header"]["stamp_ns"].as_u64())
                    .unwrap_or(now);
                let us = now.saturating_sub(stamp) as f64 / 1e3;
                let Ok(mut r) = received.lock() else { return };
                r.n += 1;
                r.bytes += payload.len() as u64;
                match sample.key_expr().as_str().rsplit('/').next() {
                    Some("pose") => r.pose_us.push(us),
                    Some("scan") => r.scan_us.push(us),
                    _ => {}
                }
            })
            .wait()
            .map_err(z)?
    };
    let topics = load(beams);
    let mut robots = Vec::new();
    for i in 0..n {
        let s = session(&[], std::slice::from_ref(&endpoint))?;
        let mut publishers = Vec::new();
        for t in &topics {
            publishers.push(
                s.declare_publisher(wire::key(&format!("bench{i}"), t.topic))
                    .congestion_control(zenoh::qos::CongestionControl::Drop)
                    .priority(t.priority)
                    .encoding(zenoh::bytes::Encoding::from(wire::encoding(t.type_name)))
                    .wait()
                    .map_err(z)?,
            );
        }
        robots.push((s, publishers));
    }
    let connected = wait_until(Duration::from_secs(20), || {
        let peers = viewer.info().peers_zid().wait().count();
        (peers >= n).then_some(())
    });
    if connected.is_none() {
        bail!("not every synthetic robot connected to the viewer within 20 s");
    }
    // Let the subscriptions reach every robot before counting.
    pause(Duration::from_millis(500));
    measuring.store(true, std::sync::atomic::Ordering::Relaxed);
    let cpu0 = cpu_seconds();
    let watch = Stopwatch::start();
    let start_ns = monotonic_ns();
    let mut next: Vec<Vec<u64>> = vec![vec![start_ns; topics.len()]; n];
    let mut sent = 0u64;
    while watch.elapsed().as_secs_f64() < seconds {
        let now = monotonic_ns();
        for (r, (_, publishers)) in robots.iter().enumerate() {
            for (k, t) in topics.iter().enumerate() {
                if now >= next[r][k] {
                    next[r][k] += (1e9 / t.rate_hz) as u64;
                    if publishers[k].put((t.sample)(monotonic_ns())).wait().is_ok() {
                        sent += 1;
                    }
                }
            }
        }
        pause(Duration::from_millis(2));
    }
    let elapsed = watch.elapsed().as_secs_f64();
    let cpu = cpu_seconds() - cpu0;
    // Samples still in flight get a second to arrive.
    pause(Duration::from_secs(1));
    measuring.store(false, std::sync::atomic::Ordering::Relaxed);
    let mut r = std::mem::take(&mut *received.lock().map_err(|_| anyhow::anyhow!("lock"))?);
    r.pose_us.sort_by(f64::total_cmp);
    r.scan_us.sort_by(f64::total_cmp);
    for (s, publishers) in robots {
        drop(publishers);
        strata_wire::session::close_bounded(s, 2000);
    }
    strata_wire::session::close_bounded(viewer, 2000);
    Ok(FleetRun {
        robots: n,
        sent,
        delivered: r.n,
        dropped: sent.saturating_sub(r.n),
        pose_p50_us: percentile(&r.pose_us, 50.0),
        pose_p99_us: percentile(&r.pose_us, 99.0),
        scan_p50_us: percentile(&r.scan_us, 50.0),
        scan_p99_us: percentile(&r.scan_us, 99.0),
        bytes_per_s_per_robot: r.bytes as f64 / elapsed / n as f64,
        cpu_percent: 100.0 * cpu / elapsed,
    })
}

/// Runs `strata bench bridge`.
pub fn run(options: &Options) -> anyhow::Result<()> {
    if !(options.seconds.is_finite() && options.seconds > 0.0) {
        bail!("--seconds must be positive");
    }
    if options.robots.iter().any(|&n| n == 0 || n > 200) {
        bail!("--robots: each fleet size must be between 1 and 200");
    }
    let costs = encodings(options.beams);
    if options.json {
        println!("{}", serde_json::json!({ "encodings": costs }));
    } else {
        print_encodings(&costs);
    }
    if !options.json {
        println!(
            "robots     sent  delivered  dropped  pose p50/p99 µs   scan p50/p99 µs   B/s per robot  CPU %"
        );
    }
    for &n in &options.robots {
        let run = run_fleet(n, options.seconds, options.beams)?;
        if options.json {
            println!("{}", serde_json::to_string(&run)?);
        } else {
            println!(
                "{:>6} {:>8} {:>10} {:>8}  {:>7.0} / {:<7.0}  {:>7.0} / {:<7.0}  {:>13.0}  {:>5.1}",
                run.robots,
                run.sent,
                run.delivered,
                run.dropped,
                run.pose_p50_us,
                run.pose_p99_us,
                run.scan_p50_us,
                run.scan_p99_us,
                run.bytes_per_s_per_robot,
                run.cpu_percent
            );
        }
    }
    Ok(())
}
