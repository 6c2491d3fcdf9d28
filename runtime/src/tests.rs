//! In-process tests of nodes, topics and the loop, each under its own iceoryx2 prefix.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use strata_interfaces::catalogue::{CMD_VEL, ESTOP, MAP, MISSION_STATUS, PLAN};
use strata_interfaces::msg::*;
use strata_interfaces::{EnumField, Flag};

use crate::clock::{wait_until, Clock};
use crate::exec::{Executor, Flow, Wake};
use crate::iox::{self, IoxConfig};
use crate::node::{Node, SendError};

static N: AtomicUsize = AtomicUsize::new(0);

/// A fresh prefix, removed again when dropped.
struct Scope(IoxConfig);

impl Scope {
    fn new() -> Self {
        let prefix = format!(
            "rt{}_{}_",
            std::process::id(),
            N.fetch_add(1, Ordering::SeqCst)
        );
        Self(IoxConfig::for_prefix(&prefix).unwrap())
    }
    fn node(&self, name: &str) -> Node {
        Node::create(name, &self.0, Clock::start(1.0).unwrap()).unwrap()
    }
}

impl Drop for Scope {
    fn drop(&mut self) {
        iox::cleanup_dead_nodes(&self.0);
        let _ = iox::remove_all(&self.0);
    }
}

#[test]
fn messages_cross_nodes_with_sequence_and_stamp() {
    let scope = Scope::new();
    let (a, b) = (scope.node("a"), scope.node("b"));
    let publisher = a.publisher(CMD_VEL).unwrap();
    let subscriber = b.subscriber(CMD_VEL).unwrap();
    for i in 0..3 {
        let cmd = VelocityCommand {
            twist: Twist2D {
                v_mps: f64::from(i),
                omega_radps: 0.0,
            },
            ..Default::default()
        };
        assert_eq!(publisher.publish(cmd), Ok(1));
    }
    // cmd_vel is a setpoint topic: a queue of 2, newest wins.
    let first = subscriber.receive().unwrap().unwrap();
    let second = subscriber.receive().unwrap().unwrap();
    assert_eq!(subscriber.receive().unwrap(), None);
    assert_eq!((first.header.seq, second.header.seq), (1, 2));
    assert_eq!(second.twist.v_mps, 2.0);
    assert!(second.header.stamp_ns >= first.header.stamp_ns && first.header.stamp_ns > 0);
}

#[test]
fn latched_topics_replay_the_last_message_to_late_joiners() {
    let scope = Scope::new();
    let (a, b) = (scope.node("a"), scope.node("b"));
    let publisher = a.publisher(MISSION_STATUS).unwrap();
    publisher
        .publish(MissionStatus {
            goal_id: 7,
            state: EnumField::new(MissionState::Active),
            ..Default::default()
        })
        .unwrap();
    let late = b.subscriber(MISSION_STATUS).unwrap();
    publisher.update_connections();
    let got = wait_until(Duration::from_secs(2), || late.take_latest().unwrap()).unwrap();
    assert_eq!(got.goal_id, 7);
    assert_eq!(got.state.get(), Ok(MissionState::Active));
}

#[test]
fn undelivered_events_are_errors() {
    let scope = Scope::new();
    let a = scope.node("a");
    let estop = a.publisher(ESTOP).unwrap();
    let msg = EmergencyStop {
        engage: Flag::TRUE,
        ..Default::default()
    };
    assert_eq!(a.n_send_errors(), 0);
    assert_eq!(estop.publish(msg), Err(SendError::NotDelivered));
    assert_eq!(a.n_send_errors(), 1, "a failed send is counted on the node");
    let b = scope.node("b");
    let sub = b.subscriber(ESTOP).unwrap();
    assert_eq!(estop.publish(msg), Ok(1));
    assert_eq!(sub.receive().unwrap().unwrap().engage.get(), Ok(true));
    assert_eq!(a.n_send_errors(), 1, "a delivered send is not");
}

#[test]
fn slice_topics_carry_a_header_and_bytes() {
    let scope = Scope::new();
    let (a, b) = (scope.node("a"), scope.node("b"));
    let publisher = a.slice_publisher(MAP.with_initial_len(16)).unwrap();
    let subscriber = b.slice_subscriber(MAP).unwrap();
    let cells: Vec<u8> = (0..100u8).collect();
    let info = GridInfo {
        width_cells: 10,
        height_cells: 10,
        resolution_m: 0.05,
        ..Default::default()
    };
    // Larger than the initial allocation: the publisher grows.
    assert_eq!(publisher.publish(info, &cells), Ok(1));
    let mut seen = 0;
    subscriber
        .for_each(|h, bytes| {
            assert_eq!(h.width_cells, 10);
            assert_eq!(bytes, &cells[..]);
            seen += 1;
        })
        .unwrap();
    assert_eq!(seen, 1);
}

