//! Logarithmic decrement estimators: the seed paper's two-peak reading, and the refined regression
//! over every cycle that fixes its bias.

use std::f64::consts::{PI, TAU};

use crate::error::IdentError;
use crate::extrema::{linear_trend, raw_extrema, refined_extrema, Extremum};
use crate::linreg::fit_line;
use crate::mode::ModeFit;
use crate::spectrum::peak_frequency;

/// The seed paper's conversion (Table 1; docs/reference.md, *Mount model*):
/// `wn = wd / sqrt(1 - zeta^2)`.
pub fn paper_wn(wd: f64, zeta: f64) -> f64 {
    wd / (1.0 - zeta * zeta).sqrt()
}

/// The seed paper's method exactly (docs/reference.md, *Mount model*): the first two successive
/// raw peaks `x0`, `x1` (same sign, one period apart) measured from the equilibrium `level` (rad;
/// the commanded angle, as the seed paper read its plots from the sensor's zero), `wd = 2 pi / T`,
/// `zeta = ln(x0 / x1) / (2 pi)`, `wn = wd / sqrt(1 - zeta^2)`.
///
/// No uncertainty is given: the method has none. Known to read zeta low on noisy records, and
/// further off when the sensor has an offset or drift (docs/reference.md, *Identification
/// accuracy*).
pub fn paper(t: &[f64], y: &[f64], level: f64) -> Result<ModeFit, IdentError> {
    let wd0 = dominant(t, y)?;
    let ex = raw_extrema(t, y, |_| level, wd0);
    let first = ex.first().ok_or_else(|| too_few(0))?;
    let second = ex
        .iter()
        .skip(1)
        .find(|e| e.sign == first.sign)
        .ok_or_else(|| too_few(ex.len()))?;
    let (x0, x1) = (
        (first.value - level) * first.sign,
        (second.value - level) * first.sign,
    );
    if x0 <= 0.0 || x1 <= 0.0 || x1 >= x0 {
        return Err(IdentError::Unfittable(format!(
            "the two peaks {x0:.4} and {x1:.4} rad (from the final level) do not decay: no damped oscillation"
        )));
    }
    let wd = TAU / (second.t - first.t);
    let zeta = (x0 / x1).ln() / TAU;
    Ok(ModeFit {
        wn: paper_wn(wd, zeta),
        zeta,
        wn_std: None,
        zeta_std: None,
    })
}

/// The refined log decrement: sub-sample extrema of every complete half cycle, amplitudes taken
/// peak to trough (so an offset and slow drift cancel), `ln(amplitude)` regressed on time (weighted
/// by amplitude squared, its inverse variance) for the decay rate, extremum times regressed on
/// their index for the period. Standard errors from both regressions.
pub fn refined(t: &[f64], y: &[f64]) -> Result<ModeFit, IdentError> {
    let wd0 = dominant(t, y)?;
    let ex = refined_extrema(t, y, linear_trend(t, y), wd0);
    regression(&ex)
}

/// The estimate from a list of alternating extrema.
pub(crate) fn regression(ex: &[Extremum]) -> Result<ModeFit, IdentError> {
    if ex.len() < 4 {
        return Err(too_few(ex.len()));
    }
    let (mut tm, mut lh, mut w) = (Vec::new(), Vec::new(), Vec::new());
    for p in ex.windows(2) {
        let h = (p[0].value - p[1].value).abs();
        if h > 0.0 {
            tm.push(0.5 * (p[0].t + p[1].t));
            lh.push(h.ln());
            w.push(h * h);
        }
    }
    let decay = fit_line(&tm, &lh, Some(&w)).ok_or_else(|| too_few(ex.len()))?;
    let index: Vec<f64> = (0..ex.len()).map(|i| i as f64).collect();
    let times: Vec<f64> = ex.iter().map(|e| e.t).collect();
    let period = fit_line(&index, &times, None).ok_or_else(|| too_few(ex.len()))?;
    let sigma = -decay.slope;
    let wd = PI / period.slope;
    if !(sigma > 0.0 && wd > 0.0) {
        return Err(IdentError::Unfittable(format!(
            "the amplitude does not decay (rate {sigma:.4} 1/s): no damped oscillation"
        )));
    }
    let wn = sigma.hypot(wd);
    let zeta = sigma / wn;
    // Delta method, the two regressions taken as independent.
    let s_sigma = decay.slope_std;
    let s_wd = period.slope_std.map(|s| wd * s / period.slope);
    let (wn_std, zeta_std) = match (s_sigma, s_wd) {
        (Some(ss), Some(sw)) => {
            let wn3 = wn * wn * wn;
            let wn_std = ((sigma / wn * ss).powi(2) + (wd / wn * sw).powi(2)).sqrt();
            let zeta_std = ((wd * wd / wn3 * ss).powi(2) + (sigma * wd / wn3 * sw).powi(2)).sqrt();
            (Some(wn_std), Some(zeta_std))
        }
        _ => (None, None),
    };
    Ok(ModeFit {
        wn,
        zeta,
        wn_std,
        zeta_std,
    })
}

