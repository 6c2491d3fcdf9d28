//! One iceoryx2 node per process, and typed ports opened only through the topic catalogue.
//!
//! Every publish-subscribe topic is paired with an event service of the same name: a publisher
//! notifies after each send, so a subscriber sleeps in its process's WaitSet until data arrives.

use std::cell::Cell;
use std::fmt::Debug;
use std::mem::MaybeUninit;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use iceoryx2::node::Node as IoxNode;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use strata_interfaces::{Message, Qos, RpcTopic, SliceTopic, Topic};

use crate::clock::Clock;
use crate::iox::{self, IoxConfig};

/// The iceoryx2 service type used across processes.
pub type Ipc = ipc::Service;

/// What could go wrong opening a port; carries the topic and iceoryx2's own description.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{op} on topic `{topic}` failed: {detail}")]
pub struct PortError {
    /// The topic.
    pub topic: &'static str,
    /// What was attempted (`open service`, `create publisher`, ...).
    pub op: &'static str,
    /// iceoryx2's error.
    pub detail: String,
}

fn port_err(topic: &'static str, op: &'static str) -> impl FnOnce(&dyn Debug) -> PortError {
    move |e| PortError {
        topic,
        op,
        detail: format!("{e:?}"),
    }
}

/// Applies a topic's QoS to a publish-subscribe service builder: the one place where the
/// catalogue's `Qos` becomes iceoryx2 settings, for typed and slice topics alike, so every
/// process opening a topic asks for the same service.
fn with_qos<P, H>(
    builder: iceoryx2::service::builder::publish_subscribe::Builder<P, H, Ipc>,
    q: &Qos,
) -> iceoryx2::service::builder::publish_subscribe::Builder<P, H, Ipc>
where
    P: Debug + iceoryx2::prelude::IceoryxSend + ?Sized,
    H: Debug + iceoryx2::prelude::ZeroCopySend,
{
    builder
        .max_publishers(q.max_publishers)
        .max_subscribers(q.max_subscribers)
        .max_nodes(q.max_publishers + q.max_subscribers)
        .history_size(q.history)
        .subscriber_max_buffer_size(q.buffer)
        .subscriber_max_borrowed_samples(q.max_borrowed)
        .enable_safe_overflow(q.safe_overflow)
}

macro_rules! try_port {
    ($e:expr, $topic:expr, $op:expr) => {
        $e.map_err(|e| port_err($topic, $op)(&e))
    };
}

/// An event service's port factory: every topic's data service is paired with one.
type EventFactory = iceoryx2::service::port_factory::event::PortFactory<Ipc>;

/// The notifier a topic's publisher wakes its subscribers with.
fn notifier_on(events: &EventFactory, topic: &'static str) -> Result<Notifier<Ipc>, PortError> {
    try_port!(events.notifier_builder().create(), topic, "create notifier")
}

/// The listener a topic's subscriber is woken by.
fn listener_on(events: &EventFactory, topic: &'static str) -> Result<Listener<Ipc>, PortError> {
    try_port!(events.listener_builder().create(), topic, "create listener")
}

/// Sending failed. Small and `Copy`: it is returned on the control path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SendError {
    /// No free sample to loan (the publisher's loans are exhausted or memory is out).
    #[error("no sample available to loan")]
    Loan,
    /// iceoryx2 refused the send (a connection is corrupt).
    #[error("the send failed")]
    Send,
    /// An event-class message reached no subscriber (nobody listening, or every queue full).
    #[error("no subscriber received the message")]
    NotDelivered,
    /// The slice is longer than the topic allows.
    #[error("payload too large")]
    TooLarge,
}

/// Receiving failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ReceiveError {
    /// iceoryx2 failed to receive (too many samples borrowed, connection broken).
    #[error("receive failed")]
    Receive,
}

/// A process's node: its identity, clock and iceoryx2 config.
pub struct Node {
    inner: IoxNode<Ipc>,
    name: String,
    clock: Clock,
    config: IoxConfig,
    /// Sends that failed on any of this node's publishers (shared with them): a process that
    /// drops a message does not stop for it, but the count reaches its heartbeat and `health`.
    n_send_errors: Arc<AtomicU64>,
    /// Messages this process received and refused ([`Node::reject`]).
    n_rejected: AtomicU64,
    /// Wall time of the last refusal logged (refusals are logged at most once a second).
    last_reject_logged_ns: AtomicU64,
}

