//! Benchmarks of `ident`: one 3 s segment at 1 kHz fitted by least squares, beside scipy's
//! `curve_fit` of the same damped sinusoid on the same data (timed in the same run by a Python
//! child process, when python3 with numpy and scipy is available), and a 1-hour 1 kHz log of one
//! joint read, segmented and fitted (timed once: a single pass takes seconds).

use std::io::Write;
use std::process::Command;
use std::time::Instant;

use criterion::Criterion;
use ident::estimate::Method;
use ident::read::{read_log, JointFilter};
use ident::synth::{step_train, write_log, Ringing, SynthJoint};

const SCIPY: &str = r#"
import sys, timeit
import numpy as np
from scipy.optimize import curve_fit
d = np.loadtxt(sys.argv[1])
t, y = d[:, 0], d[:, 1]
p0 = [float(v) for v in sys.argv[2].split(",")]
def f(t, s, w, a, b, c, e):
    return np.exp(-s * t) * (a * np.cos(w * t) + b * np.sin(w * t)) + c + e * (t - 1.5)
p, _ = curve_fit(f, t, y, p0=p0)
n = 200
per = min(timeit.repeat(lambda: curve_fit(f, t, y, p0=p0), number=n, repeat=3)) / n
wn = (p[0] ** 2 + p[1] ** 2) ** 0.5
print(f"{per * 1e3:.3f} {wn:.6f} {p[0] / wn:.6f}")
"#;

fn segment() -> (Vec<f64>, Vec<f64>) {
    Ringing {
        wn: 7.82,
        zeta: 0.098,
        amplitude: 0.05,
        offset: 0.0,
        drift: 0.0,
    }
    .sample(3.0, 1000.0, 20.0, 1)
}

/// scipy's per-fit time (ms) on the same record, started 2 % off the truth in wn and zeta.
fn scipy_ms(t: &[f64], y: &[f64]) -> Option<String> {
    let mut file = tempfile::NamedTempFile::new().ok()?;
    for (a, b) in t.iter().zip(y) {
        writeln!(file, "{a} {b}").ok()?;
    }
    let (wn, zeta): (f64, f64) = (7.82 * 1.02, 0.098 * 1.02);
    let p0 = format!(
        "{},{},0.05,0,0,0",
        zeta * wn,
        wn * (1.0 - zeta * zeta).sqrt()
    );
    let out = Command::new("python3")
        .arg("-c")
        .arg(SCIPY)
        .arg(file.path())
        .arg(p0)
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn hour_log() -> Vec<u8> {
    // A 1.45 rad move every 6 s, there and back, for an hour at 1 kHz.
    let steps: Vec<(f64, f64)> = (0..600)
        .map(|i| (1.0 + 6.0 * i as f64, if i % 2 == 0 { 1.45 } else { 0.0 }))
        .collect();
    let (t, c, y) = step_train(9.62, 0.094, &steps, 3600.0, 1000.0, 1e-3, 3);
    write_log(&[SynthJoint {
        name: "shoulder",
        t: &t,
        command: &c,
        link: Some(&y),
        position: None,
    }])
    .expect("synthetic log")
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    let (t, y) = segment();
    c.bench_function("ident nls fit, 3 s at 1 kHz", |b| {
        b.iter(|| ident::nls::fit(std::hint::black_box(&t), std::hint::black_box(&y)).unwrap())
    });
    c.bench_function("ident paper logdec, 3 s at 1 kHz", |b| {
        b.iter(|| {
            Method::Logdec
                .fit(std::hint::black_box(&t), &y, 0.0)
                .unwrap()
        })
    });
    let ours = ident::nls::fit(&t, &y).unwrap();
    println!(
        "ident nls: wn {:.6} zeta {:.6} in {} iterations",
        ours.mode.wn, ours.mode.zeta, ours.iterations
    );
    match scipy_ms(&t, &y) {
        Some(s) => println!("scipy curve_fit, same record (ms per fit, wn, zeta): {s}"),
        None => println!("scipy curve_fit: not measured (python3 with numpy and scipy not found)"),
    }
    c.final_summary();

    let bytes = hour_log();
    let start = Instant::now();
    let rec = read_log(
        "hour.mcap",
        &bytes,
        JointFilter::Only("shoulder"),
        &mut |_, _| {},
    )
    .unwrap();
    let read = start.elapsed();
    let id = ident::identify(&rec, Some("shoulder"), Method::Nls).unwrap();
    let total = start.elapsed();
    println!(
        "1 h 1 kHz log ({:.1} MB, {} segments fitted, wn {:.4} zeta {:.4}): read {:.2} s, read + segment + fit {:.2} s",
        bytes.len() as f64 / 1e6,
        id.segments.len(),
        id.wn,
        id.zeta,
        read.as_secs_f64(),
        total.as_secs_f64()
    );
}
