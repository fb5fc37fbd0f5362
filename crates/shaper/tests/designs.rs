//! Designs against the seed paper, the computed tables of docs/reference.md (*Shaper designs*,
//! *Robustness bands*) and the closed forms.

use proptest::prelude::*;
use shaper::{
    band, sensitivity_curve, Family, Impulses, SecondOrder, ShaperError, ShaperType, DEFAULT_VTOL,
};

fn wd(wn: f64, zeta: f64) -> f64 {
    wn * (1.0 - zeta * zeta).sqrt()
}

#[test]
fn paper_zvd_for_the_forced_model() {
    let zvd = ShaperType::Zvd.design(9.62, 0.1).unwrap();
    let printed = [0.3344, 0.4877, 0.1778];
    for (a, p) in zvd.amplitudes().iter().zip(printed) {
        assert!((a - p).abs() < 5e-5, "{a} vs {p}");
    }
    let exact = [0.334415, 0.487743, 0.177843];
    for (a, e) in zvd.amplitudes().iter().zip(exact) {
        assert!((a - e).abs() < 5e-7, "{a} vs {e}");
    }
    let w = wd(9.62, 0.1);
    let t = zvd.times();
    assert_eq!(t[0], 0.0);
    assert!((t[1] - core::f64::consts::PI / w).abs() < 1e-15);
    assert!((t[2] - 2.0 * core::f64::consts::PI / w).abs() < 1e-15);
    assert!((t[1] - 0.328214).abs() < 5e-7 && (t[2] - 0.656428).abs() < 5e-7);
    assert!((zvd.group_delay() - 0.2768).abs() < 5e-5);
    assert!(zvd.residual_vibration(9.62, 0.1).unwrap() < 1e-12);

    // The seed paper's printed times are pi/wn, 2 pi/wn: exact amplitudes leave 0.0045 %, the
    // rounded printed amplitudes (normalised to a unit sum) 0.018 %; both under 0.02 %
    // (docs/reference.md, *Mount model*).
    let pi_wn = core::f64::consts::PI / 9.62;
    let paper_t = [0.0, pi_wn, 2.0 * pi_wn];
    let v_exact = Impulses::custom(zvd.amplitudes(), &paper_t)
        .unwrap()
        .residual_vibration(9.62, 0.1)
        .unwrap();
    assert!((v_exact - 4.5e-5).abs() < 0.5e-5, "{v_exact}");
    let sum: f64 = printed.iter().sum();
    let norm = printed.map(|a| a / sum);
    let printed_t = [0.0, 0.3266, 0.6531];
    let v_printed = Impulses::custom(&norm, &printed_t)
        .unwrap()
        .residual_vibration(9.62, 0.1)
        .unwrap();
    assert!(v_printed < 2e-4, "{v_printed}");
}

#[test]
fn reference_residuals_for_wrong_models() {
    let zvd = ShaperType::Zvd.design(9.62, 0.1).unwrap();
    for (zeta, pct) in [(0.05, 0.52), (0.15, 0.39), (0.2, 1.33)] {
        let v = 100.0 * zvd.residual_vibration(9.62, zeta).unwrap();
        assert!((v - pct).abs() < 0.006, "zeta {zeta}: {v} %");
    }
    // Designed from the free-vibration fit, run on the forced plant: about 29 % with ZV, 8.6 %
    // with ZVD.
    let free = ShaperType::Zv.design(7.82, 0.098).unwrap();
    let v = free.residual_vibration(9.62, 0.094).unwrap();
    assert!((v - 0.29).abs() < 0.005, "{v}");
    let free = ShaperType::Zvd.design(7.82, 0.098).unwrap();
    let v = free.residual_vibration(9.62, 0.094).unwrap();
    assert!((v - 0.086).abs() < 0.001, "{v}");
}

#[test]
fn band_widths_at_zero_damping() {
    for (kind, width, lo, hi) in [
        (ShaperType::Zv, 0.064, 0.968, 1.032),
        (ShaperType::Mzv, 0.104, 0.951, 1.055),
        (ShaperType::Zvd, 0.287, 0.856, 1.144),
        (ShaperType::Zvdd, 0.480, 0.760, 1.240),
        (ShaperType::Ei, 0.399, 0.800, 1.200),
    ] {
        let imp = kind.design(1.0, 0.0).unwrap();
        let b = band(&imp, 1.0, 0.0, 0.05).unwrap();
        let w = b.relative_width(1.0);
        assert!(
            (w / width - 1.0).abs() < 0.02,
            "{kind}: width {w} vs {width}"
        );
        assert!(
            (b.low - lo).abs() < 0.0015 && (b.high - hi).abs() < 0.0015,
            "{kind}: {b:?}"
        );
    }
}

