//! The engine against literal packets, over a memory whose gate accepts floats in [0, 100].

#![allow(clippy::unwrap_used, clippy::indexing_slicing, clippy::panic)]

use damper_protocol::frame::param::{ParamId, RejectReason};

use super::map::{parameter_address, Measurement};
use super::*;

#[derive(Debug, Default)]
struct Memory {
    params: [u32; ParamId::ALL.len()],
}

fn index(param: ParamId) -> usize {
    ParamId::ALL.iter().position(|p| *p == param).unwrap()
}

impl XcpMemory for Memory {
    fn read_parameter(&self, param: ParamId) -> u32 {
        self.params[index(param)]
    }
    fn read_measurement(&self, measurement: Measurement) -> u32 {
        0x1000 + measurement.address()
    }
    fn write_parameter(&mut self, param: ParamId, raw: u32) -> Result<(), RejectReason> {
        if param.is_read_only() {
            return Err(RejectReason::ReadOnly);
        }
        if !param.is_count() && !(0.0..=100.0).contains(&f32::from_bits(raw)) {
            return Err(RejectReason::OutOfRange);
        }
        self.params[index(param)] = raw;
        Ok(())
    }
}

fn connected(max: usize) -> (XcpSlave, Memory) {
    let mut slave = XcpSlave::new(max, "DamperNodeFront");
    let mut memory = Memory::default();
    assert!(slave.handle(&[0xFF, 0x00], &mut memory).is_some());
    (slave, memory)
}

fn send(slave: &mut XcpSlave, memory: &mut Memory, command: &[u8]) -> Vec<u8> {
    slave.handle(command, memory).unwrap().to_vec()
}

fn set_mta(address: u32) -> [u8; 8] {
    let a = address.to_le_bytes();
    [0xF6, 0, 0, 0, a[0], a[1], a[2], a[3]]
}

#[test]
fn silent_until_connect_then_connect_describes_the_slave() {
    let mut slave = XcpSlave::new(8, "DamperNodeFront");
    let mut memory = Memory::default();
    assert_eq!(slave.handle(&[0xFD], &mut memory), None);
    assert_eq!(slave.handle(&[], &mut memory), None);
    assert_eq!(
        send(&mut slave, &mut memory, &[0xFF, 0x00]),
        [0xFF, 0x05, 0x80, 0x08, 0x08, 0x00, 0x01, 0x01]
    );
    let (mut fd, mut memory) = connected(64);
    assert_eq!(
        send(&mut fd, &mut memory, &[0xFF, 0x00]),
        [0xFF, 0x05, 0x80, 0x40, 0x40, 0x00, 0x01, 0x01]
    );
}

#[test]
fn session_commands() {
    let (mut s, mut m) = connected(8);
    assert_eq!(send(&mut s, &mut m, &[0xFD]), [0xFF, 0, 0, 0, 0, 0]);
    assert_eq!(send(&mut s, &mut m, &[0xFC]), [0xFE, 0x00]);
    assert_eq!(
        send(&mut s, &mut m, &[0xFB]),
        [0xFF, 0, 0, 0, 0, 0, 0, 0x01]
    );
    assert_eq!(send(&mut s, &mut m, &[0xFF, 0x07]), [0xFE, 0x22]);
    assert_eq!(send(&mut s, &mut m, &[0xFF]), [0xFE, 0x21]);
    assert_eq!(send(&mut s, &mut m, &[0xC0]), [0xFE, 0x20]);
    assert_eq!(send(&mut s, &mut m, &[0xFE]), [0xFF]);
    assert!(!s.connected());
    assert_eq!(s.handle(&[0xFD], &mut m), None);
}

#[test]
fn get_id_points_the_mta_at_the_name() {
    let (mut s, mut m) = connected(8);
    assert_eq!(
        send(&mut s, &mut m, &[0xFA, 0x00]),
        [0xFF, 0, 0, 0, 15, 0, 0, 0]
    );
    assert_eq!(send(&mut s, &mut m, &[0xF5, 7]), b"\xFFDamperN");
    assert_eq!(send(&mut s, &mut m, &[0xF5, 7]), b"\xFFodeFron");
    assert_eq!(send(&mut s, &mut m, &[0xF5, 1]), b"\xFFt");
    assert_eq!(send(&mut s, &mut m, &[0xF5, 1]), [0xFE, 0x24]);
    assert_eq!(send(&mut s, &mut m, &[0xFA, 0x04]), [0xFE, 0x22]);
}

