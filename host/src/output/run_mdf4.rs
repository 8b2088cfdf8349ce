//! `run.mf4`: a half-car run's records in one ASAM MDF 4.1 file, for CANape, INCA and
//! asammdf. Each damper's time series is a channel group named after its CSV
//! (`half-round-sequential`), whose channels are the CSV's columns with their units, the time
//! its master; a bus run's `traffic.log` is a bus logging group (`CAN_DataFrame` channels as
//! ASAM MDF bus logging defines them: bus channel, id, IDE, DLC, data length, data bytes,
//! direction, EDL, BRS, ESI), its time the log's stamps less the first one.
//!
//! The file is made after the runs from the run's own CSVs and `traffic.log`, so its values
//! are the CSV's (each CSV field parses back to the f64 the run computed, its time to the
//! CSV's microseconds) and its frames the log's, and nothing is added to the exchange loop.

use std::path::{Path, PathBuf};

use damper_protocol::FrameId;

use super::html::{MAX_LOG_LINE_BYTES, TRAFFIC_LOG_INPUT};
use super::mdf4::{Channel, ChannelValue, FileHeader, Group, Mdf4Writer};
use super::output_dir::OutputDir;
use super::run_check::CSV_INPUT;
use crate::coupling::bus::{candump, BusFrame};
use crate::files::input::open_input;
use crate::files::output::WriteError;

/// The file's name in a run directory.
pub const MDF4_FILE: &str = "run.mf4";

/// The texts of a relief-valve flag's values.
const RELIEF_STATES: &[(u64, &str)] = &[(0, "closed"), (1, "open")];

/// The texts of a frame's direction, as the host saw it.
const DIRECTION_STATES: &[(u64, &str)] = &[(0, "Rx"), (1, "Tx")];

/// A time series CSV of the run: its group's name (the CSV's stem) and its path.
#[derive(Debug, Clone, Copy)]
pub struct TraceCsv<'a> {
    /// Group name, e.g. `half-round-sequential`.
    pub name: &'a str,
    /// The CSV.
    pub path: &'a Path,
}

/// The bus traffic of a run: its candump log and the interface it was on.
#[derive(Debug, Clone, Copy)]
pub struct TrafficLog<'a> {
    /// The log.
    pub path: &'a Path,
    /// The interface (`vcan0`, `can0`, `loopback`).
    pub interface: &'a str,
    /// Whether the bus is the in-process test double.
    pub simulated: bool,
}

/// Writes `run.mf4` into `output`: a group per trace CSV and, if given, the bus traffic;
/// `comment` says what the run was. The file's path.
pub fn write_run_mdf4(
    output: &mut OutputDir,
    traces: &[TraceCsv<'_>],
    traffic: Option<TrafficLog<'_>>,
    comment: &str,
) -> Result<PathBuf, WriteError> {
    let path = output.file(MDF4_FILE)?;
    let header = FileHeader {
        tool: "damper-host",
        version: env!("CARGO_PKG_VERSION"),
        comment: comment.to_string(),
        start_ns: output.started_unix_s().saturating_mul(1_000_000_000),
    };
    let mut mdf = Mdf4Writer::create(&path, &header)?;
    for trace in traces {
        write_trace(&mut mdf, trace)?;
    }
    if let Some(traffic) = traffic {
        write_traffic(&mut mdf, &traffic)?;
    }
    mdf.finish()?;
    Ok(path)
}

/// The unit of a trace column, read off its name's suffix (the CSV's naming rule:
/// `heave_accel_m_s2`, `front_damper_force_n`); `None` for a column of no known unit.
pub fn column_unit(column: &str) -> Option<&'static str> {
    const SUFFIXES: [(&str, &str); 6] = [
        ("_m_s2", "m/s^2"),
        ("_m_s", "m/s"),
        ("_rad", "rad"),
        ("_m", "m"),
        ("_n", "N"),
        ("_s", "s"),
    ];
    SUFFIXES
        .iter()
        .find(|(suffix, _)| column.ends_with(suffix))
        .map(|&(_, unit)| unit)
}

/// Whether a trace column is a 0/1 relief-valve flag.
fn is_flag(column: &str) -> bool {
    column.ends_with("_relief_open")
}

/// The group of a trace CSV with `header`: the first column the master, then one channel
/// per column.
fn trace_group(name: &str, header: &[String]) -> Result<Group, String> {
    let (master, columns) = header.split_first().ok_or("no header")?;
    if master != "time_s" {
        return Err(format!("the first column is '{master}', not time_s"));
    }
    let channels = columns
        .iter()
        .map(|column| {
            let value = if is_flag(column) {
                ChannelValue::U8 {
                    states: RELIEF_STATES,
                }
            } else {
                ChannelValue::F64
            };
            let unit = match (&value, column_unit(column)) {
                (ChannelValue::U8 { .. }, _) => "",
                (_, Some(unit)) => unit,
                (_, None) => return Err(format!("column '{column}' has no known unit")),
            };
            Ok(Channel {
                name: column.clone(),
                unit,
                comment: String::new(),
                value,
            })
        })
        .collect::<Result<Vec<_>, String>>()?;
    Ok(Group {
        name: name.to_string(),
        comment: format!("the time series of {name}.csv, one record per exchange"),
        master: "time_s",
        channels,
        can_bus: None,
    })
}

