//! A small ASAM MDF 4.1 writer (the format CANape, INCA and asammdf exchange measurements in):
//! one job, a sorted file of channel groups, each its own data group with one data block of
//! fixed-length records. Blocks: ID, HD, FH, MD, DG, CG, CN, CC (value to text), SI, TX, DT;
//! little-endian; no compression, no record ids, no invalidation bits. A group's records are
//! streamed into its data block, whose length and the group's record count are written in
//! place when the group ends, so memory stays flat however many records a group has.
//!
//! The file is created new through [`crate::files::output::create_new`] (never through a
//! symbolic link). It is read back by asammdf in the test command (`protocol/check_mdf4.py`).

pub mod blocks;

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use blocks::{ChannelBlock, ChannelGroupBlock, DataType};

use crate::files::output::{create_new, WriteError};
// The page's escape of `& < > " '` makes character references that are XML's too.
use crate::output::html::escape_html as xml_escaped;

/// What a channel holds, and so its size in a record.
#[derive(Debug, Clone, PartialEq)]
pub enum ChannelValue {
    /// An f64.
    F64,
    /// A u8, with a text for some values (a value-to-text conversion), if any.
    U8 {
        /// (raw value, its text).
        states: &'static [(u64, &'static str)],
    },
    /// A u32.
    U32,
    /// `n` bytes.
    Bytes(u32),
    /// A structure of member channels, one after the other (ASAM bus logging's frames).
    Structure(Vec<Channel>),
}

impl ChannelValue {
    /// Bytes of the value in a record.
    pub fn bytes(&self) -> u32 {
        match self {
            Self::F64 => 8,
            Self::U8 { .. } => 1,
            Self::U32 => 4,
            Self::Bytes(n) => *n,
            Self::Structure(members) => members.iter().map(|m| m.value.bytes()).sum(),
        }
    }
}

/// A channel of a group: its name, unit and comment, and its value.
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    /// Name (for a structure's member, the full name, e.g. `CAN_DataFrame.ID`).
    pub name: String,
    /// Unit ("" for none).
    pub unit: &'static str,
    /// Comment ("" for none).
    pub comment: String,
    /// What it holds.
    pub value: ChannelValue,
}

/// A channel group: its name and comment, its time master channel (an f64 [s], first in each
/// record), its other channels in record order, and the CAN bus it was logged on, if it is a
/// bus logging group.
#[derive(Debug, Clone, PartialEq)]
pub struct Group {
    /// Acquisition name.
    pub name: String,
    /// Comment.
    pub comment: String,
    /// Name of the master channel.
    pub master: &'static str,
    /// The other channels.
    pub channels: Vec<Channel>,
    /// The CAN bus (its interface name) of a bus logging group, and whether it is simulated.
    pub can_bus: Option<(String, bool)>,
}

impl Group {
    /// Bytes of one record: the master's f64 and every channel's value.
    pub fn record_bytes(&self) -> u32 {
        8 + self.channels.iter().map(|c| c.value.bytes()).sum::<u32>()
    }
}

/// Who wrote the file and when, for its header and file history.
#[derive(Debug, Clone, PartialEq)]
pub struct FileHeader {
    /// The writing tool's name.
    pub tool: &'static str,
    /// Its version.
    pub version: &'static str,
    /// What the file holds (the header's comment).
    pub comment: String,
    /// Start of the measurement [ns since 1970, UTC].
    pub start_ns: u64,
}

/// The group being written: where its count and length go, its record size and count so far.
#[derive(Debug)]
struct OpenGroup {
    channel_group_at: u64,
    data_block_at: u64,
    record_bytes: u32,
    records: u64,
}

/// An MDF 4.1 file being written, one group at a time.
#[derive(Debug)]
pub struct Mdf4Writer {
    path: PathBuf,
    file: BufWriter<File>,
    /// File position of the next byte written.
    end: u64,
    /// Where the link to the next data group goes (the header's, then each group's).
    next_group_link_at: u64,
    group: Option<OpenGroup>,
}

/// Address of the header block's link to the first data group.
const HD_FIRST_DATA_GROUP_AT: u64 = blocks::ID_BYTES + blocks::HEADER_BYTES;

