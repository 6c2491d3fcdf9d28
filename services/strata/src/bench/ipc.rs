//! `strata bench ipc`: cross-process ping-pong latency by payload size and transport.
//!
//! Two processes (this one and a `strata bench ipc-peer` child) bounce a message back and forth.
//! One-way latency is half the round trip. Transports:
//! - `strata`: Strata slice topics (runtime `SlicePublisher`/`SliceSubscriber`), event wake-up
//!   through a WaitSet;
//! - `iceoryx2`: the same through raw iceoryx2 calls, same QoS, same wake-up;
//! - `zenoh-tcp`: Zenoh over TCP loopback, the whole payload copied into each put;
//! - `uds`: a Unix-domain stream socket, the whole payload written and read each time.
//!
//! For the shared-memory transports every sample buffer is written in full during warm-up, and
//! measured round trips write only the header (sequence number, send time), as iceoryx2's own
//! benchmark does: that is the cost a zero-copy transport adds. Transports are interleaved in
//! repeated rounds (order rotated every round) so machine noise hits all of them alike.

use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::mem::MaybeUninit;
use std::os::unix::net::{UnixListener, UnixStream};
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use anyhow::{bail, Context};
use iceoryx2::prelude::*;
use strata_core::stats::percentile;
use strata_interfaces::msg::{BenchHeader, Header};
use strata_interfaces::{Qos, QosClass, SliceTopic};
use strata_runtime::clock::{monotonic_ns, Stopwatch};
use strata_runtime::iox::{self, IoxConfig};
use strata_runtime::node::{Input, Ipc, SlicePublisher, SliceSubscriber};
use strata_runtime::{Clock, Node};
use zenoh::Wait;

const HEADER_BYTES: usize = 16;
const PHASE_TIMEOUT: Duration = Duration::from_secs(120);
const RESEND_AFTER: Duration = Duration::from_millis(50);

/// Options of `strata bench ipc` (the peer gets the same, resolved).
#[derive(Debug, Clone, clap::Args)]
pub struct Options {
    /// Payload sizes in bytes.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "8,1024,65536,1048576,4194304"
    )]
    pub sizes: Vec<usize>,
    /// Transports to measure.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "strata,iceoryx2,zenoh-tcp,uds"
    )]
    pub transports: Vec<Transport>,
    /// Rounds over every transport and size.
    #[arg(long, default_value_t = 20)]
    pub rounds: usize,
    /// Measured round trips per transport, size and round.
    #[arg(long, default_value_t = 100)]
    pub samples: usize,
    /// Do not pin the two processes to different CPUs (pinned by default when there are two or
    /// more, so that scheduling does not decide the result).
    #[arg(long)]
    pub no_pin: bool,
    /// Unmeasured round trips before each measurement (they also initialise every buffer).
    #[arg(long, default_value_t = 50)]
    pub warmup: usize,
    /// One JSON object per line instead of a table.
    #[arg(long)]
    pub json: bool,
    /// iceoryx2 prefix (default: a fresh one per run).
    #[arg(long, hide = true)]
    pub prefix: Option<String>,
    /// TCP port on 127.0.0.1 for Zenoh (default: a free one).
    #[arg(long)]
    pub zenoh_port: Option<u16>,
    /// Unix socket path (default: in a fresh temporary folder).
    #[arg(long, hide = true)]
    pub socket: Option<PathBuf>,
}

/// A transport under test.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, clap::ValueEnum)]
pub enum Transport {
    /// Strata topics.
    Strata,
    /// Raw iceoryx2.
    Iceoryx2,
    /// Zenoh over TCP loopback.
    ZenohTcp,
    /// Unix-domain socket.
    Uds,
}

