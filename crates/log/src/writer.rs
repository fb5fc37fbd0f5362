//! The one writer of the contract: it fixes the file format (zstd chunks, schema per message
//! type), registers every channel of [`Channels`] up front and writes each topic's message type
//! only (through the [`Encoder`]).

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use mcap::records::MessageHeader;

use crate::channels::{ChannelIx, Channels, Encoded, Encoder};
use crate::error::WriteError;
use crate::msg::{
    CommandMsg, ConfigMsg, ContactMsg, EventMsg, LinkMsg, LogMsg, OscInMsg, StateMsg, StatsMsg,
    MESSAGE_ENCODING, SCHEMA_ENCODING,
};

/// An MCAP log being written, with every channel of [`Channels`] registered up front: joints
/// first, in the order given, then `/osc/in`, `/events`, `/stats`, `/log`, `/config`,
/// `/sim/contact`. Joints are addressed by their index in that order.
///
/// Every message carries a sequence number counted over the whole file, from 1.
pub struct LogWriter<W: Write + Seek> {
    mcap: mcap::Writer<W>,
    /// Encodes the typed messages (and owns the channel list).
    enc: Encoder,
    /// The file's channel id of each [`ChannelIx`].
    ids: Vec<u16>,
    sequence: u32,
}

impl<W: Write + Seek> LogWriter<W> {
    /// Start a log on `w` and register the channels of `joints` (names) and of the global topics.
    ///
    /// Chunks are zstd-compressed and closed at `chunk_size` bytes or on [`LogWriter::flush`]:
    /// a reader of a file cut short recovers every closed chunk, so a writer that flushes often
    /// picks a large size (the flush decides), one that never flushes a small one.
    pub fn create<S: AsRef<str>>(w: W, joints: &[S], chunk_size: u64) -> Result<Self, WriteError> {
        let mut mcap = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .library(concat!("thirdarm ", env!("CARGO_PKG_VERSION")))
            .chunk_size(Some(chunk_size))
            .create(w)?;
        let channels = Channels::new(joints);
        let mut ids = Vec::with_capacity(channels.specs().len());
        for spec in channels.specs() {
            // MCAP stores a schema once however many channels name it.
            let schema =
                mcap.add_schema(spec.schema_name, SCHEMA_ENCODING, spec.schema.as_bytes())?;
            ids.push(mcap.add_channel(schema, &spec.topic, MESSAGE_ENCODING, &BTreeMap::new())?);
        }
        Ok(LogWriter {
            mcap,
            enc: Encoder::new(channels),
            ids,
            sequence: 0,
        })
    }

    /// The channels of the file.
    pub fn channels(&self) -> &Channels {
        self.enc.channels()
    }

    /// Encode with `encode` and write the result with its times.
    fn put(
        &mut self,
        log_time: u64,
        publish_time: u64,
        encode: impl FnOnce(&mut Encoder) -> Result<Encoded<'_>, WriteError>,
    ) -> Result<(), WriteError> {
        let e = encode(&mut self.enc)?;
        write_message(
            &mut self.mcap,
            &mut self.sequence,
            self.ids[e.channel.get()],
            log_time,
            publish_time,
            e.data,
        )
    }