impl Debug for Node {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Node").field("name", &self.name).finish()
    }
}

impl Node {
    /// Creates the process's node named `name` under the deployment's iceoryx2 config.
    ///
    /// iceoryx2's own signal handling is disabled: the runtime handles SIGINT/SIGTERM.
    pub fn create(name: &str, config: &IoxConfig, clock: Clock) -> Result<Self, PortError> {
        let node_name = try_port!(NodeName::new(name), "-", "node name")?;
        let inner = try_port!(
            NodeBuilder::new()
                .name(&node_name)
                .config(config.iceoryx2())
                .signal_handling_mode(SignalHandlingMode::Disabled)
                .create::<Ipc>(),
            "-",
            "create node"
        )?;
        Ok(Self {
            inner,
            name: name.to_string(),
            clock,
            config: config.clone(),
            n_send_errors: Arc::default(),
            n_rejected: AtomicU64::new(0),
            last_reject_logged_ns: AtomicU64::new(0),
        })
    }

    /// Counts a received message this process refuses (an invalid enum, flag or length, or a
    /// number outside its own limits), and logs it at most once a second: a flood of bad
    /// messages is counted in full (heartbeat, `health`) without flooding the log.
    pub fn reject(&self, topic: &str, why: &dyn std::fmt::Display) {
        let n = self.n_rejected.fetch_add(1, Ordering::Relaxed) + 1;
        let now = crate::clock::monotonic_ns();
        let last = self.last_reject_logged_ns.load(Ordering::Relaxed);
        if (last == 0 || now.saturating_sub(last) >= 1_000_000_000)
            && self
                .last_reject_logged_ns
                .compare_exchange(last, now, Ordering::Relaxed, Ordering::Relaxed)
                .is_ok()
        {
            tracing::warn!(topic, error = %why, rejected = n, "message refused");
        }
    }

    /// Counts `n` refusals the caller logs at its own rate (the bridge's refused remote
    /// commands), into the same count as [`Node::reject`]'s.
    pub fn count_rejected(&self, n: u64) {
        if n > 0 {
            self.n_rejected.fetch_add(n, Ordering::Relaxed);
        }
    }

    /// Messages refused so far ([`Node::reject`]).
    pub fn n_rejected(&self) -> u64 {
        self.n_rejected.load(Ordering::Relaxed)
    }

    /// Sends that failed on this node's publishers so far (loans exhausted, refused sends,
    /// event messages nobody received).
    pub fn n_send_errors(&self) -> u64 {
        self.n_send_errors.load(Ordering::Relaxed)
    }

    /// The node's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The deployment clock.
    pub fn clock(&self) -> &Clock {
        &self.clock
    }

    /// The deployment's iceoryx2 config.
    pub fn config(&self) -> &IoxConfig {
        &self.config
    }

    /// The underlying iceoryx2 node (for the supervisor and benchmarks).
    pub fn iceoryx2(&self) -> &IoxNode<Ipc> {
        &self.inner
    }

    fn event_service(&self, topic: &'static str, qos: &Qos) -> Result<EventFactory, PortError> {
        let name = iox::service_name(topic).map_err(|e| port_err(topic, "service name")(&e))?;
        iox::retry_open(|| {
            self.inner
                .service_builder(&name)
                .event()
                .max_notifiers(qos.max_publishers)
                .max_listeners(qos.max_subscribers)
                .max_nodes(qos.max_publishers + qos.max_subscribers)
                .open_or_create()
        })
        .map_err(|e| port_err(topic, "open event service")(&e))
    }

