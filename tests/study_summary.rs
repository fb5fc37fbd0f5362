//! `thirdarm study summary` end to end on answers tables built in the test, checked against
//! answers computed here in exact arithmetic: the paired test on a three-item protocol whose
//! equal differences come from different sums, `--pair`, Spearman's ties and `--bootstrap`.

use std::path::Path;
use std::process::Command;

use serde_json::Value;
use thirdarm_study::stats::bootstrap_mean_ci;
use thirdarm_study::summary::BOOTSTRAP_RESAMPLES;

const BIN: &str = env!("CARGO_BIN_EXE_thirdarm");

/// The three rating items of the shipped protocol.
const ITEMS: [&str; 3] = ["weight", "dimensions", "comfort"];

/// Per subject, the sums of their three ratings shaped and unshaped, and a measure (cm). The
/// differences in thirds are -3, 1, -3, -2, -1, 1, -3, -9: the three of one third come from
/// 13-12, 13-14 and 15-14, three different floats once divided by 3, and a ranking on exact
/// float equality would split them (W+ 3, p = 0.039, "significant"); tied, W+ is 4 and p 0.0625.
const SUBJECTS: [(i64, i64, i64); 8] = [
    (8, 11, 31),
    (13, 12, 29),
    (8, 11, 31),
    (13, 15, 27),
    (13, 14, 29),
    (15, 14, 33),
    (6, 9, 29),
    (3, 12, 25),
];

/// Subject `i`'s fitted wn (rad/s): a calibration's result, correlated like any measure.
fn fitted_wn(i: usize) -> f64 {
    9.5 + 0.01 * ((i * 5) % 8) as f64
}

/// Three ratings of 1 to 5 that add up to `sum` (3 to 15), largest first.
fn ratings(sum: i64) -> [i64; 3] {
    let a = (sum - 2).min(5);
    let b = (sum - a - 1).min(5);
    [a, b, sum - a - b]
}

/// The answers table of [`SUBJECTS`]: block 1 shaped, block 2 unshaped, a choice and the measure.
fn table() -> String {
    let mut s = String::from(thirdarm_study::table::HEADER);
    s.push('\n');
    for (i, &(shaped, unshaped, cm)) in SUBJECTS.iter().enumerate() {
        for (block, condition, sum) in [(1, "shaped", shaped), (2, "unshaped", unshaped)] {
            for (item, r) in ITEMS.iter().zip(ratings(sum)) {
                s.push_str(&format!("p{i},rating,{block},{condition},{item},{r},0\n"));
            }
        }
        let choice = if shaped >= unshaped {
            "shaped"
        } else {
            "unshaped"
        };
        s.push_str(&format!("p{i},choice,0,,,{choice},0\n"));
        s.push_str(&format!("p{i},subject,0,,biceps_cm,{cm},0\n"));
        // What a calibration keeps: the fitted mode (numeric) and shaper (not).
        s.push_str(&format!("p{i},subject,0,,fitted_wn,{},0\n", fitted_wn(i)));
        s.push_str(&format!("p{i},subject,0,,fitted_shaper,zv,0\n"));
    }
    s
}

