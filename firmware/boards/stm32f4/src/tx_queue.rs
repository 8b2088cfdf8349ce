//! A software transmit queue in front of bxCAN's three mailboxes. bxcan's `transmit` refuses
//! a frame unless it outranks every pending mailbox (it keeps same-id frames in order that
//! way), and the node drops a refused frame. A Force is pending for its ~111 us on the wire,
//! so a heartbeat or parameter ack requested in that time was lost (found by the board
//! emulator, `emu/tests/findings.rs`). Here a refused frame waits, in order, and goes to a
//! mailbox when one completes (the CAN1_TX interrupt calls [`QueuedCan::flush`]).

use bxcan::{Frame, Instance, OverrunError};

/// Frames that can wait for a mailbox (a heartbeat, an ack and a Force at most, in practice).
const DEPTH: usize = 4;

/// bxCAN with a transmit queue; the node's CAN interface.
pub struct QueuedCan<I: Instance> {
    can: bxcan::Can<I>,
    /// Waiting frames, oldest first, in `waiting[..len]`.
    waiting: [Option<Frame>; DEPTH],
    len: usize,
}

impl<I: Instance> QueuedCan<I> {
    /// Wraps an initialised bxCAN.
    pub fn new(can: bxcan::Can<I>) -> Self {
        Self {
            can,
            waiting: [None, None, None, None],
            len: 0,
        }
    }

    /// Moves waiting frames into mailboxes, oldest first, while bxcan accepts them, and clears
    /// the transmit interrupt. Called from CAN1_TX.
    pub fn flush(&mut self) {
        self.can.clear_tx_interrupt();
        while let Some(Some(frame)) = self.waiting.first() {
            if self.can.transmit(frame).is_err() {
                break;
            }
            self.waiting.rotate_left(1);
            if let Some(last) = self.waiting.last_mut() {
                *last = None;
            }
            self.len = self.len.saturating_sub(1);
        }
    }

    /// Puts a frame displaced from its mailbox at the head of the queue; hands it back when
    /// the queue is full.
    fn wait_first(&mut self, displaced: Frame) -> Option<Frame> {
        if self.len >= DEPTH {
            return Some(displaced);
        }
        self.waiting.rotate_right(1);
        if let Some(first) = self.waiting.first_mut() {
            *first = Some(displaced);
        }
        self.len += 1;
        None
    }

    fn same_id_waiting(&self, frame: &Frame) -> bool {
        self.waiting
            .iter()
            .flatten()
            .any(|waiting| waiting.id() == frame.id())
    }
}

impl<I: Instance> embedded_can::nb::Can for QueuedCan<I> {
    type Frame = Frame;
    type Error = OverrunError;

    /// Straight to a mailbox if bxcan accepts it (a Force outranks a waiting heartbeat) and
    /// no frame of its id waits; else into the queue (WouldBlock only when that is full).
    /// A lower-priority frame that bxcan takes out of its mailbox for this one (a DAQ packet
    /// for a Force, say) waits at the head of the queue, as the oldest; it is handed back
    /// only when the queue is full.
    fn transmit(&mut self, frame: &Frame) -> nb::Result<Option<Frame>, OverrunError> {
        if !self.same_id_waiting(frame) {
            if let Ok(status) = self.can.transmit(frame) {
                return Ok(status
                    .dequeued_frame()
                    .and_then(|d| self.wait_first(d.clone())));
            }
        }
        let slot = self
            .waiting
            .get_mut(self.len)
            .ok_or(nb::Error::WouldBlock)?;
        *slot = Some(frame.clone());
        self.len += 1;
        Ok(None)
    }

    fn receive(&mut self) -> nb::Result<Frame, OverrunError> {
        self.can.receive()
    }
}