impl Mdf4Writer {
    /// Creates the new file `path` (refused if anything is there) and writes its
    /// identification, header and file history.
    pub fn create(path: &Path, header: &FileHeader) -> Result<Self, WriteError> {
        let file = create_new(path)?;
        let mut writer = Self {
            path: path.to_path_buf(),
            file: BufWriter::new(file),
            end: 0,
            next_group_link_at: HD_FIRST_DATA_GROUP_AT,
            group: None,
        };
        let mut arena = Arena::new(0);
        arena.push(blocks::identification(header.tool));
        let hd = arena.push(blocks::header(0, 0, 0, header.start_ns));
        let hd_comment = arena.push(blocks::metadata(&format!(
            "<HDcomment><TX>{}</TX></HDcomment>",
            xml_escaped(&header.comment)
        )));
        let fh_comment = arena.push(blocks::metadata(&format!(
            "<FHcomment><TX>created</TX><tool_id>{}</tool_id><tool_vendor>{}</tool_vendor>\
             <tool_version>{}</tool_version></FHcomment>",
            xml_escaped(header.tool),
            "sequential-damper HIL emulator",
            xml_escaped(header.version)
        )));
        let fh = arena.push(blocks::file_history(fh_comment, header.start_ns));
        arena.link(hd, 1, fh);
        arena.link(hd, 5, hd_comment);
        writer.write(&arena.bytes)?;
        Ok(writer)
    }

    /// Starts `group`: writes its data group, channel group, channels and the header of its
    /// data block; then [`Self::record`] for each record and [`Self::end_group`].
    pub fn begin_group(&mut self, group: &Group) -> Result<(), WriteError> {
        self.end_group()?;
        let mut arena = Arena::new(self.end);
        let dg = arena.push(blocks::data_group(0));
        let name = arena.push(blocks::text(&group.name));
        let comment = arena.push(blocks::text(&group.comment));
        let source = match &group.can_bus {
            Some((interface, simulated)) => {
                let bus_name = arena.push(blocks::text(interface));
                let bus_path = arena.push(blocks::text("SocketCAN"));
                arena.push(blocks::can_bus_source(bus_name, bus_path, *simulated))
            }
            None => 0,
        };
        let master = Channel {
            name: group.master.to_string(),
            unit: "s",
            comment: String::new(),
            value: ChannelValue::F64,
        };
        let mut offset = 0;
        let first_channel = push_channels(
            &mut arena,
            std::iter::once(&master).chain(&group.channels),
            &mut offset,
            true,
        );
        let flags = if group.can_bus.is_some() {
            blocks::CG_BUS_EVENT
        } else {
            0
        };
        let cg = arena.push(
            ChannelGroupBlock {
                first_channel,
                name,
                source,
                comment,
                flags,
                record_bytes: group.record_bytes(),
            }
            .bytes(),
        );
        arena.link(dg, 1, cg);
        let data_block_at = arena.push(blocks::data_block_header(0));
        arena.link(dg, blocks::DG_DATA, data_block_at);
        self.write(&arena.bytes)?;
        self.patch(self.next_group_link_at, dg)?;
        self.next_group_link_at = dg + blocks::HEADER_BYTES + 8 * blocks::DG_NEXT as u64;
        self.group = Some(OpenGroup {
            channel_group_at: cg,
            data_block_at,
            record_bytes: group.record_bytes(),
            records: 0,
        });
        Ok(())
    }

    /// Appends one record (the master's f64, then each channel's bytes, little-endian) to the
    /// group begun last; one of another length than the group's records is refused.
    pub fn record(&mut self, record: &[u8]) -> Result<(), WriteError> {
        let Some(group) = self.group.as_mut() else {
            return Err(WriteError::at(
                &self.path,
                "a record outside any channel group",
            ));
        };
        if record.len() != group.record_bytes as usize {
            return Err(WriteError::at(
                &self.path,
                format!(
                    "a record of {} bytes in a group of {}-byte records",
                    record.len(),
                    group.record_bytes
                ),
            ));
        }
        group.records += 1;
        self.write(record)
    }

