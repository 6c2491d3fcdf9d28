//! Commands to a running deployment: `strata goal`, `cancel`, `estop`, `hop` and `localize
//! set-pose` on the robot, and any of them to a robot's bridge over Zenoh (`--remote`).

use std::process::ExitCode;
use std::time::Duration;

use anyhow::{bail, Context};
use serde_json::json;
use strata_runtime::clock::wait_until;

use super::{cleanup_if_unused, Remote, RemoteArgs, Target};

/// `strata goal`'s arguments.
#[derive(Debug, clap::Args)]
pub struct GoalArgs {
    #[command(flatten)]
    target: Target,
    #[command(flatten)]
    remote: RemoteArgs,
    /// Goal x, metres (map frame).
    #[arg(allow_hyphen_values = true)]
    x: f64,
    /// Goal y, metres.
    #[arg(allow_hyphen_values = true)]
    y: f64,
    /// Final heading, radians (omit: any heading).
    #[arg(allow_hyphen_values = true)]
    theta: Option<f64>,
    /// Position tolerance, metres (0: the executive's default).
    #[arg(long, default_value_t = 0.0)]
    tolerance: f64,
}

/// `strata goal`: to the local executive, or the robot's bridge with `--remote`.
pub fn goal_command(a: GoalArgs) -> anyhow::Result<ExitCode> {
    match a.remote.robot() {
        Some(robot) => {
            let mut body = json!({ "x_m": a.x, "y_m": a.y });
            if let Some(t) = a.theta {
                body["theta_rad"] = t.into();
            }
            if a.tolerance > 0.0 {
                body["tolerance_m"] = a.tolerance.into();
            }
            remote_command(&robot, "goal", body)?;
        }
        None => goal(&a.target, a.x, a.y, a.theta, a.tolerance)?,
    }
    Ok(ExitCode::SUCCESS)
}

/// `strata cancel`'s arguments.
#[derive(Debug, clap::Args)]
pub struct CancelArgs {
    #[command(flatten)]
    target: Target,
    #[command(flatten)]
    remote: RemoteArgs,
    /// The goal to cancel (default: the current goal and every queued one).
    #[arg(long, default_value_t = 0)]
    goal: u64,
}

/// `strata cancel`: locally, or through the robot's bridge with `--remote`.
pub fn cancel_command(a: CancelArgs) -> anyhow::Result<ExitCode> {
    match a.remote.robot() {
        Some(robot) => {
            remote_command(&robot, "cancel", json!({ "goal_id": a.goal }))?;
        }
        None => cancel(&a.target, a.goal)?,
    }
    Ok(ExitCode::SUCCESS)
}

/// `strata estop`'s arguments.
#[derive(Debug, clap::Args)]
pub struct EstopArgs {
    #[command(flatten)]
    target: Target,
    #[command(flatten)]
    remote: RemoteArgs,
    /// Release instead of engaging.
    #[arg(long)]
    release: bool,
}

