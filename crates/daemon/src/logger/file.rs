//! One MCAP log file: the channels of the contract (`ident::logformat`) registered up front, JSON
//! messages written to them, zstd chunks closed on `flush` so that a crash loses at most the open
//! chunk.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use anyhow::Context;
use ident::logformat::{self as lf, LogMessage};
use mcap::records::MessageHeader;
use serde::Serialize;

/// Channel ids of one joint.
#[derive(Debug, Clone, Copy)]
struct JointChannels {
    command: u16,
    state: u16,
    link: u16,
}

/// An open MCAP log with every channel of the contract registered.
pub struct McapFile {
    writer: mcap::Writer<CountingWriter<BufWriter<File>>>,
    path: PathBuf,
    joints: Vec<JointChannels>,
    osc_in: u16,
    events: u16,
    stats: u16,
    log: u16,
    sequence: u32,
    buf: Vec<u8>,
    bytes: Arc<AtomicU64>,
}

impl McapFile {
    /// Create `path` and register the channels for `joints` (names in configuration order), then
    /// write the effective configuration on `/config`.
    pub fn create(
        path: &Path,
        joints: &[String],
        config_json: &serde_json::Value,
        t_ns: u64,
    ) -> anyhow::Result<Self> {
        let bytes = Arc::new(AtomicU64::new(0));
        let file =
            File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .library(concat!("thirdarm ", env!("CARGO_PKG_VERSION")))
            // Chunks are closed by the flush timer; this only caps a chunk under a burst.
            .chunk_size(Some(4 << 20))
            .create(CountingWriter {
                inner: BufWriter::new(file),
                bytes: bytes.clone(),
            })?;
        let meta = BTreeMap::new();
        let channel = |w: &mut mcap::Writer<_>, topic: &str, name: &str, schema: &str| {
            let sid = w.add_schema(name, lf::SCHEMA_ENCODING, schema.as_bytes())?;
            w.add_channel(sid, topic, lf::MESSAGE_ENCODING, &meta)
        };
        let mut ids = Vec::with_capacity(joints.len());
        for j in joints {
            ids.push(JointChannels {
                command: channel(
                    &mut writer,
                    &lf::command_topic(j),
                    lf::CommandMsg::SCHEMA_NAME,
                    lf::CommandMsg::SCHEMA,
                )?,
                state: channel(
                    &mut writer,
                    &lf::state_topic(j),
                    lf::StateMsg::SCHEMA_NAME,
                    lf::StateMsg::SCHEMA,
                )?,
                link: channel(
                    &mut writer,
                    &lf::link_topic(j),
                    lf::LinkMsg::SCHEMA_NAME,
                    lf::LinkMsg::SCHEMA,
                )?,
            });
        }
        let osc_in = channel(
            &mut writer,
            lf::OSC_IN_TOPIC,
            lf::OscInMsg::SCHEMA_NAME,
            lf::OscInMsg::SCHEMA,
        )?;
        let events = channel(
            &mut writer,
            lf::EVENTS_TOPIC,
            lf::EventMsg::SCHEMA_NAME,
            lf::EventMsg::SCHEMA,
        )?;
        let stats = channel(
            &mut writer,
            lf::STATS_TOPIC,
            lf::StatsMsg::SCHEMA_NAME,
            lf::StatsMsg::SCHEMA,
        )?;
        let log = channel(
            &mut writer,
            lf::LOG_TOPIC,
            lf::LogMsg::SCHEMA_NAME,
            lf::LogMsg::SCHEMA,
        )?;
        let config = channel(
            &mut writer,
            lf::CONFIG_TOPIC,
            lf::CONFIG_SCHEMA_NAME,
            lf::CONFIG_SCHEMA,
        )?;
        let mut f = McapFile {
            writer,
            path: path.to_owned(),
            joints: ids,
            osc_in,
            events,
            stats,
            log,
            sequence: 0,
            buf: Vec::with_capacity(512),
            bytes,
        };
        f.write(config, t_ns, t_ns, config_json)?;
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

    fn write<T: Serialize + ?Sized>(
        &mut self,
        channel_id: u16,
        log_time: u64,
        publish_time: u64,
        msg: &T,
    ) -> anyhow::Result<()> {
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, msg)?;
        self.sequence = self.sequence.wrapping_add(1);
        self.writer.write_to_known_channel(
            &MessageHeader {
                channel_id,
                sequence: self.sequence,
                log_time,
                publish_time,
            },
            &self.buf,
        )?;
        Ok(())
    }

    /// `/joint/{name}/command`.
    pub fn command(&mut self, joint: usize, t_ns: u64, msg: &lf::CommandMsg) -> anyhow::Result<()> {
        let id = self.joint(joint)?.command;
        self.write(id, t_ns, t_ns, msg)
    }

    /// `/joint/{name}/state`.
    pub fn state(&mut self, joint: usize, t_ns: u64, msg: &lf::StateMsg) -> anyhow::Result<()> {
        let id = self.joint(joint)?.state;
        self.write(id, t_ns, t_ns, msg)
    }

    /// `/joint/{name}/link`.
    pub fn link(&mut self, joint: usize, t_ns: u64, angle: f64) -> anyhow::Result<()> {
        let id = self.joint(joint)?.link;
        self.write(id, t_ns, t_ns, &lf::LinkMsg { angle })
    }

    /// `/osc/in`.
    pub fn osc_in(&mut self, t_ns: u64, publish_ns: u64, msg: &lf::OscInMsg) -> anyhow::Result<()> {
        self.write(self.osc_in, t_ns, publish_ns, msg)
    }

    /// `/events`.
    pub fn event(&mut self, t_ns: u64, publish_ns: u64, msg: &lf::EventMsg) -> anyhow::Result<()> {
        self.write(self.events, t_ns, publish_ns, msg)
    }

    /// `/stats`.
    pub fn stats(&mut self, t_ns: u64, msg: &lf::StatsMsg) -> anyhow::Result<()> {
        self.write(self.stats, t_ns, t_ns, msg)
    }

    /// `/log`.
    pub fn log(&mut self, t_ns: u64, msg: &lf::LogMsg) -> anyhow::Result<()> {
        self.write(self.log, t_ns, t_ns, msg)
    }

    fn joint(&self, joint: usize) -> anyhow::Result<JointChannels> {
        self.joints
            .get(joint)
            .copied()
            .with_context(|| format!("no joint #{joint} in the log's channel list"))
    }

    /// Close the open chunk and push it to the file: a crash after this loses nothing before it.
    pub fn flush(&mut self) -> anyhow::Result<()> {
        self.writer.flush()?;
        Ok(())
    }

    /// Write the summary and close the file.
    pub fn finish(mut self) -> anyhow::Result<PathBuf> {
        self.writer.finish()?;
        let mut inner = self.writer.into_inner();
        inner.flush()?;
        Ok(self.path)
    }
}

/// A writer that counts the bytes that reach the file, for rotation by size.
struct CountingWriter<W> {
    inner: W,
    bytes: Arc<AtomicU64>,
}

impl<W: Write> Write for CountingWriter<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.bytes.fetch_add(n as u64, Ordering::Relaxed);
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

impl<W: Seek> Seek for CountingWriter<W> {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.inner.seek(pos)
    }
}
