//! Topic names of the log: the fixed global topics and the per-joint ones, with the parser that
//! inverts the per-joint names so readers never match topic strings of their own.

/// Topic of the effective configuration ([`ConfigMsg`](crate::ConfigMsg)), written once per file.
pub const CONFIG_TOPIC: &str = "/config";
/// Topic of every OSC message received ([`OscInMsg`](crate::OscInMsg)).
pub const OSC_IN_TOPIC: &str = "/osc/in";
/// Topic of discrete events ([`EventMsg`](crate::EventMsg)).
pub const EVENTS_TOPIC: &str = "/events";
/// Topic of the 1 Hz loop statistics ([`StatsMsg`](crate::StatsMsg)).
pub const STATS_TOPIC: &str = "/stats";
/// Topic of log lines ([`LogMsg`](crate::LogMsg), `foxglove.Log`).
pub const LOG_TOPIC: &str = "/log";
/// Topic of the simulated drum heads' contacts ([`ContactMsg`](crate::ContactMsg)): the truth a
/// `run --sim` log holds for checking when the stick met the drum. Empty on hardware.
pub const SIM_CONTACT_TOPIC: &str = "/sim/contact";

/// Which per-joint stream a topic carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointStream {
    /// `/joint/{name}/command` ([`CommandMsg`](crate::CommandMsg)).
    Command,
    /// `/joint/{name}/state` ([`StateMsg`](crate::StateMsg)).
    State,
    /// `/joint/{name}/link` ([`LinkMsg`](crate::LinkMsg)).
    Link,
}

impl JointStream {
    /// Every stream, in the order a joint's channels are registered.
    pub const ALL: [JointStream; 3] = [JointStream::Command, JointStream::State, JointStream::Link];

    /// The last component of the topic.
    pub fn suffix(self) -> &'static str {
        match self {
            JointStream::Command => "command",
            JointStream::State => "state",
            JointStream::Link => "link",
        }
    }

    /// This stream's topic for `joint`: `/joint/{joint}/{suffix}`.
    pub fn topic(self, joint: &str) -> String {
        format!("/joint/{joint}/{}", self.suffix())
    }
}

/// Topic of a joint's per-tick command: `/joint/{joint}/command`.
pub fn command_topic(joint: &str) -> String {
    JointStream::Command.topic(joint)
}

/// Topic of a joint's servo state: `/joint/{joint}/state`.
pub fn state_topic(joint: &str) -> String {
    JointStream::State.topic(joint)
}

/// Topic of a joint's measured link angle: `/joint/{joint}/link`.
pub fn link_topic(joint: &str) -> String {
    JointStream::Link.topic(joint)
}

/// Split a per-joint topic into its joint name and stream; `None` for any other topic.
pub fn parse_joint_topic(topic: &str) -> Option<(&str, JointStream)> {
    let rest = topic.strip_prefix("/joint/")?;
    let (joint, suffix) = rest.rsplit_once('/')?;
    if joint.is_empty() || joint.contains('/') {
        return None;
    }
    let stream = JointStream::ALL
        .into_iter()
        .find(|s| s.suffix() == suffix)?;
    Some((joint, stream))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_topics_round_trip() {
        for (f, s) in [
            (command_topic as fn(&str) -> String, JointStream::Command),
            (state_topic, JointStream::State),
            (link_topic, JointStream::Link),
        ] {
            assert_eq!(parse_joint_topic(&f("shoulder")), Some(("shoulder", s)));
        }
        assert_eq!(command_topic("elbow"), "/joint/elbow/command");
        assert_eq!(state_topic("elbow"), "/joint/elbow/state");
        assert_eq!(link_topic("elbow"), "/joint/elbow/link");
        assert_eq!(parse_joint_topic("/joint//link"), None);
        assert_eq!(parse_joint_topic("/joint/a/b/link"), None);
        assert_eq!(parse_joint_topic("/joint/a/torque"), None);
        assert_eq!(parse_joint_topic(STATS_TOPIC), None);
    }
}