/// `strata estop`: engages (or releases) the local deployment's stop, or the robot's through
/// its bridge with `--remote`.
pub fn estop_command(a: EstopArgs) -> anyhow::Result<ExitCode> {
    match a.remote.robot() {
        Some(robot) => {
            remote_command(&robot, "estop", json!({ "engage": !a.release }))?;
        }
        None => {
            estop(&a.target, !a.release)?;
            println!(
                "emergency stop {}",
                if a.release { "released" } else { "engaged" }
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// `strata localize set-pose`'s arguments.
#[derive(Debug, clap::Args)]
pub struct SetPoseArgs {
    #[command(flatten)]
    target: Target,
    #[command(flatten)]
    remote: RemoteArgs,
    /// x, metres (map frame).
    #[arg(allow_hyphen_values = true)]
    x: f64,
    /// y, metres.
    #[arg(allow_hyphen_values = true)]
    y: f64,
    /// Heading, radians.
    #[arg(allow_hyphen_values = true)]
    theta: f64,
    /// Position standard deviation, metres.
    #[arg(long, default_value_t = 0.25)]
    sigma_xy: f64,
    /// Heading standard deviation, radians.
    #[arg(long, default_value_t = 0.2)]
    sigma_theta: f64,
}

/// `strata localize set-pose`: to the local localizer, or the robot's bridge with `--remote`.
pub fn set_pose_command(a: SetPoseArgs) -> anyhow::Result<ExitCode> {
    match a.remote.robot() {
        Some(robot) => {
            let body = json!({
                "x_m": a.x,
                "y_m": a.y,
                "theta_rad": a.theta,
                "sigma_xy_m": a.sigma_xy,
                "sigma_theta_rad": a.sigma_theta,
            });
            remote_command(&robot, "initial_pose", body)?;
        }
        None => set_pose(&a.target, a.x, a.y, a.theta, a.sigma_xy, a.sigma_theta)?,
    }
    Ok(ExitCode::SUCCESS)
}

/// `strata hop`'s arguments.
#[derive(Debug, clap::Args)]
pub struct HopArgs {
    #[command(flatten)]
    target: Target,
    /// The apex height, metres.
    apex_m: f64,
}

/// `strata hop`.
pub fn hop_command(a: HopArgs) -> anyhow::Result<ExitCode> {
    hop(&a.target, a.apex_m)?;
    Ok(ExitCode::SUCCESS)
}

/// `strata estop`: sends an engage (or release) that must reach a listener.
pub fn estop(target: &Target, engage: bool) -> anyhow::Result<()> {
    let node = target.node("estop")?;
    let publisher = node.publisher(strata_interfaces::catalogue::ESTOP)?;
    let msg = strata_interfaces::msg::EmergencyStop {
        engage: strata_interfaces::Flag::new(engage),
        source: strata_interfaces::Name::new("cli").unwrap_or_default(),
        ..Default::default()
    };
    // A new publisher connects to the subscribers on its first sends; retry briefly.
    let sent = wait_until(Duration::from_secs(2), || publisher.publish(msg).ok());
    // iceoryx2 discards samples of a publisher that leaves before a subscriber connected to it:
    // stay long enough for the receivers (woken by the notification) to read it.
    if sent.is_some() {
        strata_runtime::clock::pause(Duration::from_millis(500));
    }
    drop(publisher);
    drop(node);
    cleanup_if_unused(target);
    sent.map(|_| ()).context(
        "no process received the emergency stop (is motion control running under this prefix?)",
    )
}

/// `strata hop`: gives the hopper controller a new apex target and waits until it takes it.
pub fn hop(target: &Target, apex_m: f64) -> anyhow::Result<()> {
    use strata_interfaces::catalogue::{HOPPER_STATUS, HOPPER_TARGET};
    if !apex_m.is_finite() {
        bail!("the apex height must be a finite number");
    }
    let node = target.node("hop")?;
    let status = node.subscriber(HOPPER_STATUS)?;
    let publisher = node.publisher(HOPPER_TARGET)?;
    let msg = strata_interfaces::msg::HopperTarget {
        apex_m,
        source: strata_interfaces::Name::new("cli").unwrap_or_default(),
        ..Default::default()
    };
    // Sent until the controller's status shows the target (its first sends may precede the
    // connection), for at most 3 s.
    let taken = wait_until(Duration::from_secs(3), || {
        let _ = publisher.publish(msg);
        strata_runtime::clock::pause(Duration::from_millis(50));
        status
            .take_latest()
            .ok()
            .flatten()
            .filter(|s| (s.target_apex_m - apex_m).abs() < 1e-9)
    });
    drop(publisher);
    drop(status);
    drop(node);
    cleanup_if_unused(target);
    taken.map(|_| ()).context(
        "the hopper controller did not take the target (is hopper_control running under this \
         prefix, and is the height within its range? its log says why it refused)",
    )
}

/// `strata goal`: queues a goal with the executive and waits until the mission counts it.
pub fn goal(
    target: &Target,
    x_m: f64,
    y_m: f64,
    theta_rad: Option<f64>,
    tolerance_m: f64,
) -> anyhow::Result<()> {
    use strata_interfaces::catalogue::{GOAL, MISSION_STATUS};
    use strata_interfaces::msg::{Goal, GoalKind, Pose2D};
    if !(x_m.is_finite() && y_m.is_finite() && theta_rad.is_none_or(f64::is_finite)) {
        bail!("the goal must be finite numbers");
    }
    if !(tolerance_m.is_finite() && tolerance_m >= 0.0) {
        bail!("--tolerance must be a finite number ≥ 0");
    }
    let node = target.node("goal")?;
    let status = node.subscriber(MISSION_STATUS)?;
    let publisher = node.publisher(GOAL)?;
    let before = wait_until(Duration::from_secs(1), || {
        status.take_latest().ok().flatten()
    })
    .map_or(0, |s| s.n_goals);
    // An id of our own, so the goal can be cancelled by it.
    let goal_id = (u64::from(std::process::id()) << 20)
        | (strata_runtime::clock::monotonic_ns() >> 10 & 0xFFFFF);
    let msg = Goal {
        goal_id,
        pose: Pose2D {
            x_m,
            y_m,
            theta_rad: theta_rad.unwrap_or(0.0),
        },
        tolerance_m,
        kind: strata_interfaces::EnumField::new(if theta_rad.is_some() {
            GoalKind::Pose
        } else {
            GoalKind::Position
        }),
        ..Default::default()
    };
    let sent = wait_until(Duration::from_secs(2), || {
        publisher.publish(msg).ok().filter(|n| *n > 0)
    });
    // The executive acknowledges by counting the goal in `mission_status`.
    let acked = sent.and_then(|_| {
        wait_until(Duration::from_secs(3), || {
            status
                .take_latest()
                .ok()
                .flatten()
                .filter(|s| s.n_goals > before)
        })
    });
    drop((publisher, status, node));
    cleanup_if_unused(target);
    let s =
        acked.context("the executive did not acknowledge the goal (is the deployment running?)")?;
    println!(
        "goal {goal_id} queued: ({x_m}, {y_m}); the mission has {} goals",
        s.n_goals
    );
    Ok(())
}

/// `strata localize set-pose`: gives the localizer an initial pose and waits until its status
/// counts it taken or refused.
pub fn set_pose(
    target: &Target,
    x_m: f64,
    y_m: f64,
    theta_rad: f64,
    sigma_xy_m: f64,
    sigma_theta_rad: f64,
) -> anyhow::Result<()> {
    use strata_interfaces::catalogue::{INITIAL_POSE, LOCALIZATION_STATUS};
    use strata_interfaces::msg::{Pose2D, PoseEstimate};
    if ![x_m, y_m, theta_rad].iter().all(|v| v.is_finite()) {
        bail!("the pose must be finite numbers");
    }
    if ![sigma_xy_m, sigma_theta_rad]
        .iter()
        .all(|v| v.is_finite() && *v >= 0.0)
    {
        bail!("--sigma-xy and --sigma-theta must be finite numbers ≥ 0");
    }
    let node = target.node("set-pose")?;
    let status = node.subscriber(LOCALIZATION_STATUS)?;
    let publisher = node.publisher(INITIAL_POSE)?;
    let before = wait_until(Duration::from_secs(2), || {
        status.take_latest().ok().flatten()
    })
    .context("no localization status (is a localizer running under this prefix?)")?;
    let msg = PoseEstimate {
        pose: Pose2D {
            x_m,
            y_m,
            theta_rad,
        },
        covariance: PoseEstimate::diagonal(sigma_xy_m, sigma_theta_rad),
        ..Default::default()
    };
    let sent = wait_until(Duration::from_secs(2), || {
        publisher.publish(msg).ok().filter(|n| *n > 0)
    });
    let answer = sent.and_then(|_| {
        wait_until(Duration::from_secs(3), || {
            status.take_latest().ok().flatten().filter(|s| {
                s.poses_set > before.poses_set || s.poses_refused > before.poses_refused
            })
        })
    });
    drop((publisher, status, node));
    cleanup_if_unused(target);
    let s = answer.context("the localizer did not answer the pose (is it running?)")?;
    if s.poses_refused > before.poses_refused {
        bail!(
            "the localizer refused ({x_m}, {y_m}): off the map, in an obstacle, or not finite              (its log names the nearest free cell)"
        );
    }
    println!("pose ({x_m}, {y_m}, {theta_rad}) taken: the localizer starts again around it");
    Ok(())
}

/// `strata cancel`: cancels one goal, or the current goal and the queue.
pub fn cancel(target: &Target, goal_id: u64) -> anyhow::Result<()> {
    use strata_interfaces::catalogue::{CANCEL, MISSION_STATUS};
    use strata_interfaces::msg::{Cancel, MissionState};
    let node = target.node("cancel")?;
    let status = node.subscriber(MISSION_STATUS)?;
    let publisher = node.publisher(CANCEL)?;
    let msg = Cancel {
        goal_id,
        ..Default::default()
    };
    let sent = wait_until(Duration::from_secs(2), || {
        publisher.publish(msg).ok().filter(|n| *n > 0)
    });
    // Acknowledged when the mission shows the goal cancelled; a queued goal shows nothing, so
    // give the executive time to read the event instead.
    let acked = sent.and_then(|_| {
        wait_until(Duration::from_secs(1), || {
            status.take_latest().ok().flatten().filter(|s| {
                s.state.get() == Ok(MissionState::Cancelled)
                    && (goal_id == 0 || s.goal_id == goal_id)
            })
        })
    });
    drop((publisher, status, node));
    cleanup_if_unused(target);
    sent.context("no executive received the cancel (is the deployment running?)")?;
    match acked {
        Some(s) => println!("goal {} cancelled", s.goal_id),
        None => println!("cancel sent"),
    }
    Ok(())
}

/// Sends a remote command (`goal`, `cancel`, `estop`) to a robot's bridge and waits for its
/// reply, retrying with the same sequence number until one comes (the bridge answers a retry
/// with its first reply, so nothing is carried out twice). Prints the reply as JSON; a refusal
/// is an error.
pub fn remote_command(
    remote: &Remote,
    kind: &str,
    mut body: serde_json::Value,
) -> anyhow::Result<()> {
    use zenoh::Wait;
    anyhow::ensure!(body.is_object(), "a `{kind}` command is a JSON object");
    body["seq"] = 1.into();
    body["sender"] = format!("cli-{}", std::process::id()).into();
    let payload = serde_json::to_vec(&body)?;
    let session = remote.session()?;
    let reply = strata_wire::session::send_command(
        &session,
        &remote.robot_id,
        kind,
        &payload,
        Duration::from_secs(10),
        &|| false,
    );
    let Some(reply) = reply else {
        bail!(
            "no reply from robot `{}` to `{kind}`: is its bridge reachable and does it take \
             commands?",
            remote.robot_id
        );
    };
    let _ = session.close().wait();
    println!("{}", serde_json::to_string(&reply)?);
    if reply.outcome == strata_wire::command::Outcome::Refused {
        bail!("`{kind}` refused: {}", reply.reason);
    }
    Ok(())
}
