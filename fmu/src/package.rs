//! The .fmu archive: a zip of modelDescription.xml, the shared library under
//! `binaries/x86_64-linux/` and `documentation/index.html`, written with deflate (flate2) and
//! CRC-32 (crc32fast), no zip library.

use std::io::Write;

use flate2::write::DeflateEncoder;
use flate2::Compression;

/// One file of the archive.
#[derive(Debug)]
pub struct Entry<'a> {
    /// Its path in the archive.
    pub path: &'a str,
    /// Its bytes.
    pub bytes: &'a [u8],
}

/// A zip archive of `entries`, each deflated (PKZIP 2.0: no zip64, every size below 4 GiB).
pub fn zip(entries: &[Entry]) -> std::io::Result<Vec<u8>> {
    let mut out = Vec::new();
    let mut central = Vec::new();
    for entry in entries {
        let mut encoder = DeflateEncoder::new(Vec::new(), Compression::best());
        encoder.write_all(entry.bytes)?;
        let deflated = encoder.finish()?;
        let crc = crc32fast::hash(entry.bytes);
        let too_large = || std::io::Error::other(format!("{}: larger than 4 GiB", entry.path));
        let size = u32::try_from(entry.bytes.len()).map_err(|_| too_large())?;
        let compressed = u32::try_from(deflated.len()).map_err(|_| too_large())?;
        let name_len = u16::try_from(entry.path.len()).map_err(|_| too_large())?;
        let offset = u32::try_from(out.len()).map_err(|_| too_large())?;
        // version 2.0, no flags, deflate (8), time 00:00 on 1980-01-01.
        let fields = |v: &mut Vec<u8>| {
            v.extend_from_slice(&8u16.to_le_bytes());
            v.extend_from_slice(&0u16.to_le_bytes());
            v.extend_from_slice(&0x0021u16.to_le_bytes());
            v.extend_from_slice(&crc.to_le_bytes());
            v.extend_from_slice(&compressed.to_le_bytes());
            v.extend_from_slice(&size.to_le_bytes());
            v.extend_from_slice(&name_len.to_le_bytes());
            v.extend_from_slice(&0u16.to_le_bytes());
        };
        out.extend_from_slice(&0x0403_4b50u32.to_le_bytes());
        out.extend_from_slice(&20u16.to_le_bytes());
        out.extend_from_slice(&0u16.to_le_bytes());
        fields(&mut out);
        out.extend_from_slice(entry.path.as_bytes());
        out.extend_from_slice(&deflated);

        central.extend_from_slice(&0x0201_4b50u32.to_le_bytes());
        central.extend_from_slice(&0x0314u16.to_le_bytes()); // made by: Unix, 2.0
        central.extend_from_slice(&20u16.to_le_bytes());
        central.extend_from_slice(&0u16.to_le_bytes());
        fields(&mut central);
        central.extend_from_slice(&0u16.to_le_bytes()); // comment
        central.extend_from_slice(&0u16.to_le_bytes()); // disk
        central.extend_from_slice(&0u16.to_le_bytes()); // internal attributes
        central.extend_from_slice(&(0o100_644u32 << 16).to_le_bytes()); // -rw-r--r--
        central.extend_from_slice(&offset.to_le_bytes());
        central.extend_from_slice(entry.path.as_bytes());
    }
    let count =
        u16::try_from(entries.len()).map_err(|_| std::io::Error::other("too many files"))?;
    let central_size =
        u32::try_from(central.len()).map_err(|_| std::io::Error::other("too large"))?;
    let central_offset =
        u32::try_from(out.len()).map_err(|_| std::io::Error::other("too large"))?;
    out.extend_from_slice(&central);
    out.extend_from_slice(&0x0605_4b50u32.to_le_bytes());
    out.extend_from_slice(&0u16.to_le_bytes());
    out.extend_from_slice(&0u16.to_le_bytes());
    out.extend_from_slice(&count.to_le_bytes());
    out.extend_from_slice(&count.to_le_bytes());
    out.extend_from_slice(&central_size.to_le_bytes());
    out.extend_from_slice(&central_offset.to_le_bytes());
    out.extend_from_slice(&0u16.to_le_bytes());
    Ok(out)
}
