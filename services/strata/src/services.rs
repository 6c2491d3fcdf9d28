//! The services this binary can run as subcommands (`strata service <name>`): a multi-call
//! binary, so `cargo run` builds everything `strata up` starts.

use strata_runtime::config::ConfigError;
use strata_runtime::manifest::{Manifest, ProcessSpec};
use strata_runtime::{ProcessContext, RobotDescription};

/// One runnable service.
pub struct ServiceEntry {
    /// Name used in manifests (`service = "sim"`).
    pub name: &'static str,
    /// One line about it.
    pub summary: &'static str,
    /// Validates a process's configuration for this service.
    pub check: fn(&ProcessSpec, &RobotDescription) -> Result<(), ConfigError>,
    /// Runs the service until SIGTERM.
    pub run: fn(ProcessContext) -> anyhow::Result<()>,
}

/// Every service.
pub const SERVICES: &[ServiceEntry] = &[
    ServiceEntry {
        name: "sim",
        summary: "simulated robot: plant, encoders, laser, bumpers, pose estimate, ground truth",
        check: |spec, _| strata_sim::check_config(spec).map(|_| ()),
        run: strata_sim::run,
    },
    ServiceEntry {
        name: "motion",
        summary: "motion control: wheel PID, odometry, dead-man, emergency and protective stops",
        check: |spec, robot| strata_motion::check_config(spec, robot).map(|_| ()),
        run: strata_motion::run,
    },
    ServiceEntry {
        name: "teleop",
        summary: "scripted velocity commands (a square)",
        check: |spec, _| strata_teleop::check_config(spec).map(|_| ()),
        run: strata_teleop::run,
    },
];

/// The service named `name`.
pub fn find(name: &str) -> Option<&'static ServiceEntry> {
    SERVICES.iter().find(|s| s.name == name)
}

/// Checks that every process names a known service with a valid configuration.
pub fn check_manifest(manifest: &Manifest) -> Result<(), ConfigError> {
    for p in &manifest.processes {
        let Some(service) = find(&p.service) else {
            let known: Vec<_> = SERVICES.iter().map(|s| s.name).collect();
            return Err(ConfigError::new(
                &manifest.path,
                format!(
                    "process `{}` runs unknown service `{}`; known services: {}",
                    p.name,
                    p.service,
                    known.join(", ")
                ),
            )
            .at_key(format!("process[{}].service", p.index))
            .at_line(p.line.unwrap_or(1)));
        };
        (service.check)(p, &manifest.robot)?;
    }
    Ok(())
}
