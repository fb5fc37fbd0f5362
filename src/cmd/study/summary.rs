//! `thirdarm study summary`: the study's statistics from its answers tables or the daemon's
//! logs, as tables, JSON and SVG charts.
//!
//! Reading, the statistics and the output are separate steps. The physics of each condition
//! (residual vibration, time penalty) comes from the same logs through `thirdarm report`'s
//! analysis: [`Answers::blocks`] holds each block's log and time window by condition, and
//! [`physics`] sums the moves of every block up by condition, so that comfort can be read
//! against vibration and delay.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use serde::Serialize;
use thirdarm_log::EventMsg;
use thirdarm_study::stats::PMethod;
use thirdarm_study::summary::{summarise, Estimate, Options, Summary};
use thirdarm_study::table::{self, Kind, Row};

use super::SummaryArgs;
use crate::outcome::{CmdError, CmdResult};
use crate::plot::BarChart;

/// One block's stretch of a daemon log: where the physics of its condition is to be measured.
#[derive(Debug, Clone, Serialize)]
pub struct BlockWindow {
    /// The log file.
    pub log: PathBuf,
    /// The subject.
    pub subject: String,
    /// The block, from 1.
    pub block: i64,
    /// Its condition.
    pub condition: String,
    /// Its start and end, s since the Unix epoch (`log_time` of its `study_block` events).
    pub start: f64,
    /// The end; NaN (null) when the log stops inside the block.
    pub end: f64,
}

/// Everything read from the files given.
struct Answers {
    rows: Vec<Row>,
    blocks: Vec<BlockWindow>,
}

/// The JSON document: the summary, the blocks of the logs and the physics per condition.
#[derive(Serialize)]
struct Document<'a> {
    #[serde(flatten)]
    summary: &'a Summary,
    blocks: &'a [BlockWindow],
    physics: &'a [Physics],
}

/// What the moves of one condition's blocks did, measured on the logs (`thirdarm report`).
#[derive(Debug, Clone, Serialize)]
pub struct Physics {
    /// The condition.
    pub condition: String,
    /// Moves with a measured residual (the joints with a link angle).
    pub moves: usize,
    /// Mean time penalty of those moves (s).
    pub penalty_s: f64,
    /// Mean and largest residual peak, % of the move's distance.
    pub residual_peak_pct: f64,
    /// See `residual_peak_pct`.
    pub residual_peak_pct_max: f64,
    /// Mean residual RMS, % of the move's distance.
    pub residual_rms_pct: f64,
    /// The shaping those moves ran, as `thirdarm report` labels it (`zvd 9.62/0.1 scheduled`,
    /// `off (...)`), each once, in order of first use: what the condition really was.
    pub designs: Vec<String>,
}

/// The physics of every condition over the blocks' windows, in condition order of first
/// appearance. Each log is analysed once.
fn physics(blocks: &[BlockWindow]) -> Result<Vec<Physics>, CmdError> {
    let mut reports: Vec<(PathBuf, thirdarm_report::Report)> = Vec::new();
    let mut by: Vec<(String, Vec<thirdarm_report::Move>)> = Vec::new();
    for b in blocks {
        if !reports.iter().any(|(p, _)| p == &b.log) {
            let bytes = std::fs::read(&b.log)
                .map_err(|e| CmdError::Invalid(format!("cannot read {}: {e}", b.log.display())))?;
            let run = thirdarm_report::read(&bytes)
                .map_err(|e| CmdError::Invalid(format!("{}: {e}", b.log.display())))?;
            reports.push((b.log.clone(), thirdarm_report::analyse(&run)));
        }
        let report = &reports
            .iter()
            .find(|(p, _)| p == &b.log)
            .expect("read above")
            .1;
        let origin = report.start_unix_ns as f64 * 1e-9;
        let end = if b.end.is_nan() { f64::INFINITY } else { b.end };
        let moves = report
            .moves
            .iter()
            .filter(|m| m.residual.is_some() && (b.start..end).contains(&(origin + m.start_s)))
            .cloned();
        match by.iter_mut().find(|(c, _)| c == &b.condition) {
            Some((_, v)) => v.extend(moves),
            None => by.push((b.condition.clone(), moves.collect())),
        }
    }
    Ok(by
        .into_iter()
        .map(|(condition, moves)| {
            let n = moves.len().max(1) as f64;
            let r = |f: fn(&thirdarm_report::Residual) -> f64| {
                moves.iter().filter_map(move |m| m.residual.as_ref().map(f))
            };
            Physics {
                condition,
                moves: moves.len(),
                penalty_s: moves.iter().filter_map(|m| m.penalty_s).sum::<f64>() / n,
                residual_peak_pct: r(|x| x.peak_pct).sum::<f64>() / n,
                residual_peak_pct_max: r(|x| x.peak_pct).fold(0.0, f64::max),
                residual_rms_pct: r(|x| x.rms_pct).sum::<f64>() / n,
                designs: moves.iter().fold(Vec::new(), |mut seen, m| {
                    let label = m.shaping.label();
                    if !seen.contains(&label) {
                        seen.push(label);
                    }
                    seen
                }),
            }
        })
        .collect())
}