#[test]
fn upload_reads_words_little_endian_and_moves_the_mta() {
    let (mut s, mut m) = connected(8);
    m.params[1] = 2.5e6f32.to_bits();
    let relief = parameter_address(ParamId::ReliefPressurePa);
    assert_eq!(send(&mut s, &mut m, &set_mta(relief)), [0xFF]);
    let bits = 2.5e6f32.to_bits().to_le_bytes();
    assert_eq!(
        send(&mut s, &mut m, &[0xF5, 4]),
        [0xFF, bits[0], bits[1], bits[2], bits[3]]
    );
    // The next word: the tuning factor, 0.
    assert_eq!(send(&mut s, &mut m, &[0xF5, 4]), [0xFF, 0, 0, 0, 0]);
    assert_eq!(send(&mut s, &mut m, &[0xF5, 8]), [0xFE, 0x22]);
    assert_eq!(send(&mut s, &mut m, &[0xF5, 0]), [0xFE, 0x22]);
    let force = Measurement::ForceN.address();
    let a = force.to_le_bytes();
    let want = (0x1000 + force).to_le_bytes();
    assert_eq!(
        send(&mut s, &mut m, &[0xF4, 2, 0, 0, a[0], a[1], a[2], a[3]]),
        [0xFF, want[0], want[1]]
    );
    assert_eq!(send(&mut s, &mut m, &[0xF5, 2]), [0xFF, want[2], want[3]]);
    assert_eq!(
        send(&mut s, &mut m, &[0xF4, 2, 0, 1, a[0], a[1], a[2], a[3]]),
        [0xFE, 0x22]
    );
    assert_eq!(send(&mut s, &mut m, &set_mta(0x10)), [0xFF]);
    assert_eq!(send(&mut s, &mut m, &[0xF5, 1]), [0xFE, 0x24]);
}

#[test]
fn download_goes_through_the_gate_a_whole_word_at_a_time() {
    let (mut s, mut m) = connected(8);
    let relief = parameter_address(ParamId::ReliefPressurePa);
    let ok = 50.0f32.to_bits().to_le_bytes();
    let refused = 150.0f32.to_bits().to_le_bytes();
    send(&mut s, &mut m, &set_mta(relief));
    assert_eq!(
        send(
            &mut s,
            &mut m,
            &[0xF0, 4, refused[0], refused[1], refused[2], refused[3]]
        ),
        [0xFE, 0x22]
    );
    assert_eq!(m.params[1], 0);
    assert_eq!(
        send(&mut s, &mut m, &[0xF0, 4, ok[0], ok[1], ok[2], ok[3]]),
        [0xFF]
    );
    assert_eq!(m.params[1], 50.0f32.to_bits());
    // Half a word, a read-only word, a measurement, an unmapped address.
    send(&mut s, &mut m, &set_mta(relief));
    assert_eq!(send(&mut s, &mut m, &[0xF0, 2, 1, 2]), [0xFE, 0x24]);
    send(
        &mut s,
        &mut m,
        &set_mta(parameter_address(ParamId::ForceCapN)),
    );
    assert_eq!(send(&mut s, &mut m, &[0xF0, 4, 0, 0, 0, 0]), [0xFE, 0x23]);
    send(&mut s, &mut m, &set_mta(Measurement::ForceN.address()));
    assert_eq!(send(&mut s, &mut m, &[0xF0, 4, 0, 0, 0, 0]), [0xFE, 0x23]);
    send(&mut s, &mut m, &set_mta(0));
    assert_eq!(send(&mut s, &mut m, &[0xF0, 4, 0, 0, 0, 0]), [0xFE, 0x24]);
    // More data announced than carried, more than a classic frame holds.
    assert_eq!(send(&mut s, &mut m, &[0xF0, 4, 0, 0]), [0xFE, 0x21]);
    assert_eq!(
        send(&mut s, &mut m, &[0xF0, 7, 0, 0, 0, 0, 0, 0]),
        [0xFE, 0x22]
    );
}

#[test]
fn download_beyond_the_last_characteristic_writes_nothing() {
    let (mut s, mut m) = connected(64);
    let last = parameter_address(ParamId::ExchangePeriodUs);
    send(&mut s, &mut m, &set_mta(parameter_address(ParamId::Resync)));
    // Resync and the read-only exchange period are mapped, the third word is not.
    let mut command = vec![0xF0, 12];
    command.extend_from_slice(&[1; 12]);
    assert_eq!(send(&mut s, &mut m, &command), [0xFE, 0x24]);
    send(&mut s, &mut m, &set_mta(last + 4));
    assert_eq!(send(&mut s, &mut m, &[0xF0, 4, 1, 0, 0, 0]), [0xFE, 0x24]);
    assert_eq!(m.params, [0; 11]);
}