    fn pubsub_service<T: Message>(
        &self,
        topic: &Topic<T>,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, T, ()>,
        PortError,
    > {
        let name =
            iox::service_name(topic.name).map_err(|e| port_err(topic.name, "service name")(&e))?;
        iox::retry_open(|| {
            with_qos(
                self.inner.service_builder(&name).publish_subscribe::<T>(),
                &topic.qos,
            )
            .open_or_create()
        })
        .map_err(|e| port_err(topic.name, "open service")(&e))
    }

    /// Opens a publisher on `topic`.
    pub fn publisher<T: Message>(&self, topic: Topic<T>) -> Result<Publisher<T>, PortError> {
        let service = self.pubsub_service(&topic)?;
        let events = self.event_service(topic.name, &topic.qos)?;
        let publisher = try_port!(
            service
                .publisher_builder()
                .max_loaned_samples(2)
                .backpressure_strategy(BackpressureStrategy::DiscardData)
                .create(),
            topic.name,
            "create publisher"
        )?;
        let notifier = notifier_on(&events, topic.name)?;
        Ok(Publisher {
            topic,
            publisher,
            notifier,
            stamper: Stamper::new(self.clock),
            n_send_errors: Arc::clone(&self.n_send_errors),
            n_failed: Cell::new(0),
        })
    }

    /// How many publishers `topic` has now (a dead process's port counts until it is cleaned
    /// up): tools and tests check a topic's ownership with it.
    pub fn publisher_count<T: Message>(&self, topic: Topic<T>) -> Result<usize, PortError> {
        let service = self.pubsub_service(&topic)?;
        Ok(service.dynamic_config().number_of_publishers())
    }

    /// Opens a subscriber on `topic`.
    pub fn subscriber<T: Message>(&self, topic: Topic<T>) -> Result<Subscriber<T>, PortError> {
        let service = self.pubsub_service(&topic)?;
        let events = self.event_service(topic.name, &topic.qos)?;
        let subscriber = try_port!(
            service.subscriber_builder().create(),
            topic.name,
            "create subscriber"
        )?;
        let listener = listener_on(&events, topic.name)?;
        Ok(Subscriber {
            topic,
            subscriber,
            listener,
            n_failed: Cell::new(0),
        })
    }

    fn slice_service<H: Message>(
        &self,
        topic: &SliceTopic<H, u8>,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, [u8], H>,
        PortError,
    > {
        let name =
            iox::service_name(topic.name).map_err(|e| port_err(topic.name, "service name")(&e))?;
        iox::retry_open(|| {
            let builder = self
                .inner
                .service_builder(&name)
                .publish_subscribe::<[u8]>();
            with_qos(builder.user_header::<H>(), &topic.qos).open_or_create()
        })
        .map_err(|e| port_err(topic.name, "open service")(&e))
    }

    /// Opens a publisher on the slice topic `topic`, preallocating `initial_len` bytes per
    /// sample; it grows by powers of two when a larger slice is loaned.
    pub fn slice_publisher<H: Message>(
        &self,
        topic: SliceTopic<H, u8>,
    ) -> Result<SlicePublisher<H>, PortError> {
        let service = self.slice_service(&topic)?;
        let events = self.event_service(topic.name, &topic.qos)?;
        let mut builder = service
            .publisher_builder()
            .max_loaned_samples(1)
            .initial_max_slice_len(topic.initial_len.max(1))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .backpressure_strategy(BackpressureStrategy::DiscardData);
        if topic.preallocated_samples > 0 {
            let n = topic.preallocated_samples;
            builder = builder.override_sample_preallocation(move |_| n);
        }
        let publisher = try_port!(builder.create(), topic.name, "create publisher")?;
        let notifier = notifier_on(&events, topic.name)?;
        Ok(SlicePublisher {
            topic,
            publisher,
            notifier,
            stamper: Stamper::new(self.clock),
        })
    }

    /// Opens a subscriber on the slice topic `topic`.
    pub fn slice_subscriber<H: Message>(
        &self,
        topic: SliceTopic<H, u8>,
    ) -> Result<SliceSubscriber<H>, PortError> {
        let service = self.slice_service(&topic)?;
        let events = self.event_service(topic.name, &topic.qos)?;
        let subscriber = try_port!(
            service.subscriber_builder().create(),
            topic.name,
            "create subscriber"
        )?;
        let listener = listener_on(&events, topic.name)?;
        Ok(SliceSubscriber {
            topic,
            subscriber,
            listener,
        })
    }

    fn rpc_service<Q: Message, R: Message>(
        &self,
        topic: &RpcTopic<Q, R>,
    ) -> Result<
        iceoryx2::service::port_factory::request_response::PortFactory<Ipc, Q, (), R, ()>,
        PortError,
    > {
        let name =
            iox::service_name(topic.name).map_err(|e| port_err(topic.name, "service name")(&e))?;
        iox::retry_open(|| {
            self.inner
                .service_builder(&name)
                .request_response::<Q, R>()
                .max_active_requests_per_client(topic.max_active_requests)
                .max_clients(topic.max_clients)
                .max_servers(topic.max_servers)
                .max_nodes(topic.max_clients + topic.max_servers)
                .max_response_buffer_size(2)
                .open_or_create()
        })
        .map_err(|e| port_err(topic.name, "open request-response service")(&e))
    }

    fn rpc_events<Q, R>(
        &self,
        topic: &RpcTopic<Q, R>,
        direction: &'static str,
    ) -> Result<EventFactory, PortError> {
        let qos = Qos::of(strata_interfaces::QosClass::Event)
            .with_publishers(topic.max_clients.max(topic.max_servers))
            .with_subscribers(topic.max_clients.max(topic.max_servers));
        let name = match direction {
            "request" => topic.request_events,
            _ => topic.response_events,
        };
        self.event_service(name, &qos)
    }

    /// Opens a client of the request-response service `topic`.
    pub fn client<Q: Message, R: Message>(
        &self,
        topic: RpcTopic<Q, R>,
    ) -> Result<Client<Q, R>, PortError> {
        let service = self.rpc_service(&topic)?;
        let link = self.rpc_link(&topic, RpcSide::Client)?;
        let client = try_port!(
            service.client_builder().create(),
            topic.name,
            "create client"
        )?;
        Ok(Client {
            topic,
            client,
            link,
        })
    }

    /// Opens a server of the request-response service `topic`.
    pub fn server<Q: Message, R: Message>(
        &self,
        topic: RpcTopic<Q, R>,
    ) -> Result<Server<Q, R>, PortError> {
        let service = self.rpc_service(&topic)?;
        let link = self.rpc_link(&topic, RpcSide::Server)?;
        let server = try_port!(
            service.server_builder().create(),
            topic.name,
            "create server"
        )?;
        Ok(Server {
            topic,
            server,
            link,
        })
    }

    /// The events one side of `topic` wakes the other with, and waits on.
    fn rpc_link<Q, R>(&self, topic: &RpcTopic<Q, R>, side: RpcSide) -> Result<RpcLink, PortError> {
        let requests = self.rpc_events(topic, "request")?;
        let responses = self.rpc_events(topic, "response")?;
        let (sends, waits) = match side {
            RpcSide::Client => (&requests, &responses),
            RpcSide::Server => (&responses, &requests),
        };
        Ok(RpcLink {
            notifier: notifier_on(sends, topic.name)?,
            listener: listener_on(waits, topic.name)?,
            stamper: Stamper::new(self.clock),
        })
    }
}

/// Which end of a request-response service a port is.
#[derive(Clone, Copy)]
enum RpcSide {
    Client,
    Server,
}

/// An RPC port's events (it notifies the other side and listens for it) and its stamper.
struct RpcLink {
    notifier: Notifier<Ipc>,
    listener: Listener<Ipc>,
    stamper: Stamper,
}

/// Numbers the messages one port sends, and stamps those that carry no time of their own.
struct Stamper {
    next_seq: Cell<u64>,
    clock: Clock,
}

impl Stamper {
    fn new(clock: Clock) -> Self {
        Self {
            next_seq: Cell::new(0),
            clock,
        }
    }

    /// Sets `header`'s sequence number, and its stamp when 0.
    fn stamp(&self, header: &mut strata_interfaces::msg::Header) {
        header.seq = self.next_seq.get();
        self.next_seq.set(header.seq + 1);
        if header.stamp_ns == 0 {
            header.stamp_ns = self.clock.now_ns();
        }
    }
}

/// Implements [`Input`] for a port type whose listener is at `self.<path>` and whose topic is
/// `self.topic`.
macro_rules! impl_input {
    ($port:ident<$($param:ident),+>, $($path:ident).+) => {
        impl<$($param: Message),+> Input for $port<$($param),+> {
            fn listener(&self) -> &Listener<Ipc> {
                &self.$($path).+
            }
            fn topic_name(&self) -> &'static str {
                self.topic.name
            }
        }
    };
}

/// Something a process's loop can wait on: it owns a listener that wakes the WaitSet.
pub trait Input {
    /// The listener to attach.
    fn listener(&self) -> &Listener<Ipc>;
    /// The topic's name, for logs.
    fn topic_name(&self) -> &'static str;
    /// Consumes pending notifications so the WaitSet does not report them again.
    fn drain_notifications(&self) {
        // A failed try_wait means the listener is broken; the next receive reports it.
        let _ = self.listener().try_wait(|_| {});
    }
}

/// Counts one more failure of a port in `count` and logs it, with iceoryx2's `cause`, at the
/// 1st, 10th, 100th ... failure: a port that keeps failing shows in the log without flooding it.
fn log_failure(
    count: &Cell<u64>,
    topic: &'static str,
    what: &dyn std::fmt::Display,
    cause: &dyn std::fmt::Display,
) {
    let n = count.get() + 1;
    count.set(n);
    if n.checked_ilog10().is_some_and(|d| 10u64.pow(d) == n) {
        tracing::warn!(topic, error = %cause, failures = n, "{what}");
    }
}

/// A typed publisher on a catalogue topic.
pub struct Publisher<T: Message> {
    topic: Topic<T>,
    publisher: iceoryx2::port::publisher::Publisher<Ipc, T, ()>,
    notifier: Notifier<Ipc>,
    stamper: Stamper,
    n_send_errors: Arc<AtomicU64>,
    /// This publisher's failed loans and sends, for its log lines.
    n_failed: Cell<u64>,
}

impl<T: Message> Publisher<T> {
    /// The topic.
    pub fn topic(&self) -> &Topic<T> {
        &self.topic
    }