/// Run `thirdarm study summary`.
pub fn run(args: SummaryArgs) -> CmdResult {
    let answers = read(&args.files)?;
    if !answers.rows.iter().any(|r| r.kind == Kind::Rating) {
        return Err(CmdError::Invalid("no ratings in the files given".into()));
    }
    let pair = match &args.pair {
        Some(text) => parse_pair(text, &answers.rows)?,
        None => Options::default().pair,
    };
    // The ratings' statistics, and the physics of each condition over its blocks' windows.
    let physics = physics(&answers.blocks)?;
    let summary = summarise(
        &answers.rows,
        &Options {
            pair: pair.clone(),
            bootstrap_seed: args.bootstrap,
        },
    );
    if let Some(dir) = &args.svg {
        charts(&summary, dir)?;
    }
    if args.json {
        let doc = Document {
            summary: &summary,
            blocks: &answers.blocks,
            physics: &physics,
        };
        println!(
            "{}",
            serde_json::to_string_pretty(&doc).map_err(anyhow::Error::from)?
        );
    } else {
        print_text(&summary, &pair);
        print_physics(&physics);
    }
    Ok(())
}

/// `--pair A,B`: two different conditions, each with ratings in the files.
fn parse_pair(text: &str, rows: &[Row]) -> Result<(String, String), CmdError> {
    let Some((a, b)) = text.split_once(',') else {
        return Err(CmdError::Invalid(format!(
            "--pair {text}: expected two conditions, A,B (e.g. shaped,unshaped)"
        )));
    };
    let (a, b) = (a.trim(), b.trim());
    if a == b {
        return Err(CmdError::Invalid(format!(
            "--pair {text}: a condition against itself; name two different ones"
        )));
    }
    let rated: BTreeSet<&str> = rows
        .iter()
        .filter(|r| r.kind == Kind::Rating)
        .map(|r| r.condition.as_str())
        .collect();
    for c in [a, b] {
        if !rated.contains(c) {
            let have: Vec<&str> = rated.iter().copied().collect();
            return Err(CmdError::Invalid(format!(
                "--pair {text}: no ratings in condition {c:?}; the files have {}",
                have.join(", ")
            )));
        }
    }
    Ok((a.to_owned(), b.to_owned()))
}

fn print_physics(p: &[Physics]) {
    if p.is_empty() {
        return;
    }
    println!(
        "\nphysics per condition (the moves of its blocks, from the logs):\n{:<16} {:>5} {:>10} {:>22} {:>12}  shaping",
        "condition", "moves", "penalty s", "residual peak % (max)", "residual rms %"
    );
    for c in p {
        println!(
            "{:<16} {:>5} {:>10.3} {:>13.2} ({:>6.2}) {:>12.2}  {}",
            c.condition,
            c.moves,
            c.penalty_s,
            c.residual_peak_pct,
            c.residual_peak_pct_max,
            c.residual_rms_pct,
            c.designs.join(", ")
        );
    }
}

