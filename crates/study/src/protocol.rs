//! The protocol file of a study (TOML): the conditions, the block script that every moving
//! condition plays, the rating items, the subject data asked at the start, repeats, rest and
//! counterbalancing (docs/design.md, *User study*).

use serde::Deserialize;

/// The arm is still for the block's length: the baseline of wearing it.
pub const STATIONARY: &str = "stationary";
/// The script with shaping off.
pub const UNSHAPED: &str = "unshaped";
/// The script with the shaper the daemon ran when the session began.
pub const SHAPED: &str = "shaped";
/// The script with the shaper of the wearer's own fitted model (needs a calibration block).
pub const SHAPED_FITTED: &str = "shaped-fitted";

/// What a condition does to the shaped joints.
#[derive(Debug, Clone, PartialEq)]
pub enum Shaping {
    /// No moves at all.
    Still,
    /// Shaping off.
    Off,
    /// The session's starting design, switched on.
    Start,
    /// A shaper type (`zv`, `ei`, ...) at the starting design's wn and zeta, switched on.
    Type(String),
    /// The shaper recommended for the calibration's fitted model, switched on.
    Fitted,
}

/// How the order of conditions varies across subjects.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Counterbalance {
    /// Balanced Latin square, row = enrolment number.
    Latin,
    /// Random, from `seed` (from the clock when absent; recorded either way).
    Random,
}

/// One timed step of the block script.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Step {
    /// Seconds from the block's start.
    pub at: f64,
    /// A joint to move (with `angle`).
    pub joint: Option<String>,
    /// The target angle, rad.
    pub angle: Option<f64>,
    /// Ramp velocity, rad/s (the joint's `max_velocity` when absent).
    pub velocity: Option<f64>,
    /// A MIDI note to play (instead of a move).
    pub note: Option<i32>,
    /// The note's MIDI velocity (default 100).
    pub note_velocity: Option<i32>,
}

/// A rating item asked after every block.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Item {
    /// Short name (`comfort`, `weight`): the CSV's `item` and the tablet's first argument.
    pub name: String,
    /// The question as put to the wearer.
    pub question: String,
    /// Lowest allowed answer (default 1).
    #[serde(default = "one")]
    pub min: i64,
    /// Highest allowed answer (default 5, as in QUEST).
    #[serde(default = "five")]
    pub max: i64,
}

fn one() -> i64 {
    1
}

fn five() -> i64 {
    5
}

/// One piece of subject data asked at the start (biceps circumference, length, ...).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Measure {
    /// Short name: the CSV's `item` on a `subject` row.
    pub name: String,
    /// The question as put to the researcher.
    pub question: String,
}

/// The optional calibration block: identification moves at the rest pose, unshaped, then the
/// wearer's model fitted from the daemon's log as `thirdarm ident fit` does; `shaped-fitted` runs
/// the shaper recommended for it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// The joint to identify (the one on the mount).
    pub joint: String,
    /// The joint's rest pose, rad (its `rest` in the daemon's config).
    #[serde(default)]
    pub rest: f64,
    /// How far each step moves from the rest pose, rad.
    #[serde(default = "calibration_amplitude")]
    pub amplitude: f64,
    /// How many steps out and back.
    #[serde(default = "calibration_moves")]
    pub moves: u32,
    /// Seconds each step is held, so the mount rings out.
    #[serde(default = "calibration_hold")]
    pub hold_s: f64,
}

fn calibration_amplitude() -> f64 {
    0.4
}

fn calibration_moves() -> u32 {
    4
}

fn calibration_hold() -> f64 {
    2.0
}

/// A study protocol as read from its file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Protocol {
    /// The study's name (logged with each session).
    pub name: String,
    /// The conditions, by name: `stationary`, `unshaped`, `shaped`, `shaped-fitted`, or a
    /// shaper type (`zv`, `zvd`, `ei`, ...).
    pub conditions: Vec<String>,
    /// The joints whose shaping the conditions switch (default: every joint that has a shaper).
    #[serde(default)]
    pub joints: Vec<String>,
    /// Block length, s: the script's last step must lie inside it.
    pub block_s: f64,
    /// Rest after each block (the arm homes and the ratings are asked), s.
    #[serde(default)]
    pub rest_s: f64,
    /// How often the whole order is repeated.
    #[serde(default = "one_u32")]
    pub repeats: u32,
    /// How the order varies across subjects.
    pub counterbalance: Counterbalance,
    /// The seed of a random order.
    pub seed: Option<u64>,
    /// The block script, played by every moving condition.
    #[serde(rename = "step", default)]
    pub steps: Vec<Step>,
    /// The rating items.
    #[serde(rename = "item")]
    pub items: Vec<Item>,
    /// The subject data asked at the start.
    #[serde(rename = "measure", default)]
    pub measures: Vec<Measure>,
    /// The calibration block, run first when a condition is `shaped-fitted`.
    pub calibration: Option<Calibration>,
}

fn one_u32() -> u32 {
    1
}

impl Protocol {
    /// Parse and check a protocol; the error names the problem and, for syntax, where.
    pub fn parse(text: &str) -> Result<Protocol, String> {
        let p: Protocol = toml::from_str(text).map_err(|e| e.to_string())?;
        p.check()?;
        Ok(p)
    }

