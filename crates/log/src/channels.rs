//! The contract's channels as one list, and the encoder that turns each topic's message type into
//! its JSON. Both the MCAP writer and the daemon's live view register their channels from
//! [`Channels`] and send what [`Encoder`] made, so a viewer connected live sees the topics,
//! schemas and bytes a file holds.

use std::sync::Arc;

use crate::error::WriteError;
use crate::msg::{
    CommandMsg, ConfigMsg, ContactMsg, EventMsg, LinkMsg, LogMessage, LogMsg, OscInMsg, StateMsg,
    StatsMsg,
};
use crate::topic::{
    parse_joint_topic, JointStream, CONFIG_TOPIC, EVENTS_TOPIC, LOG_TOPIC, OSC_IN_TOPIC,
    SIM_CONTACT_TOPIC, STATS_TOPIC,
};

/// A topic that is not per joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Global {
    /// `/osc/in` ([`OscInMsg`]).
    OscIn,
    /// `/events` ([`EventMsg`]).
    Events,
    /// `/stats` ([`StatsMsg`]).
    Stats,
    /// `/log` ([`LogMsg`]).
    Log,
    /// `/config` ([`ConfigMsg`]).
    Config,
    /// `/sim/contact` ([`ContactMsg`]).
    SimContact,
}

impl Global {
    /// Every global topic, in the order they are registered (after the joints').
    pub const ALL: [Global; 6] = [
        Global::OscIn,
        Global::Events,
        Global::Stats,
        Global::Log,
        Global::Config,
        Global::SimContact,
    ];

    /// The topic name.
    pub fn topic(self) -> &'static str {
        match self {
            Global::OscIn => OSC_IN_TOPIC,
            Global::Events => EVENTS_TOPIC,
            Global::Stats => STATS_TOPIC,
            Global::Log => LOG_TOPIC,
            Global::Config => CONFIG_TOPIC,
            Global::SimContact => SIM_CONTACT_TOPIC,
        }
    }

    fn spec(self) -> (&'static str, String) {
        match self {
            Global::OscIn => schema_of::<OscInMsg>(),
            Global::Events => schema_of::<EventMsg>(),
            Global::Stats => schema_of::<StatsMsg>(),
            Global::Log => schema_of::<LogMsg>(),
            Global::Config => schema_of::<ConfigMsg>(),
            Global::SimContact => schema_of::<ContactMsg>(),
        }
    }
}

fn schema_of<T: LogMessage>() -> (&'static str, String) {
    (T::SCHEMA_NAME, T::schema())
}

/// One channel of the contract, by its place in [`Channels::specs`]: the same in every file and
/// on the live view of one run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ChannelIx(usize);

impl ChannelIx {
    /// The place in [`Channels::specs`].
    pub fn get(self) -> usize {
        self.0
    }
}

/// What a channel is: its topic and the schema of its messages.
#[derive(Debug, Clone)]
pub struct ChannelSpec {
    /// The topic, e.g. `/joint/shoulder/link`.
    pub topic: String,
    /// The schema's name, e.g. `thirdarm.Link` ([`LogMessage::SCHEMA_NAME`]).
    pub schema_name: &'static str,
    /// The JSON Schema ([`LogMessage::schema`]), shared by the channels of one type.
    pub schema: Arc<str>,
}

/// Every channel of a log of `joints`: each joint's command, state and link, in joint order, then
/// the [`Global`] topics.
#[derive(Debug, Clone)]
pub struct Channels {
    joints: Vec<String>,
    specs: Vec<ChannelSpec>,
}

