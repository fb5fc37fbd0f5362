//! The live view (`[foxglove]`): a Foxglove WebSocket server, from Foxglove's own SDK, on a thread
//! of its own, with every channel of the log ([`thirdarm_log::Channels`]: the same topics,
//! schemas and JSON bytes as a file).
//!
//! It is fed from the logger thread, never from the control thread: the logger hands each
//! message it has encoded for the file to [`LiveFeed::offer`], which keeps one in
//! `foxglove.decimate` of each joint stream of the channels a viewer has subscribed to; every
//! [`BATCH_EVERY`] what was kept goes as one batch on a bounded queue to this thread, and what
//! does not fit is dropped and counted (`/stats live_dropped`). A channel nobody watches costs one atomic load per message. Each viewer then has the
//! SDK's own bounded backlog, which drops its oldest messages when that viewer stops reading, so
//! one stalled viewer holds up neither the others nor the logger.
//!
//! Hosts: when the listen address is loopback and `foxglove.allow` admits this host, the SDK
//! listens there itself. Otherwise a front door of ours listens, closes every connection from a
//! host outside `foxglove.allow` at once (counted, `/stats live_foreign`, and the first hosts
//! named in a warning), and joins the others to the SDK's server on a loopback port.
//!
//! `/config` is sent to each viewer when it subscribes to it: the SDK keeps no message, and a
//! viewer that connects late should see the configuration as a file shows it.

use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{Context, PartialMetadata, RawChannel, Schema, WebSocketServer};
use thirdarm_log::{ChannelIx, Channels, Encoded, Global, MESSAGE_ENCODING, SCHEMA_ENCODING};
use tokio::sync::{mpsc, oneshot};

use crate::config::{Decimation, ForeignHosts, FoxgloveConfig, IpRange, FOREIGN_LOGGED};
use crate::server_thread::ServerThread;

/// How often the logger hands what it kept to the live view: one wake-up of its thread, and of
/// each viewer's connection, per batch instead of per message, which is most of what serving a
/// viewer costs. A viewer's plots then move on ten times a second, each message still at its
/// own time.
pub const BATCH_EVERY: Duration = Duration::from_millis(100);
/// Batches the queue to the live view holds before the logger drops (two seconds' worth).
pub const QUEUE_BATCHES: usize = 20;
/// Messages one batch may hold: beyond, they are dropped (over 100 kHz of messages).
pub const BATCH_MAX: usize = 2048;

/// The live view's counters for `/stats`, read at one instant.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LiveCounts {
    /// Viewers connected now.
    pub viewers: u64,
    /// Messages dropped because the queue to the live view was full, since start.
    pub dropped: u64,
    /// Connections from hosts outside `foxglove.allow`, closed at once, since start.
    pub foreign: u64,
}

#[derive(Debug, Default)]
struct Counters {
    viewers: AtomicU64,
    dropped: AtomicU64,
    foreign: AtomicU64,
}

/// One message on its way to the viewers.
struct Sample {
    channel: ChannelIx,
    log_time: u64,
    data: Vec<u8>,
}

/// The logger's end: decimates, batches and queues; never blocks.
pub struct LiveFeed {
    tx: mpsc::Sender<Vec<Sample>>,
    /// What was kept since the last batch went.
    batch: Vec<Sample>,
    sent_at: Instant,
    /// The SDK's channel of each [`ChannelIx`], to ask whether anybody watches it.
    channels: Arc<[Arc<RawChannel>]>,
    /// Keep one message in `every[ix]` of each channel ...
    every: Vec<u32>,
    /// ... counting the ones skipped since the last kept.
    skipped: Vec<u32>,
    counters: Arc<Counters>,
}

impl LiveFeed {
    /// A feed of the SDK's channels `raw` (one per channel of `channels`, in order), with the
    /// receiving end of its queue.
    fn new(
        raw: Arc<[Arc<RawChannel>]>,
        channels: &Channels,
        decimate: &Decimation,
        counters: Arc<Counters>,
    ) -> (LiveFeed, mpsc::Receiver<Vec<Sample>>) {
        let (tx, rx) = mpsc::channel(QUEUE_BATCHES);
        let feed = LiveFeed {
            tx,
            batch: Vec::new(),
            sent_at: Instant::now(),
            skipped: vec![0; raw.len()],
            channels: raw,
            every: every(channels, decimate),
            counters,
        };
        (feed, rx)
    }

