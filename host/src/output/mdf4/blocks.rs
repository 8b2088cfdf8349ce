//! The bytes of the MDF 4.1 blocks the writer uses (ASAM MDF 4.1.1, section 5): every block is
//! a 24-byte header (`##XX`, 4 reserved bytes, its length, its link count), its links (file
//! addresses, 0 for none), then its data; little-endian throughout. Every block built here is
//! a multiple of 8 bytes long, so blocks written one after the other stay 8-byte aligned.

/// Length of a block's header [bytes].
pub const HEADER_BYTES: u64 = 24;

/// The identification block's fixed length [bytes] (it has no block header).
pub const ID_BYTES: u64 = 64;

/// A block: `id` (`b"HD"` for `##HD`), its links and its data, the data padded with zeros to a
/// multiple of 8 bytes.
pub fn block(id: &[u8; 2], links: &[u64], data: &[u8]) -> Vec<u8> {
    let padded = data.len().div_ceil(8) * 8;
    let length = HEADER_BYTES as usize + 8 * links.len() + padded;
    let mut bytes = Vec::with_capacity(length);
    bytes.extend_from_slice(b"##");
    bytes.extend_from_slice(id);
    bytes.extend_from_slice(&[0; 4]);
    bytes.extend_from_slice(&(length as u64).to_le_bytes());
    bytes.extend_from_slice(&(links.len() as u64).to_le_bytes());
    for link in links {
        bytes.extend_from_slice(&link.to_le_bytes());
    }
    bytes.extend_from_slice(data);
    bytes.resize(length, 0);
    bytes
}

/// The identification block: file identifier, format version 4.10, the writing program.
pub fn identification(program: &str) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(ID_BYTES as usize);
    bytes.extend_from_slice(b"MDF     ");
    bytes.extend_from_slice(b"4.10    ");
    bytes.extend_from_slice(&fixed_text::<8>(program));
    bytes.extend_from_slice(&[0; 4]);
    bytes.extend_from_slice(&410u16.to_le_bytes());
    bytes.resize(ID_BYTES as usize, 0); // reserved, and the unfinalized flags: none
    bytes
}

/// `text` in `N` bytes, cut or padded with spaces.
fn fixed_text<const N: usize>(text: &str) -> [u8; N] {
    let mut field = [b' '; N];
    for (slot, byte) in field.iter_mut().zip(text.bytes()) {
        *slot = byte;
    }
    field
}

/// A text block (`##TX`): UTF-8, zero-terminated.
pub fn text(content: &str) -> Vec<u8> {
    block(b"TX", &[], &zero_terminated(content))
}

/// A metadata block (`##MD`): XML, zero-terminated.
pub fn metadata(xml: &str) -> Vec<u8> {
    block(b"MD", &[], &zero_terminated(xml))
}

fn zero_terminated(content: &str) -> Vec<u8> {
    let mut bytes = content.as_bytes().to_vec();
    bytes.push(0);
    bytes
}

/// The header block (`##HD`): links to the first data group, the file history and a comment;
/// the start time [ns since 1970, UTC].
pub fn header(first_data_group: u64, file_history: u64, comment: u64, start_ns: u64) -> Vec<u8> {
    let mut data = Vec::with_capacity(32);
    data.extend_from_slice(&start_ns.to_le_bytes());
    data.extend_from_slice(&0i16.to_le_bytes()); // time zone offset [min]: UTC
    data.extend_from_slice(&0i16.to_le_bytes()); // daylight saving offset [min]
    data.extend_from_slice(&[0, 0, 0, 0]); // time flags (UTC), time class, flags, reserved
    data.extend_from_slice(&0f64.to_le_bytes()); // start angle [rad]
    data.extend_from_slice(&0f64.to_le_bytes()); // start distance [m]
    let links = [first_data_group, file_history, 0, 0, 0, comment];
    block(b"HD", &links, &data)
}

/// A file history block (`##FH`): when and by what tool the file was written (its comment).
pub fn file_history(comment: u64, time_ns: u64) -> Vec<u8> {
    let mut data = Vec::with_capacity(16);
    data.extend_from_slice(&time_ns.to_le_bytes());
    data.extend_from_slice(&[0; 8]); // time zone and DST offsets, flags (UTC), reserved
    block(b"FH", &[0, comment], &data)
}