impl Transport {
    fn name(self) -> &'static str {
        match self {
            Transport::Strata => "strata",
            Transport::Iceoryx2 => "iceoryx2",
            Transport::ZenohTcp => "zenoh-tcp",
            Transport::Uds => "uds",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Side {
    Ping,
    Pong,
}

/// One measurement: a transport and size in one round.
#[derive(Debug, Clone, Copy)]
struct Phase {
    id: usize,
    transport: Transport,
    size: usize,
}

fn phases(options: &Options) -> Vec<Phase> {
    let mut out = Vec::new();
    for round in 0..options.rounds {
        for &size in &options.sizes {
            let n = options.transports.len();
            for k in 0..n {
                let transport = options.transports[(k + round) % n];
                out.push(Phase {
                    id: out.len(),
                    transport,
                    size,
                });
            }
        }
    }
    out
}

fn check(options: &Options) -> anyhow::Result<()> {
    if options.sizes.is_empty() || options.transports.is_empty() {
        bail!("--sizes and --transports must not be empty");
    }
    if let Some(&bad) = options
        .sizes
        .iter()
        .find(|&&s| s < HEADER_BYTES.min(8) || s > 64 << 20)
    {
        bail!("payload size {bad} must be between 8 bytes and 64 MiB");
    }
    if options.samples == 0 || options.rounds == 0 {
        bail!("--samples and --rounds must be at least 1");
    }
    Ok(())
}

/// The QoS of a benchmark topic: one publisher, one subscriber, a queue of one, newest wins.
/// The publisher then preallocates only the few samples the ping-pong can have in flight.
const BENCH_QOS: Qos = Qos {
    class: QosClass::Stream,
    buffer: 1,
    history: 0,
    safe_overflow: true,
    max_publishers: 1,
    max_subscribers: 1,
    max_borrowed: 1,
};

fn topic_name(phase: &Phase, dir: &str) -> &'static str {
    Box::leak(format!("bench/{}/{}", phase.id, dir).into_boxed_str())
}

/// A monotonic reading in a header, and back.
fn write_header(buf: &mut [u8], seq: u64, sent_ns: u64) {
    buf[..8].copy_from_slice(&seq.to_le_bytes());
    buf[8..16].copy_from_slice(&sent_ns.to_le_bytes());
}

fn read_seq(buf: &[u8]) -> anyhow::Result<u64> {
    let bytes: [u8; 8] = buf
        .get(..8)
        .and_then(|b| b.try_into().ok())
        .context("message shorter than its header")?;
    Ok(u64::from_le_bytes(bytes))
}

// ----- shared-memory transports -----

/// The operations the ping-pong loop needs from a shared-memory transport.
trait ShmEnds {
    /// Sends seq; writes the whole payload when `full`.
    fn send(&self, seq: u64, full: bool) -> anyhow::Result<()>;
    /// The sequence numbers received since the last call.
    fn receive(&self, out: &mut Vec<u64>) -> anyhow::Result<()>;
    /// The listener woken by the other side's notifications.
    fn listener(&self) -> &iceoryx2::port::listener::Listener<Ipc>;
}

/// A WaitSet attached to one shared-memory transport's listener for a whole phase.
fn wait_on<R>(
    ends: &dyn ShmEnds,
    body: impl FnOnce(&dyn Fn(Duration) -> anyhow::Result<()>) -> anyhow::Result<R>,
) -> anyhow::Result<R> {
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))?;
    let _guard = waitset
        .attach_notification(ends.listener())
        .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))?;
    let wait = |timeout: Duration| -> anyhow::Result<()> {
        waitset
            .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, timeout)
            .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))?;
        let _ = ends.listener().try_wait(|_| {});
        Ok(())
    };
    body(&wait)
}

struct StrataEnds {
    publisher: SlicePublisher<BenchHeader>,
    subscriber: SliceSubscriber<BenchHeader>,
    size: usize,
}

impl StrataEnds {
    fn open(node: &Node, phase: &Phase, side: Side) -> anyhow::Result<Self> {
        let (out_dir, in_dir) = match side {
            Side::Ping => ("ping", "pong"),
            Side::Pong => ("pong", "ping"),
        };
        let out =
            SliceTopic::<BenchHeader, u8>::new(topic_name(phase, out_dir), BENCH_QOS, phase.size);
        let inp =
            SliceTopic::<BenchHeader, u8>::new(topic_name(phase, in_dir), BENCH_QOS, phase.size);
        let publisher = node.slice_publisher(out)?;
        let subscriber = node.slice_subscriber(inp)?;
        Ok(Self {
            publisher,
            subscriber,
            size: phase.size,
        })
    }
}

