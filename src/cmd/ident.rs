//! `thirdarm ident fit LOG.mcap`: fit the arm's vibration model (wn, zeta) from a recorded log,
//! with 95 % intervals, and recommend the shaper; `thirdarm ident lag LOG.mcap`: every joint's
//! tracking lag (the work is done by the `ident` crate).

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use ident::estimate::Method;
use ident::extrema::{linear_trend, refined_extrema};
use ident::read::{read_log, JointFilter, Recording};
use ident::{identify, IdentError, Identification};

use crate::outcome::{CmdError, CmdResult};

mod calibrate;
use crate::plot::LineChart;

/// Arguments of `thirdarm ident`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, clap::Subcommand)]
enum Command {
    /// Fit wn and zeta with 95 % intervals from a log written by `thirdarm run`, and recommend a
    /// shaper (and show every joint's tracking lag, as `lag` does).
    Fit(FitArgs),
    /// Fit every joint's tracking lag (how long after its command the servo's measured position
    /// passes an angle) from a log of moves or notes, for each `[[joint]]`'s `lag_ms`: the daemon
    /// starts notes that much earlier so that the stick meets the drum on time.
    Lag(LagArgs),
    /// Fit how the mount's mode follows another joint's angle (the elbow's) from a log of
    /// identification moves at several poses, and print the scheduled shaper for the config with
    /// a comparison of scheduled and robust designs.
    Schedule(ScheduleArgs),
    /// Drive a running daemon (or, with --sim, one on the simulated arm) through identification
    /// moves at a set of elbow poses, then fit the schedule from its log as `schedule` does.
    Calibrate(calibrate::CalibrateArgs),
}

/// Arguments of `thirdarm ident schedule`.
#[derive(Debug, clap::Args)]
struct ScheduleArgs {
    /// The MCAP log (finished, or cut short by a crash).
    log: PathBuf,
    /// The joint on the mount.
    #[arg(long, value_name = "NAME", default_value = "shoulder")]
    joint: String,
    /// The joint whose angle changes the mount's mode.
    #[arg(long, value_name = "NAME", default_value = "elbow")]
    follows: String,
    /// Print one JSON object on stdout instead of the table.
    #[arg(long)]
    json: bool,
}

/// Arguments of `thirdarm ident lag`.
#[derive(Debug, clap::Args)]
struct LagArgs {
    /// The MCAP log (finished, or cut short by a crash).
    log: PathBuf,
    /// Print one JSON array on stdout instead of the table.
    #[arg(long)]
    json: bool,
}

/// Arguments of `thirdarm ident fit`.
#[derive(Debug, clap::Args)]
struct FitArgs {
    /// The MCAP log (finished, or cut short by a crash).
    log: PathBuf,
    /// The joint to fit; by default the one with a measured link angle (or, failing that, the
    /// only one with any response).
    #[arg(long, value_name = "NAME")]
    joint: Option<String>,
    /// Estimator: nls (least squares, default), logdec (two-peak log decrement, the seed paper's
    /// method), refined (log decrement over every cycle), response (forced moves fitted as the
    /// whole response to the command, with the servo delay).
    #[arg(long, default_value = "nls", value_parser = parse_method)]
    method: Method,
    /// Print one JSON object on stdout instead of the table.
    #[arg(long, conflicts_with = "toml")]
    json: bool,
    /// Print only the `shaper = { ... }` line for the configuration.
    #[arg(long)]
    toml: bool,
    /// Write SVG plots into this directory (created if missing).
    #[arg(long, value_name = "DIR")]
    plot: Option<PathBuf>,
}

fn parse_method(s: &str) -> Result<Method, String> {
    Method::from_name(s)
        .ok_or_else(|| format!("unknown method `{s}`; expected one of {}", Method::NAMES))
}

/// Run `thirdarm ident`.
pub fn run(args: Args) -> CmdResult {
    match args.command {
        Command::Fit(a) => fit(a),
        Command::Lag(a) => lag(a),
        Command::Schedule(a) => schedule(&a.log, &a.joint, &a.follows, a.json),
        Command::Calibrate(a) => {
            let log = calibrate::run(&a)?;
            eprintln!("fitting {}", log.display());
            let (joint, follows) = a.joints();
            schedule(&log, joint, follows, a.json())
        }
    }
}

/// Fit and print the schedule of `joint` on `follows` from `log`.
fn schedule(log: &Path, joint: &str, follows: &str, json: bool) -> CmdResult {
    let rec = read(log, None)?;
    let id = identify(&rec, Some(joint), Method::Nls).map_err(invalid)?;
    let fit = ident::schedule::fit(&rec, &id, follows).map_err(invalid)?;
    if json {
        println!(
            "{}",
            serde_json::to_string(&fit).map_err(|e| CmdError::Failed(e.into()))?
        );
    } else {
        print!("{}", schedule_table(&fit));
    }
    Ok(())
}

