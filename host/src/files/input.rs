//! Every file the host reads as input (parameter and campaign files, a shard's result file, the
//! files of a run directory `report` reads) is opened here: as a regular file only (a FIFO, a
//! device or a directory is refused, without blocking: the open is non-blocking and the type is
//! checked on the open descriptor), and up to a size cap that the refusal names.

use std::fs::File;
use std::io::{BufRead, BufReader, Read};
use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
use std::path::Path;

/// Whether the last component of an input's path may be a symbolic link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Links {
    /// Followed (a file the user names: a link to it is theirs to make).
    Follow,
    /// Refused (a file found inside a directory, which must be that directory's own).
    Refuse,
}

/// What an input is and how large it may be, for the refusal's message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InputKind {
    /// What the file is, e.g. "a parameter file".
    pub what: &'static str,
    /// Largest size read [bytes].
    pub max_bytes: u64,
    /// Whether a symbolic link is followed.
    pub links: Links,
}

/// An input file, open and checked: a regular file within its cap.
#[derive(Debug)]
pub struct InputFile {
    file: File,
    kind: InputKind,
}

/// Opens `path` as `kind`: a regular file of at most `kind.max_bytes`. Never blocks (a FIFO is
/// opened non-blocking and refused); the error is an [`std::io::Error`] whose text says what
/// is wrong and, for an oversize file, the cap (the caller names the path).
pub fn open_input(path: &Path, kind: InputKind) -> std::io::Result<InputFile> {
    let mut flags = rustix::fs::OFlags::NONBLOCK | rustix::fs::OFlags::NOCTTY;
    if kind.links == Links::Refuse {
        flags |= rustix::fs::OFlags::NOFOLLOW;
    }
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(flags.bits() as i32)
        .open(path)
        .map_err(|e| match e.raw_os_error() {
            Some(code) if code == rustix::io::Errno::LOOP.raw_os_error() => invalid(format!(
                "a symbolic link, not {} of its own: not read",
                kind.what
            )),
            _ => e,
        })?;
    let meta = file.metadata()?;
    let file_type = meta.file_type();
    if !file_type.is_file() {
        let found = if file_type.is_dir() {
            "a directory"
        } else if file_type.is_fifo() {
            "a FIFO"
        } else if file_type.is_char_device() || file_type.is_block_device() {
            "a device"
        } else if file_type.is_socket() {
            "a socket"
        } else {
            "not a regular file"
        };
        return Err(invalid(format!("{found}, not {}: not read", kind.what)));
    }
    if meta.len() > kind.max_bytes {
        return Err(too_large(kind));
    }
    Ok(InputFile { file, kind })
}

/// Reads `path` as `kind` whole, as UTF-8 text (see [`open_input`]).
pub fn read_input_text(path: &Path, kind: InputKind) -> std::io::Result<String> {
    open_input(path, kind)?.read_text()
}

impl InputFile {
    /// The rest of the file as UTF-8 text; an error if it grew past the cap while read.
    pub fn read_text(self) -> std::io::Result<String> {
        String::from_utf8(self.read_bytes()?).map_err(|e| not_utf8(e.utf8_error()))
    }

    /// The rest of the file, as bytes; an error if it grew past the cap while read.
    pub fn read_bytes(self) -> std::io::Result<Vec<u8>> {
        let kind = self.kind;
        let mut bytes = Vec::new();
        self.file.take(kind.max_bytes + 1).read_to_end(&mut bytes)?;
        if bytes.len() as u64 > kind.max_bytes {
            return Err(too_large(kind));
        }
        Ok(bytes)
    }

    /// The open file, for a reader that streams it (the cap is the caller's).
    pub fn into_file(self) -> File {
        self.file
    }

    /// The file's lines, each read up to `max_line_bytes` (a longer one is an error), the
    /// whole up to the cap: memory stays bounded whatever the file holds.
    pub fn lines(self, max_line_bytes: usize) -> BoundedLines {
        let kind = self.kind;
        BoundedLines {
            reader: BufReader::new(self.file.take(kind.max_bytes + 1)),
            kind,
            max_line_bytes,
            read_bytes: 0,
            line: Vec::new(),
        }
    }
}

/// The lines of an [`InputFile`], each with whether it ended in a line break.
#[derive(Debug)]
pub struct BoundedLines {
    reader: BufReader<std::io::Take<File>>,
    kind: InputKind,
    max_line_bytes: usize,
    read_bytes: u64,
    line: Vec<u8>,
}

