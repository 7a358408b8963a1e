//! The records of an MCAP file in memory, chunks opened, each chunk's CRC
//! checked before any record in it is yielded: a damaged chunk gives an
//! error, never a garbled message.

use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::McapResult;

/// Iterator over the records of `bytes`, starting after the magic.
pub(crate) struct Records<'a> {
    rest: &'a [u8],
    reader: LinearReader,
}

impl<'a> Records<'a> {
    pub(crate) fn new(bytes: &'a [u8]) -> Self {
        // Caps how much one chunk may claim to decompress to, so a damaged
        // header cannot ask for an absurd allocation.
        let limit = bytes.len().saturating_mul(64).max(1 << 28);
        let options = LinearReaderOptions::default()
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(limit);
        Self {
            rest: bytes,
            reader: LinearReader::new_with_options(options),
        }
    }
}

impl Iterator for Records<'_> {
    type Item = McapResult<Record<'static>>;

    fn next(&mut self) -> Option<Self::Item> {
        while let Some(event) = self.reader.next_event() {
            match event {
                Ok(LinearReadEvent::ReadRequest(need)) => {
                    let len = need.min(self.rest.len());
                    self.reader.insert(len).copy_from_slice(&self.rest[..len]);
                    self.reader.notify_read(len);
                    self.rest = &self.rest[len..];
                }
                Ok(LinearReadEvent::Record { data, opcode }) => {
                    return Some(mcap::parse_record(opcode, data).map(Record::into_owned));
                }
                Err(err) => return Some(Err(err)),
            }
        }
        None
    }
}