    /// Offer a message the logger encoded, logged at `log_time` (Unix ns).
    pub fn offer(&mut self, msg: Encoded<'_>, log_time: u64) {
        let ix = msg.channel.get();
        if !self.channels.get(ix).is_some_and(|c| c.has_sinks()) {
            return;
        }
        if self.skipped[ix] + 1 < self.every[ix] {
            self.skipped[ix] += 1;
            return;
        }
        self.skipped[ix] = 0;
        if self.batch.len() >= BATCH_MAX {
            self.counters.dropped.fetch_add(1, Ordering::Relaxed);
            return;
        }
        self.batch.push(Sample {
            channel: msg.channel,
            log_time,
            data: msg.data.to_vec(),
        });
    }

    /// Hand what was kept to the live view once [`BATCH_EVERY`] has passed since the last
    /// batch went; when its queue is full the batch is dropped and counted. The logger calls
    /// this each time round its loop.
    pub fn send_due(&mut self, now: Instant) {
        if self.batch.is_empty() || now.duration_since(self.sent_at) < BATCH_EVERY {
            return;
        }
        self.sent_at = now;
        let batch = std::mem::take(&mut self.batch);
        if let Err(mpsc::error::TrySendError::Full(b)) = self.tx.try_send(batch) {
            self.counters
                .dropped
                .fetch_add(b.len() as u64, Ordering::Relaxed);
        }
    }

    /// The counters now.
    pub fn counts(&self) -> LiveCounts {
        counts(&self.counters)
    }
}

fn counts(c: &Counters) -> LiveCounts {
    LiveCounts {
        viewers: c.viewers.load(Ordering::Relaxed),
        dropped: c.dropped.load(Ordering::Relaxed),
        foreign: c.foreign.load(Ordering::Relaxed),
    }
}

/// The running live view; [`LiveView::shutdown`] (or dropping it) stops it.
pub struct LiveView {
    addr: SocketAddr,
    thread: ServerThread,
}

impl LiveView {
    /// Where viewers connect (`ws://` this address).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Stop the server and wait for its thread.
    pub fn shutdown(self) {
        self.thread.stop();
    }
}

/// How many of each channel's messages make one sent: the joint streams' decimation, 1 for the
/// global topics.
fn every(channels: &Channels, d: &Decimation) -> Vec<u32> {
    channels
        .specs()
        .iter()
        .map(|spec| {
            channels
                .of_topic(&spec.topic)
                .and_then(|ix| channels.stream_of(ix))
                .map_or(1, |s| d.of(s).max(1))
        })
        .collect()
}

/// Whether the SDK may listen on `listen` itself: a loopback address, which only this host can
/// reach, that `allow` lets in.
fn direct(listen: SocketAddr, allow: &[IpRange]) -> bool {
    let ip = listen.ip();
    ip.is_loopback() && allow.iter().any(|r| r.contains(ip))
}

/// Start the live view on `addr` with the channels of `channels`; `config_json` is the `/config`
/// message each viewer gets. Binding errors are returned here, before anything runs.
pub fn spawn(
    cfg: &FoxgloveConfig,
    addr: SocketAddr,
    channels: &Channels,
    config_json: Vec<u8>,
) -> anyhow::Result<(LiveView, LiveFeed)> {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let ctx = Context::new();
    let raw = register(&ctx, channels)?;
    let counters = Arc::new(Counters::default());
    let listener = Arc::new(Viewers {
        config: raw[channels.global(Global::Config).get()].clone(),
        config_json,
        counters: counters.clone(),
    });
    let direct = direct(addr, &cfg.allow);
    let sdk_addr = if direct {
        addr
    } else {
        SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), 0)
    };
    let server = runtime.block_on(
        WebSocketServer::new()
            .name(concat!("thirdarm ", env!("CARGO_PKG_VERSION")))
            .context(&ctx)
            .listener(listener)
            .bind(sdk_addr.ip().to_string(), sdk_addr.port())
            .start(),
    )?;
    let (door, local) = if direct {
        (None, SocketAddr::new(addr.ip(), server.port()))
    } else {
        let door = std::net::TcpListener::bind(addr)?;
        door.set_nonblocking(true)?;
        let local = door.local_addr()?;
        let inner = SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), server.port());
        (Some((door, inner)), local)
    };
    let (feed, rx) = LiveFeed::new(raw.clone(), channels, &cfg.decimate, counters.clone());
    let allow = cfg.allow.clone();
    let thread = ServerThread::spawn("thirdarm-live", runtime, move |stopped| async move {
        let door = door.map(|(door, inner)| tokio::spawn(front_door(door, inner, allow, counters)));
        forward(rx, &raw, stopped).await;
        if let Some(d) = door {
            d.abort();
        }
        server.stop().wait().await;
        // The channels go with the context; nothing is logged on them any more.
        drop(ctx);
    })?;
    Ok((
        LiveView {
            addr: local,
            thread,
        },
        feed,
    ))
}

