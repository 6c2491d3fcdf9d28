//! The hopper_control process: its configuration, and a sample in, a command out, on the same
//! wake-up.

use std::sync::mpsc::{Receiver, Sender};

use serde::Deserialize;
use strata_core::hopper::{phase_message, HopperParams, LiftOffPlan, Variant};
use strata_interfaces::catalogue::{
    HOPPER_CMD, HOPPER_SENSORS, HOPPER_STATUS, HOPPER_TARGET, JOB_DONE,
};
use strata_interfaces::check::Check;
use strata_interfaces::msg::{HopperCommand, HopperSensors, HopperStatus, JobDone};
use strata_interfaces::{EnumField, Flag, Name};
use strata_runtime::config::FileError;
use strata_runtime::manifest::ProcessSpec;
use strata_runtime::realtime::RealtimeConfig;
use strata_runtime::{Executor, Flow, ProcessContext, Wake};

use crate::check_target;
use crate::controller::{HopperController, PlanRequest, Planning, ProfileStep};
use crate::estimator::{Sample, Transition};

/// `[process.config]` of a hopper_control process.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The hopper's model (the same as the plant's).
    pub params: HopperParams,
    /// How the leg setting is solved for.
    pub variant: Variant,
    /// The apex heights to hop, in order; the last one is held after the profile ends.
    pub profile: Vec<ProfileStep>,
    /// Real-time scheduling for the loop.
    pub realtime: RealtimeConfig,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            params: HopperParams::default(),
            variant: Variant::Bisection,
            profile: vec![ProfileStep {
                apex_m: 0.80,
                hops: 10,
            }],
            realtime: RealtimeConfig::default(),
        }
    }
}

impl Config {
    /// Checks the configuration; `Err` names the key.
    pub fn validate(&self) -> Result<(), String> {
        self.params.validate().map_err(|m| format!("params.{m}"))?;
        self.realtime.validate()?;
        if self.profile.is_empty() {
            return Err("profile must have at least one step".into());
        }
        for (i, step) in self.profile.iter().enumerate() {
            check_target(&self.params, step.apex_m).map_err(|m| format!("profile[{i}]: {m}"))?;
            if step.hops == 0 || step.hops > 100_000 {
                return Err(format!("profile[{i}].hops must be 1 to 100000"));
            }
        }
        Ok(())
    }
}

/// Parses and validates a hopper_control process's configuration.
pub fn check_config(spec: &ProcessSpec) -> Result<Config, FileError> {
    spec.parse_checked(Config::validate)
}

/// Runs the controller until SIGTERM.
pub fn run(ctx: ProcessContext) -> anyhow::Result<()> {
    let config = check_config(&ctx.process)?;
    let node = ctx.node()?;
    let sensors = node.subscriber(HOPPER_SENSORS)?;
    let targets = node.subscriber(HOPPER_TARGET)?;
    let commands = node.publisher(HOPPER_CMD)?;
    let status = node.publisher(HOPPER_STATUS)?;
    let job_done = node.publisher(JOB_DONE)?;
    let mut controller = HopperController::new(config.params, config.variant, config.profile)
        .with_planning(Planning::Deferred);
    // A previous life's progress through the profile, from the state folder.
    let progress_path = ctx.state_dir.join(strata_runtime::state::HOPPER_PROGRESS);
    if let Some(flown) = read_progress(&progress_path) {
        controller.resume(flown);
        tracing::info!(flown, "resuming the profile");
    }
    let mut exec = Executor::new(&node, ctx.heartbeat_period())?;
    let sensor_input = exec.add_input(&sensors, None);
    let target_input = exec.add_input(&targets, None);
    strata_runtime::realtime::apply(&config.realtime);
    let (requests, plans) = start_planning(config.params, config.variant)?;
    let saves = start_progress_writer(progress_path)?;
    let mut saved_flown = controller.profile_progress().1;
    let name = Name::new(&ctx.process.name).unwrap_or_default();
    let mut declared_done = false;
    tracing::info!(
        variant = ?config.variant,
        hops = controller.profile_hops(),
        "hopper controller running; estimating the phase before commanding"
    );
    let publish_status = |controller: &HopperController, stamp_ns: u64| {
        let _ = status.publish(status_message(controller, stamp_ns));
    };
    publish_status(&controller, node.clock().now_ns());
    exec.run(|wake| {
        match wake {
            Wake::Data(id) if id == sensor_input => {
                // Every queued sample feeds the estimate; the newest one is answered.
                let mut newest = None;
                let mut changed = false;
                while let Ok(Some(msg)) = sensors.receive() {
                    if let Err(e) = msg.check() {
                        node.reject("hopper_sensors", &e);
                        continue;
                    }
                    let (stepped, force_n) = feed(&mut controller, &msg, &plans, &requests);
                    changed |= stepped;
                    newest = Some((msg.header, force_n));
                }
                if let Some((header, Some(force))) = newest {
                    let _ = commands.publish(HopperCommand {
                        leg_force_n: force,
                        sensor_seq: header.seq,
                        sensor_stamp_ns: header.stamp_ns,
                        ..Default::default()
                    });
                }
                let flown = controller.profile_progress().1;
                if flown != saved_flown {
                    saved_flown = flown;
                    let _ = saves.send(flown);
                }
                if changed {
                    let now = node.clock().now_ns();
                    publish_status(&controller, now);
                    if controller.profile_done() && !declared_done {
                        declared_done = true;
                        tracing::info!("height profile hopped: the job is done");
                        let mut done = JobDone {
                            process: name,
                            success: Flag::TRUE,
                            ..Default::default()
                        };
                        done.header.stamp_ns = now;
                        let _ = job_done.publish(done);
                    }
                }
            }
            Wake::Data(id) if id == target_input => {
                if let Some(msg) = targets.latest_checked(&node) {
                    match check_target(&config.params, msg.apex_m) {
                        Ok(()) => {
                            tracing::info!(
                                apex_m = msg.apex_m,
                                source = msg.source.as_str().unwrap_or("?"),
                                "new apex target; the profile is over"
                            );
                            controller.set_target(msg.apex_m);
                            publish_status(&controller, node.clock().now_ns());
                        }
                        Err(e) => node.reject("hopper_target", &e),
                    }
                }
            }
            _ => {}
        }
        Flow::Continue
    })?;
    Ok(())
}