impl Channels {
    /// The channels of a log of `joints` (names, in configuration order).
    pub fn new<S: AsRef<str>>(joints: &[S]) -> Self {
        let per_joint = JointStream::ALL.map(|s| {
            let (name, schema) = match s {
                JointStream::Command => schema_of::<CommandMsg>(),
                JointStream::State => schema_of::<StateMsg>(),
                JointStream::Link => schema_of::<LinkMsg>(),
            };
            (name, Arc::<str>::from(schema))
        });
        let mut specs =
            Vec::with_capacity(joints.len() * JointStream::ALL.len() + Global::ALL.len());
        for j in joints {
            for (stream, (name, schema)) in JointStream::ALL.iter().zip(&per_joint) {
                specs.push(ChannelSpec {
                    topic: stream.topic(j.as_ref()),
                    schema_name: name,
                    schema: schema.clone(),
                });
            }
        }
        for g in Global::ALL {
            let (name, schema) = g.spec();
            specs.push(ChannelSpec {
                topic: g.topic().to_owned(),
                schema_name: name,
                schema: schema.into(),
            });
        }
        Channels {
            joints: joints.iter().map(|j| j.as_ref().to_owned()).collect(),
            specs,
        }
    }

    /// Every channel, in the order of their [`ChannelIx`].
    pub fn specs(&self) -> &[ChannelSpec] {
        &self.specs
    }

    /// The joint names, in configuration order.
    pub fn joints(&self) -> &[String] {
        &self.joints
    }

    /// Joint `joint`'s `stream`; `None` beyond the joints.
    pub fn joint(&self, joint: usize, stream: JointStream) -> Option<ChannelIx> {
        let s = JointStream::ALL.iter().position(|x| *x == stream)?;
        (joint < self.joints.len()).then_some(ChannelIx(joint * JointStream::ALL.len() + s))
    }

    /// A global topic.
    pub fn global(&self, topic: Global) -> ChannelIx {
        let g = Global::ALL.iter().position(|x| *x == topic).unwrap_or(0);
        ChannelIx(self.joints.len() * JointStream::ALL.len() + g)
    }

    /// The channel of a topic name; `None` for a topic this log does not have.
    pub fn of_topic(&self, topic: &str) -> Option<ChannelIx> {
        if let Some((name, stream)) = parse_joint_topic(topic) {
            let j = self.joints.iter().position(|n| n == name)?;
            return self.joint(j, stream);
        }
        Global::ALL
            .into_iter()
            .find(|g| g.topic() == topic)
            .map(|g| self.global(g))
    }

    /// Which joint stream `ix` is; `None` for a global topic.
    pub fn stream_of(&self, ix: ChannelIx) -> Option<JointStream> {
        (ix.0 < self.joints.len() * JointStream::ALL.len())
            .then(|| JointStream::ALL[ix.0 % JointStream::ALL.len()])
    }
}

/// A message encoded for its channel; the bytes live in the [`Encoder`] until its next message.
#[derive(Debug, Clone, Copy)]
pub struct Encoded<'a> {
    /// The channel it goes on.
    pub channel: ChannelIx,
    /// Its JSON.
    pub data: &'a [u8],
}

/// Encodes each topic's message type, and only that, to JSON for its channel. It reuses one
/// buffer, so encoding does not allocate once the buffer has grown to the largest message.
#[derive(Debug, Clone)]
pub struct Encoder {
    channels: Channels,
    buf: Vec<u8>,
}

impl Encoder {
    /// An encoder for the channels of `channels`.
    pub fn new(channels: Channels) -> Self {
        Encoder {
            channels,
            buf: Vec::with_capacity(512),
        }
    }

    /// The channels it encodes for.
    pub fn channels(&self) -> &Channels {
        &self.channels
    }

