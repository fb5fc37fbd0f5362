//! Why a message could not be encoded or written: one error for the encoder and the writer.

/// Why a message could not be written.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// The MCAP layer failed (I/O, compression).
    #[error(transparent)]
    Mcap(#[from] mcap::McapError),
    /// A message did not serialise (it cannot happen with this crate's types; kept honest).
    #[error("a log message did not serialise")]
    Json(#[from] serde_json::Error),
    /// A joint index beyond the joints the file was created with.
    #[error("no joint #{0} in the log's channel list")]
    NoJoint(usize),
    /// A channel beyond the file's channel list (an encoder of another file's channels).
    #[error("no channel #{0} in the log's channel list")]
    NoChannel(usize),
    /// A message copied from another file on a topic the contract does not have.
    #[error("topic {0} is not in the thirdarm log contract")]
    NoTopic(String),
}
