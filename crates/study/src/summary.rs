//! A study summarised from its table of answers: per condition and item the mean rating and its
//! interval, each condition's comfort score, the preference between the moving conditions, the
//! paired test of two conditions' comfort and the rank correlation of comfort with the subject
//! measures (docs/design.md, *User study*).
//!
//! A subject's *comfort* in a condition is the mean of all the ratings they gave in it (every
//! item, every repeat): one number per subject and condition, the unit the paired test and the
//! correlations use.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::stats::{self, MeanCi, Proportion, Wilcoxon};
use crate::table::{Kind, Row};

/// Bootstrap resamples of the optional bootstrap intervals.
pub const BOOTSTRAP_RESAMPLES: usize = 10_000;

/// What to summarise beyond the defaults.
#[derive(Debug, Clone)]
pub struct Options {
    /// The paired test's conditions: the first's comfort against the second's.
    pub pair: (String, String),
    /// Add percentile bootstrap intervals, with this seed.
    pub bootstrap_seed: Option<u64>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            pair: ("shaped".into(), "unshaped".into()),
            bootstrap_seed: None,
        }
    }
}

/// A mean with its t interval and, when asked, its bootstrap interval.
#[derive(Debug, Clone, Serialize)]
pub struct Estimate {
    /// The mean and its t interval.
    #[serde(flatten)]
    pub t: MeanCi,
    /// The percentile bootstrap interval, when asked.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bootstrap: Option<(f64, f64)>,
}

/// The ratings of one item in one condition.
#[derive(Debug, Clone, Serialize)]
pub struct ItemSummary {
    /// The condition.
    pub condition: String,
    /// The item.
    pub item: String,
    /// Over every rating given (all subjects and repeats).
    #[serde(flatten)]
    pub estimate: Estimate,
}

/// One condition's comfort score: the mean over subjects of each subject's comfort.
#[derive(Debug, Clone, Serialize)]
pub struct ComfortSummary {
    /// The condition.
    pub condition: String,
    /// Over subjects.
    #[serde(flatten)]
    pub estimate: Estimate,
}

/// The share of subjects who chose a condition in the forced choice.
#[derive(Debug, Clone, Serialize)]
pub struct Preference {
    /// The condition.
    pub condition: String,
    /// Chosen by `k` of `n`, with the Wilson interval.
    #[serde(flatten)]
    pub share: Proportion,
}

/// The paired test of two conditions' comfort.
#[derive(Debug, Clone, Serialize)]
pub struct Paired {
    /// The first condition (`x`: positive differences favour it).
    pub a: String,
    /// The second.
    pub b: String,
    /// The subjects rated in both, in order.
    pub subjects: Vec<String>,
    /// Their comfort in `a`.
    pub comfort_a: Vec<f64>,
    /// Their comfort in `b`.
    pub comfort_b: Vec<f64>,
    /// `(mean a - mean b) / mean b`, in %: the seed paper's "more comfort".
    pub change_percent: f64,
    /// The test; `None` when every difference is zero.
    pub wilcoxon: Option<Wilcoxon>,
}

/// Spearman's correlation of a subject measure with comfort in a condition.
#[derive(Debug, Clone, Serialize)]
pub struct Correlation {
    /// The measure (subject data).
    pub measure: String,
    /// The condition.
    pub condition: String,
    /// Subjects with both a numeric measure and ratings in the condition.
    pub n: usize,
    /// Spearman's rho (NaN, written null, below three subjects or for a constant).
    pub rho: f64,
}

/// The whole study.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Subjects with at least one answer.
    pub subjects: usize,
    /// Ratings in the table.
    pub ratings: usize,
    /// Per condition and item.
    pub items: Vec<ItemSummary>,
    /// Per condition, the comfort score.
    pub comfort: Vec<ComfortSummary>,
    /// The forced choice: each condition chosen, of the subjects who chose.
    pub preference: Vec<Preference>,
    /// The paired test, when both conditions were rated.
    pub paired: Option<Paired>,
    /// Comfort against each numeric subject measure.
    pub correlations: Vec<Correlation>,
}