#[test]
fn band_widths_at_design_damping() {
    for (kind, lo, hi) in [
        (ShaperType::Zvd, 0.835, 1.175),
        (ShaperType::Ei, 0.769, 1.240),
    ] {
        let imp = kind.design(9.62, 0.1).unwrap();
        let b = band(&imp, 9.62, 0.1, 0.05).unwrap();
        assert!(
            (b.low / 9.62 - lo).abs() < 0.0015 && (b.high / 9.62 - hi).abs() < 0.0015,
            "{kind}: {b:?}"
        );
    }
    let zvd = ShaperType::Zvd.design(9.62, 0.1).unwrap();
    let b = band(&zvd, 9.62, 0.1, 0.05).unwrap();
    let hz = |w: f64| w / core::f64::consts::TAU;
    assert!(
        (hz(b.low) - 1.278).abs() < 0.001 && (hz(b.high) - 1.799).abs() < 0.001,
        "{b:?}"
    );
}

#[test]
fn band_edges_are_on_the_tolerance_and_errors_are_typed() {
    let zvd = ShaperType::Zvd.design(9.62, 0.1).unwrap();
    let b = band(&zvd, 9.62, 0.1, 0.05).unwrap();
    for w in [b.low, b.high] {
        assert!((zvd.residual_vibration(w, 0.1).unwrap() - 0.05).abs() < 1e-9);
    }
    let unshaped = Impulses::IDENTITY;
    assert!(matches!(
        band(&unshaped, 9.62, 0.1, 0.05),
        Err(ShaperError::NotWithinTolerance { .. })
    ));
    assert!(matches!(
        band(&zvd, 9.62, 0.1, 0.0),
        Err(ShaperError::Tolerance { .. })
    ));
    assert!(matches!(
        band(&zvd, -1.0, 0.1, 0.05),
        Err(ShaperError::Frequency { .. })
    ));
}

#[test]
fn sensitivity_curve_fills_the_buffer() {
    let zvd = ShaperType::Zvd.design(9.62, 0.1).unwrap();
    let mut out = [0.0; 201];
    let step = sensitivity_curve(&zvd, 0.1, 0.0, 19.24, &mut out).unwrap();
    assert!((step - 19.24 / 200.0).abs() < 1e-15);
    assert!(out[100] < 1e-12, "design point in the middle");
    for (i, v) in out.iter().enumerate() {
        let w = (i as f64 * step).max(f64::MIN_POSITIVE);
        assert_eq!(*v, zvd.residual_vibration(w, 0.1).unwrap());
        assert!(v.is_finite());
    }
    assert!(sensitivity_curve(&zvd, 0.1, 2.0, 1.0, &mut out).is_err());
    assert!(sensitivity_curve(&zvd, 0.1, 0.0, f64::NAN, &mut out).is_err());
    assert!(sensitivity_curve(&zvd, 0.1, 0.0, 1.0, &mut []).is_err());
}

#[test]
fn names_round_trip_and_unknown_names_list_the_valid_ones() {
    let names = ShaperType::NAMES.to_string();
    assert_eq!(
        names.split(", ").collect::<Vec<_>>(),
        ShaperType::ALL.map(ShaperType::name),
        "{names}"
    );
    for kind in ShaperType::ALL {
        assert_eq!(kind.to_string().parse::<ShaperType>().unwrap(), kind);
        assert_eq!(kind.uses_vtol(), kind.family() == Family::ExtraInsensitive);
    }
    // The types that take a tolerance, as the configuration's error message lists them.
    assert_eq!(
        Family::ExtraInsensitive.names().to_string(),
        "ei, 2hump_ei, 3hump_ei"
    );
    assert_eq!(" ZVD ".parse::<ShaperType>().unwrap(), ShaperType::Zvd);
    let err = "zvx".parse::<ShaperType>().unwrap_err();
    // The refusal lists exactly the table's names, as help texts do.
    assert_eq!(
        err.to_string(),
        format!(
            "unknown shaper type `zvx`: valid types are {}",
            ShaperType::NAMES
        )
    );
    let long = "é".repeat(40);
    assert!(long
        .parse::<ShaperType>()
        .unwrap_err()
        .to_string()
        .contains("éé"));
}

