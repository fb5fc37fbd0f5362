//! Crashed logs made whole: a file whose writer died (SIGKILL, a dead battery) has every closed
//! chunk but no summary, and its open chunk's header still holds the placeholder length
//! (2^64-1), so readers that trust the summary (the Python `mcap` reader's defaults, Foxglove)
//! see nothing or fail. Recovery reads every message of every complete chunk with the `mcap`
//! crate's linear reader and writes them through the one [`LogWriter`] into a complete file with
//! summary and indexes, laid out as the daemon lays out its files.
//!
//! [`recover_file`] never leaves a moment without the original bytes: they are linked (or
//! copied) to `NAME.mcap.crashed` first, the new file is written to `NAME.mcap.recovering` and
//! renamed over `NAME.mcap` only once it is complete and synced. The `.crashed` file is then
//! kept, for whoever wants the open chunk's lost bytes; deleting it is the user's call.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Read, Seek, Write};
use std::path::{Path, PathBuf};

use mcap::records::Record;
use mcap::sans_io::linear_reader::LinearReadEvent;

use crate::error::WriteError;
use crate::linear;
use crate::lock::try_lock_exclusive;
use crate::topic::parse_joint_topic;
use crate::writer::LogWriter;

/// Chunk size of a recovered file: it is written in one go, so chunks close by size only; this is
/// the daemon's own cap on a chunk.
const CHUNK_BYTES: u64 = 4 << 20;

/// Why a file could not be recovered (it is then left as it was).
#[derive(Debug, thiserror::Error)]
pub enum RecoverError {
    /// Reading the file, or writing its recovery, failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// What failed.
        source: std::io::Error,
    },
    /// The file does not start as an MCAP file.
    #[error("not an MCAP file: {0}")]
    NotMcap(String),
    /// A complete chunk did not decode, or a message in it could not be written again.
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// What a recovery copied, and what it could not.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Recovered {
    /// Messages copied: every message of every complete chunk.
    pub messages: u64,
    /// Bytes after the last complete record (the open chunk, cut short by the crash): lost.
    pub bytes_lost: u64,
    /// What the reader found there, when the file did not end cleanly after a record.
    pub cut: Option<String>,
    /// Where the original bytes are kept (`NAME.mcap.crashed`), for [`recover_file`].
    pub crashed: Option<PathBuf>,
}

/// What [`recover_file`] did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    /// The file is finished (summary and footer): left alone.
    Complete,
    /// A running writer holds the file's lock: left alone.
    InUse,
    /// The file holds no complete message (a file its writer has only just created, or one cut
    /// inside its first chunk): left alone, nothing to recover.
    Empty,
    /// Rewritten into a complete file.
    Recovered(Recovered),
}

/// Whether `bytes` are a finished MCAP file: the end magic, and a summary that reads.
pub fn is_complete(bytes: &[u8]) -> bool {
    bytes.ends_with(mcap::MAGIC) && matches!(mcap::Summary::read(bytes), Ok(Some(_)))
}

/// Copy every message of every complete chunk of `bytes` (an unfinished thirdarm log) through a
/// [`LogWriter`] on `out`, and finish it. Returns `out` with what was copied, or `None` with it
/// when there was no complete message (`out` then holds nothing).
pub fn recover_bytes<W: Write + Seek>(
    bytes: &[u8],
    out: W,
) -> Result<(Option<W>, Recovered), RecoverError> {
    let mut reader = linear::reader(bytes.len());
    let mut copier = Copier {
        out: Some(out),
        writer: None,
        topics: BTreeMap::new(),
        messages: 0,
    };
    let mut fed = 0usize;
    let mut good_end = 0usize;
    let mut cut = None;
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                linear::feed(&mut reader, bytes, &mut fed, need)
            }
            Ok(LinearReadEvent::Record { data, opcode }) => {
                // A record that does not parse or a chunk that does not decode ends the
                // recovery where the file stops being trustworthy, like a cut.
                match mcap::parse_record(opcode, data) {
                    Ok(record) => match copier.record(record) {
                        Ok(()) => good_end = fed,
                        Err(CopyError::Mcap(e)) => {
                            cut = Some(format!("unreadable chunk: {e}"));
                            break;
                        }
                        Err(CopyError::Write(e)) => return Err(e.into()),
                    },
                    Err(e) => {
                        cut = Some(format!("unreadable record: {e}"));
                        break;
                    }
                }
            }
            Err(e) => {
                if good_end == 0 && matches!(e, mcap::McapError::BadMagic) {
                    return Err(RecoverError::NotMcap(e.to_string()));
                }
                cut = Some(match e {
                    mcap::McapError::UnexpectedEof => "the file ends inside a record".into(),
                    e => e.to_string(),
                });
                break;
            }
        }
    }
    let out = match copier.writer {
        Some(w) => Some(w.finish()?),
        None => None,
    };
    Ok((
        out,
        Recovered {
            messages: copier.messages,
            bytes_lost: (bytes.len() - good_end) as u64,
            cut,
            crashed: None,
        },
    ))
}

/// Why a record could not be copied.
enum CopyError {
    /// It did not decode: the file is cut there.
    Mcap(mcap::McapError),
    /// The copy could not be written: the recovery fails.
    Write(WriteError),
}

