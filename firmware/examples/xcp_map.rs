//! Prints the XCP memory map as JSON, straight from the firmware's tables: every settable
//! parameter (address, type, unit, the gate's limits), every measurement, the DAQ events.
//! `bench/check_a2l.py` holds the A2L that `damper-host a2l` writes against it.

use damper_firmware::node::limits;
use damper_firmware::xcp::daq::EVENT_CHANNELS;
use damper_firmware::xcp::map::{parameter_address, parameter_name, parameter_unit, Measurement};
use damper_protocol::frame::param::ParamId;

fn entry(name: &str, address: u32, count: bool, unit: &str, limits: Option<(f32, f32)>) -> String {
    let limits = limits.map_or("null".to_owned(), |(lower, upper)| {
        format!("[{lower:e}, {upper:e}]")
    });
    format!(
        "{{\"name\": \"{name}\", \"address\": {address}, \"count\": {count}, \"unit\": \"{unit}\", \"limits\": {limits}}}"
    )
}

fn main() {
    let characteristics: Vec<String> = ParamId::ALL
        .into_iter()
        .filter_map(|p| {
            let l = limits(p)?;
            Some(entry(
                parameter_name(p),
                parameter_address(p),
                p.is_count(),
                parameter_unit(p),
                Some((l.lower, l.upper)),
            ))
        })
        .collect();
    let measurements: Vec<String> = Measurement::ALL
        .into_iter()
        .map(|m| entry(m.name(), m.address(), m.is_count(), m.unit(), None))
        .chain(
            ParamId::ALL
                .into_iter()
                .filter(|p| p.is_read_only())
                .map(|p| {
                    entry(
                        parameter_name(p),
                        parameter_address(p),
                        p.is_count(),
                        parameter_unit(p),
                        None,
                    )
                }),
        )
        .collect();
    let events: Vec<String> = EVENT_CHANNELS.iter().map(|e| format!("\"{e}\"")).collect();
    println!(
        "{{\"characteristics\": [{}], \"measurements\": [{}], \"events\": [{}]}}",
        characteristics.join(", "),
        measurements.join(", "),
        events.join(", ")
    );
}