/// The schedule fit for people: the mode per pose, the model, the config line, the designs.
fn schedule_table(f: &ident::schedule::ScheduleFit) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "joint {} following {}: {} pose(s)",
        f.joint,
        f.follows,
        f.poses.len()
    );
    let _ = writeln!(
        s,
        "  {:>10} {:>8} {:>9} {:<22} {:>7} {:<18}",
        format!("{} rad", f.follows),
        "segments",
        "wn rad/s",
        "95 %",
        "zeta",
        "95 %"
    );
    for p in &f.poses {
        let _ = writeln!(
            s,
            "  {:>10.3} {:>8} {:>9.4} {:<22} {:>7.4} {:<18}",
            p.angle,
            p.segments,
            p.wn.value,
            ci(p.wn.ci95, 4),
            p.zeta.value,
            ci(p.zeta.ci95, 4)
        );
    }
    let _ = writeln!(
        s,
        "
{}",
        f.verdict
    );
    let Some(m) = &f.model else {
        return s;
    };
    let _ = writeln!(
        s,
        "  wn(q) = {:.4} sqrt({:.4} / (1 + {:.4} cos q)), zeta(q) = {:.4}{}; the model is within {:.2} % of every pose",
        m.wn0,
        1.0 + m.coupling,
        m.coupling,
        m.zeta0,
        if m.zeta_slope == 0.0 {
            String::new()
        } else {
            format!(" + {:.5} q", m.zeta_slope)
        },
        100.0 * f.worst_fit.unwrap_or(f64::NAN)
    );
    let _ = writeln!(
        s,
        "
designs, worst residual over the poses (1 % asked) and time penalty:"
    );
    for c in &f.candidates {
        let _ = writeln!(
            s,
            "  {:<9} {:<10} {:>6.3} s {:>8.3} %{}",
            c.shaper,
            if c.scheduled {
                "scheduled"
            } else {
                "one design"
            },
            c.penalty,
            100.0 * c.worst_residual,
            if c.worst_residual <= ident::schedule::TOLERANCE {
                ""
            } else {
                "  (over 1 %)"
            }
        );
    }
    match f.best() {
        Some(b) => {
            let kind: shaper::ShaperType = b.shaper.parse().unwrap_or(shaper::ShaperType::Zvd);
            let _ = writeln!(
                s,
                "
recommended: {} {} ({:.3} s per move; the seed paper's ZVD takes 0.656 s)",
                b.shaper,
                if b.scheduled {
                    "scheduled"
                } else {
                    "for every pose"
                },
                b.penalty
            );
            let line = if b.scheduled {
                m.toml_line(kind, &f.follows)
            } else {
                format!(
                    "shaper = {{ type = \"{}\", ... }} (one design: see ident fit)",
                    b.shaper
                )
            };
            let _ = writeln!(s, "  [[joint]] {}: {line}", f.joint);
        }
        None => {
            let _ = writeln!(
                s,
                "
no design stays within 1 % at every pose"
            );
        }
    }
    s
}

/// Read the log at `path` (with progress on a terminal), only `joint`'s series when given.
fn read(path: &Path, joint: Option<&str>) -> Result<Recording, CmdError> {
    let shown = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| {
        CmdError::Invalid(format!(
            "{shown}: cannot read the log ({e}); pass the path of an .mcap file"
        ))
    })?;
    read_with_progress(&shown, &bytes, joint).map_err(invalid)
}

fn lag(a: LagArgs) -> CmdResult {
    let rec = read(&a.log, None)?;
    let lags = ident::lag::fit_all(&rec);
    if lags.is_empty() {
        return Err(CmdError::Invalid(format!(
            "{}: no joint moved by {} rad or more, so no lag can be measured; record moves or notes",
            a.log.display(),
            ident::lag::MIN_MOVE
        )));
    }
    if a.json {
        println!(
            "{}",
            serde_json::to_string(&lags).map_err(|e| CmdError::Failed(e.into()))?
        );
    } else {
        print!("{}", lag_table(&lags));
    }
    Ok(())
}

/// The lags as lines for each joint's `[[joint]]` block.
fn lag_table(lags: &[ident::lag::JointLag]) -> String {
    use std::fmt::Write;
    let mut s =
        "tracking lag, command to measured position (put each line in its [[joint]] block)\n"
            .to_string();
    for l in lags {
        let _ = writeln!(
            s,
            "  {:<12} {:<16} {} move(s), spread {:.1} ms",
            l.joint,
            l.toml_line(),
            l.moves,
            l.spread * 1e3
        );
    }
    s
}