    /// Ends the group begun last: its data block's length and its record count written in
    /// place, the block padded to 8 bytes.
    pub fn end_group(&mut self) -> Result<(), WriteError> {
        let Some(group) = self.group.take() else {
            return Ok(());
        };
        let data_bytes = group.records * u64::from(group.record_bytes);
        let padding = (8 - self.end % 8) % 8;
        self.write(&vec![0; padding as usize])?;
        self.patch(group.data_block_at + 8, blocks::HEADER_BYTES + data_bytes)?;
        self.patch(
            group.channel_group_at + blocks::CG_CYCLE_COUNT_AT,
            group.records,
        )
    }

    /// Ends the last group and flushes the file.
    pub fn finish(mut self) -> Result<(), WriteError> {
        self.end_group()?;
        self.file.flush().map_err(|e| WriteError::at(&self.path, e))
    }

    fn write(&mut self, bytes: &[u8]) -> Result<(), WriteError> {
        self.file
            .write_all(bytes)
            .map_err(|e| WriteError::at(&self.path, e))?;
        self.end += bytes.len() as u64;
        Ok(())
    }

    /// Writes `value` at file position `at`, then goes back to the end.
    fn patch(&mut self, at: u64, value: u64) -> Result<(), WriteError> {
        let patched = self
            .file
            .seek(SeekFrom::Start(at))
            .and_then(|_| self.file.write_all(&value.to_le_bytes()))
            .and_then(|()| self.file.seek(SeekFrom::Start(self.end)));
        patched
            .map(|_| ())
            .map_err(|e| WriteError::at(&self.path, e))
    }
}

/// The channels of `channels` as a chain of CN blocks (with their names, units, comments,
/// conversions and members) at `offset` and on, which it advances; the first one's address.
fn push_channels<'a>(
    arena: &mut Arena,
    channels: impl Iterator<Item = &'a Channel>,
    offset: &mut u32,
    first_is_master: bool,
) -> u64 {
    let mut addresses = Vec::new();
    for (i, channel) in channels.enumerate() {
        let at = *offset;
        let name = arena.push(blocks::text(&channel.name));
        let unit = match channel.unit {
            "" => 0,
            unit => arena.push(blocks::text(unit)),
        };
        let comment = match channel.comment.as_str() {
            "" => 0,
            comment => arena.push(blocks::text(comment)),
        };
        let (data_type, conversion, composition) = match &channel.value {
            ChannelValue::F64 => (DataType::Float, 0, 0),
            ChannelValue::U32 => (DataType::Unsigned, 0, 0),
            ChannelValue::U8 { states } => (DataType::Unsigned, push_states(arena, states), 0),
            ChannelValue::Bytes(_) => (DataType::ByteArray, 0, 0),
            ChannelValue::Structure(members) => {
                let mut member_offset = at;
                let first = push_channels(arena, members.iter(), &mut member_offset, false);
                (DataType::ByteArray, 0, first)
            }
        };
        *offset += channel.value.bytes();
        addresses.push(
            arena.push(
                ChannelBlock {
                    master: first_is_master && i == 0,
                    data_type,
                    byte_offset: at,
                    bit_count: 8 * channel.value.bytes(),
                    name,
                    composition,
                    conversion,
                    unit,
                    comment,
                }
                .bytes(),
            ),
        );
    }
    for pair in addresses.windows(2) {
        if let [this, next] = *pair {
            arena.link(this, blocks::CN_NEXT, next);
        }
    }
    addresses.first().copied().unwrap_or(0)
}

/// A value-to-text conversion for `states`, or 0 if there are none.
fn push_states(arena: &mut Arena, states: &[(u64, &str)]) -> u64 {
    if states.is_empty() {
        return 0;
    }
    let values: Vec<u64> = states.iter().map(|&(value, _)| value).collect();
    let texts: Vec<u64> = states
        .iter()
        .map(|&(_, text)| arena.push(blocks::text(text)))
        .collect();
    let default_text = arena.push(blocks::text("unknown"));
    arena.push(blocks::value_to_text(&values, &texts, default_text))
}