/// The ringing frequency of a record from its spectrum (after removing a line).
pub(crate) fn dominant(t: &[f64], y: &[f64]) -> Result<f64, IdentError> {
    if t.len() < 8 || t.len() != y.len() {
        return Err(IdentError::Unfittable(format!(
            "{} samples is too short to fit a vibration (need at least 8)",
            t.len()
        )));
    }
    let trend = linear_trend(t, y);
    let x: Vec<f64> = t.iter().zip(y).map(|(&t, &y)| y - trend(t)).collect();
    peak_frequency(t, &x).ok_or_else(|| {
        IdentError::Unfittable("no spectral peak between 0.2 and 20 Hz: no oscillation".into())
    })
}

fn too_few(n: usize) -> IdentError {
    IdentError::Unfittable(format!(
        "only {n} complete half cycles above the noise (need at least 4): no usable oscillation"
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::Ringing;

    #[test]
    fn table_1_arithmetic() {
        // Free vibration: wd 7.78, zeta 0.098 -> wn 7.82; forced: wd 9.58, zeta 0.094 -> 9.62.
        assert_eq!(format!("{:.2}", paper_wn(7.78, 0.098)), "7.82");
        assert_eq!(format!("{:.2}", paper_wn(9.58, 0.094)), "9.62");
    }

    #[test]
    fn both_methods_are_exact_on_clean_data() {
        let r = Ringing {
            wn: 7.82,
            zeta: 0.098,
            amplitude: 0.1,
            offset: 0.0,
            drift: 0.0,
        };
        let (t, y) = r.sample(3.0, 1000.0, 300.0, 1);
        let p = paper(&t, &y, 0.0).unwrap();
        // ln(x0/x1)/(2 pi) = zeta wn Td / (2 pi) = zeta / sqrt(1 - zeta^2): the seed paper's
        // formula reads high by that factor, 0.5 %, and the raw peak sits a sample from the true
        // one.
        assert!((p.zeta / 0.098 - 1.0).abs() < 0.02, "{p:?}");
        assert!((p.wn / 7.82 - 1.0).abs() < 0.01, "{p:?}");
        let f = refined(&t, &y).unwrap();
        assert!((f.zeta / 0.098 - 1.0).abs() < 1e-3, "{f:?}");
        assert!((f.wn / 7.82 - 1.0).abs() < 1e-4, "{f:?}");
    }

    #[test]
    fn refined_ignores_offset_and_drift() {
        let r = Ringing {
            wn: 7.82,
            zeta: 0.098,
            amplitude: 0.1,
            offset: 0.3,
            drift: 0.02,
        };
        let (t, y) = r.sample(3.0, 1000.0, 300.0, 1);
        let f = refined(&t, &y).unwrap();
        assert!((f.zeta / 0.098 - 1.0).abs() < 0.02, "{f:?}");
    }

    #[test]
    fn no_oscillation_is_an_error_not_a_number() {
        let t: Vec<f64> = (0..300).map(|k| k as f64 / 100.0).collect();
        let y: Vec<f64> = t.iter().map(|t| 0.1 * t).collect();
        assert!(paper(&t, &y, 0.0).is_err());
        assert!(refined(&t, &y).is_err());
        assert!(refined(&t[..3], &y[..3]).is_err());
    }
}