    fn stamp(&self, header: &mut strata_interfaces::msg::Header) {
        self.stamper.stamp(header);
    }

    /// Publishes `msg`, setting its sequence number (and its stamp when 0), and wakes the
    /// subscribers. Returns how many subscribers received it. On an event-class topic a message
    /// nobody received is an error ([`SendError::NotDelivered`]).
    ///
    /// Every failure is also counted on the node ([`Node::n_send_errors`]), so a caller that
    /// carries on without the message loses nothing silently.
    pub fn publish(&self, mut msg: T) -> Result<usize, SendError> {
        self.stamp(msg.header_mut());
        self.counted(|| {
            let sample = self
                .publisher
                .loan_uninit()
                .map_err(|e| self.failed(SendError::Loan, &e))?;
            let sample = sample.write_payload(msg);
            self.finish(
                sample
                    .send()
                    .map_err(|e| self.failed(SendError::Send, &e))?,
            )
        })
    }

    /// A failed loan or send, logged with iceoryx2's reason at the 1st, 10th, 100th, ...
    /// failure of this publisher: a publisher that stops delivering (its samples all held
    /// somewhere) must show in the log, not only in `health`'s count.
    fn failed(&self, kind: SendError, cause: &dyn std::fmt::Display) -> SendError {
        log_failure(&self.n_failed, self.topic.name, &kind, cause);
        kind
    }