/// Copies the records of a crashed file into a new [`LogWriter`], created at the first message
/// from the channels seen before it (a thirdarm writer registers every channel up front).
struct Copier<W: Write + Seek> {
    out: Option<W>,
    writer: Option<LogWriter<W>>,
    /// Channel id to topic.
    topics: BTreeMap<u16, String>,
    messages: u64,
}

impl<W: Write + Seek> Copier<W> {
    fn record(&mut self, record: Record<'_>) -> Result<(), CopyError> {
        match record {
            Record::Chunk { header, data } => {
                let inner = mcap::read::ChunkReader::new(header, &data).map_err(CopyError::Mcap)?;
                // A chunk is taken whole or not at all: decode it before copying any of it.
                let records = inner
                    .map(|r| r.map(Record::into_owned))
                    .collect::<Result<Vec<_>, _>>()
                    .map_err(CopyError::Mcap)?;
                records.into_iter().try_for_each(|r| self.record(r))
            }
            Record::Channel(c) => {
                self.topics.insert(c.id, c.topic);
                Ok(())
            }
            Record::Message { header, data } => {
                let topic = self
                    .topics
                    .get(&header.channel_id)
                    .ok_or_else(|| {
                        CopyError::Write(WriteError::NoTopic(format!(
                            "channel #{} (never declared)",
                            header.channel_id
                        )))
                    })?
                    .clone();
                if self.writer.is_none() {
                    let out = self.out.take().expect("the output is taken once");
                    let w = LogWriter::create(out, &self.joints(), CHUNK_BYTES)
                        .map_err(CopyError::Write)?;
                    self.writer = Some(w);
                }
                let w = self.writer.as_mut().expect("created above");
                w.copy(&topic, header.log_time, header.publish_time, &data)
                    .map_err(CopyError::Write)?;
                self.messages += 1;
                Ok(())
            }
            // Schemas are derived again by the writer; indexes and statistics are rebuilt.
            _ => Ok(()),
        }
    }

    /// The joint names of the channels seen, in channel order (the order the writer gave them).
    fn joints(&self) -> Vec<String> {
        let mut names: Vec<String> = Vec::new();
        for topic in self.topics.values() {
            if let Some((name, _)) = parse_joint_topic(topic) {
                if !names.iter().any(|n| n == name) {
                    names.push(name.to_owned());
                }
            }
        }
        names
    }
}

/// `NAME.mcap` + `suffix`, beside it.
fn sibling(path: &Path, suffix: &str) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(suffix);
    PathBuf::from(name)
}

/// Rewrite the crashed log `path` into a complete file in place, unless it is complete, empty or
/// held by a running writer (see [`Outcome`]). The original bytes are kept as
/// `NAME.mcap.crashed` (see the module's doc for the order of steps).
pub fn recover_file(path: &Path) -> Result<Outcome, RecoverError> {
    let io = |p: &Path| {
        let p = p.to_owned();
        move |source| RecoverError::Io { path: p, source }
    };
    let mut file = File::open(path).map_err(io(path))?;
    // Held for the whole recovery: a second recoverer leaves the file alone meanwhile.
    if !try_lock_exclusive(&file).map_err(io(path))? {
        return Ok(Outcome::InUse);
    }
    let mut bytes = Vec::new();
    file.read_to_end(&mut bytes).map_err(io(path))?;
    if is_complete(&bytes) {
        return Ok(Outcome::Complete);
    }
    let tmp = sibling(path, ".recovering");
    let out = File::create(&tmp).map_err(io(&tmp))?;
    let (out, mut recovered) = match recover_bytes(&bytes, BufWriter::new(out)) {
        Ok(r) => r,
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
    };
    let Some(out) = out else {
        std::fs::remove_file(&tmp).map_err(io(&tmp))?;
        return Ok(Outcome::Empty);
    };
    let out = out.into_inner().map_err(|e| io(&tmp)(e.into_error()))?;
    out.sync_all().map_err(io(&tmp))?;
    drop(out);

    let crashed = sibling(path, ".crashed");
    // An earlier recovery that died before its rename left a link to these same bytes.
    if crashed.exists() {
        std::fs::remove_file(&crashed).map_err(io(&crashed))?;
    }
    if std::fs::hard_link(path, &crashed).is_err() {
        std::fs::copy(path, &crashed).map_err(io(&crashed))?;
    }
    std::fs::rename(&tmp, path).map_err(io(path))?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        // The rename is durable once the directory is synced.
        File::open(dir)
            .and_then(|d| d.sync_all())
            .map_err(io(dir))?;
    }
    recovered.crashed = Some(crashed);
    Ok(Outcome::Recovered(recovered))
}

/// One file of [`recover_dir`] and what its recovery did.
pub type FileOutcome = (PathBuf, Result<Outcome, RecoverError>);

/// [`recover_file`] for every `*.mcap` file in `dir`, in name order; files that are complete,
/// empty or in use come back as such.
pub fn recover_dir(dir: &Path) -> Result<Vec<FileOutcome>, RecoverError> {
    let entries = std::fs::read_dir(dir).map_err(|source| RecoverError::Io {
        path: dir.to_owned(),
        source,
    })?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap") && p.is_file())
        .collect();
    files.sort();
    Ok(files
        .into_iter()
        .map(|p| {
            let r = recover_file(&p);
            (p, r)
        })
        .collect())
}
