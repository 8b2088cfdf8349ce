//! The node's XCP hook: frames on its XCP command id go to the handler it holds, whose answers
//! and event packets go out on its XCP response id; the default handler answers nothing; the
//! hook never changes the exchange.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod support;

use damper_firmware::node::{
    DropReason, FrameOutcome, XcpContext, XcpEvent, XcpHandler, XcpOutbox, XcpPacket,
};
use damper_protocol::fd::any::FrameFormat;
use damper_protocol::frame::motion::Motion;
use damper_protocol::{AliveCounter, CanFrame, FrameId, NodeId};
use support::{front_node, RecordingBus};

/// Echoes every command with 0xFF (XCP's positive response) in front; on every event it sends
/// one packet: the event's number and the answered count the node showed it.
#[derive(Debug, Default)]
struct Echo {
    events: Vec<XcpEvent>,
}

impl XcpHandler for Echo {
    fn on_command(&mut self, command: &[u8], ctx: &XcpContext<'_>) -> Option<XcpPacket> {
        assert_eq!(ctx.node(), NodeId::FRONT);
        let mut response = vec![0xff];
        response.extend_from_slice(command);
        response.truncate(ctx.max_packet_len());
        XcpPacket::new(&response)
    }

    fn on_event(&mut self, event: XcpEvent, ctx: &XcpContext<'_>, outbox: &mut XcpOutbox) {
        self.events.push(event);
        let number = match event {
            XcpEvent::Exchange => 0,
            XcpEvent::Tick => 1,
        };
        let answered = ctx.counters.answered as u8;
        outbox
            .push(XcpPacket::new(&[number, answered]).unwrap())
            .unwrap();
    }
}

fn motion(step: u64) -> CanFrame {
    let (bytes, _) = Motion::new(AliveCounter::for_step(step), 0.3, 0.01).emit(NodeId::FRONT);
    CanFrame::of(FrameId::Motion(NodeId::FRONT), &bytes)
}

fn xcp_command(node: NodeId, bytes: &[u8]) -> CanFrame {
    CanFrame::new_standard(FrameId::XcpCommand(node).raw(), bytes).unwrap()
}

fn sent_on(bus: &mut RecordingBus, id: FrameId) -> Vec<Vec<u8>> {
    bus.tx
        .iter()
        .filter(|f| f.raw_id() == id.raw())
        .map(|f| f.bytes().to_vec())
        .collect()
}

#[test]
fn a_command_on_the_nodes_xcp_id_is_answered_on_its_response_id() {
    let mut node = front_node().with_xcp(Echo::default());
    let outcome = node.handle_frame(&xcp_command(NodeId::FRONT, &[0xff, 0x00]));
    assert_eq!(outcome, Ok(FrameOutcome::Xcp));
    let responses = sent_on(node.bus(), FrameId::XcpResponse(NodeId::FRONT));
    assert_eq!(responses, vec![vec![0xff, 0xff, 0x00]]);
    assert_eq!(node.counters().foreign_frames, 0);
}

#[test]
fn another_nodes_xcp_command_is_not_ours() {
    let mut node = front_node().with_xcp(Echo::default());
    let outcome = node.handle_frame(&xcp_command(NodeId::REAR, &[0xff, 0x00]));
    assert_eq!(outcome, Ok(FrameOutcome::NotForUs));
    assert!(node.bus().tx.is_empty());
    assert_eq!(node.counters().foreign_frames, 1);
}

#[test]
fn without_a_handler_a_command_is_taken_and_answered_with_nothing() {
    let mut node = front_node();
    let outcome = node.handle_frame(&xcp_command(NodeId::FRONT, &[0xff, 0x00]));
    assert_eq!(outcome, Ok(FrameOutcome::Xcp));
    assert!(node.bus().tx.is_empty());
    assert_eq!(node.counters().foreign_frames, 0);
}

#[test]
fn an_xcp_command_in_the_other_format_is_refused() {
    let mut node = front_node().with_xcp(Echo::default());
    let outcome = node.handle_frame_as(&xcp_command(NodeId::FRONT, &[0xff]), FrameFormat::Fd);
    assert_eq!(outcome, Ok(FrameOutcome::Dropped(DropReason::WrongFormat)));
    assert!(node.bus().tx.is_empty());
}

#[test]
fn every_answered_motion_and_every_tick_is_an_event_after_the_force() {
    let mut node = front_node().with_xcp(Echo::default());
    for step in 0..3 {
        node.handle_frame(&motion(step)).unwrap();
        node.tick().unwrap();
    }
    // A repeated Motion is not answered: no exchange event.
    node.handle_frame(&motion(2)).unwrap();
    use XcpEvent::{Exchange, Tick};
    assert_eq!(
        node.xcp().events,
        [Exchange, Tick, Exchange, Tick, Exchange, Tick]
    );
    let ids: Vec<u16> = node.bus().tx.iter().map(CanFrame::raw_id).collect();
    let (force, xcp) = (0x180, 0x280);
    assert_eq!(ids, [force, xcp, xcp, force, xcp, xcp, force, xcp, xcp]);
    let daq = sent_on(node.bus(), FrameId::XcpResponse(NodeId::FRONT));
    assert_eq!(
        daq[0],
        [0, 1],
        "the exchange event sees its own answer counted"
    );
}

#[test]
fn the_hook_leaves_the_exchange_bit_identical() {
    let mut plain = front_node();
    let mut hooked = front_node().with_xcp(Echo::default());
    for step in 0..50 {
        if step % 7 == 3 {
            hooked
                .handle_frame(&xcp_command(NodeId::FRONT, &[0xfc]))
                .unwrap();
        }
        let a = plain.handle_frame(&motion(step)).unwrap();
        let b = hooked.handle_frame(&motion(step)).unwrap();
        assert_eq!(a, b, "step {step}");
        plain.tick().unwrap();
        hooked.tick().unwrap();
    }
    let forces = |bus: &mut RecordingBus| sent_on(bus, FrameId::Force(NodeId::FRONT));
    assert_eq!(forces(plain.bus()), forces(hooked.bus()));
    assert_eq!(plain.state(), hooked.state());
}
