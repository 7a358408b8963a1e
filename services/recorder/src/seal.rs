//! When a write fails (a full disk), the file so far must stay readable by
//! any MCAP reader, not only by ours (which recovers a cut-off file): a
//! reader that seeks to the footer (the Python `mcap` reader, Foxglove)
//! refuses a file without one.
//!
//! - [`Reserve`]: a small file kept beside the one being written and removed
//!   when a write fails, so that there is room to finish it (its summary);
//! - [`seal`]: when finishing failed all the same, the file is cut back to
//!   its last complete record of the data section and closed with a data end,
//!   a footer without a summary and the magic (about 60 bytes; a reader then
//!   reads it linearly);
//! - [`is_disk_full`]: whether an error was the disk being full.
//!
//! Plain and synchronous.

use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// MCAP's magic, at both ends of a file.
const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
const OP_HEADER: u8 = 0x01;
const OP_FOOTER: u8 = 0x02;
const OP_CHUNK: u8 = 0x06;
const OP_DATA_END: u8 = 0x0F;
/// Records that may stand in the data section (header, schema, channel,
/// message, chunk, message index, attachment, metadata).
const DATA_OPS: [u8; 8] = [0x01, 0x03, 0x04, 0x05, 0x06, 0x07, 0x09, 0x0C];
/// Opcode and length before every record's content.
const RECORD_HEAD: usize = 9;
/// Footer record and magic: what a well-formed file ends with.
const FOOTER_TAIL: usize = RECORD_HEAD + 20 + 8;

/// Bytes kept free beside a file being written.
pub const RESERVE_BYTES: usize = 32 * 1024;

/// A file of [`RESERVE_BYTES`] beside the one being written, removed with
/// [`Reserve::release`] (or when dropped).
#[derive(Debug)]
pub struct Reserve(Option<PathBuf>);

impl Reserve {
    /// Makes `.<name>.reserve` beside `file`; best effort: on a disk too
    /// full for it there is none.
    pub fn beside(file: &Path) -> Reserve {
        let name = file
            .file_name()
            .map(|n| format!(".{}.reserve", n.to_string_lossy()))
            .unwrap_or_else(|| ".reserve".into());
        let path = file.with_file_name(name);
        let made = std::fs::File::create(&path).and_then(|mut f| {
            f.write_all(&[0u8; RESERVE_BYTES])
                .and_then(|_| f.sync_all())
        });
        match made {
            Ok(()) => Reserve(Some(path)),
            Err(e) => {
                tracing::warn!(
                    "no room for {} ({e}): a full disk may leave the file unfinished",
                    path.display()
                );
                let _ = std::fs::remove_file(&path);
                Reserve(None)
            }
        }
    }

    /// Frees the reserved bytes.
    pub fn release(&mut self) {
        if let Some(p) = self.0.take() {
            let _ = std::fs::remove_file(p);
        }
    }
}

impl Drop for Reserve {
    fn drop(&mut self) {
        self.release();
    }
}

/// Whether the write error `e` of the file `beside` was the disk being
/// full: said by `e` or what caused it, or (the MCAP writer does not always
/// keep the cause) a probe of one block beside the file finds no room.
pub fn is_disk_full(e: &(dyn std::error::Error + 'static), beside: &Path) -> bool {
    let full = |io: &std::io::Error| {
        io.kind() == std::io::ErrorKind::StorageFull || io.raw_os_error() == Some(28)
    };
    let mut cur = Some(e);
    while let Some(err) = cur {
        if err.downcast_ref::<std::io::Error>().is_some_and(full) {
            return true;
        }
        cur = err.source();
    }
    let probe = beside.with_file_name(".disk-full.probe");
    let wrote = std::fs::File::create(&probe)
        .and_then(|mut f| f.write_all(&[0u8; 4096]).and_then(|_| f.sync_all()));
    let _ = std::fs::remove_file(&probe);
    wrote.as_ref().is_err_and(full)
}

fn u64_at(data: &[u8], at: usize) -> Option<u64> {
    let b = data.get(at..at + 8)?;
    Some(u64::from_le_bytes(b.try_into().ok()?))
}

fn u32_at(data: &[u8], at: usize) -> Option<u32> {
    let b = data.get(at..at + 4)?;
    Some(u32::from_le_bytes(b.try_into().ok()?))
}

/// Whether a chunk record's content (`data[start..end]`) is self-consistent:
/// its fields add up to its length (a chunk cut off, or one whose header the
/// writer had not filled in yet, does not).
fn chunk_complete(data: &[u8], start: usize, end: usize) -> bool {
    let fixed = 8 + 8 + 8 + 4;
    let Some(clen) = u32_at(data, start + fixed) else {
        return false;
    };
    let records_at = start + fixed + 4 + clen as usize;
    match u64_at(data, records_at) {
        Some(rlen) => (records_at as u64 + 8).checked_add(rlen) == Some(end as u64),
        None => false,
    }
}

/// Where the complete data section of `data` ends (after the magic and the
/// last whole record before a data end, a summary or a cut-off record);
/// `None` when it is not an MCAP file.
pub fn data_end(data: &[u8]) -> Option<usize> {
    if data.len() < MAGIC.len() + RECORD_HEAD || &data[..MAGIC.len()] != MAGIC {
        return None;
    }
    if data[MAGIC.len()] != OP_HEADER {
        return None;
    }
    let mut pos = MAGIC.len();
    while pos + RECORD_HEAD <= data.len() {
        let op = data[pos];
        if !DATA_OPS.contains(&op) {
            break;
        }
        let Some(len) = u64_at(data, pos + 1) else {
            break;
        };
        let Some(end) = (pos + RECORD_HEAD)
            .checked_add(usize::try_from(len).unwrap_or(usize::MAX))
            .filter(|e| *e <= data.len())
        else {
            break;
        };
        if op == OP_CHUNK && !chunk_complete(data, pos + RECORD_HEAD, end) {
            break;
        }
        pos = end;
    }
    Some(pos)
}

/// Whether `data` ends the way a finished MCAP file does (a footer, then
/// the magic).
fn finished(data: &[u8]) -> bool {
    data.len() >= MAGIC.len() * 2 + FOOTER_TAIL
        && data.ends_with(MAGIC)
        && data[data.len() - FOOTER_TAIL] == OP_FOOTER
        && u64_at(data, data.len() - FOOTER_TAIL + 1) == Some(20)
}

/// What [`seal`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sealed {
    /// The file was already finished.
    AlreadyFinished,
    /// Cut back to this many bytes of data and closed.
    Cut { data_bytes: u64 },
}