fn fill_payload(payload: &mut [MaybeUninit<u8>], full: bool) {
    if full {
        for (i, b) in payload.iter_mut().enumerate() {
            b.write(i as u8);
        }
    }
}

impl ShmEnds for StrataEnds {
    fn send(&self, seq: u64, full: bool) -> anyhow::Result<()> {
        // SAFETY: with `full` every byte is written; otherwise the chunk was written in full
        // during warm-up (every preallocated chunk is cycled through by then).
        unsafe {
            self.publisher
                .publish_in_place(self.size, |header, payload| {
                    header.header = Header {
                        stamp_ns: monotonic_ns(),
                        seq,
                    };
                    fill_payload(payload, full);
                })?;
        }
        Ok(())
    }
    fn receive(&self, out: &mut Vec<u64>) -> anyhow::Result<()> {
        self.subscriber.for_each(|h, _| out.push(h.header.seq))?;
        Ok(())
    }
    fn listener(&self) -> &iceoryx2::port::listener::Listener<Ipc> {
        self.subscriber.listener()
    }
}

type RawPublisher = iceoryx2::port::publisher::Publisher<Ipc, [u8], BenchHeader>;
type RawSubscriber = iceoryx2::port::subscriber::Subscriber<Ipc, [u8], BenchHeader>;

struct RawEnds {
    publisher: RawPublisher,
    notifier: iceoryx2::port::notifier::Notifier<Ipc>,
    subscriber: RawSubscriber,
    listener: iceoryx2::port::listener::Listener<Ipc>,
    size: usize,
}

impl RawEnds {
    fn open(node: &iceoryx2::node::Node<Ipc>, phase: &Phase, side: Side) -> anyhow::Result<Self> {
        let e = |e: &dyn std::fmt::Debug| anyhow::anyhow!("iceoryx2: {e:?}");
        let (out_dir, in_dir) = match side {
            Side::Ping => ("ping", "pong"),
            Side::Pong => ("pong", "ping"),
        };
        let open_pubsub = |dir: &str| {
            let name = ServiceName::new(&format!("raw/{}/{dir}", phase.id)).map_err(|x| e(&x))?;
            node.service_builder(&name)
                .publish_subscribe::<[u8]>()
                .user_header::<BenchHeader>()
                .max_publishers(1)
                .max_subscribers(1)
                .max_nodes(2)
                .history_size(0)
                .subscriber_max_buffer_size(1)
                .subscriber_max_borrowed_samples(1)
                .enable_safe_overflow(true)
                .open_or_create()
                .map_err(|x| e(&x))
        };
        let open_event = |dir: &str| {
            let name = ServiceName::new(&format!("raw/{}/{dir}", phase.id)).map_err(|x| e(&x))?;
            node.service_builder(&name)
                .event()
                .max_notifiers(1)
                .max_listeners(1)
                .max_nodes(2)
                .open_or_create()
                .map_err(|x| e(&x))
        };
        let publisher = open_pubsub(out_dir)?
            .publisher_builder()
            .max_loaned_samples(1)
            .initial_max_slice_len(phase.size)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|x| e(&x))?;
        let subscriber = open_pubsub(in_dir)?
            .subscriber_builder()
            .create()
            .map_err(|x| e(&x))?;
        let notifier = open_event(out_dir)?
            .notifier_builder()
            .create()
            .map_err(|x| e(&x))?;
        let listener = open_event(in_dir)?
            .listener_builder()
            .create()
            .map_err(|x| e(&x))?;
        Ok(Self {
            publisher,
            notifier,
            subscriber,
            listener,
            size: phase.size,
        })
    }
}