/// One sensor sample into the controller, after the planner's newest lift-off plan (if one
/// came) and before its next request goes out; returns whether the phase or the plan changed
/// and the leg force to command.
fn feed(
    controller: &mut HopperController,
    msg: &HopperSensors,
    plans: &Receiver<LiftOffPlan>,
    requests: &Sender<PlanRequest>,
) -> (bool, Option<f64>) {
    let mut changed = false;
    let sample = Sample {
        t_s: msg.header.stamp_ns as f64 * 1e-9,
        leg_m: msg.leg_length_m,
        accel_mps2: msg.accel_mps2,
        contact: msg.contact.get().unwrap_or(false),
    };
    if let Ok(plan) = plans.try_recv() {
        controller.apply_plan(plan);
        changed = true;
    }
    let out = controller.step(sample);
    if let Some(request) = out.plan_request {
        let _ = requests.send(request);
    }
    if let Some(t) = out.transition {
        changed = true;
        if let Transition::LiftOff {
            speed_minus_mps, ..
        } = t
        {
            tracing::debug!(speed_minus_mps, "lift-off");
        }
    }
    (changed, out.force_n)
}

/// The hops flown that a previous life wrote; `None` for none. An unreadable file is set aside.
fn read_progress(path: &std::path::Path) -> Option<u32> {
    let text = std::fs::read_to_string(path).ok()?;
    match text.trim().parse() {
        Ok(flown) => Some(flown),
        Err(_) => {
            tracing::warn!(path = %path.display(), "the profile's progress file is unreadable; starting the profile afresh");
            let _ = strata_runtime::state::set_aside(path);
            None
        }
    }
}

/// The height controller's solve takes milliseconds: it runs on a thread of its own, on the
/// normal scheduler, and its answer is wanted only at the apex, some 200 ms later. The 1 kHz
/// loop never waits for it: requests in, plans out.
fn start_planning(
    params: HopperParams,
    variant: Variant,
) -> anyhow::Result<(Sender<PlanRequest>, Receiver<LiftOffPlan>)> {
    let (requests, request_rx) = std::sync::mpsc::channel::<PlanRequest>();
    let (plans_tx, plans) = std::sync::mpsc::channel();
    strata_runtime::thread::spawn("height-plan", move || {
        strata_runtime::realtime::demote_current_thread();
        while let Ok(request) = request_rx.recv() {
            if plans_tx.send(request.solve(&params, variant)).is_err() {
                break;
            }
        }
    })?;
    Ok((requests, plans))
}

/// The progress file is written on a thread of its own as well: a write that waits for the
/// disk has no place in the loop, and none behind a solve either (a successor would resume a
/// hop behind). Only the newest count queued is written.
fn start_progress_writer(path: std::path::PathBuf) -> anyhow::Result<Sender<u32>> {
    let (saves, save_rx) = std::sync::mpsc::channel::<u32>();
    strata_runtime::thread::spawn("progress", move || {
        strata_runtime::realtime::demote_current_thread();
        while let Ok(mut flown) = save_rx.recv() {
            while let Ok(newer) = save_rx.try_recv() {
                flown = newer;
            }
            let text = flown.to_string();
            if let Err(e) = strata_runtime::state::write_atomic(&path, text.as_bytes()) {
                tracing::warn!(error = %e, "the profile's progress could not be written");
            }
        }
    })?;
    Ok(saves)
}

/// `hopper_status`: the controller's targets, plan, phase and progress through the profile.
fn status_message(controller: &HopperController, stamp_ns: u64) -> HopperStatus {
    let plan = controller.last_plan();
    let (planned, flown) = controller.profile_progress();
    let mut msg = HopperStatus {
        target_apex_m: controller.target_m(),
        flight_target_m: controller.flight_target_m().unwrap_or(0.0),
        leg_set_m: controller.leg_set_m(),
        predicted_apex_m: plan.map_or(0.0, |p| p.predicted_apex_m),
        liftoff_speed_mps: controller.last_liftoff_speed(),
        n_liftoffs: controller.n_liftoffs(),
        profile_step: controller.profile_step() as u32,
        profile_hops_planned: planned,
        profile_hops_flown: flown,
        phase: EnumField::new(
            controller
                .estimator()
                .phase()
                .map_or(strata_interfaces::msg::HopperPhase::Unknown, phase_message),
        ),
        saturated: Flag::new(plan.is_some_and(|p| p.saturated)),
        profile_done: Flag::new(controller.profile_done()),
        ..Default::default()
    };
    msg.header.stamp_ns = stamp_ns;
    msg
}
