//! Accuracy of the estimators on synthetic records with a known answer (docs/reference.md,
//! *Identification accuracy*): wn 7.82 rad/s, zeta 0.098, 3 s, white noise at 20 dB, 200 seeded
//! trials.
//!
//! The series are generated in memory (the MCAP round trip is tested in `log_round_trip.rs`).

use ident::estimate::Method;
use ident::synth::Ringing;
use ident::uncertainty;

const WN: f64 = 7.82;
const ZETA: f64 = 0.098;
const TRIALS: u64 = 200;
const AMPLITUDE: f64 = 0.05;

/// Bias and spread in percent of the truth, and 95 % interval coverage, over the trials.
#[derive(Debug)]
struct Stats {
    wn_bias: f64,
    wn_std: f64,
    zeta_bias: f64,
    zeta_std: f64,
    wn_cover: f64,
    zeta_cover: f64,
}

fn run(method: Method, rate: f64, offset: f64, drift: f64) -> Stats {
    let r = Ringing {
        wn: WN,
        zeta: ZETA,
        amplitude: AMPLITUDE,
        offset,
        drift,
    };
    let (mut wn, mut zeta) = (Vec::new(), Vec::new());
    let (mut wn_in, mut zeta_in) = (0u32, 0u32);
    for seed in 0..TRIALS {
        let (t, y) = r.sample(3.0, rate, 20.0, seed);
        let f = method
            .fit(&t, &y, 0.0)
            .unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        wn.push(100.0 * (f.wn / WN - 1.0));
        zeta.push(100.0 * (f.zeta / ZETA - 1.0));
        if let (Some(sw), Some(sz)) = (f.wn_std, f.zeta_std) {
            wn_in += u32::from((f.wn - WN).abs() <= uncertainty::Z95 * sw);
            zeta_in += u32::from((f.zeta - ZETA).abs() <= uncertainty::Z95 * sz);
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let sd = |v: &[f64]| {
        let m = mean(v);
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
    };
    let n = TRIALS as f64;
    let s = Stats {
        wn_bias: mean(&wn),
        wn_std: sd(&wn),
        zeta_bias: mean(&zeta),
        zeta_std: sd(&zeta),
        wn_cover: f64::from(wn_in) / n,
        zeta_cover: f64::from(zeta_in) / n,
    };
    println!("{method:?} {rate} Hz offset {offset} drift {drift}: {s:?}");
    s
}

/// docs/reference.md, *Identification accuracy*, as printed there: per method and rate, wn's
/// bias and spread, then zeta's, in percent of the truth.
const TABLE: [(Method, f64, [f64; 4]); 6] = [
    (Method::Nls, 100.0, [0.0, 0.13, 0.0, 1.4]),
    (Method::Nls, 1000.0, [0.0, 0.042, 0.0, 0.36]),
    (Method::Logdec, 100.0, [0.25, 4.0, -9.2, 8.8]),
    (Method::Logdec, 1000.0, [-0.16, 3.4, -13.3, 5.7]),
    (Method::Refined, 100.0, [0.0, 0.9, -1.2, 3.3]),
    (Method::Refined, 1000.0, [0.0, 0.5, -0.2, 1.2]),
];

/// `s` is the table's row: each bias within 0.05 points plus 2 % of the printed value, each
/// spread within 3 % (the trials are seeded: the same on every machine, to rounding).
fn assert_row(s: &Stats, [wn_bias, wn_std, zeta_bias, zeta_std]: [f64; 4]) {
    let bias = |got: f64, printed: f64| (got - printed).abs() <= 0.05 + 0.02 * printed.abs();
    let spread = |got: f64, printed: f64| (got / printed - 1.0).abs() <= 0.03;
    assert!(
        bias(s.wn_bias, wn_bias) && spread(s.wn_std, wn_std),
        "wn: {s:?}"
    );
    assert!(
        bias(s.zeta_bias, zeta_bias) && spread(s.zeta_std, zeta_std),
        "zeta: {s:?}"
    );
}

#[test]
fn every_estimator_measures_as_the_table_says() {
    for (method, rate, row) in TABLE {
        assert_row(&run(method, rate, 0.0, 0.0), row);
    }
}

/// The default method's 95 % intervals cover the truth as they claim.
#[test]
fn the_least_squares_intervals_cover_the_truth() {
    for rate in [100.0, 1000.0] {
        let s = run(Method::Nls, rate, 0.0, 0.0);
        for c in [s.wn_cover, s.zeta_cover] {
            assert!((0.90..=0.99).contains(&c), "coverage {c}: {s:?}");
        }
    }
}

#[test]
fn least_squares_fits_the_sensors_offset_and_drift_away() {
    // 5 % of the amplitude as offset, 3 % of it per second as drift: the same as without.
    let s = run(Method::Nls, 100.0, 0.05 * AMPLITUDE, 0.03 * AMPLITUDE);
    assert_row(&s, TABLE[0].2);
}

#[test]
fn the_papers_two_peak_method_reads_zeta_low_and_offsets_move_it() {
    // Noisy maxima read high, and the second (smaller) peak more so relative to its size, so
    // ln(x0/x1) shrinks: the bias the default method exists to remove, kept on record.
    let s100 = run(Method::Logdec, 100.0, 0.0, 0.0);
    let s1k = run(Method::Logdec, 1000.0, 0.0, 0.0);
    assert!(s100.zeta_bias < -5.0 && s1k.zeta_bias < s100.zeta_bias);
    // With the sensor's offset and drift (peaks read from the commanded zero) it moves by about
    // 22 points, up or down depending on which side of zero the two peaks lie (here the first
    // whole lobe is a trough, so the offset shrinks x0 less than x1 and zeta reads high, +12 %).
    let off = run(Method::Logdec, 100.0, 0.05 * AMPLITUDE, 0.03 * AMPLITUDE);
    assert!((off.zeta_bias - 12.4).abs() < 0.5, "{off:?}");
}