    fn counted(&self, send: impl FnOnce() -> Result<usize, SendError>) -> Result<usize, SendError> {
        let result = send();
        if result.is_err() {
            self.n_send_errors.fetch_add(1, Ordering::Relaxed);
        }
        result
    }

    /// Publishes a message built in place in shared memory (for large messages): `fill` gets a
    /// default-initialised message to write into.
    pub fn publish_with(&self, fill: impl FnOnce(&mut T)) -> Result<usize, SendError> {
        self.counted(|| {
            let sample = self
                .publisher
                .loan_uninit()
                .map_err(|e| self.failed(SendError::Loan, &e))?;
            let mut sample = sample.write_payload(T::default());
            fill(sample.payload_mut());
            self.stamp(sample.payload_mut().header_mut());
            self.finish(
                sample
                    .send()
                    .map_err(|e| self.failed(SendError::Send, &e))?,
            )
        })
    }

    /// Publishes `bytes` as the whole message, as they are: no sequence number, no stamp. For
    /// `strata chaos`'s corrupt fault (a rogue publisher) and tests of receivers' checks.
    /// `bytes` shorter than the message are repeated to fill it.
    ///
    /// # Safety
    /// Every bit pattern must be a valid `T`. The catalogue's messages are built so: integers,
    /// floats and byte arrays only, with enums, flags and lengths behind checked accessors
    /// (`EnumField`, `Flag`, `Bounded`).
    pub unsafe fn publish_bytes(&self, bytes: &[u8]) -> Result<usize, SendError> {
        if bytes.is_empty() {
            return Err(SendError::Send);
        }
        self.counted(|| {
            let mut sample = self.publisher.loan_uninit().map_err(|_| SendError::Loan)?;
            let size = std::mem::size_of::<T>();
            let dst = sample.payload_mut().as_mut_ptr().cast::<u8>();
            for k in 0..size {
                // SAFETY: `dst` points at the loaned payload of `size` bytes.
                unsafe { dst.add(k).write(bytes[k % bytes.len()]) };
            }
            // SAFETY: every byte is written, and the caller vouches that any bytes form a `T`.
            let sample = unsafe { sample.assume_init() };
            self.finish(sample.send().map_err(|_| SendError::Send)?)
        })
    }