/// One line of an input file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Line {
    /// Its text, without the line break.
    pub text: String,
    /// False for a last line cut short (no line break at the end of the file).
    pub complete: bool,
}

impl Iterator for BoundedLines {
    type Item = std::io::Result<Line>;

    fn next(&mut self) -> Option<Self::Item> {
        self.line.clear();
        let limit = self.max_line_bytes as u64 + 1;
        let read = match (&mut self.reader)
            .take(limit)
            .read_until(b'\n', &mut self.line)
        {
            Ok(0) => return None,
            Ok(n) => n,
            Err(e) => return Some(Err(e)),
        };
        self.read_bytes += read as u64;
        if self.read_bytes > self.kind.max_bytes {
            return Some(Err(too_large(self.kind)));
        }
        let complete = self.line.last() == Some(&b'\n');
        if complete {
            self.line.pop();
        }
        if self.line.len() > self.max_line_bytes {
            let max = self.max_line_bytes;
            return Some(Err(invalid(format!(
                "a line longer than {max} bytes, which {} never holds: not read",
                self.kind.what
            ))));
        }
        Some(match String::from_utf8(std::mem::take(&mut self.line)) {
            Ok(text) => Ok(Line { text, complete }),
            Err(e) => Err(not_utf8(e.utf8_error())),
        })
    }
}

fn invalid(message: String) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidData, message)
}

fn not_utf8(error: std::str::Utf8Error) -> std::io::Error {
    invalid(format!("not UTF-8 ({error})"))
}

fn too_large(kind: InputKind) -> std::io::Error {
    std::io::Error::new(
        std::io::ErrorKind::FileTooLarge,
        format!(
            "larger than {} bytes, the cap for {}: not read",
            kind.max_bytes, kind.what
        ),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: InputKind = InputKind {
        what: "a test file",
        max_bytes: 10,
        links: Links::Refuse,
    };

    #[test]
    fn a_fifo_a_device_and_a_directory_are_refused_at_once() {
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("fifo");
        rustix::fs::mkfifoat(
            rustix::fs::CWD,
            &fifo,
            rustix::fs::Mode::RUSR | rustix::fs::Mode::WUSR,
        )
        .unwrap();
        let e = open_input(&fifo, SMALL).unwrap_err().to_string();
        assert_eq!(e, "a FIFO, not a test file: not read");
        let e = open_input(Path::new("/dev/zero"), SMALL)
            .unwrap_err()
            .to_string();
        assert_eq!(e, "a device, not a test file: not read");
        let e = open_input(dir.path(), SMALL).unwrap_err().to_string();
        assert_eq!(e, "a directory, not a test file: not read");
    }

    #[test]
    fn a_file_over_the_cap_is_refused_naming_the_cap() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("big");
        std::fs::write(&path, "12345678901").unwrap();
        let e = read_input_text(&path, SMALL).unwrap_err().to_string();
        assert_eq!(e, "larger than 10 bytes, the cap for a test file: not read");
        std::fs::write(&path, "1234567890").unwrap();
        assert_eq!(read_input_text(&path, SMALL).unwrap(), "1234567890");
    }

    #[test]
    fn a_link_is_refused_or_followed_as_the_kind_says() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("target");
        std::fs::write(&target, "x").unwrap();
        let link = dir.path().join("link");
        std::os::unix::fs::symlink(&target, &link).unwrap();
        let e = read_input_text(&link, SMALL).unwrap_err().to_string();
        assert_eq!(e, "a symbolic link, not a test file of its own: not read");
        let follow = InputKind {
            links: Links::Follow,
            ..SMALL
        };
        assert_eq!(read_input_text(&link, follow).unwrap(), "x");
    }

    #[test]
    fn lines_are_bounded_and_a_cut_last_line_is_marked() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("lines");
        std::fs::write(&path, "ab\ncd").unwrap();
        let lines: Vec<Line> = open_input(&path, SMALL)
            .unwrap()
            .lines(4)
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(
            lines[0],
            Line {
                text: "ab".into(),
                complete: true
            }
        );
        assert_eq!(
            lines[1],
            Line {
                text: "cd".into(),
                complete: false
            }
        );
        std::fs::write(&path, "abcdefg\n").unwrap();
        let e = open_input(&path, SMALL)
            .unwrap()
            .lines(4)
            .next()
            .unwrap()
            .unwrap_err();
        assert!(e.to_string().contains("a line longer than 4 bytes"), "{e}");
    }
}
