//! The board ELF: its loadable segments at their load (flash) addresses, checked against a
//! sha256 if one is given.

use object::{Object, ObjectSegment};
use sha2::{Digest, Sha256};

/// A bad ELF or a hash mismatch, in one line.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // the fields are described by each variant
pub enum ElfError {
    /// The file cannot be read.
    #[error("{path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    /// Its sha256 is not the expected one.
    #[error("{path}: sha256 is {actual}, expected {expected}")]
    Hash {
        path: String,
        actual: String,
        expected: String,
    },
    /// Not an ELF the emulator can load.
    #[error("{path}: not a loadable ARM ELF: {reason}")]
    Format { path: String, reason: String },
}

/// The image to put in flash.
#[derive(Debug)]
pub struct Image {
    /// (load address, bytes) of each loadable segment.
    pub segments: Vec<(u32, Vec<u8>)>,
}

/// The hex sha256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Reads the ELF at `path`; refuses it if `expected_sha256` is given and differs.
pub fn load(path: &str, expected_sha256: Option<&str>) -> Result<Image, ElfError> {
    let bytes = std::fs::read(path).map_err(|source| ElfError::Read {
        path: path.into(),
        source,
    })?;
    if let Some(expected) = expected_sha256 {
        let actual = sha256_hex(&bytes);
        if !actual.eq_ignore_ascii_case(expected.trim()) {
            return Err(ElfError::Hash {
                path: path.into(),
                actual,
                expected: expected.into(),
            });
        }
    }
    let format = |reason: String| ElfError::Format {
        path: path.into(),
        reason,
    };
    let file = object::File::parse(&*bytes).map_err(|e| format(e.to_string()))?;
    if file.architecture() != object::Architecture::Arm {
        return Err(format(format!("architecture {:?}", file.architecture())));
    }
    let mut segments = Vec::new();
    for segment in file.segments() {
        let data = segment.data().map_err(|e| format(e.to_string()))?;
        if data.is_empty() {
            continue;
        }
        let (offset, _) = segment.file_range();
        // The load (physical) address: .data is stored in flash after .text.
        let paddr = physical_address(&bytes, offset).unwrap_or(segment.address());
        let address = u32::try_from(paddr).map_err(|_| format(format!("segment at {paddr:#x}")))?;
        segments.push((address, data.to_vec()));
    }
    if segments.is_empty() {
        return Err(format("no loadable segment".into()));
    }
    Ok(Image { segments })
}

/// The p_paddr of the 32-bit program header whose p_offset is `offset`.
fn physical_address(bytes: &[u8], offset: u64) -> Option<u64> {
    let u16_at = |at: usize| Some(u16::from_le_bytes(bytes.get(at..at + 2)?.try_into().ok()?));
    let u32_at = |at: usize| Some(u32::from_le_bytes(bytes.get(at..at + 4)?.try_into().ok()?));
    let phoff = u32_at(0x1c)? as usize;
    let phentsize = usize::from(u16_at(0x2a)?);
    let phnum = usize::from(u16_at(0x2c)?);
    (0..phnum).find_map(|i| {
        let header = phoff + i * phentsize;
        let loadable = u32_at(header)? == 1;
        let paddr = u64::from(u32_at(header + 12)?);
        (loadable && u64::from(u32_at(header + 4)?) == offset).then_some(paddr)
    })
}