    fn finish(&self, n_delivered: usize) -> Result<usize, SendError> {
        // A failed notify only delays the subscriber until its next wake-up; data is delivered.
        let _ = self.notifier.notify();
        if n_delivered == 0 && !self.topic.qos.safe_overflow {
            return Err(SendError::NotDelivered);
        }
        Ok(n_delivered)
    }

    /// Hands the latched history to subscribers that joined since the last send.
    pub fn update_connections(&self) {
        use iceoryx2::port::update_connections::UpdateConnections;
        let _ = self.publisher.update_connections();
    }
}

/// A typed subscriber on a catalogue topic.
pub struct Subscriber<T: Message> {
    topic: Topic<T>,
    subscriber: iceoryx2::port::subscriber::Subscriber<Ipc, T, ()>,
    listener: Listener<Ipc>,
    /// Failed receives, for the log lines.
    n_failed: Cell<u64>,
}

impl_input!(Subscriber<T>, listener);

impl<T: Message> Subscriber<T> {
    /// The topic.
    pub fn topic(&self) -> &Topic<T> {
        &self.topic
    }

    /// The next queued message (a copy), if any.
    pub fn receive(&self) -> Result<Option<T>, ReceiveError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(*sample.payload())),
            Ok(None) => Ok(None),
            Err(e) => Err(self.failed(&e)),
        }
    }

    /// A failed receive, logged with iceoryx2's reason at the 1st, 10th, 100th ... failure of
    /// this subscriber: callers that carry on without the message must not hide a subscriber
    /// that stopped receiving.
    fn failed(&self, cause: &dyn std::fmt::Display) -> ReceiveError {
        log_failure(&self.n_failed, self.topic.name, &"receive failed", cause);
        ReceiveError::Receive
    }

    /// Drains the queue and returns the newest message, if any.
    pub fn take_latest(&self) -> Result<Option<T>, ReceiveError> {
        let mut latest = None;
        while let Some(msg) = self.receive()? {
            latest = Some(msg);
        }
        Ok(latest)
    }

    /// Drains the queue and returns the newest message that passes its plausibility check;
    /// every one that fails is refused and counted on `node` ([`Node::reject`]).
    pub fn latest_checked(&self, node: &Node) -> Option<T>
    where
        T: strata_interfaces::check::Check,
    {
        let mut latest = None;
        while let Ok(Some(msg)) = self.receive() {
            match msg.check() {
                Ok(()) => latest = Some(msg),
                Err(e) => node.reject(self.topic.name, &e),
            }
        }
        latest
    }

    /// Calls `f` on each queued message in place (no copy), oldest first.
    pub fn for_each(&self, mut f: impl FnMut(&T)) -> Result<usize, ReceiveError> {
        let mut n = 0;
        loop {
            match self.subscriber.receive() {
                Ok(Some(sample)) => {
                    f(sample.payload());
                    n += 1;
                }
                Ok(None) => return Ok(n),
                Err(e) => return Err(self.failed(&e)),
            }
        }
    }
}

/// A publisher on a slice topic (header + bytes).
pub struct SlicePublisher<H: Message> {
    topic: SliceTopic<H, u8>,
    publisher: iceoryx2::port::publisher::Publisher<Ipc, [u8], H>,
    notifier: Notifier<Ipc>,
    stamper: Stamper,
}

impl<H: Message> SlicePublisher<H> {
    /// The topic.
    pub fn topic(&self) -> &SliceTopic<H, u8> {
        &self.topic
    }

    /// Publishes `header` with a copy of `payload`.
    pub fn publish(&self, mut header: H, payload: &[u8]) -> Result<usize, SendError> {
        self.stamper.stamp(header.header_mut());
        let mut sample = self
            .publisher
            .loan_slice_uninit(payload.len())
            .map_err(|_| SendError::Loan)?;
        *sample.user_header_mut() = header;
        let sample = sample.write_from_slice(payload);
        let n = sample.send().map_err(|_| SendError::Send)?;
        let _ = self.notifier.notify();
        Ok(n)
    }