impl ShmEnds for RawEnds {
    fn send(&self, seq: u64, full: bool) -> anyhow::Result<()> {
        let mut sample = self
            .publisher
            .loan_slice_uninit(self.size)
            .map_err(|e| anyhow::anyhow!("loan: {e:?}"))?;
        sample.user_header_mut().header = Header {
            stamp_ns: monotonic_ns(),
            seq,
        };
        fill_payload(sample.payload_mut(), full);
        // SAFETY: as in StrataEnds::send.
        let sample = unsafe { sample.assume_init() };
        sample.send().map_err(|e| anyhow::anyhow!("send: {e:?}"))?;
        self.notifier
            .notify()
            .map_err(|e| anyhow::anyhow!("notify: {e:?}"))?;
        Ok(())
    }
    fn receive(&self, out: &mut Vec<u64>) -> anyhow::Result<()> {
        while let Some(sample) = self
            .subscriber
            .receive()
            .map_err(|e| anyhow::anyhow!("receive: {e:?}"))?
        {
            out.push(sample.user_header().header.seq);
        }
        Ok(())
    }
    fn listener(&self) -> &iceoryx2::port::listener::Listener<Ipc> {
        &self.listener
    }
}

// ----- copying transports -----

struct ZenohEnds {
    publisher: zenoh::pubsub::Publisher<'static>,
    subscriber:
        zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    buffer: std::cell::RefCell<Vec<u8>>,
}

impl ZenohEnds {
    fn open(session: &zenoh::Session, phase: &Phase, side: Side) -> anyhow::Result<Self> {
        let (out_dir, in_dir) = match side {
            Side::Ping => ("ping", "pong"),
            Side::Pong => ("pong", "ping"),
        };
        let z = |e: zenoh::Error| anyhow::anyhow!("zenoh: {e}");
        let publisher = session
            .declare_publisher(format!("strata/bench/{}/{out_dir}", phase.id))
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .express(true)
            .wait()
            .map_err(z)?;
        let subscriber = session
            .declare_subscriber(format!("strata/bench/{}/{in_dir}", phase.id))
            .wait()
            .map_err(z)?;
        let mut buffer = vec![0u8; phase.size.max(HEADER_BYTES)];
        for (i, b) in buffer.iter_mut().enumerate() {
            *b = i as u8;
        }
        Ok(Self {
            publisher,
            subscriber,
            buffer: std::cell::RefCell::new(buffer),
        })
    }

    fn send(&self, seq: u64) -> anyhow::Result<()> {
        let mut buffer = self.buffer.borrow_mut();
        write_header(&mut buffer, seq, monotonic_ns());
        // The whole payload is copied into a new buffer: what a copying transport costs.
        let payload: Vec<u8> = buffer.clone();
        self.publisher
            .put(payload)
            .wait()
            .map_err(|e| anyhow::anyhow!("zenoh put: {e}"))
    }

    fn receive(&self, timeout: Duration) -> anyhow::Result<Option<u64>> {
        match self
            .subscriber
            .recv_timeout(timeout)
            .map_err(|e| anyhow::anyhow!("zenoh recv: {e}"))?
        {
            Some(sample) => {
                let bytes = sample.payload().to_bytes();
                Ok(Some(read_seq(&bytes)?))
            }
            None => Ok(None),
        }
    }
}

fn zenoh_session(port: u16, side: Side) -> anyhow::Result<zenoh::Session> {
    let mut config = zenoh::Config::default();
    let set = |c: &mut zenoh::Config, k: &str, v: &str| {
        c.insert_json5(k, v)
            .map_err(|e| anyhow::anyhow!("zenoh config {k}: {e}"))
    };
    set(&mut config, "mode", "\"peer\"")?;
    set(&mut config, "scouting/multicast/enabled", "false")?;
    set(&mut config, "scouting/gossip/enabled", "false")?;
    let endpoint = format!("[\"tcp/127.0.0.1:{port}\"]");
    match side {
        Side::Ping => {
            set(&mut config, "listen/endpoints", &endpoint)?;
        }
        Side::Pong => {
            set(&mut config, "listen/endpoints", "[]")?;
            set(&mut config, "connect/endpoints", &endpoint)?;
        }
    }
    zenoh::open(config)
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot open a zenoh session: {e}"))
}

fn uds_send(stream: &mut UnixStream, buffer: &mut [u8], seq: u64) -> anyhow::Result<()> {
    write_header(buffer, seq, monotonic_ns());
    stream.write_all(&(buffer.len() as u32).to_le_bytes())?;
    stream.write_all(buffer)?;
    Ok(())
}

