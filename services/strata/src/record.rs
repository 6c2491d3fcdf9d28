//! The command lines of `strata record` (record, recover, info, export) and `strata replay`;
//! the recorder and replayer services and the MCAP file are `strata_recorder`'s.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Subcommand;

/// `strata record`'s arguments.
#[derive(Debug, clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct RecordArgs {
    #[command(subcommand)]
    pub command: Option<RecordCommand>,
    /// The running deployment's manifest (its iceoryx2 prefix, robot id and configuration go
    /// into the file).
    #[arg(long, required_unless_present = "recover")]
    pub manifest: Option<PathBuf>,
    /// The deployment's iceoryx2 prefix, if it was started with `--prefix`.
    #[arg(long)]
    pub prefix: Option<String>,
    /// Topics to record, comma-separated (default: every catalogue topic but heartbeat and
    /// fault).
    #[arg(long, value_delimiter = ',')]
    pub topics: Vec<String>,
    /// The file to write.
    #[arg(short = 'o', long, default_value = "strata.mcap")]
    pub output: PathBuf,
    /// Stop after this many seconds (wall time).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Chunk compression.
    #[arg(long, value_enum, default_value_t)]
    pub compression: strata_recorder::Compression,
    /// Start a new file once the current one reaches this size (`1GiB`, `512MiB`): the
    /// output, then `<stem>_001.mcap`, `<stem>_002.mcap` ..., each whole on its own.
    #[arg(long, value_name = "SIZE")]
    pub split_size: Option<strata_recorder::ByteSize>,
    /// Rewrite this cut-off or damaged recording whole into `--output` (the input is only read).
    #[arg(long, value_name = "FILE", conflicts_with_all = ["manifest", "topics", "duration", "split_size"])]
    pub recover: Option<PathBuf>,
    /// Print the totals as one JSON object.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Subcommand)]