#[test]
fn build_checksum_is_the_byte_sum() {
    let (mut s, mut m) = connected(8);
    m.params[0] = 0x0102_0304;
    m.params[1] = 0xFF00_00FF;
    send(&mut s, &mut m, &set_mta(parameter_address(ParamId::Mode)));
    let sum: u32 = 1 + 2 + 3 + 4 + 0xFF + 0xFF;
    let b = sum.to_le_bytes();
    assert_eq!(
        send(&mut s, &mut m, &[0xF3, 0, 0, 0, 8, 0, 0, 0]),
        [0xFF, 0x03, 0, 0, b[0], b[1], b[2], b[3]]
    );
    send(&mut s, &mut m, &set_mta(parameter_address(ParamId::Mode)));
    assert_eq!(
        send(&mut s, &mut m, &[0xF3, 0, 0, 0, 0xFF, 0, 0, 0]),
        [0xFE, 0x24]
    );
    assert_eq!(
        send(&mut s, &mut m, &[0xF3, 0, 0, 0, 0, 0, 0, 0]),
        [0xFE, 0x22]
    );
}

fn configure_force_and_opening(s: &mut XcpSlave, m: &mut Memory, event: u8) {
    let force = Measurement::ForceN.address().to_le_bytes();
    let opening = Measurement::ValveOpening.address().to_le_bytes();
    for (command, response) in [
        (vec![0xD6], vec![0xFF]),
        (vec![0xD5, 0, 1, 0], vec![0xFF]),
        (vec![0xD4, 0, 0, 0, 1], vec![0xFF]),
        (vec![0xD3, 0, 0, 0, 0, 2], vec![0xFF]),
        (vec![0xE2, 0, 0, 0, 0, 0], vec![0xFF]),
        (
            vec![0xE1, 0xFF, 4, 0, force[0], force[1], force[2], force[3]],
            vec![0xFF],
        ),
        (
            vec![
                0xE1, 0xFF, 4, 0, opening[0], opening[1], opening[2], opening[3],
            ],
            vec![0xFF],
        ),
        (vec![0xE0, 0x00, 0, 0, event, 0, 1, 0], vec![0xFF]),
        (vec![0xDE, 0x02, 0, 0], vec![0xFF, 0x00]),
        (vec![0xDD, 0x01], vec![0xFF]),
    ] {
        assert_eq!(send(s, m, &command), response, "{command:02x?}");
    }
}

#[test]
fn a_daq_list_samples_its_event_only() {
    let (mut s, mut m) = connected(64);
    assert_eq!(
        send(&mut s, &mut m, &[0xDA]),
        [0xFF, 0x03, 4, 0, 2, 0, 0, 0]
    );
    configure_force_and_opening(&mut s, &mut m, 0);
    assert!(s.daq_running());
    assert_eq!(send(&mut s, &mut m, &[0xFD]), [0xFF, 0x40, 0, 0, 0, 0]);
    let mut sent = Vec::new();
    s.on_event(1, &m, |p| sent.push(p.to_vec()));
    assert!(sent.is_empty());
    s.on_event(0, &m, |p| sent.push(p.to_vec()));
    let force = (0x1000 + Measurement::ForceN.address()).to_le_bytes();
    let opening = (0x1000 + Measurement::ValveOpening.address()).to_le_bytes();
    let mut want = vec![0x00];
    want.extend_from_slice(&force);
    want.extend_from_slice(&opening);
    assert_eq!(sent, vec![want]);
}

#[test]
fn an_odt_larger_than_a_dto_is_refused() {
    let (mut s, mut m) = connected(8);
    let a = Measurement::ForceN.address().to_le_bytes();
    for command in [
        vec![0xD6],
        vec![0xD5, 0, 1, 0],
        vec![0xD4, 0, 0, 0, 1],
        vec![0xD3, 0, 0, 0, 0, 2],
        vec![0xE2, 0, 0, 0, 0, 0],
        vec![0xE1, 0xFF, 4, 0, a[0], a[1], a[2], a[3]],
    ] {
        assert_eq!(send(&mut s, &mut m, &command), [0xFF]);
    }
    assert_eq!(
        send(&mut s, &mut m, &[0xE1, 0xFF, 4, 0, a[0], a[1], a[2], a[3]]),
        [0xFE, 0x2A]
    );
    assert_eq!(
        send(&mut s, &mut m, &[0xE1, 0xFF, 3, 0, a[0], a[1], a[2], a[3]]),
        [0xFF]
    );
}