/// Summarise `rows`. Conditions keep the order in which they first appear; so do items.
pub fn summarise(rows: &[Row], opts: &Options) -> Summary {
    let mut conditions: Vec<&str> = Vec::new();
    let mut items: Vec<&str> = Vec::new();
    let mut subjects: Vec<&str> = Vec::new();
    for r in rows {
        if !subjects.contains(&r.subject.as_str()) {
            subjects.push(&r.subject);
        }
        if r.kind == Kind::Rating {
            if !conditions.contains(&r.condition.as_str()) {
                conditions.push(&r.condition);
            }
            if !items.contains(&r.item.as_str()) {
                items.push(&r.item);
            }
        }
    }
    let estimate = |xs: &[f64]| Estimate {
        t: stats::mean_ci(xs),
        bootstrap: opts
            .bootstrap_seed
            .map(|seed| stats::bootstrap_mean_ci(xs, BOOTSTRAP_RESAMPLES, seed)),
    };
    let ratings = |c: &str, item: Option<&str>, subject: Option<&str>| -> Vec<f64> {
        rows.iter()
            .filter(|r| r.condition == c)
            .filter(|r| item.is_none_or(|i| r.item == i))
            .filter(|r| subject.is_none_or(|s| r.subject == s))
            .filter_map(Row::rating)
            .collect()
    };
    let mut item_summaries = Vec::new();
    for c in &conditions {
        for i in &items {
            let xs = ratings(c, Some(i), None);
            if !xs.is_empty() {
                item_summaries.push(ItemSummary {
                    condition: c.to_string(),
                    item: i.to_string(),
                    estimate: estimate(&xs),
                });
            }
        }
    }
    // comfort[condition][subject]
    let mut comfort: BTreeMap<&str, BTreeMap<&str, f64>> = BTreeMap::new();
    for c in &conditions {
        for s in &subjects {
            let xs = ratings(c, None, Some(s));
            if !xs.is_empty() {
                let mean = xs.iter().sum::<f64>() / xs.len() as f64;
                comfort.entry(c).or_default().insert(s, mean);
            }
        }
    }
    let comfort_summaries = conditions
        .iter()
        .map(|c| {
            let xs: Vec<f64> = subjects
                .iter()
                .filter_map(|s| comfort.get(c).and_then(|m| m.get(s)).copied())
                .collect();
            ComfortSummary {
                condition: c.to_string(),
                estimate: estimate(&xs),
            }
        })
        .collect();
    Summary {
        subjects: subjects.len(),
        ratings: rows.iter().filter(|r| r.kind == Kind::Rating).count(),
        items: item_summaries,
        comfort: comfort_summaries,
        preference: preference(rows, &subjects, &conditions),
        paired: paired(&comfort, &subjects, &opts.pair),
        correlations: correlations(rows, &comfort, &conditions, &subjects),
    }
}

/// Each subject's last choice counts once; every rated condition but `stationary` is listed,
/// chosen or not.
fn preference(rows: &[Row], subjects: &[&str], conditions: &[&str]) -> Vec<Preference> {
    let chosen: Vec<&str> = subjects
        .iter()
        .filter_map(|s| {
            rows.iter()
                .rev()
                .find(|r| r.kind == Kind::Choice && r.subject == *s)
                .map(|r| r.value.as_str())
        })
        .collect();
    if chosen.is_empty() {
        return Vec::new();
    }
    let mut names: Vec<&str> = conditions
        .iter()
        .copied()
        .filter(|c| *c != crate::protocol::STATIONARY)
        .collect();
    for c in &chosen {
        if !names.contains(c) {
            names.push(c);
        }
    }
    names
        .iter()
        .map(|c| Preference {
            condition: c.to_string(),
            share: stats::wilson(chosen.iter().filter(|x| *x == c).count(), chosen.len()),
        })
        .collect()
}

fn paired(
    comfort: &BTreeMap<&str, BTreeMap<&str, f64>>,
    subjects: &[&str],
    (a, b): &(String, String),
) -> Option<Paired> {
    let (ca, cb) = (comfort.get(a.as_str())?, comfort.get(b.as_str())?);
    let both: Vec<&str> = subjects
        .iter()
        .copied()
        .filter(|s| ca.contains_key(s) && cb.contains_key(s))
        .collect();
    if both.is_empty() {
        return None;
    }
    let xa: Vec<f64> = both.iter().map(|s| ca[s]).collect();
    let xb: Vec<f64> = both.iter().map(|s| cb[s]).collect();
    let (ma, mb) = (
        xa.iter().sum::<f64>() / xa.len() as f64,
        xb.iter().sum::<f64>() / xb.len() as f64,
    );
    Some(Paired {
        a: a.clone(),
        b: b.clone(),
        subjects: both.iter().map(|s| s.to_string()).collect(),
        change_percent: (ma - mb) / mb * 100.0,
        wilcoxon: stats::wilcoxon(&xa, &xb),
        comfort_a: xa,
        comfort_b: xb,
    })
}

