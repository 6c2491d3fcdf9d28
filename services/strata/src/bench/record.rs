//! `strata bench record`: what recording costs the robot and what it writes.
//!
//! Runs the deployment (by default `deploy/robot.toml`) once per setting and round — without a
//! recorder, then with one per compression, then with a `camera` publishing 4 MiB frames at
//! 30 Hz without and with a recorder — interleaved, so the settings share the machine's noise. Each run measures the motion loop's period as `strata bench motion` does; with a
//! recorder it also reads the recorder's CPU time (`/proc`) and the file (`strata record info`):
//! throughput, size per minute of deployment time, drops.

use anyhow::bail;
use serde::Serialize;

use crate::child::load_with_motion;
use strata_core::stats::percentile;
use strata_recorder::Compression;
use strata_runtime::temp::TempDir;

/// Options of `strata bench record` (the deployment needs a motion process).
#[derive(Debug, Clone, clap::Args)]
pub struct Options {
    #[command(flatten)]
    pub deployment: crate::bench::args::MeasuredDeployment,
    /// Rounds over the settings.
    #[arg(long, default_value_t = 2)]
    pub rounds: u32,
    /// Time scale (default: the manifest's).
    #[arg(long)]
    pub time_scale: Option<f64>,
    /// One JSON object.
    #[arg(long)]
    pub json: bool,
}

/// One setting's figures over every round.
#[derive(Debug, Clone, Serialize)]
pub struct Setting {
    /// `off`, or the recorder's compression; `+image` with the camera's 4 MiB frames at 30 Hz.
    pub recorder: String,
    /// Motion loop period (deployment time), median over rounds of each round's p50, ms.
    pub period_p50_ms: f64,
    /// Median over rounds of each round's p99, ms.
    pub period_p99_ms: f64,
    /// Motion control's overruns, summed.
    pub overruns: u64,
    /// The recorder's CPU per wall second (1.0: one core), median.
    pub recorder_cpu: Option<f64>,
    /// File bytes per wall second of recording, MB/s, median.
    pub throughput_mb_s: Option<f64>,
    /// File size per minute of deployment time, MB, median.
    pub mb_per_minute: Option<f64>,
    /// Messages written per wall second, median.
    pub messages_per_s: Option<f64>,
    /// Samples the recorder dropped, summed.
    pub dropped: Option<u64>,
    /// `image` frames written per wall second, median (the camera publishes 30).
    pub image_fps: Option<f64>,
}

#[derive(Default)]
struct Rounds {
    p50: Vec<f64>,
    p99: Vec<f64>,
    overruns: u64,
    cpu: Vec<f64>,
    mb_s: Vec<f64>,
    mb_min: Vec<f64>,
    msg_s: Vec<f64>,
    fps: Vec<f64>,
    dropped: u64,
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(percentile(&v, 50.0))
}

/// Runs `strata bench record`.
pub fn run(options: &Options) -> anyhow::Result<()> {
    if !(options.deployment.seconds.is_finite() && options.deployment.seconds > 0.0)
        || options.rounds == 0
    {
        bail!("--seconds must be positive and --rounds at least 1");
    }
    strata_runtime::signals::install()?;
    let (manifest, motion, config, _) = load_with_motion(&options.deployment.manifest)?;
    let scale = options.time_scale.unwrap_or(manifest.time_scale);
    // The bench's own folder, removed (with its recordings) however the bench ends.
    let temp = TempDir::new("bench-record")?;
    let dir = temp.path();
    let mut doc: toml::Table =
        toml::from_str(&std::fs::read_to_string(&options.deployment.manifest)?)?;
    if let Some(d) = doc.get_mut("deployment").and_then(|d| d.as_table_mut()) {
        d.insert("time_scale".into(), scale.into());
    }
    // (the recorder's compression, or none; a camera publishing 4 MiB frames at 30 Hz).
    let settings: [(Option<Compression>, bool); 7] = [
        (None, false),
        (Some(Compression::Zstd), false),
        (Some(Compression::Lz4), false),
        (Some(Compression::None), false),
        (None, true),
        (Some(Compression::Zstd), true),
        (Some(Compression::None), true),
    ];
    let mut figures: Vec<Rounds> = settings.iter().map(|_| Rounds::default()).collect();
    // In the bench's own folder, never beside the shipped manifests: its files made absolute.
    crate::mission_run::absolute_paths(
        &mut doc,
        &crate::mission_run::base_dir(&options.deployment.manifest)?,
    );
    let copy = dir.join("manifest.toml");
    for round in 0..options.rounds {
        for (k, (setting, image)) in settings.iter().enumerate() {
            if strata_runtime::signals::termination_requested() {
                bail!("interrupted");
            }
            let file = dir.join(format!("run-{round}-{k}.mcap"));
            let run_doc = with_setting(&doc, *setting, *image, &file)?;
            std::fs::write(&copy, toml::to_string(&run_doc)?)?;
            let prefix = format!("benchr{}_{round}{k}", std::process::id());
            let m = crate::bench::motion::measure(
                &copy,
                dir,
                &prefix,
                options.deployment.seconds,
                scale,
                config.rate_hz,
                &motion.name,
                setting.map(|_| "recorder"),
            )?;
            let f = &mut figures[k];
            f.p50.push(percentile(&m.periods_ms, 50.0));
            f.p99.push(percentile(&m.periods_ms, 99.0));
            f.overruns += m.overruns;
            if setting.is_some() {
                f.add_recording(&file, &m, scale, *image)?;
                let _ = std::fs::remove_file(&file);
            }
        }
    }
    let rows: Vec<Setting> = settings
        .iter()
        .zip(figures)
        .map(|((s, image), f)| Setting {
            recorder: format!(
                "{}{}",
                s.map_or("off".into(), |c| {
                    serde_json::to_value(c)
                        .ok()
                        .and_then(|v| v.as_str().map(String::from))
                        .unwrap_or_default()
                }),
                if *image { "+image" } else { "" }
            ),
            period_p50_ms: median(f.p50).unwrap_or(0.0),
            period_p99_ms: median(f.p99).unwrap_or(0.0),
            overruns: f.overruns,
            recorder_cpu: median(f.cpu),
            throughput_mb_s: median(f.mb_s),
            mb_per_minute: median(f.mb_min),
            messages_per_s: median(f.msg_s),
            dropped: s.map(|_| f.dropped),
            image_fps: median(f.fps),
        })
        .collect();
    if options.json {
        println!(
            "{}",
            serde_json::json!({
                "manifest": options.deployment.manifest.display().to_string(),
                "time_scale": scale,
                "seconds": options.deployment.seconds,
                "rounds": options.rounds,
                "motion_rate_hz": config.rate_hz,
                "settings": rows,
            })
        );
        return Ok(());
    }
    print_table(options, scale, config.rate_hz, &rows);
    Ok(())
}

