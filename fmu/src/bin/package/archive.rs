//! The .fmu archive: a zip (the `zip` crate, deflate) of modelDescription.xml, the shared
//! library under `binaries/<platform>/` and `documentation/index.html`.

use std::io::{Cursor, Write};

use zip::write::SimpleFileOptions;
use zip::{CompressionMethod, ZipWriter};

/// One file of the archive.
#[derive(Debug)]
pub struct Entry<'a> {
    /// Its path in the archive.
    pub path: &'a str,
    /// Its bytes.
    pub bytes: &'a [u8],
}

/// A zip archive of `entries`, each deflated, every file `-rw-r--r--` and dated 1980-01-01 so
/// that the same inputs give the same archive.
pub fn zip(entries: &[Entry]) -> zip::result::ZipResult<Vec<u8>> {
    let options = SimpleFileOptions::default()
        .compression_method(CompressionMethod::Deflated)
        .compression_level(Some(9))
        .unix_permissions(0o644);
    let mut archive = ZipWriter::new(Cursor::new(Vec::new()));
    for entry in entries {
        archive.start_file(entry.path, options)?;
        archive.write_all(entry.bytes)?;
    }
    Ok(archive.finish()?.into_inner())
}
