//! `thirdarm study`: the seed paper's user study as one command (docs/design.md, *User study*).
//!
//! - `study run PROTOCOL --subject ID` ([`mod@run`]) drives a running daemon (or one it starts on the
//!   simulated arm) through a subject's session: the counterbalanced order of conditions, each
//!   switched over OSC and confirmed by the daemon before its block, the block script, and the
//!   ratings after each block from the terminal or a tablet, written to the study directory's
//!   CSV and the daemon's log as they arrive.
//! - `study summary LOG_OR_CSV...` ([`mod@summary`]) computes the study's statistics from those
//!   answers with `thirdarm_study`.
//!
//! The pieces: [`super::daemon_link`] is the OSC link to the daemon, [`answers`] where the answers come
//! from (terminal, tablet), [`dir`] the study directory (enrolment, answers table).

mod answers;
mod dir;
mod run;
mod summary;
mod web;

use std::net::SocketAddr;
use std::path::PathBuf;

use crate::outcome::CmdResult;

/// Arguments of `thirdarm study`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, clap::Subcommand)]
enum Command {
    /// Run one subject's session of a study protocol; run it again with the same subject to
    /// resume an interrupted session at its first block with incomplete ratings.
    Run(Box<RunArgs>),
    /// Summarise a study from its answers table(s) (ratings.csv) or the daemon's log(s).
    Summary(SummaryArgs),
}

/// Arguments of `thirdarm study run`.
#[derive(Debug, clap::Args)]
#[command(
    after_help = "The session: enrolment (the subject's number decides the order of \
    conditions), the subject data, then per block: the condition switched on the daemon and \
    confirmed by its /arm/{joint}/shaper/active reply, the block script, the arm homed, the \
    ratings; last the forced choice between the moving conditions and a free comment.\n\n\
    Every answer is appended to STUDY_DIR/ratings.csv (and fsynced) and sent to the daemon as \
    /annotate records, which it logs as /events. Examples:\n  \
    thirdarm study run examples/study/protocol.toml --subject p01 --sim\n  \
    thirdarm run --config arm.toml --reply 127.0.0.1:7401 &   # a real arm\n  \
    thirdarm study run protocol.toml --subject p02 --daemon 127.0.0.1:7400 \
    --tablet 192.168.1.30:9000 --tablet-listen 0.0.0.0:7402\n  \
    thirdarm study run protocol.toml --subject p03 --sim --web 0.0.0.0:8080 \
    --web-allow 192.168.1.0/24   # rate on http://THIS-HOST:8080/ from a tablet"
)]
pub struct RunArgs {
    /// The protocol file (TOML; examples/study/protocol.toml is a sample).
    protocol: PathBuf,
    /// The subject's id (letters, digits, `-`, `_`).
    #[arg(long)]
    subject: String,
    /// The study directory: enrolment (subjects.csv), answers (ratings.csv) and, with --sim, the
    /// daemon's logs (logs/).
    #[arg(long, value_name = "STUDY_DIR", default_value = "study")]
    dir: PathBuf,
    /// Start the daemon on the simulated arm (`thirdarm run --sim`) for this session, with its
    /// replies sent to --replies: for tests and rehearsal.
    #[arg(long, conflicts_with = "daemon")]
    sim: bool,
    /// The running daemon's OSC address (its osc.listen); its osc.reply must be --replies.
    #[arg(long, value_name = "ADDR", default_value = "127.0.0.1:7400")]
    daemon: SocketAddr,
    /// Where this runner receives the daemon's replies (the daemon's osc.reply or --reply;
    /// default 127.0.0.1:7401, the daemon's default; with --sim any free port).
    #[arg(long, value_name = "ADDR")]
    replies: Option<SocketAddr>,
    /// The tablet's OSC address: ratings, choice and comment are asked there (/study/ask...)
    /// instead of in the terminal, and each answer acknowledged or refused there.
    #[arg(long, value_name = "ADDR", requires = "tablet_listen")]
    tablet: Option<SocketAddr>,
    /// Where this runner receives the tablet's /study/rating, /study/choice, /study/comment.
    #[arg(long, value_name = "ADDR", requires = "tablet")]
    tablet_listen: Option<SocketAddr>,
    /// Serve the rating page here (http://ADDR/): ratings, choice and comment are asked in the
    /// browser of any tablet or laptop instead of in the terminal. Port 0 picks a free one
    /// (printed).
    #[arg(long, value_name = "ADDR", conflicts_with = "tablet")]
    web: Option<SocketAddr>,
    /// The hosts that may open the rating page, as addresses or CIDR ranges, comma-separated
    /// (default: this host only). Needed to serve --web on a network address.
    #[arg(long, value_name = "HOSTS", value_delimiter = ',', requires = "web")]
    web_allow: Option<Vec<String>>,
    /// The running daemon's log file (its running line names it): the calibration block fits
    /// it. With --sim the runner knows it.
    #[arg(long, value_name = "FILE")]
    daemon_log: Option<PathBuf>,
    /// Enrol the subject (if new) and print the session's blocks, without running it.
    #[arg(long)]
    plan: bool,
    /// A subject measure given on the command line (repeatable): NAME=VALUE; the measures not
    /// given are asked in the terminal.
    #[arg(long, value_name = "NAME=VALUE")]
    measure: Vec<String>,
}

/// Arguments of `thirdarm study summary`.
#[derive(Debug, clap::Args)]
#[command(
    after_help = "Per condition and item: the mean rating and its 95 % t interval. Per \
    condition: the comfort score, the mean over subjects of each subject's mean rating. The \
    forced choice: each condition's share with its Wilson interval. The paired test: Wilcoxon \
    signed-rank of the --pair conditions' comfort (zero differences dropped, ties mid-ranked, \
    exact p up to 25 pairs, else the tie-corrected normal approximation) with the matched-pairs \
    rank-biserial correlation. Spearman's rho of comfort with each numeric subject measure.\n\n\
    Give the answers tables (ratings.csv) or the daemon's logs (*.mcap); an answer found in \
    several files counts once."
)]
pub struct SummaryArgs {
    /// Answers tables (`*.csv`) or daemon logs (`*.mcap`).
    #[arg(required = true, value_name = "LOG_OR_CSV")]
    files: Vec<PathBuf>,
    /// Print one JSON object on stdout instead of the tables.
    #[arg(long)]
    json: bool,
    /// Write comfort.svg (comfort per condition with intervals) and preference.svg into DIR.
    #[arg(long, value_name = "DIR")]
    svg: Option<PathBuf>,
    /// The paired test's two conditions, A,B: A's comfort against B's [default:
    /// shaped,unshaped, when the files have both].
    #[arg(long, value_name = "A,B")]
    pair: Option<String>,
    /// Add percentile bootstrap intervals (10 000 resamples) from this seed.
    #[arg(long, value_name = "SEED")]
    bootstrap: Option<u64>,
}

/// Run `thirdarm study`.
pub fn run(args: Args) -> CmdResult {
    match args.command {
        Command::Run(a) => run::run(*a),
        Command::Summary(a) => summary::run(a),
    }
}
