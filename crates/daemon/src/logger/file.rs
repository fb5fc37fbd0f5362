//! One MCAP log file: a [`LogWriter`] of the contract (`thirdarm_log`) on a buffered file that
//! counts its bytes for rotation, with the effective configuration written first and chunks
//! closed on `flush` so that a crash loses at most the open chunk. The file's advisory lock is
//! held while it is open, so that a daemon starting on the same directory does not take it for a
//! crashed run's file and recover it (`thirdarm_log::recover`).

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use anyhow::Context;
use thirdarm_log::{ConfigMsg, LogWriter};

/// Largest chunk: chunks are closed by the logger's flush timer; this only caps one under a burst.
const CHUNK_BYTES: u64 = 4 << 20;

/// An open MCAP log with every channel of the contract registered.
pub struct McapFile {
    writer: LogWriter<FileSink>,
    path: PathBuf,
    /// The sink's byte count (the sink itself is inside the MCAP writer).
    bytes: Arc<AtomicU64>,
}

impl McapFile {
    /// Create `path`, which must not exist yet (two daemons on one directory never open each
    /// other's file), and register the channels for `joints` (names in configuration order),
    /// then write the effective configuration on `/config`. A file that cannot be set up (a
    /// full disk) is removed again: no empty file is left behind. [`Created::Exists`] when the
    /// name is taken.
    pub fn create(
        path: &Path,
        joints: &[String],
        config_json: &serde_json::Value,
        t_ns: u64,
    ) -> anyhow::Result<Created> {
        let file = match File::create_new(path) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => return Ok(Created::Exists),
            Err(e) => return Err(e).with_context(|| format!("cannot create {}", path.display())),
        };
        match Self::set_up(file, path, joints, config_json, t_ns) {
            Ok(f) => Ok(Created::File(Box::new(f))),
            Err(e) => {
                let _ = std::fs::remove_file(path);
                Err(e)
            }
        }
    }

    fn set_up(
        file: File,
        path: &Path,
        joints: &[String],
        config_json: &serde_json::Value,
        t_ns: u64,
    ) -> anyhow::Result<Self> {
        // Taken before anything is written: until then a recovery finds the file empty and
        // leaves it alone.
        let locked = thirdarm_log::lock::try_lock_exclusive(&file)
            .with_context(|| format!("cannot lock {}", path.display()))?;
        anyhow::ensure!(locked, "{} is locked by another writer", path.display());
        let bytes = Arc::new(AtomicU64::new(0));
        let sink = FileSink {
            inner: BufWriter::new(file),
            bytes: bytes.clone(),
        };
        let mut writer = LogWriter::create(sink, joints, CHUNK_BYTES)?;
        writer.config(t_ns, &ConfigMsg(config_json.clone()))?;
        let mut f = McapFile {
            writer,
            path: path.to_owned(),
            bytes,
        };
        f.flush()?;
        Ok(f)
    }

    /// Where the file is.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Bytes written to the file so far (closed chunks and records; the open chunk is not counted).
    pub fn bytes_written(&self) -> u64 {
        self.bytes.load(Ordering::Relaxed)
    }

    /// The writer of the contract's messages.
    pub fn writer(&mut self) -> &mut LogWriter<FileSink> {
        &mut self.writer
    }

    /// Close the open chunk and push it to the file: a crash after this loses nothing before it.
    pub fn flush(&mut self) -> anyhow::Result<()> {
        self.writer.flush()?;
        Ok(())
    }

    /// Write the summary and close the file.
    pub fn finish(self) -> anyhow::Result<PathBuf> {
        let mut sink = self.writer.finish()?;
        sink.inner.flush()?;
        Ok(self.path)
    }
}

/// What [`McapFile::create`] made.
pub enum Created {
    /// The new log, open and locked.
    File(Box<McapFile>),
    /// A file of that name exists already.
    Exists,
}

/// The file end of a log: buffered, counting the bytes that reach the file, for rotation by size.
pub struct FileSink {
    inner: BufWriter<File>,
    bytes: Arc<AtomicU64>,
}

impl Write for FileSink {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.bytes.fetch_add(n as u64, Ordering::Relaxed);
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

impl Seek for FileSink {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.inner.seek(pos)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A name another writer has is left alone, its bytes untouched: `create` never truncates.
    #[test]
    fn a_taken_name_is_never_truncated() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("thirdarm-x.mcap");
        std::fs::write(&path, b"another daemon's log").unwrap();
        let made = McapFile::create(&path, &["shoulder".into()], &serde_json::json!({}), 0);
        assert!(matches!(made, Ok(Created::Exists)));
        assert_eq!(std::fs::read(&path).unwrap(), b"another daemon's log");
        let fresh = dir.path().join("thirdarm-y.mcap");
        let Ok(Created::File(f)) =
            McapFile::create(&fresh, &["shoulder".into()], &serde_json::json!({}), 0)
        else {
            panic!("a new name is created");
        };
        assert!(f.finish().unwrap().exists());
    }
}
