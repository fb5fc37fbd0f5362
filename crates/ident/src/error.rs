//! The ways identification can fail on its input, each with what went wrong, where, and what to do.

/// Why a log could not be turned into a fit. Every variant is the user's input being unusable
/// (the CLI exits 2 on all of them).
#[derive(Debug, thiserror::Error)]
pub enum IdentError {
    /// The bytes are not an MCAP file at all.
    #[error("{path}: not an MCAP file ({reason}); pass a log written by `thirdarm run`")]
    NotMcap {
        /// The file, as given.
        path: String,
        /// What the MCAP reader said.
        reason: String,
    },
    /// The file holds no message at all (or was cut before its first chunk).
    #[error("{path}: the log holds no messages{lost}; record a run first")]
    Empty {
        /// The file, as given.
        path: String,
        /// A note on bytes lost to truncation, or empty.
        lost: String,
    },
    /// The requested joint has no topics in the log.
    #[error("joint `{joint}` is not in the log; joints present: {available}")]
    UnknownJoint {
        /// The joint asked for.
        joint: String,
        /// The joints that are present, comma separated (or "none").
        available: String,
    },
    /// No `--joint` was given and the log holds several joints with a response.
    #[error("the log holds several joints ({available}); choose one with --joint NAME")]
    AmbiguousJoint {
        /// The joints that are present, comma separated.
        available: String,
    },
    /// A topic the fit needs is missing.
    #[error("joint `{joint}`: no `{topic}` messages in the log; {hint}")]
    MissingTopic {
        /// The joint.
        joint: String,
        /// The topic that is missing.
        topic: String,
        /// What to do about it.
        hint: &'static str,
    },
    /// Every candidate segment was rejected.
    #[error("joint `{joint}`: no usable vibration segment ({reasons}); record moves that ring, or free releases")]
    NoSegments {
        /// The joint.
        joint: String,
        /// Each rejected segment with its reason, `;` separated (or "no commanded move or release found").
        reasons: String,
    },
    /// A numeric series cannot be fitted (too short, not finite, no oscillation).
    #[error("{0}")]
    Unfittable(String),
}