/// Makes the MCAP file at `path` well-formed after its writer failed: cut
/// back to the end of its complete data section, then a data end, a footer
/// without a summary, the magic.
pub fn seal(path: &Path) -> std::io::Result<Sealed> {
    let data = std::fs::read(path)?;
    if finished(&data) {
        return Ok(Sealed::AlreadyFinished);
    }
    let end = data_end(&data).ok_or_else(|| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("{}: not an MCAP file", path.display()),
        )
    })?;
    let mut tail = Vec::with_capacity(RECORD_HEAD + 4 + FOOTER_TAIL);
    tail.push(OP_DATA_END);
    tail.extend_from_slice(&4u64.to_le_bytes());
    tail.extend_from_slice(&0u32.to_le_bytes()); // data section CRC: not computed
    tail.push(OP_FOOTER);
    tail.extend_from_slice(&20u64.to_le_bytes());
    tail.extend_from_slice(&0u64.to_le_bytes()); // no summary
    tail.extend_from_slice(&0u64.to_le_bytes()); // no summary offsets
    tail.extend_from_slice(&0u32.to_le_bytes()); // summary CRC
    tail.extend_from_slice(MAGIC);
    let mut f = std::fs::OpenOptions::new().write(true).open(path)?;
    f.set_len(end as u64)?;
    f.seek(SeekFrom::Start(end as u64))?;
    f.write_all(&tail)?;
    f.sync_all()?;
    Ok(Sealed::Cut {
        data_bytes: end as u64,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use paul_common::dataset::{read_raw, RecordingWriter, WriterOptions};

    fn a_file(dir: &Path, n: u64) -> PathBuf {
        let path = dir.join("a.mcap");
        let mut w = RecordingWriter::create_new(&path, WriterOptions::default()).unwrap();
        let c = w.add_raw_channel("paul/x", None, "json").unwrap();
        for i in 0..n {
            w.write_raw(c, i, i, format!("{{\"i\":{i}}}").as_bytes())
                .unwrap();
        }
        w.finish().unwrap();
        path
    }

    #[test]
    fn a_cut_off_file_is_sealed_with_every_whole_chunk() {
        let dir = tempfile::tempdir().unwrap();
        let path = a_file(dir.path(), 20);
        let whole = std::fs::read(&path).unwrap();
        assert_eq!(seal(&path).unwrap(), Sealed::AlreadyFinished);
        let end = data_end(&whole).unwrap();
        // every cut inside the data section leaves the chunks before it
        let mut last = usize::MAX;
        for cut in (MAGIC.len() + 1..end).rev().step_by(37) {
            std::fs::write(&path, &whole[..cut]).unwrap();
            let sealed = seal(&path).unwrap();
            assert!(matches!(sealed, Sealed::Cut { data_bytes } if data_bytes as usize <= cut));
            let raw = read_raw(&path).unwrap();
            assert!(
                raw.truncated.is_none(),
                "sealed at {cut}: {:?}",
                raw.truncated
            );
            assert!(raw.messages.len() <= last);
            last = raw.messages.len();
            assert!(raw
                .messages
                .iter()
                .enumerate()
                .all(|(i, m)| m.log_time_ns == i as u64));
        }
        // and cut in the summary, the whole data section stays
        std::fs::write(&path, &whole[..whole.len() - 10]).unwrap();
        seal(&path).unwrap();
        assert_eq!(read_raw(&path).unwrap().messages.len(), 20);
    }

    #[test]
    fn not_an_mcap_file_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.mcap");
        std::fs::write(&p, b"hello world, not mcap").unwrap();
        assert!(seal(&p).is_err());
    }

    #[test]
    fn the_reserve_goes_when_released() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("c.mcap");
        let mut r = Reserve::beside(&file);
        let reserve = dir.path().join(".c.mcap.reserve");
        assert_eq!(
            std::fs::metadata(&reserve).unwrap().len() as usize,
            RESERVE_BYTES
        );
        r.release();
        assert!(!reserve.exists());
    }

    #[test]
    fn disk_full_is_found_behind_other_errors() {
        let io = std::io::Error::from_raw_os_error(28);
        let e = paul_common::dataset::DatasetError::Io {
            path: "x".into(),
            action: "write",
            source: io,
        };
        let dir = tempfile::tempdir().unwrap();
        let beside = dir.path().join("a.mcap");
        assert!(is_disk_full(&e, &beside));
        // not full: the probe finds room, and leaves nothing behind
        let other = std::io::Error::from(std::io::ErrorKind::PermissionDenied);
        assert!(!is_disk_full(&other, &beside));
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }
}