    fn check(&self) -> Result<(), String> {
        if self.conditions.is_empty() {
            return Err("conditions: name at least one".into());
        }
        for (i, c) in self.conditions.iter().enumerate() {
            if self.conditions[..i].contains(c) {
                return Err(format!("conditions: \"{c}\" is named twice"));
            }
            if c.is_empty() || c.contains(|ch: char| ch == ',' || ch == '"' || ch.is_whitespace()) {
                return Err(format!("conditions: \"{c}\" is not a usable name"));
            }
        }
        if self.conditions.iter().any(|c| c == SHAPED_FITTED) && self.calibration.is_none() {
            return Err(format!(
                "conditions: {SHAPED_FITTED} needs a [calibration] block to fit the wearer's model"
            ));
        }
        if let Some(c) = &self.calibration {
            if !(c.amplitude.is_finite() && c.amplitude != 0.0 && c.rest.is_finite()) {
                return Err(format!(
                    "[calibration]: amplitude = {} must be a non-zero angle and rest = {} finite",
                    c.amplitude, c.rest
                ));
            }
            if c.moves == 0 || !(c.hold_s.is_finite() && c.hold_s > 0.0) {
                return Err(format!(
                    "[calibration]: moves = {} must be at least 1 and hold_s = {} positive",
                    c.moves, c.hold_s
                ));
            }
        }
        if !(self.block_s.is_finite() && self.block_s > 0.0) {
            return Err(format!("block_s = {} must be positive", self.block_s));
        }
        if !(self.rest_s.is_finite() && self.rest_s >= 0.0) {
            return Err(format!("rest_s = {} must be 0 or more", self.rest_s));
        }
        if self.repeats == 0 {
            return Err("repeats must be at least 1".into());
        }
        for (i, s) in self.steps.iter().enumerate() {
            let what = format!("step {} (at = {})", i + 1, s.at);
            if !(s.at.is_finite() && (0.0..self.block_s).contains(&s.at)) {
                return Err(format!(
                    "{what}: at must lie in [0, block_s = {})",
                    self.block_s
                ));
            }
            match (&s.joint, s.angle, s.note) {
                (Some(_), Some(_), None) | (None, None, Some(_)) => {}
                _ => return Err(format!("{what}: give either joint and angle, or note")),
            }
        }
        if self.items.is_empty() {
            return Err("[[item]]: name at least one rating item".into());
        }
        for (i, it) in self.items.iter().enumerate() {
            if self.items[..i].iter().any(|o| o.name == it.name) {
                return Err(format!("[[item]] \"{}\" is named twice", it.name));
            }
            if it.min >= it.max {
                return Err(format!(
                    "[[item]] \"{}\": min = {} must be below max = {}",
                    it.name, it.min, it.max
                ));
            }
        }
        Ok(())
    }

    /// What condition `name` does to the shaped joints.
    pub fn shaping(name: &str) -> Shaping {
        match name {
            STATIONARY => Shaping::Still,
            UNSHAPED => Shaping::Off,
            SHAPED => Shaping::Start,
            SHAPED_FITTED => Shaping::Fitted,
            other => Shaping::Type(other.to_owned()),
        }
    }

    /// The conditions that move the arm: the forced choice is between these.
    pub fn moving(&self) -> Vec<&str> {
        self.conditions
            .iter()
            .map(String::as_str)
            .filter(|c| *c != STATIONARY)
            .collect()
    }

    /// The item named `name`.
    pub fn item(&self, name: &str) -> Option<&Item> {
        self.items.iter().find(|i| i.name == name)
    }

    /// The blocks of a session for a subject whose order (indices into `conditions`) is
    /// `order`: the order, `repeats` times.
    pub fn blocks(&self, order: &[usize]) -> Vec<String> {
        (0..self.repeats)
            .flat_map(|_| order.iter().map(|&i| self.conditions[i].clone()))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"
name = "t"
conditions = ["stationary", "unshaped", "shaped"]
block_s = 3
counterbalance = "latin"
[[step]]
at = 0.5
joint = "shoulder"
angle = 0.8
[[step]]
at = 2
note = 42
[[item]]
name = "comfort"
question = "How comfortable?"
"#;

    #[test]
    fn a_protocol_reads_with_its_defaults() {
        let p = Protocol::parse(MINIMAL).unwrap();
        assert_eq!(
            (p.repeats, p.rest_s, p.items[0].min, p.items[0].max),
            (1, 0.0, 1, 5)
        );
        assert_eq!(p.moving(), vec!["unshaped", "shaped"]);
        assert_eq!(
            p.blocks(&[2, 0, 1]),
            vec!["shaped", "stationary", "unshaped"]
        );
        assert_eq!(Protocol::shaping("zv"), Shaping::Type("zv".into()));
    }

    #[test]
    fn bad_protocols_say_what_is_wrong() {
        let bad = |from: &str, to: &str| Protocol::parse(&MINIMAL.replace(from, to)).unwrap_err();
        assert!(bad("at = 2\n", "at = 3\n").contains("at must lie in [0, block_s = 3)"));
        assert!(bad("note = 42", "").contains("give either joint and angle, or note"));
        assert!(bad("\"shaped\"]", "\"shaped-fitted\"]").contains("[calibration]"));
        assert!(bad("\"shaped\"]", "\"unshaped\"]").contains("named twice"));
        assert!(bad("block_s = 3", "block_s = 3\nblock = 1").contains("unknown field"));
    }
}