/// One CSV record as an MDF record of `group`.
fn trace_record(
    group: &Group,
    fields: &csv::StringRecord,
    record: &mut Vec<u8>,
) -> Result<(), String> {
    record.clear();
    let mut fields = fields.iter();
    let time: f64 = parse_field(fields.next(), "time_s")?;
    record.extend_from_slice(&time.to_le_bytes());
    for channel in &group.channels {
        let field = fields.next();
        match channel.value {
            ChannelValue::U8 { .. } => record.push(parse_field(field, &channel.name)?),
            _ => record.extend_from_slice(&parse_field::<f64>(field, &channel.name)?.to_le_bytes()),
        }
    }
    Ok(())
}

fn parse_field<T: std::str::FromStr>(field: Option<&str>, column: &str) -> Result<T, String> {
    let text = field.ok_or_else(|| format!("no {column} field"))?;
    text.parse()
        .map_err(|_| format!("{column} field '{text}' does not parse"))
}

/// The group of one trace CSV, its rows streamed from the file.
fn write_trace(mdf: &mut Mdf4Writer, trace: &TraceCsv<'_>) -> Result<(), WriteError> {
    let fail = |e: String| WriteError::at(trace.path, format!("not turned into MDF4: {e}"));
    let file = open_input(trace.path, CSV_INPUT).map_err(|e| fail(e.to_string()))?;
    let mut csv = csv::Reader::from_reader(std::io::BufReader::new(file.into_file()));
    let header: Vec<String> = csv
        .headers()
        .map_err(|e| fail(e.to_string()))?
        .iter()
        .map(str::to_string)
        .collect();
    let group = trace_group(trace.name, &header).map_err(fail)?;
    mdf.begin_group(&group)?;
    let mut record = Vec::with_capacity(group.record_bytes() as usize);
    let mut fields = csv::StringRecord::new();
    let mut row = 1u64;
    while csv
        .read_record(&mut fields)
        .map_err(|e| fail(e.to_string()))?
    {
        row += 1;
        trace_record(&group, &fields, &mut record).map_err(|e| fail(format!("line {row}: {e}")))?;
        mdf.record(&record)?;
    }
    mdf.end_group()
}

/// Bytes of the data field of a bus logging group: a classic frame's 8, an FD frame's 64.
fn data_field_bytes(fd: bool) -> u32 {
    if fd {
        64
    } else {
        8
    }
}

/// The bus logging group of a log whose frames are FD (`fd`) or classic.
fn traffic_group(traffic: &TrafficLog<'_>, fd: bool) -> Group {
    let member = |name: &str, unit: &'static str, comment: &str, value: ChannelValue| Channel {
        name: format!("CAN_DataFrame.{name}"),
        unit,
        comment: comment.to_string(),
        value,
    };
    let flag = || ChannelValue::U8 { states: &[] };
    let frame = Channel {
        name: "CAN_DataFrame".into(),
        unit: "",
        comment: "a CAN data frame (ASAM MDF bus logging)".into(),
        value: ChannelValue::Structure(vec![
            member(
                "BusChannel",
                "",
                "bus channel (1: the run's interface)",
                flag(),
            ),
            member("ID", "", "11-bit identifier", ChannelValue::U32),
            member("IDE", "", "extended identifier (never)", flag()),
            member("DLC", "", "data length code", flag()),
            member("DataLength", "byte", "bytes of data", flag()),
            member(
                "DataBytes",
                "",
                "the payload, zero past DataLength",
                ChannelValue::Bytes(data_field_bytes(fd)),
            ),
            member(
                "Dir",
                "",
                "direction from the host: Tx (Motion, parameter request) or Rx",
                ChannelValue::U8 {
                    states: DIRECTION_STATES,
                },
            ),
            member("EDL", "", "CAN FD frame", flag()),
            member("BRS", "", "bit-rate switch", flag()),
            member("ESI", "", "error state indicator", flag()),
        ]),
    };
    Group {
        name: format!("CAN bus {}", traffic.interface),
        comment: "every frame of traffic.log; time: its stamps less the first one".into(),
        master: "Timestamp",
        channels: vec![frame],
        can_bus: Some((traffic.interface.to_string(), traffic.simulated)),
    }
}