#[test]
fn invalid_parameters_are_typed_errors() {
    for kind in ShaperType::ALL {
        for wn in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(
                matches!(kind.design(wn, 0.1), Err(ShaperError::Frequency { .. })),
                "{kind} {wn}"
            );
        }
        for zeta in [-0.1, 1.0, f64::NAN] {
            assert!(
                matches!(kind.design(9.62, zeta), Err(ShaperError::Damping { .. })),
                "{kind} {zeta}"
            );
        }
        for vtol in [0.0, 1.0, -0.5, f64::NAN] {
            assert!(matches!(
                kind.design_with_tolerance(9.62, 0.1, vtol),
                Err(ShaperError::Tolerance { .. })
            ));
        }
    }
    // The curve fits' ranges.
    assert!(ShaperType::Ei.design(9.62, 0.31).is_err());
    assert!(ShaperType::ThreeHumpEi.design(9.62, 0.21).is_err());
    assert!(ShaperType::Ei
        .design_with_tolerance(9.62, 0.1, 0.2)
        .is_err());
    assert!(ShaperType::TwoHumpEi
        .design_with_tolerance(9.62, 0.1, 0.1)
        .is_err());
    assert!(ShaperType::TwoHumpEi
        .design_with_tolerance(9.62, 0.0, 0.1)
        .is_ok());
    let msg = ShaperType::Ei.design(9.62, 0.31).unwrap_err().to_string();
    assert!(msg.contains("0.31") && msg.contains("[0, 0.3]"), "{msg}");
}

#[test]
fn undamped_extra_insensitive_closed_forms() {
    for vtol in [0.01, 0.05, 0.1] {
        let ei = ShaperType::Ei
            .design_with_tolerance(3.0, 0.0, vtol)
            .unwrap();
        assert!((ei.residual_vibration(3.0, 0.0).unwrap() - vtol).abs() < 1e-12);
        let h3 = ShaperType::ThreeHumpEi
            .design_with_tolerance(3.0, 0.0, vtol)
            .unwrap();
        assert!((h3.residual_vibration(3.0, 0.0).unwrap() - vtol).abs() < 1e-12);
        // Two humps: zero at the design point, the humps reach vtol.
        let h2 = ShaperType::TwoHumpEi
            .design_with_tolerance(3.0, 0.0, vtol)
            .unwrap();
        assert!(h2.residual_vibration(3.0, 0.0).unwrap() < 1e-12);
        let mut v = vec![0.0; 30001];
        sensitivity_curve(&h2, 0.0, 1.5, 4.5, &mut v).unwrap();
        let humps: Vec<f64> = v
            .windows(3)
            .filter(|w| w[1] > w[0] && w[1] > w[2])
            .map(|w| w[1])
            .collect();
        assert_eq!(humps.len(), 2, "vtol {vtol}: {humps:?}");
        for h in humps {
            assert!((h - vtol).abs() < 1e-6, "vtol {vtol}: hump {h}");
        }
    }
}

