//! `thirdarm shaper design|sensitivity|segments|simulate`: design a shaper and look at what it does,
//! before putting it in a configuration file.

use clap::Subcommand;
use serde_json::{json, Value};
use shaper::{
    band, buffer_len, sensitivity_curve, shaped_ramp, Hold, Impulses, SecondOrder, ShaperError,
    ShaperType, Split, StreamingShaper, DEFAULT_VTOL,
};

use crate::outcome::{CmdError, CmdResult};
use crate::plot::LineChart;

/// Arguments of `thirdarm shaper`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Impulses, duration, group delay and residual vibration at the design point.
    Design(DesignArgs),
    /// Residual vibration vs frequency, and the band where it stays under a tolerance.
    Sensitivity(SensitivityArgs),
    /// A shaped ramp as constant-velocity segments (goal position + profile velocity per segment).
    Segments(SegmentsArgs),
    /// An unshaped and a shaped ramp through a second-order plant: residual and time penalty.
    Simulate(SimulateArgs),
}

/// The shaper being designed: shared by every `shaper` subcommand.
#[derive(Debug, clap::Args)]
struct Shared {
    // The help lists the names from the `shaper` crate's table, so that it cannot miss one.
    #[arg(long = "type", value_name = "T", default_value = "zvd",
          help = format!("Shaper type: {}", ShaperType::NAMES))]
    kind: String,
    /// Natural frequency of the mode to suppress (rad/s).
    #[arg(
        long,
        value_name = "W",
        default_value_t = 9.62,
        allow_negative_numbers = true
    )]
    wn: f64,
    /// Damping ratio of the mode, in [0, 1).
    #[arg(
        long,
        value_name = "Z",
        default_value_t = 0.1,
        allow_negative_numbers = true
    )]
    zeta: f64,
    /// Vibration tolerance of the EI family, in (0, 1).
    #[arg(long, value_name = "V", default_value_t = DEFAULT_VTOL, allow_negative_numbers = true)]
    vtol: f64,
    /// Sample rate of the streaming shaper (Hz).
    #[arg(long, value_name = "HZ", default_value_t = shaper::DEFAULT_RATE, allow_negative_numbers = true)]
    rate: f64,
    /// Print one JSON object on stdout instead of the human-readable report.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, clap::Args)]
struct DesignArgs {
    #[command(flatten)]
    shared: Shared,
}

#[derive(Debug, clap::Args)]
struct SensitivityArgs {
    #[command(flatten)]
    shared: Shared,
    /// Lowest frequency of the curve (rad/s); default wn / 2.
    #[arg(long, value_name = "W", allow_negative_numbers = true)]
    from: Option<f64>,
    /// Highest frequency of the curve (rad/s); default 1.5 wn.
    #[arg(long, value_name = "W", allow_negative_numbers = true)]
    to: Option<f64>,
    /// Number of frequencies on the curve (2 to 100000).
    #[arg(long, value_name = "N", default_value_t = 401)]
    points: usize,
    /// Residual vibration tolerance of the band, a fraction in (0, 1).
    #[arg(
        long,
        value_name = "F",
        default_value_t = 0.05,
        allow_negative_numbers = true
    )]
    tol: f64,
    /// Damping of the plant the curve is evaluated on; default the design's zeta.
    #[arg(long, value_name = "Z", allow_negative_numbers = true)]
    plant_zeta: Option<f64>,
    /// Write the curve with the band marked as an SVG plot.
    #[arg(long, value_name = "FILE")]
    svg: Option<std::path::PathBuf>,
}

#[derive(Debug, clap::Args)]
struct SegmentsArgs {
    #[command(flatten)]
    shared: Shared,
    /// Move distance (rad), either sign.
    #[arg(
        long,
        value_name = "D",
        default_value_t = 1.34,
        allow_negative_numbers = true
    )]
    distance: f64,
    /// Ramp velocity of the unshaped move (rad/s).
    #[arg(
        long,
        value_name = "V",
        default_value_t = 3.45,
        allow_negative_numbers = true
    )]
    velocity: f64,
}

#[derive(Debug, clap::Args)]
struct SimulateArgs {
    #[command(flatten)]
    shared: Shared,
    /// Move distance (rad), either sign.
    #[arg(
        long,
        value_name = "D",
        default_value_t = 1.45,
        allow_negative_numbers = true
    )]
    distance: f64,
    /// Ramp velocity of the move (rad/s).
    #[arg(
        long,
        value_name = "V",
        default_value_t = 3.45,
        allow_negative_numbers = true
    )]
    velocity: f64,
    /// Natural frequency of the simulated plant (rad/s); default the forced-response fit.
    #[arg(
        long,
        value_name = "W",
        default_value_t = 9.62,
        allow_negative_numbers = true
    )]
    plant_wn: f64,
    /// Damping ratio of the simulated plant.
    #[arg(
        long,
        value_name = "Z",
        default_value_t = 0.094,
        allow_negative_numbers = true
    )]
    plant_zeta: f64,
    /// How long to watch the plant after the shaped move ends (s), in (0, 600].
    #[arg(
        long,
        value_name = "S",
        default_value_t = 3.0,
        allow_negative_numbers = true
    )]
    settle: f64,
    /// Write both responses as an SVG plot.
    #[arg(long, value_name = "FILE")]
    svg: Option<std::path::PathBuf>,
}