/// The SDK's channel of each of `channels`, in `ctx`.
fn register(ctx: &Arc<Context>, channels: &Channels) -> anyhow::Result<Arc<[Arc<RawChannel>]>> {
    let raw: Vec<Arc<RawChannel>> = channels
        .specs()
        .iter()
        .map(|spec| {
            ctx.channel_builder(spec.topic.clone())
                .message_encoding(MESSAGE_ENCODING)
                .schema(Schema::new(
                    spec.schema_name,
                    SCHEMA_ENCODING,
                    spec.schema.as_bytes().to_vec(),
                ))
                .build_raw()
        })
        .collect::<Result<_, _>>()?;
    Ok(raw.into())
}

/// Pass the queued messages to the SDK's channels until told to stop.
async fn forward(
    mut rx: mpsc::Receiver<Vec<Sample>>,
    channels: &[Arc<RawChannel>],
    mut stopped: oneshot::Receiver<()>,
) {
    loop {
        tokio::select! {
            batch = rx.recv() => match batch {
                Some(b) => for s in b {
                    channels[s.channel.get()]
                        .log_with_meta(&s.data, PartialMetadata::with_log_time(s.log_time));
                },
                None => return,
            },
            _ = &mut stopped => return,
        }
    }
}

/// Accept viewers on `door`, close those from outside `allow`, and join the others to the SDK's
/// server at `inner`.
async fn front_door(
    door: std::net::TcpListener,
    inner: SocketAddr,
    allow: Vec<IpRange>,
    counters: Arc<Counters>,
) {
    let Ok(door) = tokio::net::TcpListener::from_std(door) else {
        tracing::error!(
            "the live view's listening socket could not be used; no viewer can connect"
        );
        return;
    };
    let mut seen = ForeignHosts::default();
    loop {
        let (mut viewer, peer) = match door.accept().await {
            Ok(c) => c,
            // Out of file descriptors, say: wait rather than spin, and try again.
            Err(_) => {
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        if !allow.iter().any(|r| r.contains(peer.ip())) {
            counters.foreign.fetch_add(1, Ordering::Relaxed);
            let why = format!(
                "a viewer from {} was refused: the host is outside foxglove.allow",
                peer.ip()
            );
            match seen.note(peer.ip()) {
                None => {}
                Some(false) => tracing::warn!("{why} (only counted from now on)"),
                Some(true) => tracing::warn!(
                    "{why}; {FOREIGN_LOGGED} hosts outside it have tried, further ones are only \
                     counted (/stats live_foreign)"
                ),
            }
            continue;
        }
        tokio::spawn(async move {
            if let Ok(mut server) = tokio::net::TcpStream::connect(inner).await {
                let _ = viewer.set_nodelay(true);
                let _ = server.set_nodelay(true);
                let _ = tokio::io::copy_bidirectional(&mut viewer, &mut server).await;
            }
        });
    }
}

/// What the server tells us of its viewers.
struct Viewers {
    config: Arc<RawChannel>,
    config_json: Vec<u8>,
    counters: Arc<Counters>,
}

impl ServerListener for Viewers {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        if channel.id() == self.config.id() {
            self.config.log_with_meta_to_sink(
                &self.config_json,
                PartialMetadata::with_log_time(crate::rt::unix_ns()),
                client.sink_id(),
            );
        }
    }

    fn on_client_connect(&self) {
        self.count(1);
    }

    fn on_client_disconnect(&self) {
        self.count(-1);
    }
}

impl Viewers {
    fn count(&self, delta: i64) {
        let _ = self
            .counters
            .viewers
            .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |v| {
                Some(v.saturating_add_signed(delta))
            });
    }
}

#[cfg(test)]
mod tests {
    use std::num::NonZeroU64;

    use foxglove::{Metadata, Sink, SinkId};
    use thirdarm_log::{CommandMsg, Encoder, EventMsg, JointStream};