/// Nominal duration in damped periods, for the closed forms.
fn periods(kind: ShaperType) -> Option<f64> {
    match kind {
        ShaperType::Zv => Some(0.5),
        ShaperType::Zvd | ShaperType::Ei => Some(1.0),
        ShaperType::Zvdd => Some(1.5),
        ShaperType::Zvddd => Some(2.0),
        ShaperType::Mzv => Some(0.75),
        _ => None,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1024))]

    #[test]
    fn every_design_holds_its_promises(
        wn in 0.5f64..200.0, zeta in 0.0f64..0.5, k in 0..ShaperType::ALL.len()
    ) {
        let kind = ShaperType::ALL[k];
        let result = kind.design(wn, zeta);
        if !kind.damping().contains(zeta) {
            prop_assert!(matches!(result, Err(ShaperError::Damping { .. })), "{kind} zeta {zeta}");
            return Ok(());
        }
        let imp = result.unwrap();
        let sum: f64 = imp.amplitudes().iter().sum();
        prop_assert!((sum - 1.0).abs() < 1e-12, "{kind}: sum {sum}");
        prop_assert_eq!(imp.times()[0], 0.0);
        let v = imp.residual_vibration(wn, zeta).unwrap();
        let td = core::f64::consts::TAU / wd(wn, zeta);
        if kind.family() == Family::ZeroVibration {
            prop_assert!(v <= 1e-9, "{kind} wn {wn} zeta {zeta}: V {v}");
        }
        match kind {
            ShaperType::Ei => prop_assert!((v - DEFAULT_VTOL).abs() <= 0.005, "EI V {v}"),
            ShaperType::TwoHumpEi => prop_assert!(v <= 0.005, "2-hump V {v}"),
            ShaperType::ThreeHumpEi => prop_assert!((v - DEFAULT_VTOL).abs() <= 0.01, "3-hump V {v}"),
            ShaperType::Zvd => {
                let d = imp.residual_derivative(wn, zeta).unwrap() * wn;
                prop_assert!(d.abs() <= 1e-8, "ZVD dV/dw * wn = {d}");
            }
            ShaperType::UmZv => {
                prop_assert!(imp.has_negative());
                prop_assert_eq!(imp.amplitudes(), &[1.0, -1.0, 1.0][..]);
                let (t0, t1) = (td / 6.0, td / 3.0);
                prop_assert!(imp.times()[1] >= t0 * 0.999 && imp.duration() >= t1 * 0.999);
            }
            _ => {}
        }
        if let Some(p) = periods(kind) {
            prop_assert!((imp.duration() - p * td).abs() <= 1e-12 * td, "{kind} duration");
        } else if kind != ShaperType::UmZv {
            let p = if kind == ShaperType::TwoHumpEi { 1.5 } else { 2.0 };
            let t = core::f64::consts::TAU / wn;
            prop_assert!((imp.duration() / (p * t) - 1.0).abs() < 0.1, "{kind} duration");
        }
        prop_assert_eq!(imp.has_negative(), kind.has_negative_impulse(), "{}", kind);
        // ZV's V has a simple zero: a nonzero slope; ZVD and longer a flat one.
        if kind == ShaperType::Zv {
            prop_assert!(imp.residual_derivative(wn, zeta).unwrap() * wn > 0.1);
        }
    }

    #[test]
    fn damped_ei_fit_meets_its_tolerance(wn in 0.5f64..200.0, zeta in 0.0f64..=0.3, vtol in 0.02f64..=0.1) {
        let ei = ShaperType::Ei.design_with_tolerance(wn, zeta, vtol).unwrap();
        let v = ei.residual_vibration(wn, zeta).unwrap();
        prop_assert!((v - vtol).abs() <= 0.005, "zeta {zeta} vtol {vtol}: V {v}");
        let mode = SecondOrder::new(wn, zeta).unwrap();
        prop_assert!((mode.residual_vibration(&ei) - v).abs() < 1e-15);
    }

    #[test]
    fn extra_insensitive_is_exact_undamped(wn in 0.5f64..200.0, vtol in 0.001f64..0.5) {
        let ei = ShaperType::Ei.design_with_tolerance(wn, 0.0, vtol).unwrap();
        prop_assert!((ei.residual_vibration(wn, 0.0).unwrap() - vtol).abs() < 1e-12);
    }
}

/// docs/reference.md, *Bugs in public implementations* (computed): MZV's impulses in reverse
/// order leave 16 % at zeta 0.1, and MZV with ZV's damping exponent (`exp(-zeta pi / root)`
/// instead of `exp(-0.75 zeta pi / root)`) leaves 2.5 %.
#[test]
fn the_public_mzv_bugs_leave_what_the_reference_says() {
    let (wn, zeta) = (9.62, 0.1);
    let mzv = ShaperType::Mzv.design(wn, zeta).unwrap();
    assert!(mzv.residual_vibration(wn, zeta).unwrap() < 1e-12);
    let reversed: Vec<f64> = mzv.amplitudes().iter().rev().copied().collect();
    let v = Impulses::custom(&reversed, mzv.times())
        .unwrap()
        .residual_vibration(wn, zeta)
        .unwrap();
    assert!((v - 0.162).abs() < 0.001, "reversed: {v}");
    let root = (1.0 - zeta * zeta).sqrt();
    let k = (-zeta * core::f64::consts::PI / root).exp();
    let (a, b) = (
        1.0 - core::f64::consts::FRAC_1_SQRT_2,
        core::f64::consts::SQRT_2 - 1.0,
    );
    let raw = [a, b * k, a * k * k];
    let sum: f64 = raw.iter().sum();
    let v = Impulses::custom(&raw.map(|x| x / sum), mzv.times())
        .unwrap()
        .residual_vibration(wn, zeta)
        .unwrap();
    assert!((v - 0.0251).abs() < 0.0005, "ZV's exponent: {v}");
}