/// Run `thirdarm shaper`.
pub fn run(args: Args) -> CmdResult {
    match args.command {
        Command::Design(a) => design(a),
        Command::Sensitivity(a) => sensitivity(a),
        Command::Segments(a) => segments(a),
        Command::Simulate(a) => simulate(a),
    }
}

/// A validation failure of the shaper crate: exit 2 with its one-line message.
fn invalid(e: ShaperError) -> CmdError {
    CmdError::Invalid(e.to_string())
}

impl Shared {
    /// Validate the options and design the shaper.
    fn design(&self) -> Result<(ShaperType, Impulses), CmdError> {
        let kind: ShaperType = self.kind.parse().map_err(invalid)?;
        let imp = kind
            .design_with_tolerance(self.wn, self.zeta, self.vtol)
            .map_err(invalid)?;
        if !(self.rate.is_finite() && self.rate > 0.0) {
            return Err(invalid(ShaperError::SampleRate { value: self.rate }));
        }
        Ok((kind, imp))
    }

    /// The design as JSON fields.
    fn json(&self, kind: ShaperType, imp: &Impulses) -> Value {
        json!({
            "type": kind.name(),
            "wn": self.wn,
            "zeta": self.zeta,
            "vtol": self.vtol,
            "impulses": impulses_json(imp),
            "duration": imp.duration(),
            "group_delay": imp.group_delay(),
        })
    }
}

fn impulses_json(imp: &Impulses) -> Value {
    imp.amplitudes()
        .iter()
        .zip(imp.times())
        .map(|(a, t)| json!({ "amplitude": a, "time": t }))
        .collect()
}

/// The streaming shaper the daemon would run for `imp` at `rate`, with a buffer sized for it.
fn streaming(imp: Impulses, rate: f64) -> Result<StreamingShaper<Vec<f64>>, CmdError> {
    let len = buffer_len(imp.duration(), rate);
    if len > 1 << 28 {
        return Err(CmdError::Invalid(format!(
            "a shaper of {} s at {rate} Hz needs {len} samples of delay line: at most {} are allowed \
             (raise wn or lower --rate)",
            imp.duration(),
            1u64 << 28
        )));
    }
    StreamingShaper::new(vec![0.0; len], rate, Split::Linear, imp).map_err(invalid)
}

fn print_json(v: &Value) -> CmdResult {
    println!("{}", serde_json::to_string(v).map_err(anyhow::Error::from)?);
    Ok(())
}

fn design(a: DesignArgs) -> CmdResult {
    let s = &a.shared;
    let (kind, imp) = s.design()?;
    let residual = imp.residual_vibration(s.wn, s.zeta).map_err(invalid)?;
    let sampled = streaming(imp, s.rate)?
        .sampled_residual(s.wn, s.zeta)
        .map_err(invalid)?;
    if s.json {
        let mut v = s.json(kind, &imp);
        v["residual"] = json!(residual);
        v["rate"] = json!(s.rate);
        v["sampled_residual"] = json!(sampled);
        return print_json(&v);
    }
    println!("{kind} shaper for wn = {} rad/s, zeta = {}", s.wn, s.zeta);
    println!();
    println!("  {:>3}  {:>12}  {:>12}", "#", "amplitude", "time (s)");
    for (i, (a, t)) in imp.amplitudes().iter().zip(imp.times()).enumerate() {
        println!("  {:>3}  {:>12.6}  {:>12.6}", i + 1, a, t);
    }
    println!();
    println!("  duration           {:.6} s", imp.duration());
    println!("  group delay        {:.6} s", imp.group_delay());
    println!("  residual at wn     {:.6} %", 100.0 * residual);
    println!(
        "  sampled at {} Hz {:.6} % (linear split)",
        s.rate,
        100.0 * sampled
    );
    Ok(())
}