/// A data group (`##DG`) of one channel group, without record ids (a sorted file).
pub fn data_group(channel_group: u64) -> Vec<u8> {
    block(b"DG", &[0, channel_group, 0, 0], &[0; 8])
}

/// Link indices of a data group: the next data group, the data block.
pub const DG_NEXT: usize = 0;
/// See [`DG_NEXT`].
pub const DG_DATA: usize = 2;

/// The channel group flag of a bus event group (ASAM MDF 4.1 bus logging).
pub const CG_BUS_EVENT: u16 = 1 << 1;

/// A channel group (`##CG`): its first channel, acquisition name, source and comment, the
/// record size [bytes] and flags; the cycle count is written when the records are.
#[derive(Debug, Clone, Copy)]
pub struct ChannelGroupBlock {
    /// First channel.
    pub first_channel: u64,
    /// Acquisition name (TX).
    pub name: u64,
    /// Acquisition source (SI), or 0.
    pub source: u64,
    /// Comment (TX), or 0.
    pub comment: u64,
    /// Flags, e.g. [`CG_BUS_EVENT`].
    pub flags: u16,
    /// Bytes of one record.
    pub record_bytes: u32,
}

/// Byte position of the cycle count in a channel group block.
pub const CG_CYCLE_COUNT_AT: u64 = HEADER_BYTES + 6 * 8 + 8;

impl ChannelGroupBlock {
    /// The block, with no records counted yet.
    pub fn bytes(&self) -> Vec<u8> {
        let mut data = Vec::with_capacity(32);
        data.extend_from_slice(&0u64.to_le_bytes()); // record id (none)
        data.extend_from_slice(&0u64.to_le_bytes()); // cycle count
        data.extend_from_slice(&self.flags.to_le_bytes());
        data.extend_from_slice(&u16::from(b'.').to_le_bytes()); // path separator
        data.extend_from_slice(&[0; 4]);
        data.extend_from_slice(&self.record_bytes.to_le_bytes());
        data.extend_from_slice(&0u32.to_le_bytes()); // invalidation bytes
        let links = [
            0,
            self.first_channel,
            self.name,
            self.source,
            0,
            self.comment,
        ];
        block(b"CG", &links, &data)
    }
}

/// How a channel's bytes are read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DataType {
    /// Unsigned integer, little-endian.
    Unsigned,
    /// IEEE 754 floating point, little-endian.
    Float,
    /// Bytes as they are.
    ByteArray,
}

impl DataType {
    fn code(self) -> u8 {
        match self {
            Self::Unsigned => 0,
            Self::Float => 4,
            Self::ByteArray => 10,
        }
    }
}

/// A channel (`##CN`).
#[derive(Debug, Clone, Copy)]
pub struct ChannelBlock {
    /// The group's time master channel (else a value channel).
    pub master: bool,
    /// How its bytes are read.
    pub data_type: DataType,
    /// Where its bytes start in the record.
    pub byte_offset: u32,
    /// Its size [bits].
    pub bit_count: u32,
    /// Name (TX).
    pub name: u64,
    /// First member of a structure (CN), or 0.
    pub composition: u64,
    /// Conversion (CC), or 0 (the value as it is).
    pub conversion: u64,
    /// Unit (TX), or 0.
    pub unit: u64,
    /// Comment (TX), or 0.
    pub comment: u64,
}

/// Link index of a channel's next channel.
pub const CN_NEXT: usize = 0;

impl ChannelBlock {
    /// The block, the next channel not linked yet.
    pub fn bytes(&self) -> Vec<u8> {
        let mut data = Vec::with_capacity(72);
        let (kind, sync) = if self.master { (2, 1) } else { (0, 0) }; // master: time
        data.extend_from_slice(&[kind, sync, self.data_type.code(), 0]);
        data.extend_from_slice(&self.byte_offset.to_le_bytes());
        data.extend_from_slice(&self.bit_count.to_le_bytes());
        data.extend_from_slice(&0u32.to_le_bytes()); // flags
        data.extend_from_slice(&0u32.to_le_bytes()); // invalidation bit position
        data.extend_from_slice(&[0, 0, 0, 0]); // precision, reserved, attachment count
        data.extend_from_slice(&[0; 48]); // value range and limits (not given)
        let links = [
            0,
            self.composition,
            self.name,
            0,
            self.conversion,
            0,
            self.unit,
            self.comment,
        ];
        block(b"CN", &links, &data)
    }
}