/// The answers of every file; an answer found in several (a table and the log of the same
/// session) counts once, the last one read.
fn read(files: &[PathBuf]) -> Result<Answers, CmdError> {
    let mut rows = Vec::new();
    let mut blocks = Vec::new();
    for f in files {
        let shown = f.display();
        if f.extension().is_some_and(|x| x == "mcap") {
            let bytes = std::fs::read(f)
                .map_err(|e| CmdError::Invalid(format!("cannot read {shown}: {e}")))?;
            read_log(f, &bytes, &mut rows, &mut blocks)
                .map_err(|e| CmdError::Invalid(format!("{shown}: {e}")))?;
        } else {
            let text = std::fs::read_to_string(f)
                .map_err(|e| CmdError::Invalid(format!("cannot read {shown}: {e}")))?;
            rows.extend(
                table::parse(&text).map_err(|e| CmdError::Invalid(format!("{shown}: {e}")))?,
            );
        }
    }
    let mut seen = BTreeSet::new();
    let mut unique: Vec<Row> = rows
        .into_iter()
        .rev()
        .filter(|r| {
            seen.insert((
                r.subject.clone(),
                r.kind,
                r.block,
                r.condition.clone(),
                r.item.clone(),
            ))
        })
        .collect();
    unique.reverse();
    Ok(Answers {
        rows: unique,
        blocks,
    })
}

/// The study records of one log (a log cut short is read up to its last whole chunk).
fn read_log(
    path: &Path,
    bytes: &[u8],
    rows: &mut Vec<Row>,
    blocks: &mut Vec<BlockWindow>,
) -> Result<(), String> {
    // The same reader as `thirdarm report` and the physics below; a log with no message holds
    // no answers.
    let run = match thirdarm_report::read(bytes) {
        Ok(run) => run,
        Err(thirdarm_report::ReadError::Empty(_)) => return Ok(()),
        Err(e) => return Err(e.to_string()),
    };
    let origin = run.start_unix_ns as f64 * 1e-9;
    for thirdarm_report::At { t, msg: event } in run.events {
        let t = origin + t;
        let row =
            |subject: String, kind, block: i64, condition: String, item: String, value: String| {
                Row {
                    subject,
                    kind,
                    block: block.max(0) as u32,
                    condition,
                    item,
                    value,
                    unix_time: t,
                }
            };
        match event {
            EventMsg::StudySubject {
                subject,
                measure,
                value,
            } => rows.push(row(
                subject,
                Kind::Subject,
                0,
                String::new(),
                measure,
                value,
            )),
            EventMsg::StudyRating {
                subject,
                block,
                condition,
                item,
                value,
            } => rows.push(row(
                subject,
                Kind::Rating,
                block,
                condition,
                item,
                value.to_string(),
            )),
            EventMsg::StudyChoice { subject, condition } => rows.push(row(
                subject,
                Kind::Choice,
                0,
                String::new(),
                String::new(),
                condition,
            )),
            EventMsg::StudyComment { subject, comment } => rows.push(row(
                subject,
                Kind::Comment,
                0,
                String::new(),
                String::new(),
                comment,
            )),
            EventMsg::StudyBlock {
                subject,
                block,
                condition,
                phase,
            } => {
                if phase == "start" {
                    blocks.push(BlockWindow {
                        log: path.to_owned(),
                        subject,
                        block,
                        condition,
                        start: t,
                        end: f64::NAN,
                    });
                } else if let Some(w) = blocks.iter_mut().rev().find(|w| {
                    w.subject == subject && w.block == block && w.log == path && w.end.is_nan()
                }) {
                    w.end = t;
                }
            }
            _ => {}
        }
    }
    Ok(())
}