fn sensitivity(a: SensitivityArgs) -> CmdResult {
    let s = &a.shared;
    let (kind, imp) = s.design()?;
    let plant_zeta = a.plant_zeta.unwrap_or(s.zeta);
    let (from, to) = (a.from.unwrap_or(0.5 * s.wn), a.to.unwrap_or(1.5 * s.wn));
    if !(2..=100_000).contains(&a.points) {
        return Err(CmdError::Invalid(format!(
            "--points {} is out of range: allowed 2 to 100000",
            a.points
        )));
    }
    let mut curve = vec![0.0; a.points];
    let step = sensitivity_curve(&imp, plant_zeta, from, to, &mut curve).map_err(invalid)?;
    let b = band(&imp, s.wn, plant_zeta, a.tol).map_err(invalid)?;
    let w = |i: usize| from + step * i as f64;
    let pct = 100.0 * a.tol;
    if let Some(path) = &a.svg {
        LineChart::new(
            format!(
                "Residual vibration of {kind} (wn {} rad/s, zeta {})",
                s.wn, s.zeta
            ),
            "mode frequency (rad/s)",
            "residual vibration (% of unshaped)",
        )
        .series(
            kind.name(),
            curve.iter().enumerate().map(|(i, v)| (w(i), 100.0 * v)),
        )
        .band(
            b.low,
            b.high,
            format!("{pct} % band {:.3}-{:.3} rad/s", b.low, b.high),
        )
        .hline(pct, format!("{pct} % tolerance"))
        .x_range(from..to)
        .write_svg(path)
        .map_err(|e| CmdError::Failed(e.into()))?;
    }
    if s.json {
        let mut v = s.json(kind, &imp);
        v["plant_zeta"] = json!(plant_zeta);
        v["tolerance"] = json!(a.tol);
        v["band"] = json!({
            "low": b.low,
            "high": b.high,
            "relative_low": b.low / s.wn,
            "relative_high": b.high / s.wn,
            "relative_width": b.relative_width(s.wn),
        });
        v["curve"] = curve
            .iter()
            .enumerate()
            .map(|(i, r)| json!({ "w": w(i), "residual": r }))
            .collect();
        return print_json(&v);
    }
    println!(
        "{kind} shaper for wn = {} rad/s, zeta = {} (plant zeta {plant_zeta})",
        s.wn, s.zeta
    );
    println!();
    println!(
        "  {pct} % band: {:.4} .. {:.4} rad/s = {:.4} .. {:.4} wn (width {:.4})",
        b.low,
        b.high,
        b.low / s.wn,
        b.high / s.wn,
        b.relative_width(s.wn)
    );
    println!();
    println!("  {:>12}  {:>14}", "w (rad/s)", "residual (%)");
    let rows = 10.min(a.points - 1);
    for r in 0..=rows {
        let i = r * (a.points - 1) / rows;
        println!("  {:>12.4}  {:>14.4}", w(i), 100.0 * curve[i]);
    }
    if let Some(path) = &a.svg {
        println!();
        println!("  plot written to {}", path.display());
    }
    Ok(())
}

fn segments(a: SegmentsArgs) -> CmdResult {
    let s = &a.shared;
    let (kind, imp) = s.design()?;
    let segs = shaped_ramp(&imp, a.distance, a.velocity).map_err(invalid)?;
    let unshaped = shaped_ramp(&Impulses::IDENTITY, a.distance, a.velocity).map_err(invalid)?;
    let rows = |list: &[shaper::Segment]| -> Value {
        list.iter()
            .map(|g| {
                json!({"start": g.start, "end": g.end, "from": g.from, "to": g.to, "velocity": g.velocity})
            })
            .collect()
    };
    if s.json {
        let mut v = s.json(kind, &imp);
        v["distance"] = json!(a.distance);
        v["velocity"] = json!(a.velocity);
        v["unshaped"] = rows(unshaped.as_slice());
        v["segments"] = rows(segs.as_slice());
        v["end_time"] = json!(segs.end_time());
        return print_json(&v);
    }
    println!(
        "{kind} shaper for wn = {} rad/s, zeta = {}: ramp of {} rad at {} rad/s",
        s.wn, s.zeta, a.distance, a.velocity
    );
    println!();
    println!(
        "  {:<9} {:>7}  {:>9}  {:>9}  {:>9}  {:>15}",
        "command", "segment", "start (s)", "from (rad)", "to (rad)", "velocity (rad/s)"
    );
    for (name, list) in [
        ("unshaped", unshaped.as_slice()),
        ("shaped", segs.as_slice()),
    ] {
        for (i, g) in list.iter().enumerate() {
            println!(
                "  {:<9} {:>7}  {:>9.4}  {:>10.4}  {:>9.4}  {:>16.4}",
                name,
                i + 1,
                g.start,
                g.from,
                g.to,
                g.velocity
            );
        }
    }
    println!();
    println!("  shaped move ends at {:.4} s", segs.end_time());
    Ok(())
}

/// One run of the plant: the time series and the peak residual after the command ends.
struct Run {
    command: Vec<f64>,
    response: Vec<f64>,
    /// Peak |response - distance| after `end`, as a fraction of |distance|.
    residual: f64,
    /// When the command reaches the target (s).
    end: f64,
}

