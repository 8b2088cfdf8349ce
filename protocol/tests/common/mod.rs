//! What the DBC agreement tests share (`dbc_agrees_with_codec.rs` for the classic frame set,
//! `fd_dbc_agrees_with_codec.rs` for the FD one): a DBC of this package parsed by `can-dbc`,
//! a frame's signals decoded by the DBC's own bit positions, scale and offset (not by the
//! codec), and the small conversions both use. How a decoded value is compared with the
//! codec's stays with each test (the classic scalings to a tolerance, FD bit for bit).

use std::collections::HashMap;

use can_dbc::{ByteOrder, MessageId, MultiplexIndicator, SignalExtendedValueType, ValueType, DBC};
use damper_protocol::NodeId;

/// The DBC file `name` of this package (`damper.dbc`, `damper_fd.dbc`), parsed; panics, with
/// the text where the parser stopped, if it does not parse.
pub fn parse(name: &str) -> DBC {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(name);
    let text = std::fs::read_to_string(path).unwrap();
    match DBC::try_from(text.as_str()) {
        Ok(dbc) => dbc,
        Err(can_dbc::Error::Incomplete(_, rest)) => panic!(
            "{name}: cannot parse from: {}",
            &rest[..rest.len().min(200)]
        ),
        Err(_) => panic!("{name} does not parse"),
    }
}

/// `size` bits of `payload` from bit `start` (little-endian bit numbering, as the DBC's `@1`).
fn raw_bits(payload: &[u8], start: u64, size: u64) -> u64 {
    (0..size).fold(0u64, |acc, i| {
        let bit = start + i;
        let set = (payload[(bit / 8) as usize] >> (bit % 8)) & 1;
        acc | (u64::from(set) << i)
    })
}

/// Every signal of the frame with this id that is present in `payload` (multiplexed signals
/// only under their multiplexer value), as physical values by the DBC's definitions: raw bits,
/// as f32 where the DBC says so (`SIG_VALTYPE_`), else as a signed or unsigned integer, then
/// times the factor plus the offset. Panics unless the DBC has the message, its length is the
/// payload's and every signal of it is little-endian.
pub fn decode(dbc: &DBC, id: u16, payload: &[u8]) -> HashMap<String, f64> {
    let message = dbc
        .messages()
        .iter()
        .find(|m| *m.message_id() == MessageId::Standard(id))
        .unwrap_or_else(|| panic!("no message 0x{id:03X} in the DBC"));
    assert_eq!(*message.message_size() as usize, payload.len());
    let mux = message
        .signals()
        .iter()
        .find(|s| *s.multiplexer_indicator() == MultiplexIndicator::Multiplexor)
        .map(|s| raw_bits(payload, s.start_bit, s.signal_size));
    let mut values = HashMap::new();
    for signal in message.signals() {
        assert_eq!(
            *signal.byte_order(),
            ByteOrder::LittleEndian,
            "{}",
            signal.name()
        );
        if let MultiplexIndicator::MultiplexedSignal(value) = signal.multiplexer_indicator() {
            if Some(*value) != mux {
                continue;
            }
        }
        let r = raw_bits(payload, signal.start_bit, signal.signal_size);
        let is_float = matches!(
            dbc.extended_value_type_for_signal(*message.message_id(), signal.name()),
            Some(SignalExtendedValueType::IEEEfloat32Bit)
        );
        let value = if is_float {
            f64::from(f32::from_bits(r as u32))
        } else if *signal.value_type() == ValueType::Signed {
            let shift = 64 - signal.signal_size;
            (((r << shift) as i64) >> shift) as f64
        } else {
            r as f64
        };
        values.insert(signal.name().clone(), value * signal.factor + signal.offset);
    }
    values
}

/// The value of signal `name` among `values` (as `decode` returns them); panics if it is
/// missing.
pub fn signal(values: &HashMap<String, f64>, name: &str) -> f64 {
    *values
        .get(name)
        .unwrap_or_else(|| panic!("signal {name} missing"))
}

/// A flag as the DBC decodes it: 1 for true, 0 for false.
pub fn flag(b: bool) -> f64 {
    f64::from(u8::from(b))
}

/// The node with this index (0 front, 1 rear).
pub fn node(index: u8) -> NodeId {
    NodeId::new(index).unwrap()
}