    use super::*;

    /// A sink that subscribes to every channel and drops what it gets: a viewer watching all.
    struct Watcher(SinkId);

    impl Sink for Watcher {
        fn id(&self) -> SinkId {
            self.0
        }
        fn log(
            &self,
            _: &RawChannel,
            _: &[u8],
            _: &Metadata,
        ) -> Result<(), foxglove::FoxgloveError> {
            Ok(())
        }
    }

    type Setup = (Arc<Context>, LiveFeed, mpsc::Receiver<Vec<Sample>>, Encoder);

    fn setup(watched: bool) -> Setup {
        let channels = Channels::new(&["shoulder", "elbow"]);
        let ctx = Context::new();
        let raw = register(&ctx, &channels).unwrap();
        if watched {
            ctx.add_sink(Arc::new(Watcher(SinkId::new(NonZeroU64::new(99).unwrap()))));
        }
        let decimate = Decimation {
            command: 5,
            state: 1,
            link: 2,
        };
        let (feed, rx) = LiveFeed::new(raw, &channels, &decimate, Arc::default());
        (ctx, feed, rx, Encoder::new(channels))
    }

    const CMD: CommandMsg = CommandMsg {
        reference: 0.5,
        shaped: 0.25,
        goal: 2100,
    };

    #[test]
    fn one_in_n_of_a_joint_stream_goes_live_and_every_event() {
        let (_ctx, mut feed, mut rx, mut enc) = setup(true);
        for t in 0..20 {
            feed.offer(enc.command(1, &CMD).unwrap(), t);
        }
        for t in 0..3 {
            let e = EventMsg::Condition { label: "a".into() };
            feed.offer(enc.event(&e).unwrap(), 100 + t);
        }
        let start = feed.sent_at;
        feed.send_due(start + BATCH_EVERY / 2);
        assert!(rx.try_recv().is_err(), "no batch before its time");
        feed.send_due(start + BATCH_EVERY);
        let got: Vec<_> = rx
            .try_recv()
            .unwrap()
            .into_iter()
            .map(|s| (s.channel, s.log_time))
            .collect();
        let cmd = enc.channels().joint(1, JointStream::Command).unwrap();
        let events = enc.channels().global(Global::Events);
        let want: Vec<_> = [4, 9, 14, 19]
            .map(|t| (cmd, t))
            .into_iter()
            .chain([100, 101, 102].map(|t| (events, t)))
            .collect();
        assert_eq!(got, want);
        assert_eq!(feed.counts(), LiveCounts::default());
    }

    #[test]
    fn nothing_is_queued_while_nobody_watches() {
        let (_ctx, mut feed, mut rx, mut enc) = setup(false);
        for t in 0..100 {
            feed.offer(enc.command(0, &CMD).unwrap(), t);
        }
        feed.send_due(feed.sent_at + BATCH_EVERY);
        assert!(rx.try_recv().is_err());
    }

    #[test]
    fn a_full_batch_or_queue_drops_and_counts() {
        let (_ctx, mut feed, _rx, mut enc) = setup(true);
        let e = EventMsg::Condition { label: "a".into() };
        let extra = 7;
        for t in 0..(BATCH_MAX + extra) as u64 {
            feed.offer(enc.event(&e).unwrap(), t);
        }
        assert_eq!(feed.counts().dropped, extra as u64);
        // A live thread that takes nothing: the full batch is the first of the queue, then
        // single messages fill it, then each batch is dropped whole.
        let mut now = feed.sent_at + BATCH_EVERY;
        feed.send_due(now);
        for _ in 0..QUEUE_BATCHES + 2 {
            now += BATCH_EVERY;
            feed.offer(enc.event(&e).unwrap(), 0);
            feed.send_due(now);
        }
        assert_eq!(feed.counts().dropped, extra as u64 + 3);
    }

    #[test]
    fn the_sdk_listens_itself_only_where_no_other_host_can_reach() {
        let lo: SocketAddr = "127.0.0.1:8765".parse().unwrap();
        let any: SocketAddr = "0.0.0.0:8765".parse().unwrap();
        assert!(direct(lo, &IpRange::LOOPBACK));
        assert!(!direct(any, &IpRange::LOOPBACK));
        let lan: Vec<IpRange> = vec!["192.168.1.0/24".parse().unwrap()];
        assert!(
            !direct(lo, &lan),
            "this host is not allowed, so the door must refuse it"
        );
    }
}
