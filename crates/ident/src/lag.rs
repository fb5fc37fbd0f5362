//! Each joint's tracking lag: how long after its command the servo's measured position passes
//! an angle. The daemon starts a note's pose and strike that much earlier (`lag_ms` of each
//! `[[joint]]`), so that the stick, not its command, meets the drum at the note's time.
//!
//! Measured where it is used: per move, the lag is the time between the command and the measured
//! position passing the same angles over the last part of the way (75 to 95 % of the distance the
//! position covered; a servo that starts from rest lags less at first), and the median of those.
//! The distance covered, not the one commanded: a strike's command goes beyond the drum's head,
//! the stick stops on it. The joint's lag is the median over its moves, with their spread.

use crate::read::{Recording, Series};

/// Smallest move considered (rad): shorter ones are lost in the position's quantisation.
pub const MIN_MOVE: f64 = 0.05;
/// Longest lag considered (s).
pub const MAX_LAG: f64 = 0.2;
/// Fractions of the covered distance at which the lag is measured: the last part of the way,
/// where a strike meets its head and a pose arrives.
const LEVELS: [f64; 5] = [0.75, 0.8, 0.85, 0.9, 0.95];
/// A pause in the command longer than this (s) ends a move.
const PAUSE: f64 = 0.005;

/// One joint's fitted lag.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct JointLag {
    /// Joint name.
    pub joint: String,
    /// The lag (s): the median over the joint's moves.
    pub lag: f64,
    /// Half the range of the middle half of the moves' lags (s): how much they disagree.
    pub spread: f64,
    /// Moves measured.
    pub moves: usize,
}

impl JointLag {
    /// The config line of the joint's `[[joint]]` block.
    pub fn toml_line(&self) -> String {
        format!("lag_ms = {:.1}", self.lag * 1e3)
    }
}

/// A move of the command: when it started and ended, and from where to where.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Move {
    start: f64,
    end: f64,
    from: f64,
    to: f64,
}

/// The command's moves of at least [`MIN_MOVE`].
fn moves(command: &Series) -> Vec<Move> {
    let mut out = Vec::new();
    let mut current: Option<Move> = None;
    for k in 1..command.len() {
        let (t, y, y0) = (command.t[k], command.y[k], command.y[k - 1]);
        if y == y0 {
            continue;
        }
        match &mut current {
            // Still moving the same way: extend.
            Some(m) if t - m.end <= PAUSE && (y - y0) * (m.to - m.from) > 0.0 => {
                m.end = t;
                m.to = y;
            }
            _ => {
                if let Some(m) = current.take() {
                    out.push(m);
                }
                current = Some(Move {
                    start: command.t[k - 1],
                    end: t,
                    from: y0,
                    to: y,
                });
            }
        }
    }
    out.extend(current);
    out.retain(|m| (m.to - m.from).abs() >= MIN_MOVE);
    out
}

/// When `s` first passes `level` going the way `direction` says, in `[from, to)` (s), linearly
/// between samples.
fn passing(s: &Series, level: f64, direction: f64, from: f64, to: f64) -> Option<f64> {
    let a = s.t.partition_point(|&t| t < from).max(1);
    (a..s.len())
        .take_while(|&k| s.t[k - 1] < to)
        .find(|&k| (s.y[k - 1] - level) * direction < 0.0 && (s.y[k] - level) * direction >= 0.0)
        .map(|k| {
            let (t0, t1, y0, y1) = (s.t[k - 1], s.t[k], s.y[k - 1], s.y[k]);
            t0 + (level - y0) / (y1 - y0) * (t1 - t0)
        })
}

/// The lag of one move: the median over the levels both the command and the position passed.
fn move_lag(command: &Series, position: &Series, m: Move, next_start: f64) -> Option<f64> {
    let direction = (m.to - m.from).signum();
    let until = (m.end + MAX_LAG).min(next_start);
    let (_, ys) = position.window(m.start, until);
    let reached = ys
        .iter()
        .map(|&y| (y - m.from) * direction)
        .fold(f64::NEG_INFINITY, f64::max);
    let covered = reached.min((m.to - m.from).abs());
    if covered < MIN_MOVE {
        return None;
    }
    let mut lags: Vec<f64> = LEVELS
        .iter()
        .filter_map(|f| {
            let level = m.from + direction * f * covered;
            let tc = passing(command, level, direction, m.start, m.end + 1e-9)?;
            let tp = passing(position, level, direction, tc, until)?;
            Some(tp - tc).filter(|l| (0.0..=MAX_LAG).contains(l))
        })
        .collect();
    median(&mut lags)
}

fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

/// The lag of a joint from its shaped command and measured position, if it made any move.
pub fn fit(joint: &str, command: &Series, position: &Series) -> Option<JointLag> {
    let ms = moves(command);
    let mut lags: Vec<f64> = ms
        .iter()
        .enumerate()
        .filter_map(|(i, &m)| {
            let next = ms.get(i + 1).map_or(f64::INFINITY, |n| n.start);
            move_lag(command, position, m, next)
        })
        .collect();
    let moves = lags.len();
    let lag = median(&mut lags)?;
    let q = |f: f64| lags[((moves - 1) as f64 * f).round() as usize];
    Some(JointLag {
        joint: joint.to_owned(),
        lag,
        spread: 0.5 * (q(0.75) - q(0.25)),
        moves,
    })
}

/// Every joint's lag in `rec` that moved, in name order.
pub fn fit_all(rec: &Recording) -> Vec<JointLag> {
    rec.joints
        .iter()
        .filter_map(|(name, log)| fit(name, &log.shaped, &log.position))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A command at 1 kHz of ramps at `v` rad/s between `targets`, each held 1 s; and the position
    /// of a servo following it `delay` s late, read at 200 Hz, stopped by a head at `head` rad.
    fn run(targets: &[f64], v: f64, delay: f64, head: f64) -> (Series, Series) {
        let mut command = Series::default();
        let (mut y, mut t) = (0.0f64, 0.0);
        for &to in targets {
            let end = t + (to - y).abs() / v + 1.0;
            while t < end {
                command.t.push(t);
                command.y.push(y);
                y = if to > y {
                    (y + v * 1e-3).min(to)
                } else {
                    (y - v * 1e-3).max(to)
                };
                t += 1e-3;
            }
        }
        let at = |t: f64| {
            let k = command.t.partition_point(|&x| x <= t).saturating_sub(1);
            command.y[k]
        };
        let mut position = Series::default();
        let mut s = 0.0;
        while s < t {
            position.t.push(s);
            position.y.push(at(s - delay).min(head));
            s += 5e-3;
        }
        (command, position)
    }

    #[test]
    fn a_pure_delay_is_recovered_from_moves_both_ways() {
        let (c, p) = run(&[1.0, -0.5, 0.3], 3.0, 0.0297, f64::INFINITY);
        let l = fit("elbow", &c, &p).unwrap();
        assert_eq!(l.moves, 3);
        // Sampling the command at 1 kHz and the position at 200 Hz: within a fraction of a ms.
        assert!((l.lag - 0.0297).abs() < 5e-4, "{l:?}");
        assert!(l.spread < 5e-4, "{l:?}");
        assert_eq!(l.toml_line(), format!("lag_ms = {:.1}", l.lag * 1e3));
    }

    /// A strike's command goes to 0.6 rad, the head stops the stick at 0.5: the lag is measured
    /// on the way to the head, not from the stick's standstill on it.
    #[test]
    fn strikes_stopped_by_a_head_are_measured_on_the_way_to_it() {
        let targets: Vec<f64> = (0..6).flat_map(|_| [0.6, 0.0]).collect();
        let (c, p) = run(&targets, 6.0, 0.031, 0.5);
        let l = fit("stick", &c, &p).unwrap();
        assert_eq!(l.moves, 12);
        assert!((l.lag - 0.031).abs() < 5e-4, "{l:?}");
    }

    #[test]
    fn no_move_no_lag() {
        let (c, p) = run(&[0.0, 0.01], 1.0, 0.03, f64::INFINITY);
        assert_eq!(fit("wrist", &c, &p), None);
        assert_eq!(fit("wrist", &Series::default(), &p), None);
    }
}