/// The run's manifest for one setting: `doc` with a camera publishing 4 MiB frames when
/// `image`, and a recorder writing `file` with compression `setting` (none: no recorder).
fn with_setting(
    doc: &toml::Table,
    setting: Option<Compression>,
    image: bool,
    file: &std::path::Path,
) -> anyhow::Result<toml::Table> {
    let mut run_doc = doc.clone();
    if image {
        let mut entry = toml::Table::new();
        entry.insert("name".into(), "camera".into());
        entry.insert("service".into(), "camera".into());
        if let Some(toml::Value::Array(ps)) = run_doc.get_mut("process") {
            ps.push(toml::Value::Table(entry));
        }
    }
    if let Some(c) = setting {
        let mut cfg = toml::Table::new();
        cfg.insert("output".into(), file.display().to_string().into());
        let name = serde_json::to_value(c)?
            .as_str()
            .unwrap_or("zstd")
            .to_string();
        cfg.insert("compression".into(), name.into());
        let mut entry = toml::Table::new();
        entry.insert("name".into(), "recorder".into());
        entry.insert("service".into(), "recorder".into());
        entry.insert("config".into(), toml::Value::Table(cfg));
        if let Some(toml::Value::Array(ps)) = run_doc.get_mut("process") {
            ps.push(toml::Value::Table(entry));
        }
    }
    Ok(run_doc)
}

impl Rounds {
    /// What a round's recording wrote and cost: the recorder's CPU, MB/s and MB per minute of
    /// deployment time, messages and image frames per second, drops.
    fn add_recording(
        &mut self,
        file: &std::path::Path,
        m: &crate::bench::motion::Measured,
        scale: f64,
        image: bool,
    ) -> anyhow::Result<()> {
        let info = strata_recorder::file::info(file)?;
        let wall = info.duration_s.max(1e-9);
        self.cpu.extend(m.cpu_share);
        self.mb_s.push(info.bytes as f64 / wall / 1e6);
        self.mb_min
            .push(info.bytes as f64 / (wall * scale) * 60.0 / 1e6);
        self.msg_s.push(info.messages as f64 / wall);
        if image {
            let frames = info
                .channels
                .iter()
                .find(|c| c.topic == "image")
                .map_or(0, |c| c.messages);
            self.fps.push(frames as f64 / wall);
        }
        self.dropped += info.drops.map_or(0, |d| d.values().sum());
        Ok(())
    }
}

/// The settings' figures as a table.
fn print_table(options: &Options, scale: f64, rate_hz: f64, rows: &[Setting]) {
    println!(
        "recording {} at time scale {scale}: {} rounds of {} s per setting, interleaved; motion loop at {} Hz",
        options.deployment.manifest.display(),
        options.rounds,
        options.deployment.seconds,
        rate_hz
    );
    println!(
        "  {:<10} {:>9} {:>9} {:>8} {:>9} {:>8} {:>10} {:>8} {:>8} {:>9}",
        "recorder",
        "p50_ms",
        "p99_ms",
        "overrun",
        "cpu",
        "MB/s",
        "MB/min",
        "msg/s",
        "dropped",
        "image/s"
    );
    let opt = |v: Option<f64>, d: usize| v.map_or("-".to_string(), |v| format!("{v:.d$}"));
    for r in rows {
        println!(
            "  {:<10} {:>9.3} {:>9.3} {:>8} {:>9} {:>8} {:>10} {:>8} {:>8} {:>9}",
            r.recorder,
            r.period_p50_ms,
            r.period_p99_ms,
            r.overruns,
            opt(r.recorder_cpu, 3),
            opt(r.throughput_mb_s, 3),
            opt(r.mb_per_minute, 2),
            opt(r.messages_per_s, 0),
            r.dropped.map_or("-".into(), |d| d.to_string()),
            opt(r.image_fps, 1)
        );
    }
}