fn summary(csv: &Path, args: &[&str]) -> Value {
    let out = Command::new(BIN)
        .args(["study", "summary", "--json"])
        .arg(csv)
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Mid-ranks of integer keys, doubled so that they are integers: the keys below, plus half the
/// keys equal (itself included), plus one half.
fn doubled_ranks(keys: &[i64]) -> Vec<i64> {
    let below = |k: i64| keys.iter().filter(|&&o| o < k).count() as i64;
    let equal = |k: i64| keys.iter().filter(|&&o| o == k).count() as i64;
    keys.iter().map(|&k| 2 * below(k) + equal(k) + 1).collect()
}

/// The signed-rank test of differences `d` (integers, none zero) by enumeration of every sign
/// pattern: (W+, two-sided p = 2 min(P(W+ <= w), P(W+ >= w)), at most 1).
fn signed_rank_by_enumeration(d: &[i64]) -> (f64, f64) {
    let ranks = doubled_ranks(&d.iter().map(|v| v.abs()).collect::<Vec<_>>());
    let w: i64 = ranks
        .iter()
        .zip(d)
        .filter(|(_, v)| **v > 0)
        .map(|(r, _)| r)
        .sum();
    let patterns = 1u32 << d.len();
    let sums: Vec<i64> = (0..patterns)
        .map(|signs| {
            let plus = ranks
                .iter()
                .enumerate()
                .filter(|(i, _)| signs >> i & 1 == 1);
            plus.map(|(_, r)| r).sum()
        })
        .collect();
    let below = sums.iter().filter(|&&s| s <= w).count();
    let above = sums.iter().filter(|&&s| s >= w).count();
    let p = (2.0 * below.min(above) as f64 / f64::from(patterns)).min(1.0);
    (w as f64 / 2.0, p)
}

#[test]
fn equal_differences_from_different_sums_are_exact_ties_in_the_summary() {
    let tmp = tempfile::tempdir().unwrap();
    let csv = tmp.path().join("ratings.csv");
    std::fs::write(&csv, table()).unwrap();

    // The table is the trap: the one-third differences are not one float.
    let float_diffs: Vec<f64> = [1, 4, 5]
        .map(|i| SUBJECTS[i].0 as f64 / 3.0 - SUBJECTS[i].1 as f64 / 3.0)
        .map(f64::abs)
        .to_vec();
    assert!(
        float_diffs[0] != float_diffs[1] || float_diffs[1] != float_diffs[2],
        "{float_diffs:?}"
    );

    let thirds: Vec<i64> = SUBJECTS.iter().map(|s| s.0 - s.1).collect();
    let (w_plus, p) = signed_rank_by_enumeration(&thirds);
    assert_eq!((w_plus, p), (4.0, 0.0625), "the enumeration itself");

    let v = summary(&csv, &[]);
    let w = &v["paired"]["wilcoxon"];
    assert_eq!(v["paired"]["a"], "shaped");
    assert_eq!(w["method"], "exact");
    assert_eq!(w["n"], 8);
    assert_eq!(w["w_plus"].as_f64(), Some(w_plus), "{w}");
    assert_eq!(w["w_minus"].as_f64(), Some(36.0 - w_plus), "{w}");
    assert!((w["p"].as_f64().unwrap() - p).abs() < 1e-12, "{w}");

    // --pair the other way round: the signs flip, the ranks and p do not.
    let swapped = summary(&csv, &["--pair", "unshaped,shaped"]);
    let ws = &swapped["paired"]["wilcoxon"];
    assert_eq!(swapped["paired"]["a"], "unshaped");
    let negated: Vec<i64> = thirds.iter().map(|t| -t).collect();
    let (w_plus_swapped, p_swapped) = signed_rank_by_enumeration(&negated);
    assert_eq!(ws["w_plus"].as_f64(), Some(w_plus_swapped), "{ws}");
    assert_eq!(w_plus_swapped, w["w_minus"].as_f64().unwrap());
    assert!(
        (ws["p"].as_f64().unwrap() - p_swapped).abs() < 1e-12,
        "{ws}"
    );
    assert_eq!(
        ws["rank_biserial"].as_f64(),
        w["rank_biserial"].as_f64().map(|r| -r)
    );
    // A condition the table does not have is named in the error.
    let out = Command::new(BIN)
        .args(["study", "summary"])
        .arg(&csv)
        .args(["--pair", "shaped,zv"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{text}");
    assert!(
        text.contains("\"zv\"") && text.contains("the files have shaped, unshaped"),
        "{text}"
    );

    // Spearman of comfort with the measures (biceps with ties), on integer mid-ranks; the
    // fitted shaper, a name, is no measure to correlate.
    let rho_of = |measure: &[i64], pick: fn(&(i64, i64, i64)) -> i64| {
        let x = doubled_ranks(measure);
        let y = doubled_ranks(&SUBJECTS.iter().map(pick).collect::<Vec<_>>());
        let mean = |v: &[i64]| v.iter().sum::<i64>() as f64 / v.len() as f64;
        let (mx, my) = (mean(&x), mean(&y));
        let dot = |a: &[i64], ma: f64, b: &[i64], mb: f64| -> f64 {
            a.iter()
                .zip(b)
                .map(|(p, q)| (*p as f64 - ma) * (*q as f64 - mb))
                .sum()
        };
        dot(&x, mx, &y, my) / (dot(&x, mx, &x, mx) * dot(&y, my, &y, my)).sqrt()
    };
    let correlations = v["correlations"].as_array().unwrap();
    let biceps: Vec<i64> = SUBJECTS.iter().map(|s| s.2).collect();
    // In hundredths, exact.
    let wn: Vec<i64> = (0..SUBJECTS.len())
        .map(|i| (fitted_wn(i) * 100.0).round() as i64)
        .collect();
    for (measure, values) in [("biceps_cm", &biceps), ("fitted_wn", &wn)] {
        for (condition, pick) in [
            (
                "shaped",
                (|s: &(i64, i64, i64)| s.0) as fn(&(i64, i64, i64)) -> i64,
            ),
            ("unshaped", |s| s.1),
        ] {
            let c = correlations
                .iter()
                .find(|c| c["measure"] == measure && c["condition"] == condition)
                .unwrap_or_else(|| panic!("{measure} vs {condition} in {correlations:?}"));
            let rho = rho_of(values, pick);
            assert!(
                (c["rho"].as_f64().unwrap() - rho).abs() < 1e-12,
                "{c} vs {rho}"
            );
        }
    }
    assert!(
        correlations.iter().all(|c| c["measure"] != "fitted_shaper"),
        "{correlations:?}"
    );
}

#[test]
fn bootstrap_intervals_are_the_seeded_percentile_bootstrap_of_each_estimate() {
    let tmp = tempfile::tempdir().unwrap();
    let csv = tmp.path().join("ratings.csv");
    std::fs::write(&csv, table()).unwrap();
    let plain = summary(&csv, &[]);
    assert!(
        plain["comfort"][0].get("bootstrap").is_none(),
        "only when asked"
    );
    let v = summary(&csv, &["--bootstrap", "7"]);
    assert_eq!(v, summary(&csv, &["--bootstrap", "7"]), "the same seed");
    assert_ne!(v, summary(&csv, &["--bootstrap", "8"]), "another seed");

    let interval = |e: &Value| {
        let b = e["bootstrap"].as_array().expect("a bootstrap interval");
        (b[0].as_f64().unwrap(), b[1].as_f64().unwrap())
    };
    // Each item's: the ratings of the subjects in order (p0 to p7).
    let mut overshoots = 0;
    for e in v["items"].as_array().unwrap() {
        let at = ITEMS.iter().position(|i| e["item"] == *i).unwrap();
        let shaped = e["condition"] == "shaped";
        let xs: Vec<f64> = SUBJECTS
            .iter()
            .map(|s| ratings(if shaped { s.0 } else { s.1 })[at] as f64)
            .collect();
        let (lo, hi) = interval(e);
        assert_eq!(
            (lo, hi),
            bootstrap_mean_ci(&xs, BOOTSTRAP_RESAMPLES, 7),
            "{e}"
        );
        // Resampled means stay on the scale; the t interval need not.
        assert!(
            (1.0..=5.0).contains(&lo) && (1.0..=5.0).contains(&hi),
            "{e}"
        );
        overshoots += usize::from(e["hi"].as_f64().unwrap() > 5.0);
    }
    assert!(
        overshoots > 0,
        "a t interval past the scale, which the bootstrap is there for"
    );
    // Each condition's comfort: the subjects' mean ratings.
    for e in v["comfort"].as_array().unwrap() {
        let shaped = e["condition"] == "shaped";
        let xs: Vec<f64> = SUBJECTS
            .iter()
            .map(|s| (if shaped { s.0 } else { s.1 }) as f64 / 3.0)
            .collect();
        assert_eq!(
            interval(e),
            bootstrap_mean_ci(&xs, BOOTSTRAP_RESAMPLES, 7),
            "{e}"
        );
    }

    // The tables print it beside each t interval.
    let out = Command::new(BIN)
        .args(["study", "summary"])
        .arg(&csv)
        .args(["--bootstrap", "7"])
        .output()
        .unwrap();
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.matches("bootstrap [").count(), 6 + 2, "{text}");
}

#[test]
fn bad_summary_arguments_are_refused_with_the_value_and_the_fix() {
    let tmp = tempfile::tempdir().unwrap();
    let csv = tmp.path().join("ratings.csv");
    std::fs::write(&csv, table()).unwrap();
    let empty = tmp.path().join("empty.csv");
    std::fs::write(&empty, format!("{}\n", thirdarm_study::table::HEADER)).unwrap();
    for (file, args, says) in [
        (&empty, &[][..], "no ratings in the files given"),
        (
            &csv,
            &["--pair", "shaped,shaped"],
            "--pair shaped,shaped: a condition against itself",
        ),
        (
            &csv,
            &["--pair", "shaped"],
            "--pair shaped: expected two conditions, A,B",
        ),
    ] {
        let out = Command::new(BIN)
            .args(["study", "summary"])
            .arg(file)
            .args(args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
}