fn print_text(s: &Summary, pair: &(String, String)) {
    let ci = |lo: f64, hi: f64| {
        if lo.is_nan() {
            "-".to_string()
        } else {
            format!("[{lo:.2}, {hi:.2}]")
        }
    };
    // The bootstrap interval beside the t interval, when asked: on a bounded 1-5 scale the t
    // interval can reach past the scale, the percentile one cannot.
    let boot = |e: &Estimate| {
        e.bootstrap
            .map(|(lo, hi)| format!("  bootstrap {}", ci(lo, hi)))
            .unwrap_or_default()
    };
    println!("{} subjects, {} ratings", s.subjects, s.ratings);
    println!(
        "\n{:<16} {:<16} {:>4} {:>6}  95 % t interval",
        "condition", "item", "n", "mean"
    );
    for i in &s.items {
        let t = &i.estimate.t;
        println!(
            "{:<16} {:<16} {:>4} {:>6.2}  {:<14}{}",
            i.condition,
            i.item,
            t.n,
            t.mean,
            ci(t.lo, t.hi),
            boot(&i.estimate)
        );
    }
    println!("\ncomfort score (mean over subjects of each subject's mean rating)");
    for c in &s.comfort {
        let t = &c.estimate.t;
        println!(
            "{:<16} n {:>3}  {:.2}  {}{}",
            c.condition,
            t.n,
            t.mean,
            ci(t.lo, t.hi),
            boot(&c.estimate)
        );
    }
    if !s.preference.is_empty() {
        println!("\npreferred (forced choice), with the 95 % Wilson interval");
        for p in &s.preference {
            let sh = &p.share;
            println!(
                "{:<16} {} of {} = {:.0} %  [{:.0} %, {:.0} %]",
                p.condition,
                sh.k,
                sh.n,
                sh.share * 100.0,
                sh.lo * 100.0,
                sh.hi * 100.0
            );
        }
    }
    if let Some(p) = &s.paired {
        println!(
            "\n{} vs {} comfort: {:+.1} % over {} subjects",
            p.a,
            p.b,
            p.change_percent,
            p.subjects.len()
        );
        match &p.wilcoxon {
            Some(w) => println!(
                "Wilcoxon signed-rank: W = {} (W+ {}, W- {}), n = {} non-zero, p = {:.4} ({}), \
                 rank-biserial r = {:.2}",
                w.statistic,
                w.w_plus,
                w.w_minus,
                w.n,
                w.p,
                match w.method {
                    PMethod::Exact => "exact, ties mid-ranked",
                    PMethod::Normal => "normal approximation, tie-corrected",
                },
                w.rank_biserial
            ),
            None => println!("Wilcoxon signed-rank: every difference is zero"),
        }
    } else {
        println!(
            "\nno paired test: no subject rated both {} and {}; name two conditions with --pair",
            pair.0, pair.1
        );
    }
    for c in &s.correlations {
        println!(
            "Spearman {} vs comfort in {}: rho = {:.2} (n = {})",
            c.measure, c.condition, c.rho, c.n
        );
    }
}

/// comfort.svg (the seed paper's bar chart of comfort per condition) and preference.svg.
fn charts(s: &Summary, dir: &Path) -> CmdResult {
    std::fs::create_dir_all(dir)?;
    let mut comfort = BarChart::new(
        "Comfort per condition (95 % t interval)",
        "comfort (mean rating)",
    );
    for c in &s.comfort {
        let t = &c.estimate.t;
        comfort = comfort.bar(&c.condition, t.mean, t.lo, t.hi);
    }
    comfort
        .write_svg(dir.join("comfort.svg"))
        .map_err(anyhow::Error::from)?;
    if !s.preference.is_empty() {
        let mut pref = BarChart::new(
            "Preferred condition (95 % Wilson interval)",
            "share of subjects",
        )
        .y_range(0.0..1.0);
        for p in &s.preference {
            pref = pref.bar(&p.condition, p.share.share, p.share.lo, p.share.hi);
        }
        pref.write_svg(dir.join("preference.svg"))
            .map_err(anyhow::Error::from)?;
    }
    Ok(())
}
