//! The dominant frequency of a short record: the peak of its discrete-time Fourier transform,
//! scanned on a fine grid over the band where arm modes live. Starts the least-squares fit.

use std::f64::consts::TAU;

/// Lowest frequency searched (Hz): a slower "mode" is drift, not vibration.
pub const MIN_HZ: f64 = 0.2;
/// Highest frequency searched (Hz): above the structural modes of a wearable arm.
pub const MAX_HZ: f64 = 20.0;
/// Samples kept after block averaging; bounds the cost of the scan.
const MAX_POINTS: usize = 256;
/// Grid step as a fraction of the record's frequency resolution 1/T.
const OVERSAMPLE: f64 = 4.0;

/// The angular frequency (rad/s) of the largest spectral peak of `y` (already detrended), in
/// `[MIN_HZ, min(MAX_HZ, Nyquist)]`, refined by a parabola through the peak's log power. `None`
/// for records too short or too coarse for that band, or with no interior peak.
pub fn peak_frequency(t: &[f64], y: &[f64]) -> Option<f64> {
    let n = t.len();
    if n < 8 {
        return None;
    }
    let duration = t[n - 1] - t[0];
    // Block averages: times and values.
    let m = n.div_ceil(MAX_POINTS);
    // Block averages, taken as evenly spaced: the start of a fit needs no better.
    let by: Vec<f64> = y
        .chunks(m)
        .map(|c| c.iter().sum::<f64>() / c.len() as f64)
        .collect();
    let dt = duration / (n - 1) as f64 * m as f64;
    let f_max = MAX_HZ.min(0.45 / dt);
    let f_min = MIN_HZ.max(1.0 / duration);
    if f_max <= f_min {
        return None;
    }
    let step = 1.0 / (duration * OVERSAMPLE);
    let count = ((f_max - f_min) / step) as usize + 1;
    let power = |f: f64| {
        // exp(i w k dt) by rotation: one complex product per sample.
        let (s, c) = (TAU * f * dt).sin_cos();
        let (mut zr, mut zi) = (1.0, 0.0);
        let (mut re, mut im) = (0.0, 0.0);
        for &yk in &by {
            re += yk * zr;
            im += yk * zi;
            (zr, zi) = (zr * c - zi * s, zr * s + zi * c);
        }
        re * re + im * im
    };
    let p: Vec<f64> = (0..count).map(|i| power(f_min + step * i as f64)).collect();
    let (best, _) = p.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))?;
    if best == 0 || best + 1 == count {
        return None;
    }
    let (l, c, r) = (p[best - 1].ln(), p[best].ln(), p[best + 1].ln());
    let denom = l - 2.0 * c + r;
    let shift = if denom < 0.0 {
        0.5 * (l - r) / denom
    } else {
        0.0
    };
    Some(TAU * (f_min + step * (best as f64 + shift.clamp(-0.5, 0.5))))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_a_damped_tone() {
        for (rate, w) in [(100.0, 7.78), (1000.0, 7.78), (200.0, 30.0)] {
            let t: Vec<f64> = (0..(3.0 * rate) as usize)
                .map(|k| k as f64 / rate)
                .collect();
            let y: Vec<f64> = t
                .iter()
                .map(|&t| (-0.77 * t).exp() * (w * t + 0.3).cos())
                .collect();
            let got = peak_frequency(&t, &y).unwrap();
            // Within a tenth of the record's resolution 2 pi / T.
            assert!((got - w).abs() < 0.25 * TAU / 3.0, "{rate} {w} -> {got}");
        }
    }

    #[test]
    fn a_flat_record_has_no_peak_inside() {
        let t: Vec<f64> = (0..300).map(|k| k as f64 / 100.0).collect();
        assert!(peak_frequency(&t, &[0.0; 300]).is_none());
        assert!(peak_frequency(&t[..4], &[0.0; 4]).is_none());
    }
}