fn uds_receive(stream: &mut UnixStream, buffer: &mut Vec<u8>) -> anyhow::Result<u64> {
    let mut len = [0u8; 4];
    stream.read_exact(&mut len)?;
    let len = u32::from_le_bytes(len) as usize;
    buffer.resize(len, 0);
    stream.read_exact(buffer)?;
    read_seq(buffer)
}

// ----- the two sides -----

struct Resources {
    node: Node,
    raw_node: iceoryx2::node::Node<Ipc>,
    zenoh: Option<zenoh::Session>,
    uds: Option<UnixStream>,
}

fn raw_node(iox: &IoxConfig, name: &str) -> anyhow::Result<iceoryx2::node::Node<Ipc>> {
    NodeBuilder::new()
        .name(&NodeName::new(name).map_err(|e| anyhow::anyhow!("{e:?}"))?)
        .config(iox.iceoryx2())
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| anyhow::anyhow!("iceoryx2 node: {e:?}"))
}

/// Ping side of one shared-memory phase: returns the round trips in nanoseconds.
fn ping_shm(ends: &dyn ShmEnds, warmup: usize, samples: usize) -> anyhow::Result<Vec<u64>> {
    wait_on(ends, |wait| ping_shm_with(ends, wait, warmup, samples))
}

fn ping_shm_with(
    ends: &dyn ShmEnds,
    wait: &dyn Fn(Duration) -> anyhow::Result<()>,
    warmup: usize,
    samples: usize,
) -> anyhow::Result<Vec<u64>> {
    let mut rtts = Vec::with_capacity(samples);
    let mut got = Vec::with_capacity(4);
    let phase_watch = Stopwatch::start();
    for seq in 0..(warmup + samples) as u64 {
        let full = (seq as usize) < warmup;
        let t0 = monotonic_ns();
        ends.send(seq, full)?;
        let mut last_send = Stopwatch::start();
        'wait: loop {
            wait(RESEND_AFTER)?;
            got.clear();
            ends.receive(&mut got)?;
            if got.contains(&seq) {
                break 'wait;
            }
            if phase_watch.elapsed() > PHASE_TIMEOUT {
                bail!("no answer from the peer for round trip {seq}");
            }
            // Only the first message can be lost (the peer may not have joined yet).
            if seq == 0 && last_send.elapsed() >= RESEND_AFTER {
                ends.send(seq, full)?;
                last_send = Stopwatch::start();
            }
        }
        let t1 = monotonic_ns();
        if seq as usize >= warmup {
            rtts.push(t1 - t0);
        }
    }
    Ok(rtts)
}

/// Pong side of one shared-memory phase.
fn pong_shm(ends: &dyn ShmEnds, warmup: usize, samples: usize) -> anyhow::Result<()> {
    wait_on(ends, |wait| pong_shm_with(ends, wait, warmup, samples))
}

fn pong_shm_with(
    ends: &dyn ShmEnds,
    wait: &dyn Fn(Duration) -> anyhow::Result<()>,
    warmup: usize,
    samples: usize,
) -> anyhow::Result<()> {
    let last = (warmup + samples - 1) as u64;
    let mut got = Vec::with_capacity(4);
    let watch = Stopwatch::start();
    loop {
        wait(RESEND_AFTER)?;
        got.clear();
        ends.receive(&mut got)?;
        for &seq in &got {
            ends.send(seq, (seq as usize) < warmup)?;
            if seq == last {
                return Ok(());
            }
        }
        if watch.elapsed() > PHASE_TIMEOUT {
            bail!("the pinging side went quiet");
        }
    }
}

fn ping_zenoh(ends: &ZenohEnds, warmup: usize, samples: usize) -> anyhow::Result<Vec<u64>> {
    let mut rtts = Vec::with_capacity(samples);
    let watch = Stopwatch::start();
    for seq in 0..(warmup + samples) as u64 {
        let t0 = monotonic_ns();
        ends.send(seq)?;
        loop {
            match ends.receive(RESEND_AFTER)? {
                Some(s) if s == seq => break,
                Some(_) => {}
                None if seq == 0 => ends.send(seq)?,
                None => {}
            }
            if watch.elapsed() > PHASE_TIMEOUT {
                bail!("no zenoh answer for round trip {seq}");
            }
        }
        if seq as usize >= warmup {
            rtts.push(monotonic_ns() - t0);
        }
    }
    Ok(rtts)
}