fn simulate(a: SimulateArgs) -> CmdResult {
    let s = &a.shared;
    let (kind, imp) = s.design()?;
    let plant = SecondOrder::new(a.plant_wn, a.plant_zeta).map_err(invalid)?;
    // Validate the move as `segments` does.
    shaped_ramp(&imp, a.distance, a.velocity).map_err(invalid)?;
    if !(a.settle > 0.0 && a.settle <= 600.0) {
        return Err(CmdError::Invalid(format!(
            "--settle {} s is out of range: allowed (0, 600]",
            a.settle
        )));
    }
    let dt = 1.0 / s.rate;
    let ramp_end = a.distance.abs() / a.velocity;
    let total = ramp_end + imp.duration() + a.settle;
    let samples = (total * s.rate).ceil() as usize + 1;
    if samples > 50_000_000 {
        return Err(CmdError::Invalid(format!(
            "the simulation would take {samples} samples: at most 50000000 are allowed (lower --rate)"
        )));
    }
    let reference =
        |n: usize| a.distance.signum() * (a.velocity * n as f64 * dt).min(a.distance.abs());
    let mut shaper = streaming(imp, s.rate)?;
    shaper.reset(0.0);
    let run = |shape: &mut dyn FnMut(f64) -> f64, end: f64| -> Result<Run, CmdError> {
        let mut p = plant.discretize(dt, Hold::First).map_err(invalid)?;
        let (mut command, mut response) =
            (Vec::with_capacity(samples), Vec::with_capacity(samples));
        let mut residual: f64 = 0.0;
        for n in 0..samples {
            let u = shape(reference(n));
            let y = p.step(u);
            if n as f64 * dt >= end {
                residual = residual.max((y - a.distance).abs());
            }
            command.push(u);
            response.push(y);
        }
        Ok(Run {
            command,
            response,
            residual: residual / a.distance.abs(),
            end,
        })
    };
    let unshaped = run(&mut |x| x, ramp_end)?;
    let shaped = run(&mut |x| shaper.step(x), ramp_end + imp.duration())?;
    let penalty = shaped.end - unshaped.end;
    let ratio = shaped.residual / unshaped.residual;

    if let Some(path) = &a.svg {
        let t = |v: &[f64]| -> Vec<(f64, f64)> {
            v.iter()
                .enumerate()
                .map(|(n, y)| (n as f64 * dt, *y))
                .collect()
        };
        let reference: Vec<f64> = (0..samples).map(&reference).collect();
        LineChart::new(
            format!(
                "Ramp of {} rad at {} rad/s through wn {} rad/s, zeta {}",
                a.distance, a.velocity, a.plant_wn, a.plant_zeta
            ),
            "time (s)",
            "angle (rad)",
        )
        .series("reference (unshaped command)", t(&reference))
        .series("unshaped response", t(&unshaped.response))
        .series(format!("{kind} shaped command"), t(&shaped.command))
        .series(format!("{kind} shaped response"), t(&shaped.response))
        .hline(a.distance, "target")
        .write_svg(path)
        .map_err(|e| CmdError::Failed(e.into()))?;
    }
    if s.json {
        let mut v = s.json(kind, &imp);
        v["plant"] = json!({ "wn": a.plant_wn, "zeta": a.plant_zeta });
        v["distance"] = json!(a.distance);
        v["velocity"] = json!(a.velocity);
        v["rate"] = json!(s.rate);
        v["unshaped"] = json!({ "end": unshaped.end, "residual_pct": 100.0 * unshaped.residual });
        v["shaped"] = json!({ "end": shaped.end, "residual_pct": 100.0 * shaped.residual });
        v["residual_ratio"] = json!(ratio);
        v["time_penalty"] = json!(penalty);
        return print_json(&v);
    }
    println!(
        "ramp of {} rad at {} rad/s through a plant wn = {} rad/s, zeta = {}, at {} Hz",
        a.distance, a.velocity, a.plant_wn, a.plant_zeta, s.rate
    );
    println!("{kind} shaper for wn = {} rad/s, zeta = {}", s.wn, s.zeta);
    println!();
    println!(
        "  {:<10} {:>16}  {:>28}",
        "command", "move ends (s)", "peak residual after (% of move)"
    );
    println!(
        "  {:<10} {:>16.4}  {:>28.4}",
        "unshaped",
        unshaped.end,
        100.0 * unshaped.residual
    );
    println!(
        "  {:<10} {:>16.4}  {:>28.4}",
        "shaped",
        shaped.end,
        100.0 * shaped.residual
    );
    println!();
    println!(
        "  shaped residual = {:.3} % of the unshaped one",
        100.0 * ratio
    );
    println!("  time penalty    = {penalty:.4} s");
    if let Some(path) = &a.svg {
        println!("  plot written to {}", path.display());
    }
    Ok(())
}
