//! Reading a log from memory record by record with the `mcap` crate's sans-IO linear reader,
//! which, unlike the summary-based readers, also reads an unfinished file up to its last complete
//! chunk. `ident`'s and `report`'s readers share [`scan`]; crash recovery, which copies whole
//! chunks, drives the reader itself.

use mcap::sans_io::linear_reader::{LinearReader, LinearReaderOptions};

/// A linear reader for a file of `len` bytes: chunks decompressed and their records emitted one
/// by one, and any record up to the file's size accepted (the crate's default limit is lower
/// than a long run's chunk).
pub fn reader(len: usize) -> LinearReader {
    LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_emit_chunks(true)
            .with_record_length_limit(len.max(1 << 20)),
    )
}

/// Answer the reader's request for `need` more bytes from `bytes`, of which `fed` were given
/// already (advanced by what is given now; at the end of `bytes` nothing is, and the reader ends).
pub fn feed(reader: &mut LinearReader, bytes: &[u8], fed: &mut usize, need: usize) {
    let n = need.min(bytes.len() - *fed);
    reader.insert(n).copy_from_slice(&bytes[*fed..*fed + n]);
    reader.notify_read(n);
    *fed += n;
}

/// How a linear read of a whole file went.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Scan {
    /// Records read (a chunk counts once).
    pub records: u64,
    /// Bytes read up to the end of the last whole record.
    pub good_end: usize,
    /// Why reading stopped before the end of the file (a crash, a copy cut short), if it did.
    pub cut: Option<String>,
}

/// The bytes do not begin as an MCAP file: the reason the reader gave.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct NotMcap(pub String);

/// Read every record of `bytes` into `on_record`, the records inside each chunk one by one, with
/// how many bytes were read so far (for progress): the one loop of every reader that takes a
/// file as far as it is whole. A file cut short gives everything up to its last whole record and
/// says where and why it stopped.
pub fn scan(
    bytes: &[u8],
    mut on_record: impl FnMut(mcap::records::Record<'_>, usize),
) -> Result<Scan, NotMcap> {
    use mcap::records::Record;
    use mcap::sans_io::linear_reader::LinearReadEvent;
    let mut reader = reader(bytes.len());
    let (mut fed, mut good_end, mut records) = (0usize, 0usize, 0u64);
    let mut cut = None;
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(need)) => feed(&mut reader, bytes, &mut fed, need),
            Ok(LinearReadEvent::Record { data, opcode }) => {
                records += 1;
                good_end = fed;
                let record = match mcap::parse_record(opcode, data) {
                    Ok(r) => r,
                    Err(e) => {
                        cut = Some(format!("unreadable record: {e}"));
                        break;
                    }
                };
                let Record::Chunk { header, data } = record else {
                    on_record(record, fed);
                    continue;
                };
                let inner = mcap::read::ChunkReader::new(header, &data)
                    .and_then(|mut chunk| chunk.try_for_each(|r| r.map(|r| on_record(r, fed))));
                if let Err(e) = inner {
                    cut = Some(format!("unreadable chunk: {e}"));
                    break;
                }
            }
            Err(e) => {
                if records == 0
                    && (fed < mcap::MAGIC.len() || matches!(e, mcap::McapError::BadMagic))
                {
                    return Err(NotMcap(e.to_string()));
                }
                cut = Some(match e {
                    mcap::McapError::UnexpectedEof => "the file ends inside a record".into(),
                    e => e.to_string(),
                });
                break;
            }
        }
    }
    Ok(Scan {
        records,
        good_end,
        cut,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{LinkMsg, LogWriter};

    /// A log of 100 link angles, flushed into a chunk every 10.
    fn log() -> Vec<u8> {
        let mut w =
            LogWriter::create(std::io::Cursor::new(Vec::new()), &["elbow"], 1 << 20).unwrap();
        for k in 0..100u64 {
            w.link(0, k, &LinkMsg { angle: k as f64 }).unwrap();
            if k % 10 == 9 {
                w.flush().unwrap();
            }
        }
        w.finish().unwrap().into_inner()
    }

    fn messages(bytes: &[u8]) -> (u64, Result<Scan, NotMcap>) {
        let mut n = 0;
        let scan = scan(bytes, |r, _| {
            n += u64::from(matches!(r, mcap::records::Record::Message { .. }))
        });
        (n, scan)
    }

    #[test]
    fn a_whole_file_gives_every_message_and_a_cut_one_its_whole_chunks() {
        let bytes = log();
        let (n, scan) = messages(&bytes);
        assert_eq!(n, 100);
        assert_eq!(scan.unwrap().cut, None);
        // Cut anywhere: only whole chunks count, so a multiple of 10 messages, never fewer for a
        // longer prefix, and a cut short of the end says so.
        let mut last = 0;
        let mut partial = false;
        for at in (8..bytes.len()).step_by(97) {
            let (n, scan) = messages(&bytes[..at]);
            let scan = scan.unwrap_or_else(|e| panic!("{at}: {e}"));
            assert!(n % 10 == 0 && n >= last, "{at}: {n} after {last}");
            assert!(scan.cut.is_some() && scan.good_end <= at, "{at}: {scan:?}");
            partial |= n > 0 && n < 100;
            last = n;
        }
        assert!(partial, "some cut fell among the chunks");
        // Not MCAP at all.
        assert!(messages(b"not a log, just text").1.is_err());
    }
}
