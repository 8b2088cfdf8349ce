//! Negative checks: faulty boards that the emulator's checks must catch. Each check is run on
//! the fault and must fail there (and pass on the shipped board, in the other tests).

mod common;

use common::*;
use stm32f4_emu::bxcan::Frame;
use stm32f4_emu::events::Event;

/// The closed-loop check: every Motion answered, nothing overrun.
fn check_answers(run: &Run, motions: usize) -> Result<(), String> {
    let forces = run.sent.iter().filter(|(_, f)| f.id == 0x180).count();
    let overruns = run.log.fifo_overruns;
    if forces == motions && overruns == 0 {
        Ok(())
    } else {
        Err(format!("{forces} Force frames for {motions} Motion frames, {overruns} FIFO overruns, {} IWDG resets", run.log.iwdg_resets))
    }
}

/// The filter check: no frame on a foreign id reached the FIFO.
fn check_filters(run: &Run) -> Result<(), String> {
    match run.log.foreign_passed() {
        0 => Ok(()),
        n => Err(format!("{n} frames on foreign ids passed the filters")),
    }
}

#[test]
fn a_500_kbit_board_does_not_join_a_1_mbit_bus() {
    let schedule = host_frames(5, 50, false);
    let run = run_board(
        &board_elf("node0-500k"),
        1_000_000,
        schedule.clone(),
        ms(60),
        None,
    );
    assert!(
        !run.events
            .iter()
            .any(|(_, e)| matches!(e, Event::CanSync(_))),
        "never synchronises"
    );
    assert!(run.sent.is_empty(), "sends nothing: {:?}", run.sent.first());
    assert_eq!(run.log.passed_filters(), 0, "receives nothing");
    let failed = check_answers(&run, 50).expect_err("the closed-loop check fails");
    eprintln!("500 kbit/s board on a 1 Mbit/s bus: {failed}");
    // The same board on a bus of its own rate joins and answers.
    let own_rate = run_board(&board_elf("node0-500k"), 500_000, schedule, ms(60), None);
    assert!(own_rate
        .events
        .iter()
        .any(|(_, e)| *e == Event::CanSync(500_000)));
    check_answers(&own_rate, 50).expect("answers at its own rate");
}

#[test]
fn a_filter_that_passes_a_foreign_id_is_caught() {
    let mut incoming = host_frames(5, 50, false);
    // Node 1's Motion frames on the same bus, between node 0's.
    incoming.extend((0..50).map(|i| (ms(5 + i) + ms(1) / 2, Frame::standard(0x101, &[0; 8]))));
    incoming.sort_by_key(|(at, _)| *at);
    let faulty = run_board(
        &board_elf("fault-foreign-filter"),
        1_000_000,
        incoming.clone(),
        ms(60),
        None,
    );
    let failed = check_filters(&faulty).expect_err("the filter check fails on the fault");
    eprintln!("fault-foreign-filter: {failed}");
    let shipped = run_board(&board_elf("node0-1M"), 1_000_000, incoming, ms(60), None);
    check_filters(&shipped).expect("the shipped filter passes only node 0's ids");
}

#[test]
fn a_handler_that_never_releases_its_fifo_is_caught() {
    let schedule = host_frames(5, 50, false);
    let faulty = run_board(
        &board_elf("fault-no-fifo-release"),
        1_000_000,
        schedule.clone(),
        ms(60),
        None,
    );
    let failed = check_answers(&faulty, 50).expect_err("the closed-loop check fails on the fault");
    eprintln!("fault-no-fifo-release: {failed}");
    assert!(faulty.log.fifo_overruns > 0);
    let shipped = run_board(&board_elf("node0-1M"), 1_000_000, schedule, ms(60), None);
    check_answers(&shipped, 50).expect("the shipped board answers every Motion");
}