    fn encode<T: LogMessage>(
        &mut self,
        channel: Option<ChannelIx>,
        joint: usize,
        msg: &T,
    ) -> Result<Encoded<'_>, WriteError> {
        let channel = channel.ok_or(WriteError::NoJoint(joint))?;
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, msg)?;
        Ok(Encoded {
            channel,
            data: &self.buf,
        })
    }

    fn joint_msg<T: LogMessage>(
        &mut self,
        joint: usize,
        stream: JointStream,
        msg: &T,
    ) -> Result<Encoded<'_>, WriteError> {
        let ix = self.channels.joint(joint, stream);
        self.encode(ix, joint, msg)
    }

    fn global_msg<T: LogMessage>(
        &mut self,
        topic: Global,
        msg: &T,
    ) -> Result<Encoded<'_>, WriteError> {
        let ix = self.channels.global(topic);
        self.encode(Some(ix), 0, msg)
    }

    /// `/joint/{name}/command` of joint `joint`.
    pub fn command(&mut self, joint: usize, msg: &CommandMsg) -> Result<Encoded<'_>, WriteError> {
        self.joint_msg(joint, JointStream::Command, msg)
    }

    /// `/joint/{name}/state` of joint `joint`.
    pub fn state(&mut self, joint: usize, msg: &StateMsg) -> Result<Encoded<'_>, WriteError> {
        self.joint_msg(joint, JointStream::State, msg)
    }

    /// `/joint/{name}/link` of joint `joint`.
    pub fn link(&mut self, joint: usize, msg: &LinkMsg) -> Result<Encoded<'_>, WriteError> {
        self.joint_msg(joint, JointStream::Link, msg)
    }

    /// `/osc/in`.
    pub fn osc_in(&mut self, msg: &OscInMsg) -> Result<Encoded<'_>, WriteError> {
        self.global_msg(Global::OscIn, msg)
    }

    /// `/events`.
    pub fn event(&mut self, msg: &EventMsg) -> Result<Encoded<'_>, WriteError> {
        self.global_msg(Global::Events, msg)
    }

    /// `/stats`.
    pub fn stats(&mut self, msg: &StatsMsg) -> Result<Encoded<'_>, WriteError> {
        self.global_msg(Global::Stats, msg)
    }

    /// `/log`.
    pub fn log(&mut self, msg: &LogMsg) -> Result<Encoded<'_>, WriteError> {
        self.global_msg(Global::Log, msg)
    }

    /// `/config`.
    pub fn config(&mut self, msg: &ConfigMsg) -> Result<Encoded<'_>, WriteError> {
        self.global_msg(Global::Config, msg)
    }

    /// `/sim/contact`.
    pub fn sim_contact(&mut self, msg: &ContactMsg) -> Result<Encoded<'_>, WriteError> {
        self.global_msg(Global::SimContact, msg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_topic_has_one_channel_and_finds_it_again() {
        let ch = Channels::new(&["shoulder", "elbow"]);
        assert_eq!(ch.specs().len(), 2 * 3 + Global::ALL.len());
        for (i, spec) in ch.specs().iter().enumerate() {
            let ix = ch.of_topic(&spec.topic).expect("its own topic");
            assert_eq!(ix.get(), i, "{}", spec.topic);
        }
        assert_eq!(
            ch.joint(1, JointStream::Link)
                .map(|ix| ch.specs()[ix.get()].topic.as_str()),
            Some("/joint/elbow/link")
        );
        assert_eq!(ch.joint(2, JointStream::Link), None);
        assert_eq!(ch.of_topic("/joint/wrist/link"), None);
        assert_eq!(ch.of_topic("/nope"), None);
        assert_eq!(
            ch.stream_of(ch.joint(1, JointStream::State).unwrap()),
            Some(JointStream::State)
        );
        assert_eq!(ch.stream_of(ch.global(Global::Events)), None);
        let events = &ch.specs()[ch.global(Global::Events).get()];
        assert_eq!(events.schema_name, EventMsg::SCHEMA_NAME);
        assert_eq!(&*events.schema, EventMsg::schema());
    }

    #[test]
    fn the_encoder_writes_a_topics_type_on_its_channel_and_refuses_a_joint_beyond() {
        let ch = Channels::new(&["shoulder"]);
        let mut enc = Encoder::new(ch.clone());
        let e = enc.link(0, &LinkMsg { angle: 0.5 }).unwrap();
        assert_eq!(e.channel, ch.joint(0, JointStream::Link).unwrap());
        assert_eq!(e.data, br#"{"angle":0.5}"#);
        assert!(matches!(
            enc.link(1, &LinkMsg { angle: 0.5 }),
            Err(WriteError::NoJoint(1))
        ));
    }
}