fn pong_zenoh(ends: &ZenohEnds, warmup: usize, samples: usize) -> anyhow::Result<()> {
    let last = (warmup + samples - 1) as u64;
    let watch = Stopwatch::start();
    loop {
        if let Some(seq) = ends.receive(RESEND_AFTER)? {
            ends.send(seq)?;
            if seq == last {
                return Ok(());
            }
        }
        if watch.elapsed() > PHASE_TIMEOUT {
            bail!("the pinging side went quiet");
        }
    }
}

fn run_phase(
    res: &mut Resources,
    phase: &Phase,
    side: Side,
    options: &Options,
) -> anyhow::Result<Vec<u64>> {
    let (w, n) = (options.warmup, options.samples);
    match phase.transport {
        Transport::Strata => {
            let ends = StrataEnds::open(&res.node, phase, side)?;
            match side {
                Side::Ping => ping_shm(&ends, w, n),
                Side::Pong => pong_shm(&ends, w, n).map(|_| Vec::new()),
            }
        }
        Transport::Iceoryx2 => {
            let ends = RawEnds::open(&res.raw_node, phase, side)?;
            match side {
                Side::Ping => ping_shm(&ends, w, n),
                Side::Pong => pong_shm(&ends, w, n).map(|_| Vec::new()),
            }
        }
        Transport::ZenohTcp => {
            let session = res.zenoh.as_ref().context("no zenoh session")?;
            let ends = ZenohEnds::open(session, phase, side)?;
            match side {
                Side::Ping => ping_zenoh(&ends, w, n),
                Side::Pong => pong_zenoh(&ends, w, n).map(|_| Vec::new()),
            }
        }
        Transport::Uds => {
            let stream = res.uds.as_mut().context("no unix socket")?;
            let mut buffer = vec![0u8; phase.size.max(HEADER_BYTES)];
            for (i, b) in buffer.iter_mut().enumerate() {
                *b = i as u8;
            }
            let mut inbox = Vec::with_capacity(buffer.len());
            let mut rtts = Vec::with_capacity(n);
            for seq in 0..(w + n) as u64 {
                match side {
                    Side::Ping => {
                        let t0 = monotonic_ns();
                        uds_send(stream, &mut buffer, seq)?;
                        let back = uds_receive(stream, &mut inbox)?;
                        if back != seq {
                            bail!("unix socket answered {back} for {seq}");
                        }
                        if seq as usize >= w {
                            rtts.push(monotonic_ns() - t0);
                        }
                    }
                    Side::Pong => {
                        let got = uds_receive(stream, &mut inbox)?;
                        // Copy the received payload into the reply: the whole payload again.
                        buffer.copy_from_slice(&inbox);
                        uds_send(stream, &mut buffer, got)?;
                    }
                }
            }
            Ok(rtts)
        }
    }
}

/// CPUs for the pinging and the echoing process, when pinning applies.
fn pinning(options: &Options) -> Option<(usize, usize)> {
    let n = std::thread::available_parallelism().map_or(1, |n| n.get());
    (!options.no_pin && n >= 2).then_some((0, 1))
}

/// Pins the calling thread (and the threads it starts later) to `cpu`. Async-signal-safe.
fn pin_to(cpu: usize) {
    // SAFETY: cpu_set_t is plain data; CPU_SET and sched_setaffinity only touch it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}

fn free_port() -> anyhow::Result<u16> {
    let listener = std::net::TcpListener::bind("127.0.0.1:0")?;
    Ok(listener.local_addr()?.port())
}

fn spawn_peer(options: &Options) -> anyhow::Result<Child> {
    let exe = std::env::current_exe()?;
    let mut cmd = Command::new(exe);
    cmd.args(["bench", "ipc-peer"])
        .arg("--sizes")
        .arg(
            options
                .sizes
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(","),
        )
        .arg("--transports")
        .arg(
            options
                .transports
                .iter()
                .map(|t| t.name())
                .collect::<Vec<_>>()
                .join(","),
        )
        .arg("--rounds")
        .arg(options.rounds.to_string())
        .arg("--samples")
        .arg(options.samples.to_string())
        .arg("--warmup")
        .arg(options.warmup.to_string())
        .arg("--prefix")
        .arg(options.prefix.as_deref().unwrap_or_default())
        .arg("--zenoh-port")
        .arg(options.zenoh_port.unwrap_or_default().to_string())
        .arg("--socket")
        .arg(
            options
                .socket
                .as_deref()
                .unwrap_or(std::path::Path::new("")),
        )
        .stdin(Stdio::null());
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
            Ok(())
        });
    }
    cmd.spawn().context("cannot start the benchmark peer")
}

