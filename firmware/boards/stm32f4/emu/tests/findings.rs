//! What the emulator found in the board code, kept as regression tests.
//!
//! bxcan's `transmit` accepts a frame only if it outranks every pending mailbox (it keeps
//! same-id frames in order that way), and the node's `transmit` drops a refused frame. A Force
//! spends its 111 bit times on the wire after its request, so a heartbeat (0x700), a parameter
//! ack (0x580) or a second Force requested within that time was lost: in the closed loop below
//! (the tick 12.5 us after each whole millisecond, the Motions on the millisecond, their Force
//! on the wire from 6 to 117 us) every heartbeat was, 0 of 10. The board now queues a refused
//! frame and sends it from CAN1_TX when a mailbox completes (`src/tx_queue.rs`).

mod common;

use common::*;

fn heartbeats(run: &Run) -> usize {
    run.sent.iter().filter(|(_, f)| f.id == 0x700).count()
}

#[test]
fn heartbeats_requested_while_a_force_is_on_the_wire_are_sent_after_it() {
    let elf = board_elf("node0-1M");
    let idle = run_board(&elf, 1_000_000, vec![], ms(1017), None);
    assert_eq!(
        heartbeats(&idle),
        10,
        "an idle board sends one every 100 ms"
    );
    let closed_loop = run_board(&elf, 1_000_000, motion_schedule(5, 1010), ms(1017), None);
    assert_eq!(closed_loop.log.force_frames_sent, 1000);
    assert_eq!(heartbeats(&closed_loop), 10, "none lost in the closed loop");
}