#[test]
fn requests_get_responses() {
    let scope = Scope::new();
    let (a, b) = (scope.node("client"), scope.node("server"));
    let server = b.server(PLAN).unwrap();
    let client = a.client(PLAN).unwrap();
    let pending = client
        .request(PlanRequest {
            goal_id: 42,
            ..Default::default()
        })
        .unwrap();
    let served = wait_until(Duration::from_secs(2), || {
        match server.serve(|req| PlanResponse {
            path: Path {
                goal_id: req.goal_id,
                failure: EnumField::new(PlanFailure::NoPath),
                ..Default::default()
            },
            ..Default::default()
        }) {
            Ok(0) => None,
            other => Some(other),
        }
    });
    assert_eq!(served, Some(Ok(1)));
    let response = wait_until(Duration::from_secs(2), || pending.try_response().unwrap()).unwrap();
    assert_eq!(response.path.goal_id, 42);
    assert_eq!(response.path.failure.get(), Ok(PlanFailure::NoPath));
}

#[test]
fn the_loop_ticks_reports_stale_inputs_and_beats() {
    let scope = Scope::new();
    let node = scope.node("looper");
    let input = node.subscriber(CMD_VEL).unwrap();
    let beats = node
        .subscriber(strata_interfaces::catalogue::HEARTBEAT)
        .unwrap();
    let mut exec = Executor::new(&node, Duration::from_millis(20)).unwrap();
    exec.tick_every(Duration::from_millis(10));
    let id = exec.add_input(&input, Some(Duration::from_millis(30)));
    let (mut ticks, mut stale) = (0, 0);
    let mut stamps = Vec::new();
    exec.run(|wake| {
        match wake {
            Wake::Tick { now_ns } => {
                ticks += 1;
                stamps.push(now_ns);
            }
            Wake::Stale(i) if i == id => stale += 1,
            _ => {}
        }
        if ticks >= 20 {
            Flow::Stop
        } else {
            Flow::Continue
        }
    })
    .unwrap();
    assert!(stale >= 1, "no data for 30 ms is reported as stale");
    assert!(exec.stats().n_stale_inputs >= 1);
    let span_ms = (stamps[19] - stamps[0]) as f64 * 1e-6;
    assert!(span_ms >= 150.0, "19 periods of 10 ms took {span_ms} ms");
    let mut n_beats = 0;
    let mut first_state = None;
    while let Some(hb) = beats.receive().unwrap() {
        first_state.get_or_insert(hb.state.get());
        n_beats += 1;
        assert_eq!(hb.process.as_str(), Ok("looper"));
        assert_eq!(hb.pid, std::process::id());
    }
    assert!(n_beats >= 2, "ready, periodic and stopping beats");
    assert_eq!(first_state, Some(Ok(ProcessState::Ready)));
}

#[test]
fn events_vanish_with_a_publisher_the_subscriber_never_saw() {
    // iceoryx2 drops samples whose publisher left before the subscriber connected to it. That is
    // why short-lived senders (`strata estop`) keep their publisher a while after sending.
    let scope = Scope::new();
    let b = scope.node("b");
    let sub = b.subscriber(ESTOP).unwrap();
    {
        let a = scope.node("a");
        let estop = a.publisher(ESTOP).unwrap();
        let msg = EmergencyStop {
            engage: Flag::TRUE,
            ..Default::default()
        };
        assert_eq!(estop.publish(msg), Ok(1));
    }
    assert!(sub.receive().unwrap().is_none());
    // Once the subscriber has connected to a publisher, what it sent stays readable.
    let a = scope.node("a2");
    let estop = a.publisher(ESTOP).unwrap();
    let msg = EmergencyStop::default();
    assert_eq!(estop.publish(msg), Ok(1));
    assert!(sub.receive().unwrap().is_some());
    assert_eq!(estop.publish(msg), Ok(1));
    drop(estop);
    drop(a);
    assert!(sub.receive().unwrap().is_some());
}