/// `strata bench ipc`.
pub fn run(options: &Options) -> anyhow::Result<()> {
    check(options)?;
    let mut options = options.clone();
    options
        .prefix
        .get_or_insert_with(|| format!("bench{}_", std::process::id()));
    if options.zenoh_port.is_none() {
        options.zenoh_port = Some(free_port()?);
    }
    let socket_dir = std::env::temp_dir().join(format!("strata-bench-{}", std::process::id()));
    std::fs::create_dir_all(&socket_dir)?;
    options
        .socket
        .get_or_insert_with(|| socket_dir.join("ipc.sock"));
    let iox = IoxConfig::for_prefix(options.prefix.as_deref().unwrap_or_default())?;
    if let Some((cpu, _)) = pinning(&options) {
        pin_to(cpu);
    }
    let result = run_ping(&options, &iox);
    let _ = std::fs::remove_dir_all(&socket_dir);
    iox::cleanup_dead_nodes(&iox);
    let _ = iox::remove_all(&iox);
    result
}

fn run_ping(options: &Options, iox: &IoxConfig) -> anyhow::Result<()> {
    let uses = |t| options.transports.contains(&t);
    let socket = options.socket.clone().context("socket path")?;
    let listener = if uses(Transport::Uds) {
        Some(UnixListener::bind(&socket).with_context(|| format!("bind {}", socket.display()))?)
    } else {
        None
    };
    let zenoh = if uses(Transport::ZenohTcp) {
        Some(zenoh_session(
            options.zenoh_port.unwrap_or_default(),
            Side::Ping,
        )?)
    } else {
        None
    };
    let mut peer = spawn_peer(options)?;
    let outcome = (|| -> anyhow::Result<BTreeMap<(Transport, usize), Vec<f64>>> {
        let uds = match &listener {
            Some(l) => Some(l.accept().context("the peer did not connect")?.0),
            None => None,
        };
        let mut res = Resources {
            node: Node::create("bench-ping", iox, Clock::start(1.0)?)?,
            raw_node: raw_node(iox, "bench-ping-raw")?,
            zenoh,
            uds,
        };
        let all = phases(options);
        let mut results: BTreeMap<(Transport, usize), Vec<f64>> = BTreeMap::new();
        let bar = crate::progress::bar(
            all.len() as u64,
            "bench ipc [{bar:40}] {pos}/{len} phases {msg}",
            options.json,
        );
        for phase in &all {
            bar.set_message(format!("{} {} B", phase.transport.name(), phase.size));
            bar.inc(1);
            let rtts = run_phase(&mut res, phase, Side::Ping, options)
                .with_context(|| format!("{} with {} B", phase.transport.name(), phase.size))?;
            results
                .entry((phase.transport, phase.size))
                .or_default()
                .extend(rtts.iter().map(|&ns| ns as f64 / 2.0 / 1000.0));
        }
        bar.finish_and_clear();
        Ok(results)
    })();
    let status = match &outcome {
        Ok(_) => peer.wait()?,
        Err(_) => {
            let _ = peer.kill();
            peer.wait()?
        }
    };
    let results = outcome?;
    if !status.success() {
        bail!("the benchmark peer failed ({status})");
    }
    report(options, results);
    Ok(())
}