/// Blocks laid out one after the other from a file position, in memory until written, so that
/// a block can link to one pushed after it.
#[derive(Debug)]
struct Arena {
    base: u64,
    bytes: Vec<u8>,
}

impl Arena {
    fn new(base: u64) -> Self {
        Self {
            base,
            bytes: Vec::new(),
        }
    }

    /// Appends `block`; its file address.
    fn push(&mut self, block: Vec<u8>) -> u64 {
        let at = self.base + self.bytes.len() as u64;
        self.bytes.extend_from_slice(&block);
        at
    }

    /// Sets link `index` of the block at `block` to `target`.
    fn link(&mut self, block: u64, index: usize, target: u64) {
        let at = (block - self.base) as usize + blocks::HEADER_BYTES as usize + 8 * index;
        if let Some(slot) = self.bytes.get_mut(at..at + 8) {
            slot.copy_from_slice(&target.to_le_bytes());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn u64_at(bytes: &[u8], at: u64) -> u64 {
        u64::from_le_bytes(bytes[at as usize..at as usize + 8].try_into().unwrap())
    }

    /// Walks every block from the header block on, checking each is aligned, named `##XX`
    /// and inside the file, and following each link; the ids of the blocks seen.
    fn walk(bytes: &[u8]) -> Vec<String> {
        let mut seen = std::collections::BTreeSet::new();
        let mut todo = vec![HD_FIRST_DATA_GROUP_AT - blocks::HEADER_BYTES];
        let mut ids = Vec::new();
        while let Some(at) = todo.pop() {
            if at == 0 || !seen.insert(at) {
                continue;
            }
            assert_eq!(at % 8, 0, "block at {at} not aligned");
            assert_eq!(
                &bytes[at as usize..at as usize + 2],
                b"##",
                "no block at {at}"
            );
            let length = u64_at(bytes, at + 8);
            assert!(
                at + length <= bytes.len() as u64,
                "block at {at} past the end"
            );
            ids.push(String::from_utf8_lossy(&bytes[at as usize + 2..at as usize + 4]).into());
            for link in 0..u64_at(bytes, at + 16) {
                todo.push(u64_at(bytes, at + 24 + 8 * link));
            }
        }
        ids.sort();
        ids
    }

    #[test]
    fn every_link_points_at_a_block_and_the_counts_are_written_in_place() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.mf4");
        let header = FileHeader {
            tool: "damper-host",
            version: "test",
            comment: "a <test>".into(),
            start_ns: 0,
        };
        let mut mdf = Mdf4Writer::create(&path, &header).unwrap();
        let group = |name: &str| Group {
            name: name.into(),
            comment: "c".into(),
            master: "time_s",
            channels: vec![Channel {
                name: "open".into(),
                unit: "",
                comment: String::new(),
                value: ChannelValue::U8 {
                    states: &[(0, "closed"), (1, "open")],
                },
            }],
            can_bus: Some(("vcan0".into(), false)),
        };
        mdf.begin_group(&group("a")).unwrap();
        for i in 0..3u8 {
            let mut record = f64::from(i).to_le_bytes().to_vec();
            record.push(i % 2);
            mdf.record(&record).unwrap();
        }
        assert!(mdf.record(&[0; 3]).is_err(), "a record of the wrong length");
        mdf.begin_group(&group("b")).unwrap();
        mdf.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(bytes.len() % 8, 0);
        let ids = walk(&bytes);
        for id in ["HD", "FH", "MD", "DG", "CG", "CN", "CC", "SI", "TX", "DT"] {
            assert!(ids.iter().any(|i| i == id), "no {id} block: {ids:?}");
        }
        assert_eq!(ids.iter().filter(|i| *i == "DG").count(), 2);
        let first_dg = u64_at(&bytes, HD_FIRST_DATA_GROUP_AT);
        let cg = u64_at(&bytes, first_dg + 24 + 8);
        assert_eq!(u64_at(&bytes, cg + blocks::CG_CYCLE_COUNT_AT), 3);
        let dt = u64_at(&bytes, first_dg + 24 + 16);
        assert_eq!(u64_at(&bytes, dt + 8), 24 + 3 * 9);
    }
}