/// The data length code of an FD frame of `length` bytes (a classic frame's is its length).
fn fd_dlc(length: usize) -> u8 {
    const LENGTHS: [usize; 7] = [12, 16, 20, 24, 32, 48, 64];
    if length <= 8 {
        return length as u8;
    }
    LENGTHS
        .iter()
        .position(|&l| length <= l)
        .map_or(15, |i| 9 + i as u8)
}

/// Whether the host sent a frame of this id (else it received it).
fn sent_by_host(id: u16) -> bool {
    matches!(
        FrameId::from_raw(id),
        Some(FrameId::Motion(_) | FrameId::ParamRequest(_) | FrameId::XcpCommand(_))
    )
}

/// One frame as a record of the bus logging group.
fn traffic_record(time_s: f64, frame: &BusFrame, data_bytes: u32, record: &mut Vec<u8>) {
    let bytes = frame.bytes();
    let fd = frame.is_fd();
    record.clear();
    record.extend_from_slice(&time_s.to_le_bytes());
    record.push(1);
    record.extend_from_slice(&u32::from(frame.raw_id()).to_le_bytes());
    record.push(0);
    record.push(if fd {
        fd_dlc(bytes.len())
    } else {
        bytes.len() as u8
    });
    record.push(bytes.len() as u8);
    let start = record.len();
    record.extend_from_slice(bytes);
    record.resize(start + data_bytes as usize, 0);
    record.push(u8::from(sent_by_host(frame.raw_id())));
    record.extend_from_slice(&[u8::from(fd), u8::from(fd), 0]);
}

/// The frames of `traffic`'s log, each with its stamp [s], or the first line that is not one.
fn read_frames(path: &Path) -> Result<Vec<(f64, BusFrame)>, String> {
    let lines = open_input(path, TRAFFIC_LOG_INPUT).map_err(|e| e.to_string())?;
    let mut frames = Vec::new();
    for (number, line) in lines.lines(MAX_LOG_LINE_BYTES).enumerate() {
        let line = line.map_err(|e| e.to_string())?;
        let (time_s, _, frame) = candump::parse_line(&line.text)
            .ok_or_else(|| format!("line {} is not a candump log line", number + 1))?;
        frames.push((time_s, frame));
    }
    Ok(frames)
}

/// The bus logging group of the run's traffic log.
fn write_traffic(mdf: &mut Mdf4Writer, traffic: &TrafficLog<'_>) -> Result<(), WriteError> {
    let frames = read_frames(traffic.path)
        .map_err(|e| WriteError::at(traffic.path, format!("not turned into MDF4: {e}")))?;
    let fd = frames.iter().any(|(_, frame)| frame.is_fd());
    let group = traffic_group(traffic, fd);
    mdf.begin_group(&group)?;
    let first_s = frames.first().map_or(0.0, |&(t, _)| t);
    let mut record = Vec::with_capacity(group.record_bytes() as usize);
    for (time_s, frame) in &frames {
        traffic_record(time_s - first_s, frame, data_field_bytes(fd), &mut record);
        mdf.record(&record)?;
    }
    mdf.end_group()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{HalfCar, Plant};
    use crate::output::trace::Trace;

    #[test]
    fn every_trace_column_has_a_unit_or_is_a_flag() {
        let header = Trace::<2>::new(HalfCar::STRUT_NAMES).header();
        let group = trace_group("x", &header).unwrap();
        assert_eq!(group.channels.len(), header.len() - 1);
        assert_eq!(column_unit("heave_accel_m_s2"), Some("m/s^2"));
        assert_eq!(column_unit("front_relative_velocity_m_s"), Some("m/s"));
        assert_eq!(column_unit("front_damper_force_n"), Some("N"));
        assert!(trace_group("x", &["time_s".into(), "mystery".into()]).is_err());
    }

    #[test]
    fn fd_lengths_have_their_data_length_codes() {
        let codes: Vec<u8> = [0, 8, 12, 16, 20, 24, 32, 48, 64].map(fd_dlc).to_vec();
        assert_eq!(codes, [0, 8, 9, 10, 11, 12, 13, 14, 15]);
    }

    #[test]
    fn a_frame_record_has_the_groups_record_length() {
        let traffic = TrafficLog {
            path: Path::new("traffic.log"),
            interface: "vcan0",
            simulated: false,
        };
        for fd in [false, true] {
            let group = traffic_group(&traffic, fd);
            let frame = if fd {
                BusFrame::new_fd(0x180, &[7; 24]).unwrap()
            } else {
                BusFrame::new_standard(0x100, &[7; 8]).unwrap()
            };
            let mut record = Vec::new();
            traffic_record(0.5, &frame, data_field_bytes(fd), &mut record);
            assert_eq!(record.len(), group.record_bytes() as usize);
        }
    }
}