fn correlations(
    rows: &[Row],
    comfort: &BTreeMap<&str, BTreeMap<&str, f64>>,
    conditions: &[&str],
    subjects: &[&str],
) -> Vec<Correlation> {
    let mut measures: Vec<&str> = Vec::new();
    for r in rows.iter().filter(|r| r.kind == Kind::Subject) {
        if !measures.contains(&r.item.as_str()) {
            measures.push(&r.item);
        }
    }
    let value = |s: &str, m: &str| -> Option<f64> {
        rows.iter()
            .rev()
            .find(|r| r.kind == Kind::Subject && r.subject == s && r.item == m)
            .and_then(|r| r.value.trim().parse().ok())
    };
    let mut out = Vec::new();
    for m in &measures {
        for c in conditions {
            let (mut xs, mut ys) = (Vec::new(), Vec::new());
            for s in subjects {
                if let (Some(x), Some(y)) = (value(s, m), comfort.get(c).and_then(|cs| cs.get(s))) {
                    xs.push(x);
                    ys.push(*y);
                }
            }
            if !xs.is_empty() {
                out.push(Correlation {
                    measure: m.to_string(),
                    condition: c.to_string(),
                    n: xs.len(),
                    rho: stats::spearman(&xs, &ys),
                });
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rating(subject: &str, block: u32, condition: &str, item: &str, v: i32) -> Row {
        Row {
            subject: subject.into(),
            kind: Kind::Rating,
            block,
            condition: condition.into(),
            item: item.into(),
            value: v.to_string(),
            unix_time: 0.0,
        }
    }

    fn other(subject: &str, kind: Kind, item: &str, value: &str) -> Row {
        Row {
            subject: subject.into(),
            kind,
            block: 0,
            condition: String::new(),
            item: item.into(),
            value: value.into(),
            unix_time: 0.0,
        }
    }

    #[test]
    fn a_condition_nobody_chose_has_a_share_of_zero() {
        let mut rows = vec![
            rating("a", 1, "stationary", "comfort", 4),
            rating("a", 2, "unshaped", "comfort", 3),
            rating("a", 3, "shaped", "comfort", 5),
        ];
        rows.push(other("a", Kind::Choice, "", "shaped"));
        let sum = summarise(&rows, &Options::default());
        let pref: Vec<(&str, usize, usize)> = sum
            .preference
            .iter()
            .map(|p| (p.condition.as_str(), p.share.k, p.share.n))
            .collect();
        assert_eq!(pref, vec![("unshaped", 0, 1), ("shaped", 1, 1)]);
    }

    #[test]
    fn a_small_study_summarises_to_its_hand_computed_values() {
        let mut rows = Vec::new();
        // Three subjects; comfort and weight in two conditions.
        for (s, sh, un, biceps, choice) in [
            ("a", [5, 4], [3, 3], "30", "shaped"),
            ("b", [4, 4], [4, 2], "34", "unshaped"),
            ("c", [3, 5], [2, 2], "28", "shaped"),
        ] {
            rows.push(other(s, Kind::Subject, "biceps_cm", biceps));
            rows.push(rating(s, 1, "shaped", "comfort", sh[0]));
            rows.push(rating(s, 1, "shaped", "weight", sh[1]));
            rows.push(rating(s, 2, "unshaped", "comfort", un[0]));
            rows.push(rating(s, 2, "unshaped", "weight", un[1]));
            rows.push(other(s, Kind::Choice, "", choice));
        }
        let sum = summarise(&rows, &Options::default());
        assert_eq!((sum.subjects, sum.ratings), (3, 12));
        let shaped_comfort = &sum.items[0];
        assert_eq!(
            (
                shaped_comfort.condition.as_str(),
                shaped_comfort.item.as_str()
            ),
            ("shaped", "comfort")
        );
        assert_eq!(shaped_comfort.estimate.t.mean, 4.0);
        // Comfort per subject: shaped 4.5, 4, 4; unshaped 3, 3, 2.
        let p = sum.paired.unwrap();
        assert_eq!(
            (p.comfort_a.clone(), p.comfort_b.clone()),
            (vec![4.5, 4.0, 4.0], vec![3.0, 3.0, 2.0])
        );
        assert!((p.change_percent - (12.5 / 3.0 - 8.0 / 3.0) / (8.0 / 3.0) * 100.0).abs() < 1e-12);
        // Differences 1.5, 1, 2: all positive, W+ = 6, exact p = 2/8.
        let w = p.wilcoxon.unwrap();
        assert_eq!((w.w_plus, w.statistic, w.p), (6.0, 0.0, 0.25));
        // Two of three chose shaped, one unshaped.
        let pref: Vec<(&str, usize, usize)> = sum
            .preference
            .iter()
            .map(|p| (p.condition.as_str(), p.share.k, p.share.n))
            .collect();
        assert_eq!(pref, vec![("shaped", 2, 3), ("unshaped", 1, 3)]);
        // Biceps 30, 34, 28 against shaped comfort 4.5, 4, 4: ranks (2, 3, 1) and (3, 1.5, 1.5),
        // deviations (0, 1, -1) and (1, -0.5, -0.5): no correlation. Against unshaped comfort
        // 3, 3, 2: ranks (2.5, 2.5, 1), deviations (0.5, 0.5, -1): rho = 1.5 / sqrt(2 * 1.5).
        let c = &sum.correlations[0];
        assert_eq!(
            (c.measure.as_str(), c.condition.as_str(), c.n),
            ("biceps_cm", "shaped", 3)
        );
        assert!(c.rho.abs() < 1e-15, "{}", c.rho);
        let c = &sum.correlations[1];
        assert_eq!(c.condition, "unshaped");
        assert!((c.rho - 1.5 / 3.0_f64.sqrt()).abs() < 1e-15, "{}", c.rho);
    }
}
