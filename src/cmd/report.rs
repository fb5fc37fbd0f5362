//! `thirdarm report LOG.mcap [--json] [--svg DIR]`: what a run did, from its log. The figures
//! are `thirdarm_report`'s; this shell reads the file, prints them, and plots each move.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use thirdarm_report::{analyse, read, Move, Report, Run};

use crate::outcome::{CmdError, CmdResult};
use crate::plot::LineChart;

/// Arguments of `thirdarm report`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The run's log (`*.mcap`, finished or cut short by a crash).
    file: PathBuf,
    /// Print the report as one JSON object instead of tables.
    #[arg(long)]
    json: bool,
    /// Also write, per move, a plot of its reference, shaped command and link angle to DIR
    /// (`move-NNN-JOINT.svg`, created if missing).
    #[arg(long, value_name = "DIR")]
    svg: Option<PathBuf>,
}

/// How much of the time before a move's start and after its shaped command's end a plot shows
/// (s), so that the rest before and the ringing after are seen.
const PLOT_MARGIN_S: f64 = 0.2;

/// Run `thirdarm report`.
pub fn run(args: Args) -> CmdResult {
    let shown = args.file.display().to_string();
    let bytes = std::fs::read(&args.file)
        .map_err(|e| CmdError::Failed(anyhow::anyhow!("cannot read {shown}: {e}")))?;
    let run = read(&bytes).map_err(|e| CmdError::Invalid(format!("{shown}: {e}")))?;
    let report = analyse(&run);
    if let Some(dir) = &args.svg {
        plot_moves(&run, &report, dir)?;
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).map_err(anyhow::Error::from)?
        );
    } else {
        print!("{}", text(&shown, &report));
    }
    Ok(())
}

/// One SVG per move: its reference, shaped command and (where measured) link angle.
fn plot_moves(run: &Run, report: &Report, dir: &Path) -> CmdResult {
    std::fs::create_dir_all(dir)
        .map_err(|e| CmdError::Failed(anyhow::anyhow!("cannot create {}: {e}", dir.display())))?;
    for (i, m) in report.moves.iter().enumerate() {
        let Some(trace) = run.joints.get(&m.joint) else {
            continue;
        };
        let (t0, t1) = plot_span(m);
        let inside = |t: f64| t >= t0 && t <= t1;
        let cmd = trace.command.iter().filter(|c| inside(c.0));
        let mut chart = LineChart::new(
            format!(
                "move {i}: {} {:.3} -> {:.3} rad, {}",
                m.joint,
                m.from,
                m.to,
                m.shaping.label()
            ),
            "time since the log's start (s)",
            "angle (rad)",
        )
        .series("reference", cmd.clone().map(|c| (c.0, c.1)))
        .series("shaped command", cmd.map(|c| (c.0, c.2)));
        let link: Vec<(f64, f64)> = trace.link.iter().copied().filter(|l| inside(l.0)).collect();
        if !link.is_empty() {
            chart = chart.series("link angle", link);
        }
        chart
            .x_range(t0..t1)
            .write_svg(dir.join(format!("move-{i:03}-{}.svg", m.joint)))
            .map_err(|e| CmdError::Failed(e.into()))?;
    }
    Ok(())
}

/// The time span a move's plot shows: from a little before it starts to the end of its
/// residual window (or of the move).
fn plot_span(m: &Move) -> (f64, f64) {
    let end = m
        .residual
        .as_ref()
        .zip(m.shaped_end_s)
        .map_or(m.end_s, |(r, s)| s + r.window_s);
    (
        (m.start_s - PLOT_MARGIN_S).max(0.0),
        end.max(m.start_s + PLOT_MARGIN_S),
    )
}

/// The report as tables for a terminal.
fn text(file: &str, r: &Report) -> String {
    let mut s = String::new();
    let opt = |v: Option<f64>, scale: f64, digits: usize| {
        v.map_or("-".into(), |v| format!("{:.*}", digits, v * scale))
    };
    let _ = writeln!(s, "{file}: {:.1} s", r.duration_s);
    if let Some(t) = &r.truncated {
        let _ = writeln!(s, "cut short: {t} (read up to the last complete chunk)");
    }
    let _ = writeln!(s, "\nmoves: {}", r.moves.len());
    let _ = writeln!(
        s,
        "{:>8}  {:<9} {:>7}  {:<22} {:<12} {:>11}  {:>17}  {:>17}",
        "t (s)",
        "joint",
        "dist",
        "shaping",
        "condition",
        "penalty (s)",
        "residual peak",
        "residual rms"
    );
    for m in &r.moves {
        let res = |f: fn(&thirdarm_report::Residual) -> (f64, f64)| {
            m.residual.as_ref().map_or("-".into(), |x| {
                let (rad, pct) = f(x);
                format!("{:.4} ({:.2} %)", rad, pct)
            })
        };
        let _ = writeln!(
            s,
            "{:>8.3}  {:<9} {:>7.3}  {:<22} {:<12} {:>11}  {:>17}  {:>17}",
            m.start_s,
            m.joint,
            m.distance,
            m.shaping.label(),
            m.condition.as_deref().unwrap_or("-"),
            opt(m.penalty_s, 1.0, 3),
            res(|x| (x.peak, x.peak_pct)),
            res(|x| (x.rms, x.rms_pct)),
        );
    }
    let _ = writeln!(s, "\nnotes: {}", r.notes.len());
    for n in &r.notes {
        let truth = n.contact_lateness_s().map_or(String::new(), |late| {
            format!(" (the simulator's contact: {:.2} ms)", late * 1e3)
        });
        let _ = writeln!(
            s,
            "  note {:>3} due {:>8} s, struck {:>8.3} s: {} ms late{truth}",
            n.note,
            opt(n.due_s, 1.0, 3),
            n.strike_s,
            opt(Some(n.lateness_s), 1e3, 2)
        );
    }
    let l = &r.loop_stats;
    let _ = writeln!(
        s,
        "\nloop: {} ticks, {} late (longest catch-up {:.1} ms), {} overruns, wake-up jitter p99 up \
         to {:.0} us, max {:.0} us; {} log records dropped",
        l.ticks,
        l.late_ticks,
        l.catch_up_max_ms,
        l.overruns,
        l.jitter_p99_us_max,
        l.jitter_max_us,
        l.log_dropped
    );
    let _ = writeln!(
        s,
        "bus: {} errors, {} timeouts, {} simulator stalls",
        r.bus.bus_errors, r.bus.timeouts, r.bus.sim_stalls
    );
    let _ = writeln!(
        s,
        "OSC: {} received, {} rejected, {} from outside osc.allow",
        r.osc.received, r.osc.rejected, r.osc.foreign
    );
    let _ = writeln!(s, "\nfaults: {}", r.faults.len());
    for f in &r.faults {
        let who = f
            .joint
            .as_deref()
            .map(|j| format!("{j}: "))
            .unwrap_or_default();
        let _ = writeln!(s, "  {:>8.3} s  {who}{}", f.t, f.message);
    }
    let _ = writeln!(s, "rejected OSC messages: {}", r.rejections.len());
    for x in &r.rejections {
        let _ = writeln!(
            s,
            "  {:>8.3} s  {} from {}: {}",
            x.t, x.address, x.from, x.error
        );
    }
    s
}