    /// Write a message an [`Encoder`] of this file's channels made, with its times: how the
    /// daemon writes what it also sends to a live viewer.
    pub fn write_encoded(
        &mut self,
        channel: ChannelIx,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<(), WriteError> {
        let id = *self
            .ids
            .get(channel.get())
            .ok_or(WriteError::NoChannel(channel.get()))?;
        write_message(
            &mut self.mcap,
            &mut self.sequence,
            id,
            log_time,
            publish_time,
            data,
        )
    }

    /// Write a message already serialised by a writer of this contract on `topic`, with its
    /// times: how a crashed file's messages are copied into a complete one (the recovery), so
    /// that the copy is laid out exactly as the daemon lays out its files.
    pub(crate) fn copy(
        &mut self,
        topic: &str,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<(), WriteError> {
        let ix = self
            .channels()
            .of_topic(topic)
            .ok_or_else(|| WriteError::NoTopic(topic.to_owned()))?;
        self.write_encoded(ix, log_time, publish_time, data)
    }

    /// `/joint/{name}/command` of joint `joint` at `t_ns` (Unix ns, log and publish time).
    pub fn command(&mut self, joint: usize, t_ns: u64, msg: &CommandMsg) -> Result<(), WriteError> {
        self.put(t_ns, t_ns, |e| e.command(joint, msg))
    }

    /// `/joint/{name}/state` of joint `joint` at `t_ns`.
    pub fn state(&mut self, joint: usize, t_ns: u64, msg: &StateMsg) -> Result<(), WriteError> {
        self.put(t_ns, t_ns, |e| e.state(joint, msg))
    }

    /// `/joint/{name}/link` of joint `joint`, measured at `t_ns`.
    pub fn link(&mut self, joint: usize, t_ns: u64, msg: &LinkMsg) -> Result<(), WriteError> {
        self.put(t_ns, t_ns, |e| e.link(joint, msg))
    }

    /// `/osc/in`: received at `t_ns`; `publish_ns` is the time its timetag set, else `t_ns`.
    pub fn osc_in(&mut self, t_ns: u64, publish_ns: u64, msg: &OscInMsg) -> Result<(), WriteError> {
        self.put(t_ns, publish_ns, |e| e.osc_in(msg))
    }

    /// `/events`: happened at `t_ns`; `publish_ns` is when it is due (a scheduled note), else
    /// `t_ns`.
    pub fn event(&mut self, t_ns: u64, publish_ns: u64, msg: &EventMsg) -> Result<(), WriteError> {
        self.put(t_ns, publish_ns, |e| e.event(msg))
    }

    /// `/stats` at `t_ns`.
    pub fn stats(&mut self, t_ns: u64, msg: &StatsMsg) -> Result<(), WriteError> {
        self.put(t_ns, t_ns, |e| e.stats(msg))
    }

    /// `/log` at `t_ns`.
    pub fn log(&mut self, t_ns: u64, msg: &LogMsg) -> Result<(), WriteError> {
        self.put(t_ns, t_ns, |e| e.log(msg))
    }

    /// `/config` at `t_ns`.
    pub fn config(&mut self, t_ns: u64, msg: &ConfigMsg) -> Result<(), WriteError> {
        self.put(t_ns, t_ns, |e| e.config(msg))
    }

    /// A simulated drum contact at its simulated instant, Unix ns (`/sim/contact`).
    pub fn sim_contact(&mut self, t_ns: u64, msg: &ContactMsg) -> Result<(), WriteError> {
        self.put(t_ns, t_ns, |e| e.sim_contact(msg))
    }

    /// Close the open chunk and hand it to `W`: a crash after this loses nothing before it (once
    /// `W` has passed it on, e.g. a `BufWriter` flushed).
    pub fn flush(&mut self) -> Result<(), WriteError> {
        self.mcap.flush()?;
        Ok(())
    }

    /// Write the summary and the footer; returns `W`, whose own buffers the caller flushes.
    pub fn finish(mut self) -> Result<W, WriteError> {
        self.mcap.finish()?;
        Ok(self.mcap.into_inner())
    }
}

/// Write one message with the next sequence number of the file.
fn write_message<W: Write + Seek>(
    mcap: &mut mcap::Writer<W>,
    sequence: &mut u32,
    channel_id: u16,
    log_time: u64,
    publish_time: u64,
    data: &[u8],
) -> Result<(), WriteError> {
    *sequence = sequence.wrapping_add(1);
    mcap.write_to_known_channel(
        &MessageHeader {
            channel_id,
            sequence: *sequence,
            log_time,
            publish_time,
        },
        data,
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use std::io::Cursor;

    use super::*;
    use crate::msg::{LogLevel, LogMessage, LogTime};
    use crate::topic::{parse_joint_topic, JointStream};
    use crate::topic::{
        CONFIG_TOPIC, EVENTS_TOPIC, LOG_TOPIC, OSC_IN_TOPIC, SIM_CONTACT_TOPIC, STATS_TOPIC,
    };

    #[test]
    fn every_channel_is_registered_and_each_message_lands_on_its_topic() {
        let mut w =
            LogWriter::create(Cursor::new(Vec::new()), &["shoulder", "elbow"], 4096).unwrap();
        let cmd = CommandMsg {
            reference: 0.5,
            shaped: 0.25,
            goal: 2211,
        };
        w.command(1, 10, &cmd).unwrap();
        w.state(
            0,
            11,
            &StateMsg {
                position: 0.1,
                velocity: 0.0,
                current: 0.0,
                voltage: 12.0,
                temperature: 30.0,
                hardware_error: 0,
            },
        )
        .unwrap();
        w.link(1, 12, &LinkMsg { angle: 0.01 }).unwrap();
        w.event(13, 99, &EventMsg::Condition { label: "a".into() })
            .unwrap();
        w.log(
            14,
            &LogMsg {
                timestamp: LogTime::from_nanos(14),
                level: LogLevel::Info,
                message: "hi".into(),
                name: "t".into(),
                file: "f.rs".into(),
                line: 1,
            },
        )
        .unwrap();
        w.flush().unwrap();
        w.config(15, &ConfigMsg(serde_json::json!({ "joints": [] })))
            .unwrap();
        assert!(matches!(
            w.link(2, 16, &LinkMsg { angle: 0.0 }),
            Err(WriteError::NoJoint(2))
        ));
        let bytes = w.finish().unwrap().into_inner();

        let summary = mcap::Summary::read(&bytes).unwrap().expect("finished");
        let mut topics: Vec<(String, String)> = summary
            .channels
            .values()
            .map(|c| {
                let s = c.schema.as_ref().unwrap();
                assert_eq!(c.message_encoding, MESSAGE_ENCODING);
                assert_eq!(s.encoding, SCHEMA_ENCODING);
                (c.topic.clone(), s.name.clone())
            })
            .collect();
        topics.sort();
        let mut expected: Vec<(String, String)> = ["shoulder", "elbow"]
            .iter()
            .flat_map(|j| {
                JointStream::ALL.map(|s| {
                    let name = match s {
                        JointStream::Command => CommandMsg::SCHEMA_NAME,
                        JointStream::State => StateMsg::SCHEMA_NAME,
                        JointStream::Link => LinkMsg::SCHEMA_NAME,
                    };
                    (s.topic(j), name.to_string())
                })
            })
            .chain(
                [
                    (OSC_IN_TOPIC, OscInMsg::SCHEMA_NAME),
                    (EVENTS_TOPIC, EventMsg::SCHEMA_NAME),
                    (STATS_TOPIC, StatsMsg::SCHEMA_NAME),
                    (LOG_TOPIC, LogMsg::SCHEMA_NAME),
                    (CONFIG_TOPIC, ConfigMsg::SCHEMA_NAME),
                    (SIM_CONTACT_TOPIC, ContactMsg::SCHEMA_NAME),
                ]
                .map(|(t, n)| (t.to_string(), n.to_string())),
            )
            .collect();
        expected.sort();
        assert_eq!(topics, expected);
        // Three joint schemas shared by both joints, six global ones.
        assert_eq!(summary.schemas.len(), 9);

        let msgs: Vec<_> = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| m.unwrap())
            .collect();
        let got: Vec<(String, u32, u64, u64)> = msgs
            .iter()
            .map(|m| {
                (
                    m.channel.topic.clone(),
                    m.sequence,
                    m.log_time,
                    m.publish_time,
                )
            })
            .collect();
        let want = [
            ("/joint/elbow/command", 1, 10, 10),
            ("/joint/shoulder/state", 2, 11, 11),
            ("/joint/elbow/link", 3, 12, 12),
            (EVENTS_TOPIC, 4, 13, 99),
            (LOG_TOPIC, 5, 14, 14),
            (CONFIG_TOPIC, 6, 15, 15),
        ]
        .map(|(t, s, l, p)| (t.to_string(), s, l, p));
        assert_eq!(got, want);
        let first = &msgs[0];
        assert_eq!(
            parse_joint_topic(&first.channel.topic),
            Some(("elbow", JointStream::Command))
        );
        let schema = first.channel.schema.as_ref().unwrap();
        assert_eq!(
            std::str::from_utf8(&schema.data).unwrap(),
            CommandMsg::schema()
        );
        let back: CommandMsg = serde_json::from_slice(&first.data).unwrap();
        assert_eq!(back, cmd);
    }
}