#[test]
fn daq_allocation_keeps_its_order_and_its_bounds() {
    let (mut s, mut m) = connected(8);
    assert_eq!(send(&mut s, &mut m, &[0xD4, 0, 0, 0, 1]), [0xFE, 0x29]);
    assert_eq!(send(&mut s, &mut m, &[0xD5, 0, 5, 0]), [0xFE, 0x30]);
    assert_eq!(send(&mut s, &mut m, &[0xD5, 0, 2, 0]), [0xFF]);
    assert_eq!(send(&mut s, &mut m, &[0xD5, 0, 2, 0]), [0xFE, 0x29]);
    assert_eq!(send(&mut s, &mut m, &[0xD3, 0, 0, 0, 0, 1]), [0xFE, 0x29]);
    assert_eq!(send(&mut s, &mut m, &[0xD4, 0, 2, 0, 1]), [0xFE, 0x22]);
    assert_eq!(send(&mut s, &mut m, &[0xD4, 0, 1, 0, 17]), [0xFE, 0x30]);
    assert_eq!(send(&mut s, &mut m, &[0xD4, 0, 1, 0, 3]), [0xFF]);
    assert_eq!(send(&mut s, &mut m, &[0xD4, 0, 0, 0, 1]), [0xFE, 0x29]);
    assert_eq!(send(&mut s, &mut m, &[0xD3, 0, 1, 0, 3, 1]), [0xFE, 0x22]);
    assert_eq!(send(&mut s, &mut m, &[0xD3, 0, 1, 0, 0, 65]), [0xFE, 0x30]);
    assert_eq!(send(&mut s, &mut m, &[0xD3, 0, 1, 0, 1, 2]), [0xFF]);
    assert_eq!(send(&mut s, &mut m, &[0xD3, 0, 1, 0, 0, 2]), [0xFE, 0x29]);
    // List 1 has its first ODT at absolute number 0: list 0 has none.
    assert_eq!(send(&mut s, &mut m, &[0xDE, 0x01, 1, 0]), [0xFE, 0x2A]);
    assert_eq!(send(&mut s, &mut m, &[0xD6]), [0xFF]);
    assert_eq!(send(&mut s, &mut m, &[0xD5, 0, 4, 0]), [0xFF]);
}

#[test]
fn disconnect_mid_daq_stops_and_frees_it() {
    let (mut s, mut m) = connected(8);
    configure_force_and_opening_short(&mut s, &mut m);
    assert!(s.daq_running());
    assert_eq!(send(&mut s, &mut m, &[0xFE]), [0xFF]);
    assert!(!s.daq_running());
    let mut sent = 0;
    s.on_event(0, &m, |_| sent += 1);
    assert_eq!(sent, 0);
    send(&mut s, &mut m, &[0xFF, 0]);
    s.on_event(0, &m, |_| sent += 1);
    assert_eq!(sent, 0);
    assert_eq!(send(&mut s, &mut m, &[0xDE, 0x01, 0, 0]), [0xFE, 0x22]);
}

fn configure_force_and_opening_short(s: &mut XcpSlave, m: &mut Memory) {
    let a = Measurement::ForceN.address().to_le_bytes();
    for command in [
        vec![0xD6],
        vec![0xD5, 0, 1, 0],
        vec![0xD4, 0, 0, 0, 1],
        vec![0xD3, 0, 0, 0, 0, 1],
        vec![0xE2, 0, 0, 0, 0, 0],
        vec![0xE1, 0xFF, 4, 0, a[0], a[1], a[2], a[3]],
        vec![0xE0, 0x00, 0, 0, 0, 0, 2, 0],
    ] {
        assert_eq!(send(s, m, &command), [0xFF], "{command:02x?}");
    }
    assert_eq!(send(s, m, &[0xDE, 0x01, 0, 0]), [0xFF, 0x00]);
}

#[test]
fn the_prescaler_skips_events() {
    let (mut s, mut m) = connected(8);
    configure_force_and_opening_short(&mut s, &mut m);
    let mut sent = Vec::new();
    for _ in 0..6 {
        s.on_event(0, &m, |p| sent.push(p.to_vec()));
    }
    let force = (0x1000 + Measurement::ForceN.address()).to_le_bytes();
    let want = vec![0x00, force[0], force[1], force[2], force[3]];
    assert_eq!(sent, vec![want.clone(), want.clone(), want]);
}