pub enum RecordCommand {
    /// What a recording holds: topics, counts, rates, duration, drops, attachments.
    Info {
        /// The MCAP file.
        file: PathBuf,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Write a recording in another format.
    Export {
        /// The MCAP file.
        file: PathBuf,
        /// As a Carmen log: `scan` as ROBOTLASER1 lines with the ground truth as the robot
        /// pose (a corrected log), `odom` as ODOM lines.
        #[arg(long, value_name = "OUT")]
        carmen: PathBuf,
    },
}

/// `strata record` and its subcommands.
pub fn record(args: RecordArgs) -> anyhow::Result<ExitCode> {
    if let Some(RecordCommand::Info { file, json }) = &args.command {
        let info = strata_recorder::file::info(file)?;
        if *json {
            println!("{}", serde_json::to_string(&info)?);
        } else {
            print_record_info(&info);
        }
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(RecordCommand::Export { file, carmen }) = &args.command {
        let (scans, odometry) = crate::localize::export_carmen(file, carmen)?;
        println!(
            "{}: {scans} scans and {odometry} odometry samples written to {}",
            file.display(),
            carmen.display()
        );
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(input) = &args.recover {
        let (n, damage) = strata_recorder::file::recover(input, &args.output)?;
        println!(
            "{}: {n} messages recovered into {}{}",
            input.display(),
            args.output.display(),
            damage.map_or(String::new(), |d| format!(" (reading stopped at: {d})"))
        );
        return Ok(ExitCode::SUCCESS);
    }
    let Some(manifest_path) = &args.manifest else {
        anyhow::bail!("name the deployment with --manifest <file>");
    };
    if let Some(d) = args.duration {
        anyhow::ensure!(
            d.is_finite() && d > 0.0,
            "--duration must be a positive number of seconds"
        );
    }
    let mut manifest = strata_runtime::Manifest::load(manifest_path)?;
    if let Some(prefix) = &args.prefix {
        strata_runtime::manifest::validate_prefix(prefix).map_err(anyhow::Error::msg)?;
        manifest.prefix = prefix.clone();
    }
    let config = strata_recorder::RecordConfig {
        output: args.output.clone(),
        topics: args.topics.clone(),
        compression: args.compression,
        split_size: args.split_size,
        ..Default::default()
    };
    config.validate().map_err(anyhow::Error::msg)?;
    strata_runtime::signals::install()?;
    let iox = strata_runtime::iox::IoxConfig::for_prefix(&manifest.prefix)?;
    let node = strata_runtime::Node::create(
        &format!("record-{}", std::process::id()),
        &iox,
        strata_runtime::Clock::start(1.0)?,
    )?;
    let totals = strata_recorder::record_running(
        &node,
        &manifest,
        &config,
        args.duration.map(std::time::Duration::from_secs_f64),
    )?;
    if args.json {
        println!("{}", serde_json::to_string(&totals)?);
    } else {
        let recorded: u64 = totals.recorded.values().sum();
        let dropped: u64 = totals.dropped.values().sum();
        println!(
            "{}: {recorded} samples recorded, {dropped} dropped",
            totals.files.join(", ")
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn print_record_info(info: &strata_recorder::file::Info) {
    println!(
        "{}: {} bytes, {} messages over {:.1} s{}",
        info.file,
        info.bytes,
        info.messages,
        info.duration_s,
        if info.complete {
            ""
        } else {
            " (cut off: no summary section; `strata record --recover` rewrites it whole)"
        }
    );
    for (k, v) in &info.deployment {
        println!("  {k}: {v}");
    }
    println!(
        "  {:<28} {:<28} {:>8} {:>9}",
        "topic", "schema", "messages", "rate_hz"
    );
    for c in &info.channels {
        println!(
            "  {:<28} {:<28} {:>8} {:>9.2}",
            c.topic, c.schema, c.messages, c.rate_hz
        );
    }
    match &info.drops {
        Some(d) => println!("  dropped: {}", d.values().sum::<u64>()),
        None => println!("  dropped: unknown (the recorder did not finish)"),
    }
    println!("  attachments: {}", info.attachments.join(", "));
}

/// `strata replay`'s arguments.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// The recording (`strata record`, or a `recorder` process).
    pub file: PathBuf,
    /// The deployment's manifest.
    #[arg(long)]
    pub manifest: PathBuf,
    /// Processes the recording stands in for, comma-separated.
    #[arg(long, value_delimiter = ',')]
    pub replace: Vec<String>,
    /// Replay at this time scale (the deployment's, so live processes keep pace).
    #[arg(long)]
    pub speed: Option<f64>,
    /// Start again at the end, until Ctrl-C.
    #[arg(long = "loop")]
    pub repeat: bool,
    /// Skip the recording's first seconds.
    #[arg(long, default_value_t = 0.0)]
    pub start: f64,
    /// Lock-step: behaviors run one cycle per command they gave in the recording, at its
    /// recorded time, each finished before the next step's inputs go out; the replay ends
    /// at the recording's end. Deterministic when every input of behaviors is replayed
    /// (`--replace sim,motion,planner,executive`).
    #[arg(long)]
    pub step: bool,
    /// Lock-step: write each step's command (and the recorded one) here, a JSON object per
    /// line.
    #[arg(long, value_name = "FILE", requires = "step")]
    pub commands: Option<PathBuf>,
    /// Use this iceoryx2 prefix instead of the manifest's.
    #[arg(long)]
    pub prefix: Option<String>,
    /// Exit when the mission ends, as `strata up --exit-when-done`.
    #[arg(long)]
    pub exit_when_done: bool,
    /// Print the summary as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// The bridge listens on this Zenoh endpoint instead of its config's (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub zenoh_listen: Vec<String>,
}

/// `strata replay`: a recording into a fresh deployment of a manifest, in place of the
/// processes it replaces.
pub fn replay(args: ReplayArgs) -> anyhow::Result<ExitCode> {
    let ReplayArgs {
        file,
        manifest,
        replace,
        speed,
        repeat,
        start,
        step,
        commands,
        prefix,
        exit_when_done,
        json,
        zenoh_listen,
    } = args;
    anyhow::ensure!(
        start.is_finite() && start >= 0.0,
        "--start must be a non-negative number of seconds"
    );
    let file = std::fs::canonicalize(&file)
        .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", file.display()))?;
    // Read it now: a bad file is refused before anything starts.
    strata_recorder::file::info(&file)?;
    let text = std::fs::read_to_string(&manifest)
        .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", manifest.display()))?;
    // Relative to where the command runs, as a user expects of an output path.
    let commands = match &commands {
        Some(c) if c.is_relative() => Some(std::env::current_dir()?.join(c)),
        c => c.clone(),
    };
    let derived = strata_recorder::replay::replay_manifest(
        &text,
        &strata_recorder::replay::ReplayOptions {
            file: &file,
            replace: &replace,
            repeat,
            start_s: start,
            step,
            commands_out: commands.as_deref(),
        },
        &crate::services::published_by,
    )?;
    // Beside the original, so that its relative paths (worlds, configs) still resolve.
    let stem = manifest
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("manifest");
    let replay_path =
        manifest.with_file_name(format!(".{stem}.replay-{}.toml", std::process::id()));
    std::fs::write(&replay_path, derived)
        .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", replay_path.display()))?;
    let outcome = crate::up::up(&crate::up::UpOptions {
        manifest: replay_path.clone(),
        prefix,
        time_scale: speed,
        exit_when_done,
        plot: None,
        robot_id: None,
        zenoh_listen,
    });
    let _ = std::fs::remove_file(&replay_path);
    crate::up::report(outcome?, json)
}