/// A value-to-text conversion (`##CC`, type 7): each raw value's text (TX), and a default.
pub fn value_to_text(values: &[u64], texts: &[u64], default_text: u64) -> Vec<u8> {
    let count = values.len() as u16;
    let mut data = Vec::with_capacity(24 + 8 * values.len());
    data.extend_from_slice(&[7, 0]); // type, precision
    data.extend_from_slice(&0u16.to_le_bytes()); // flags
    data.extend_from_slice(&(count + 1).to_le_bytes()); // references
    data.extend_from_slice(&count.to_le_bytes()); // values
    data.extend_from_slice(&[0; 16]); // physical range (not given)
    for &value in values {
        data.extend_from_slice(&(value as f64).to_le_bytes());
    }
    let mut links = vec![0, 0, 0, 0]; // name, unit, comment, inverse
    links.extend_from_slice(texts);
    links.push(default_text);
    block(b"CC", &links, &data)
}

/// A source information block (`##SI`) of a CAN bus.
pub fn can_bus_source(name: u64, path: u64, simulated: bool) -> Vec<u8> {
    const SOURCE_BUS: u8 = 2;
    const BUS_CAN: u8 = 2;
    let data = [SOURCE_BUS, BUS_CAN, u8::from(simulated), 0, 0, 0, 0, 0];
    block(b"SI", &[name, path, 0], &data)
}

/// The header of a data block (`##DT`) of `data_bytes` bytes of records.
pub fn data_block_header(data_bytes: u64) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(HEADER_BYTES as usize);
    bytes.extend_from_slice(b"##DT");
    bytes.extend_from_slice(&[0; 4]);
    bytes.extend_from_slice(&(HEADER_BYTES + data_bytes).to_le_bytes());
    bytes.extend_from_slice(&0u64.to_le_bytes());
    bytes
}

#[cfg(test)]
mod tests {
    use super::*;

    fn length_of(block: &[u8]) -> u64 {
        u64::from_le_bytes(block[8..16].try_into().unwrap())
    }

    #[test]
    fn a_block_states_its_length_and_links_and_is_padded_to_8_bytes() {
        let b = block(b"TX", &[7], b"abc");
        assert_eq!(&b[..4], b"##TX");
        assert_eq!(length_of(&b), 40);
        assert_eq!(b.len(), 40);
        assert_eq!(u64::from_le_bytes(b[16..24].try_into().unwrap()), 1);
        assert_eq!(u64::from_le_bytes(b[24..32].try_into().unwrap()), 7);
        assert_eq!(&b[32..36], b"abc\0");
    }

    #[test]
    fn the_fixed_blocks_have_the_lengths_of_the_standard() {
        assert_eq!(identification("damper-host").len(), 64);
        assert_eq!(&identification("damper-host")[16..24], b"damper-h");
        assert_eq!(length_of(&header(0, 0, 0, 0)), 104);
        assert_eq!(length_of(&file_history(0, 0)), 56);
        assert_eq!(length_of(&data_group(0)), 64);
        let group = ChannelGroupBlock {
            first_channel: 0,
            name: 0,
            source: 0,
            comment: 0,
            flags: 0,
            record_bytes: 8,
        };
        assert_eq!(length_of(&group.bytes()), 104);
        let channel = ChannelBlock {
            master: true,
            data_type: DataType::Float,
            byte_offset: 0,
            bit_count: 64,
            name: 0,
            composition: 0,
            conversion: 0,
            unit: 0,
            comment: 0,
        };
        assert_eq!(length_of(&channel.bytes()), 160);
        assert_eq!(length_of(&can_bus_source(0, 0, true)), 56);
        assert_eq!(
            length_of(&value_to_text(&[0, 1], &[0, 0], 0)),
            24 + 7 * 8 + 40
        );
    }
}