    /// Loans `len` bytes and lets `fill` write the header and any part of the bytes, then sends.
    ///
    /// # Safety
    ///
    /// `fill` must leave every byte initialised, either by writing it or because this publisher
    /// wrote it in an earlier sample using the same chunk (the IPC benchmark writes each chunk
    /// fully during warm-up and then only a header per round trip, as iceoryx2's own benchmark).
    pub unsafe fn publish_in_place(
        &self,
        len: usize,
        fill: impl FnOnce(&mut H, &mut [MaybeUninit<u8>]),
    ) -> Result<usize, SendError> {
        let mut sample = self
            .publisher
            .loan_slice_uninit(len)
            .map_err(|_| SendError::Loan)?;
        let mut header = H::default();
        fill(&mut header, sample.payload_mut());
        *sample.user_header_mut() = header;
        // SAFETY: the caller guarantees every byte is initialised.
        let sample = unsafe { sample.assume_init() };
        let n = sample.send().map_err(|_| SendError::Send)?;
        let _ = self.notifier.notify();
        Ok(n)
    }
}

/// A subscriber on a slice topic.
pub struct SliceSubscriber<H: Message> {
    topic: SliceTopic<H, u8>,
    subscriber: iceoryx2::port::subscriber::Subscriber<Ipc, [u8], H>,
    listener: Listener<Ipc>,
}

impl_input!(SliceSubscriber<H>, listener);

impl<H: Message> SliceSubscriber<H> {
    /// Calls `f` with the header and bytes of each queued sample, in place, oldest first.
    pub fn for_each(&self, mut f: impl FnMut(&H, &[u8])) -> Result<usize, ReceiveError> {
        let mut n = 0;
        loop {
            match self.subscriber.receive() {
                Ok(Some(sample)) => {
                    f(sample.user_header(), sample.payload());
                    n += 1;
                }
                Ok(None) => return Ok(n),
                Err(_) => return Err(ReceiveError::Receive),
            }
        }
    }
}

/// A client of a request-response service.
pub struct Client<Q: Message, R: Message> {
    topic: RpcTopic<Q, R>,
    client: iceoryx2::port::client::Client<Ipc, Q, (), R, ()>,
    link: RpcLink,
}

/// A request in flight.
pub struct PendingRequest<Q: Message, R: Message> {
    pending: iceoryx2::pending_response::PendingResponse<Ipc, Q, (), R, ()>,
}

impl<Q: Message, R: Message> PendingRequest<Q, R> {
    /// The response, if it has arrived.
    pub fn try_response(&self) -> Result<Option<R>, ReceiveError> {
        match self.pending.receive() {
            Ok(Some(r)) => Ok(Some(*r.payload())),
            Ok(None) => Ok(None),
            Err(_) => Err(ReceiveError::Receive),
        }
    }

    /// Whether a server still holds the request (false: no answer will come).
    pub fn is_connected(&self) -> bool {
        self.pending.is_connected()
    }
}

impl_input!(Client<Q, R>, link.listener);

impl<Q: Message, R: Message> Client<Q, R> {
    /// Sends `request` (stamping its header) and wakes the servers.
    pub fn request(&self, mut request: Q) -> Result<PendingRequest<Q, R>, SendError> {
        self.link.stamper.stamp(request.header_mut());
        let pending = self
            .client
            .send_copy(request)
            .map_err(|_| SendError::Send)?;
        let _ = self.link.notifier.notify();
        Ok(PendingRequest { pending })
    }
}

/// A server of a request-response service.
pub struct Server<Q: Message, R: Message> {
    topic: RpcTopic<Q, R>,
    server: iceoryx2::port::server::Server<Ipc, Q, (), R, ()>,
    link: RpcLink,
}

impl_input!(Server<Q, R>, link.listener);

impl<Q: Message, R: Message> Server<Q, R> {
    /// Answers every queued request with `answer(request)`; returns how many were answered.
    pub fn serve(&self, mut answer: impl FnMut(&Q) -> R) -> Result<usize, ReceiveError> {
        let mut n = 0;
        loop {
            let active = match self.server.receive() {
                Ok(Some(active)) => active,
                Ok(None) => break,
                Err(_) => return Err(ReceiveError::Receive),
            };
            let mut response = answer(active.payload());
            self.link.stamper.stamp(response.header_mut());
            // A client that vanished cannot be answered; that is not the server's failure.
            let _ = active.send_copy(response);
            n += 1;
        }
        if n > 0 {
            let _ = self.link.notifier.notify();
        }
        Ok(n)
    }
}
