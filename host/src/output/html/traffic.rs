//! The bus traffic of a run's candump log, per frame: the DBC's message name, the frame set,
//! the count and the rate over the time the log spans.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use damper_protocol::FrameId;

use super::{escape_html, read_if_listed, significant, HtmlError};
use super::{MAX_LOG_LINE_BYTES, TRAFFIC_LOG_INPUT};
use crate::coupling::bus::candump;

/// The frames of one identifier and format in the log.
#[derive(Debug, Default)]
struct Tally {
    frames: u64,
    first_s: f64,
    last_s: f64,
}

/// The DBC message name of the frame `raw` (`Motion_0`, `ForceFd_1`, ...), or what it is if
/// the DBCs have no such frame.
fn frame_name(raw: u16, fd: bool) -> String {
    match FrameId::from_raw(raw) {
        Some(id) => format!("{}_{}", id.dbc_base_name(fd), id.node().value()),
        None => "not a frame of the damper protocol".to_string(),
    }
}

/// A summary of the candump log at `log`, read line by line (nothing if there is no log).
pub fn traffic_section(log: &Path, files: &[PathBuf]) -> Result<String, HtmlError> {
    let Some(file) = read_if_listed(log, files, TRAFFIC_LOG_INPUT)? else {
        return Ok(String::new());
    };
    let mut tallies: BTreeMap<(u16, bool), Tally> = BTreeMap::new();
    let (mut first, mut last, mut bad) = (f64::INFINITY, f64::NEG_INFINITY, 0u64);
    for line in file.lines(MAX_LOG_LINE_BYTES) {
        let line = line.map_err(|source| HtmlError::Read {
            path: log.to_path_buf(),
            source,
        })?;
        let Some((t, _, frame)) = candump::parse_line(&line.text) else {
            bad += 1;
            continue;
        };
        let tally = tallies
            .entry((frame.raw_id(), frame.is_fd()))
            .or_insert(Tally {
                frames: 0,
                first_s: t,
                last_s: t,
            });
        tally.frames += 1;
        tally.first_s = tally.first_s.min(t);
        tally.last_s = tally.last_s.max(t);
        first = first.min(t);
        last = last.max(t);
    }
    let span_s = (last - first).max(0.0);
    let mut html = String::from(
        "<h2>Bus traffic (traffic.log)</h2><div class=\"scroll\"><table id=\"traffic\"><tr>\
         <th>id</th><th class=\"l\">frame (DBC name)</th><th class=\"l\">set</th><th>frames</th>\
         <th>rate over the log [frames/s]</th><th>first [s]</th><th>last [s]</th></tr>",
    );
    for ((id, fd), tally) in &tallies {
        let rate = if span_s > 0.0 {
            significant(tally.frames as f64 / span_s)
        } else {
            "-".to_string()
        };
        let _ = write!(
            html,
            "<tr><td>0x{id:03X}</td><td class=\"l\">{}</td><td class=\"l\">{}</td><td>{}</td>\
             <td>{rate}</td><td>{:.3}</td><td>{:.3}</td></tr>",
            escape_html(&frame_name(*id, *fd)),
            if *fd { "CAN FD" } else { "classic" },
            tally.frames,
            tally.first_s,
            tally.last_s
        );
    }
    let total: u64 = tallies.values().map(|t| t.frames).sum();
    let _ = write!(
        html,
        "</table></div><p>{total} frames over {span_s:.3} s of the log's timestamps; {bad} \
         unreadable lines. Names as in protocol/damper.dbc and protocol/damper_fd.dbc.</p>"
    );
    Ok(html)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_named_as_in_the_dbcs() {
        assert_eq!(frame_name(0x100, false), "Motion_0");
        assert_eq!(frame_name(0x181, true), "ForceFd_1");
        assert_eq!(frame_name(0x701, false), "Heartbeat_1");
        assert_eq!(
            frame_name(0x0ff, false),
            "not a frame of the damper protocol"
        );
    }
}