fn report(options: &Options, mut results: BTreeMap<(Transport, usize), Vec<f64>>) {
    let mut p50 = BTreeMap::new();
    for ((transport, size), values) in &mut results {
        values.sort_by(|a, b| a.total_cmp(b));
        let (a, b) = (percentile(values, 50.0), percentile(values, 99.0));
        p50.insert((*transport, *size), a);
        if options.json {
            println!(
                "{}",
                serde_json::json!({
                    "transport": transport.name(),
                    "payload_bytes": size,
                    "p50_us": (a * 100.0).round() / 100.0,
                    "p99_us": (b * 100.0).round() / 100.0,
                    "samples": values.len(),
                })
            );
        }
    }
    if options.json {
        return;
    }
    println!("one-way latency (round trip / 2), microseconds");
    print!("{:>10}", "payload");
    for t in &options.transports {
        print!(" {:>21}", format!("{} p50 / p99", t.name()));
    }
    println!();
    for &size in &options.sizes {
        print!("{:>10}", human(size));
        for &t in &options.transports {
            let v = &results[&(t, size)];
            print!(
                " {:>21}",
                format!("{:.1} / {:.1}", percentile(v, 50.0), percentile(v, 99.0))
            );
        }
        println!();
    }
    let n = results.values().next().map_or(0, |v| v.len());
    println!(
        "{n} samples per cell ({} rounds × {})",
        options.rounds, options.samples
    );
    if options.transports.contains(&Transport::Strata)
        && options.transports.contains(&Transport::Iceoryx2)
    {
        for &size in &options.sizes {
            println!(
                "strata / iceoryx2 p50 at {:>8}: {:.2}×",
                human(size),
                p50[&(Transport::Strata, size)] / p50[&(Transport::Iceoryx2, size)]
            );
        }
    }
    if let (Some(&small), Some(&large)) = (options.sizes.first(), options.sizes.last()) {
        for t in &options.transports {
            println!(
                "{} p50 {} / {}: {:.2}×",
                t.name(),
                human(large),
                human(small),
                p50[&(*t, large)] / p50[&(*t, small)]
            );
        }
    }
}

fn human(bytes: usize) -> String {
    if bytes >= 1 << 20 && bytes.is_multiple_of(1 << 20) {
        format!("{} MiB", bytes >> 20)
    } else if bytes >= 1 << 10 && bytes.is_multiple_of(1 << 10) {
        format!("{} KiB", bytes >> 10)
    } else {
        format!("{bytes} B")
    }
}

/// `strata bench ipc-peer`: the echo side.
pub fn peer(options: &Options) -> anyhow::Result<()> {
    let prefix = options.prefix.clone().context("--prefix")?;
    let iox = IoxConfig::for_prefix(&prefix)?;
    let uses = |t| options.transports.contains(&t);
    let uds = if uses(Transport::Uds) {
        let path = options.socket.clone().context("--socket")?;
        Some(UnixStream::connect(&path).with_context(|| format!("connect {}", path.display()))?)
    } else {
        None
    };
    let zenoh = if uses(Transport::ZenohTcp) {
        Some(zenoh_session(
            options.zenoh_port.unwrap_or_default(),
            Side::Pong,
        )?)
    } else {
        None
    };
    let mut res = Resources {
        node: Node::create("bench-pong", &iox, Clock::start(1.0)?)?,
        raw_node: raw_node(&iox, "bench-pong-raw")?,
        zenoh,
        uds,
    };
    for phase in phases(options) {
        run_phase(&mut res, &phase, Side::Pong, options)
            .with_context(|| format!("peer: {} with {} B", phase.transport.name(), phase.size))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_use_nearest_rank() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(percentile(&v, 50.0), 50.0);
        assert_eq!(percentile(&v, 99.0), 99.0);
        assert_eq!(percentile(&[3.0], 99.0), 3.0);
    }

    #[test]
    fn rounds_rotate_the_transport_order() {
        let options = Options {
            sizes: vec![8],
            transports: vec![Transport::Strata, Transport::Uds],
            rounds: 2,
            samples: 1,
            warmup: 0,
            no_pin: false,
            json: false,
            prefix: None,
            zenoh_port: None,
            socket: None,
        };
        let order: Vec<_> = phases(&options).iter().map(|p| p.transport).collect();
        assert_eq!(
            order,
            [
                Transport::Strata,
                Transport::Uds,
                Transport::Uds,
                Transport::Strata
            ]
        );
    }
}