fn fit(a: FitArgs) -> CmdResult {
    let rec = read(&a.log, a.joint.as_deref())?;
    let id = identify(&rec, a.joint.as_deref(), a.method).map_err(invalid)?;
    if let Some(dir) = &a.plot {
        plots(dir, &rec, &id)?;
    }
    if a.json {
        println!(
            "{}",
            serde_json::to_string(&id).map_err(|e| CmdError::Failed(e.into()))?
        );
    } else if a.toml {
        match &id.recommendation {
            Some(r) => println!("{}", r.toml_line()),
            None => {
                return Err(CmdError::Invalid(
                    "no shaper could be designed for the fitted model".into(),
                ))
            }
        }
    } else {
        print!("{}", table(&id));
    }
    for w in &id.warnings {
        eprintln!("warning: {w}");
    }
    Ok(())
}

fn invalid(e: IdentError) -> CmdError {
    CmdError::Invalid(e.to_string())
}

/// Read the log, with a progress bar on a terminal for logs over a few megabytes.
fn read_with_progress(
    path: &str,
    bytes: &[u8],
    joint: Option<&str>,
) -> Result<Recording, IdentError> {
    let filter = joint.map_or(JointFilter::All, JointFilter::Only);
    let bar = (std::io::stderr().is_terminal() && bytes.len() > 4 << 20).then(|| {
        let bar = indicatif::ProgressBar::new(bytes.len() as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template("reading {bar:40} {bytes}/{total_bytes} {eta}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar
    });
    let rec = read_log(path, bytes, filter, &mut |done, _| {
        if let Some(b) = &bar {
            b.set_position(done);
        }
    });
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    rec
}

fn ci(c: Option<[f64; 2]>, digits: usize) -> String {
    c.map_or_else(
        || "(none)".into(),
        |c| format!("[{:.digits$}, {:.digits$}]", c[0], c[1]),
    )
}

/// The human-readable report.
fn table(id: &Identification) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let source = match id.source {
        ident::identify::Source::Link => "link angle",
        ident::identify::Source::ServoPosition => "servo position",
    };
    let _ = writeln!(
        s,
        "joint {} ({source}), method {}, experiment {}",
        id.joint,
        id.method.name(),
        id.experiment.name()
    );
    let _ = writeln!(
        s,
        "  wn   {:>9.4} rad/s   95 % {}",
        id.wn,
        ci(id.wn_ci95, 4)
    );
    let _ = writeln!(
        s,
        "  zeta {:>9.4}         95 % {}",
        id.zeta,
        ci(id.zeta_ci95, 4)
    );
    for p in &id.pooled {
        let _ = writeln!(
            s,
            "  {}: {} segment(s), Cochran's Q wn {:.2} zeta {:.2} on {} df{}",
            p.experiment.name(),
            p.segments,
            p.wn.q,
            p.zeta.q,
            p.wn.df,
            if p.wn.inconsistent || p.zeta.inconsistent {
                "  INCONSISTENT"
            } else {
                ""
            }
        );
    }
    let _ = writeln!(s, "\nsegments");
    let _ = writeln!(
        s,
        "  {:>2} {:<6} {:>8} {:>8} {:>9} {:<22} {:>7} {:<18}",
        "#", "kind", "start s", "end s", "wn rad/s", "95 %", "zeta", "95 %"
    );
    for (i, g) in id.segments.iter().enumerate() {
        let _ = writeln!(
            s,
            "  {:>2} {:<6} {:>8.2} {:>8.2} {:>9.4} {:<22} {:>7.5} {:<20}",
            i + 1,
            g.experiment.name(),
            g.start,
            g.end,
            g.wn,
            ci(g.wn_ci95, 4),
            g.zeta,
            ci(g.zeta_ci95, 5)
        );
    }
    if !id.rejected.is_empty() {
        let _ = writeln!(s, "\nrejected");
        for r in &id.rejected {
            let _ = writeln!(
                s,
                "  {:<6} {:>8.2} {:>8.2}  {}",
                r.experiment.name(),
                r.start,
                r.end,
                r.reason
            );
        }
    }
    if let Some(r) = &id.recommendation {
        let _ = writeln!(
            s,
            "\nrecommendation: {} (duration {:.3} s, group delay {:.3} s), worst residual {:.2} % over the fitted interval{}",
            r.shaper,
            r.duration,
            r.group_delay,
            100.0 * r.worst_residual,
            if r.covers { "" } else { " -- NO design stays within 5 %: collect more or cleaner segments" }
        );
        if let Some(b) = r.band {
            let _ = writeln!(s, "  5 % band {:.3}-{:.3} rad/s", b[0], b[1]);
        }
        let _ = writeln!(s, "  {}", r.toml_line());
    }
    if !id.lags.is_empty() {
        let _ = write!(s, "\n{}", lag_table(&id.lags));
    }
    s
}

/// Write the plots: each segment's data with the fit and its residual, the per-cycle log
/// amplitude, and the recommended shaper's sensitivity with the fitted interval shaded.
fn plots(dir: &Path, rec: &Recording, id: &Identification) -> CmdResult {
    std::fs::create_dir_all(dir).map_err(|e| {
        CmdError::Invalid(format!(
            "{}: cannot create the plot directory ({e})",
            dir.display()
        ))
    })?;
    let log = &rec.joints[&id.joint];
    let response = if log.link.is_empty() {
        &log.position
    } else {
        &log.link
    };
    let fail = |e: crate::plot::PlotError| CmdError::Failed(e.into());
    let mut cycles = LineChart::new(
        format!("{}: log amplitude per half cycle", id.joint),
        "time (s)",
        "ln(peak to trough / rad)",
    );
    for (i, g) in id.segments.iter().enumerate() {
        let (t, y) = response.window(g.start, g.end);
        let mut chart = LineChart::new(
            format!(
                "{} segment {} ({}): wn {:.3} rad/s, zeta {:.4}",
                id.joint,
                i + 1,
                g.experiment.name(),
                g.wn,
                g.zeta
            ),
            "time (s)",
            "angle (rad)",
        )
        .series("measured", t.iter().copied().zip(y.iter().copied()));
        if let Some(c) = &g.curve {
            chart = chart.series("fit", t.iter().map(|&x| (x, c.model(x))));
            LineChart::new(
                format!("{} segment {}: residual", id.joint, i + 1),
                "time (s)",
                "residual (rad)",
            )
            .series(
                "measured - fit",
                t.iter().zip(y).map(|(&x, &v)| (x, v - c.model(x))),
            )
            .hline(0.0, "0")
            .write_svg(dir.join(format!("segment-{:02}-residual.svg", i + 1)))
            .map_err(fail)?;
        }
        chart
            .write_svg(dir.join(format!("segment-{:02}.svg", i + 1)))
            .map_err(fail)?;
        let wd = g.wn * (1.0 - g.zeta * g.zeta).sqrt();
        let ex = refined_extrema(t, y, linear_trend(t, y), wd);
        let pts: Vec<(f64, f64)> = ex
            .windows(2)
            .filter_map(|p| {
                let h = (p[0].value - p[1].value).abs();
                (h > 0.0).then(|| (0.5 * (p[0].t + p[1].t), h.ln()))
            })
            .collect();
        if !pts.is_empty() {
            // The fitted decay exp(-zeta wn t) through the points' centroid.
            let (mt, ml) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
            let (mt, ml) = (mt / pts.len() as f64, ml / pts.len() as f64);
            let rate = g.zeta * g.wn;
            let line = [g.start, g.end].map(|x| (x, ml - rate * (x - mt)));
            cycles = cycles
                .series(format!("segment {}", i + 1), pts)
                .series(format!("fit {}", i + 1), line);
        }
    }
    if !id.segments.is_empty() {
        cycles
            .write_svg(dir.join("log-amplitude.svg"))
            .map_err(fail)?;
    }
    if let Some(r) = &id.recommendation {
        let imp = r
            .kind
            .design(r.wn, r.zeta)
            .map_err(|e| CmdError::Failed(anyhow::anyhow!("{e}")))?;
        let pts: Vec<(f64, f64)> = (0..=400)
            .map(|i| r.wn * (0.5 + i as f64 / 400.0))
            .filter_map(|w| {
                imp.residual_vibration(w, r.zeta)
                    .ok()
                    .map(|v| (w, 100.0 * v))
            })
            .collect();
        let [lo, hi] = id.wn_ci95.unwrap_or([id.wn; 2]);
        LineChart::new(
            format!("{} sensitivity at zeta {:.3}", r.shaper, r.zeta),
            "frequency (rad/s)",
            "residual vibration (%)",
        )
        .series(r.shaper, pts)
        .band(lo, hi, "fitted wn, 95 %")
        .hline(5.0, "5 %")
        .write_svg(dir.join("sensitivity.svg"))
        .map_err(fail)?;
    }
    Ok(())
}
