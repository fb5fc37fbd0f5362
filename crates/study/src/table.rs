//! The tidy table of a study's answers: one CSV row per answer (a rating, a forced choice, a
//! comment, a piece of subject data), appended as each arrives, so an interrupted session loses
//! nothing and resumes at the first block whose ratings are incomplete (docs/design.md,
//! *User study*).

use std::collections::BTreeSet;
use std::fmt::Write as _;

use crate::protocol::Protocol;

/// The CSV's header line (without its newline).
pub const HEADER: &str = "subject,kind,block,condition,item,value,unix_time";

/// What a row records.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Kind {
    /// A piece of subject data: `item` the measure, `value` the answer as given.
    Subject,
    /// A rating after a block: `block` (from 1), `condition`, `item`, `value` an integer.
    Rating,
    /// The forced choice between the moving conditions: `value` the condition chosen.
    Choice,
    /// The free comment: `value` the text.
    Comment,
}

impl Kind {
    /// The name in the CSV's `kind` column.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Subject => "subject",
            Kind::Rating => "rating",
            Kind::Choice => "choice",
            Kind::Comment => "comment",
        }
    }

    fn parse(s: &str) -> Option<Kind> {
        [Kind::Subject, Kind::Rating, Kind::Choice, Kind::Comment]
            .into_iter()
            .find(|k| k.name() == s)
    }
}

/// One answer.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// The subject's id.
    pub subject: String,
    /// What it records.
    pub kind: Kind,
    /// The block (from 1) of a rating; 0 otherwise.
    pub block: u32,
    /// The block's condition for a rating; empty otherwise.
    pub condition: String,
    /// The rating item or measure; empty for a choice or comment.
    pub item: String,
    /// The answer.
    pub value: String,
    /// When it was given, s since the Unix epoch.
    pub unix_time: f64,
}

impl Row {
    /// The row as one CSV line, with its newline; fields that need it quoted.
    pub fn to_csv(&self) -> String {
        let mut s = String::new();
        let fields = [
            self.subject.as_str(),
            self.kind.name(),
            &self.block.to_string(),
            &self.condition,
            &self.item,
            &self.value,
            &format!("{:.3}", self.unix_time),
        ];
        for (i, f) in fields.iter().enumerate() {
            if i > 0 {
                s.push(',');
            }
            if f.contains([',', '"', '\n', '\r']) {
                let _ = write!(s, "\"{}\"", f.replace('"', "\"\""));
            } else {
                s.push_str(f);
            }
        }
        s.push('\n');
        s
    }

    /// A rating's value as a number.
    pub fn rating(&self) -> Option<f64> {
        (self.kind == Kind::Rating)
            .then(|| self.value.parse().ok())
            .flatten()
    }
}

/// Every row of a table's text. A last line cut short by a crash (no newline after it) is
/// dropped; any other bad line is an error naming its line.
pub fn parse(text: &str) -> Result<Vec<Row>, String> {
    let mut rows = Vec::new();
    let records = records(text);
    for (line, fields, end) in records {
        if end.is_none() {
            break;
        }
        if line == 1 && fields.join(",") == HEADER {
            continue;
        }
        let bad = |why: &str| format!("line {line}: {why}");
        let [subject, kind, block, condition, item, value, unix_time]: [String; 7] = fields
            .try_into()
            .map_err(|f: Vec<String>| bad(&format!("{} fields, expected 7 ({HEADER})", f.len())))?;
        rows.push(Row {
            subject,
            kind: Kind::parse(&kind).ok_or_else(|| bad(&format!("unknown kind \"{kind}\"")))?,
            block: block
                .parse()
                .map_err(|_| bad(&format!("block \"{block}\"")))?,
            condition,
            item,
            value,
            unix_time: unix_time
                .parse()
                .map_err(|_| bad(&format!("unix_time \"{unix_time}\"")))?,
        });
    }
    Ok(rows)
}

/// The length of `text` up to the end of its last complete record (its newline included): what a
/// table cut short by a crash keeps, once the torn record after it is cut away.
pub fn complete_len(text: &str) -> usize {
    records(text).iter().rev().find_map(|r| r.2).unwrap_or(0)
}

/// The CSV records of `text`: (line of its start, fields, the byte just past the newline that
/// ends it; `None` for a last record cut short).
fn records(text: &str) -> Vec<(usize, Vec<String>, Option<usize>)> {
    let mut out = Vec::new();
    let mut fields = Vec::new();
    let mut field = String::new();
    let mut quoted = false;
    let mut line = 1;
    let mut start = 1;
    let mut chars = text.char_indices().peekable();
    while let Some((at, c)) = chars.next() {
        match (quoted, c) {
            (true, '"') if chars.peek().map(|p| p.1) == Some('"') => {
                chars.next();
                field.push('"');
            }
            (true, '"') => quoted = false,
            (false, '"') if field.is_empty() => quoted = true,
            (false, ',') => fields.push(std::mem::take(&mut field)),
            (false, '\n') => {
                fields.push(std::mem::take(&mut field));
                out.push((start, std::mem::take(&mut fields), Some(at + 1)));
                line += 1;
                start = line;
            }
            (false, '\r') => {}
            (_, c) => {
                if c == '\n' {
                    line += 1;
                }
                field.push(c);
            }
        }
    }
    if !field.is_empty() || !fields.is_empty() || quoted {
        fields.push(field);
        out.push((start, fields, None));
    }
    out
}

/// What a subject's session has already given, and so what a resumed session skips.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Progress {
    /// The measures answered.
    pub measures: BTreeSet<String>,
    /// The (block, item) rated.
    pub rated: BTreeSet<(u32, String)>,
    /// The forced choice was made.
    pub chose: bool,
    /// The comment was given (perhaps empty).
    pub commented: bool,
}

impl Progress {
    /// The progress of `subject` in `rows`, checked against the session's `blocks` (condition of
    /// each block, from block 1): a rating for another condition than the plan's means the
    /// protocol or the order changed, and is an error.
    pub fn of(rows: &[Row], subject: &str, blocks: &[String]) -> Result<Progress, String> {
        let mut p = Progress::default();
        for r in rows.iter().filter(|r| r.subject == subject) {
            match r.kind {
                Kind::Subject => {
                    p.measures.insert(r.item.clone());
                }
                Kind::Rating => {
                    let planned = r.block.checked_sub(1).and_then(|b| blocks.get(b as usize));
                    if planned != Some(&r.condition) {
                        return Err(format!(
                            "subject {subject}: block {} was rated as \"{}\", but the session's block {} is {}",
                            r.block,
                            r.condition,
                            r.block,
                            planned.map_or("not in the session".into(), |c| format!("\"{c}\""))
                        ));
                    }
                    p.rated.insert((r.block, r.item.clone()));
                }
                Kind::Choice => p.chose = true,
                Kind::Comment => p.commented = true,
            }
        }
        Ok(p)
    }

    /// The first block (from 1) of `blocks` blocks with an item of `protocol` not yet rated.
    pub fn first_incomplete(&self, protocol: &Protocol, blocks: usize) -> Option<u32> {
        (1..=blocks as u32).find(|&b| self.missing(protocol, b).next().is_some())
    }

    /// The items of `protocol` not yet rated in `block`.
    pub fn missing<'a>(
        &'a self,
        protocol: &'a Protocol,
        block: u32,
    ) -> impl Iterator<Item = &'a crate::protocol::Item> + 'a {
        protocol
            .items
            .iter()
            .filter(move |i| !self.rated.contains(&(block, i.name.clone())))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(kind: Kind, block: u32, condition: &str, item: &str, value: &str) -> Row {
        Row {
            subject: "s1".into(),
            kind,
            block,
            condition: condition.into(),
            item: item.into(),
            value: value.into(),
            unix_time: 1.5,
        }
    }

    #[test]
    fn rows_round_trip_through_csv_with_quotes_commas_and_newlines() {
        let rows = vec![
            row(Kind::Rating, 2, "shaped", "comfort", "4"),
            row(
                Kind::Comment,
                0,
                "",
                "",
                "less recoil, \"smoother\"\nand quiet",
            ),
        ];
        let text: String = std::iter::once(format!("{HEADER}\n"))
            .chain(rows.iter().map(Row::to_csv))
            .collect();
        assert_eq!(parse(&text).unwrap(), rows);
        // A last line cut short is dropped; a malformed one named.
        assert_eq!(parse(&format!("{text}s1,rating,3,sh")).unwrap(), rows);
        // Cut at every byte of the comment's row (whose quoted field holds a newline), the
        // complete part is the rows before it.
        let before = text.len() - rows[1].to_csv().len();
        for cut in before..text.len() {
            assert_eq!(complete_len(&text[..cut]), before, "cut at {cut}");
        }
        assert_eq!(complete_len(&text), text.len());
        let e = parse(&format!("{text}s1,rating,x,a,b,c,1\n")).unwrap_err();
        assert_eq!(e, "line 5: block \"x\"");
    }

    #[test]
    fn progress_finds_the_first_block_with_a_missing_rating() {
        let p = Protocol::parse(
            r#"name = "t"
conditions = ["stationary", "shaped"]
block_s = 1
counterbalance = "latin"
[[item]]
name = "comfort"
question = "q"
[[item]]
name = "weight"
question = "q"
"#,
        )
        .unwrap();
        let blocks = vec!["shaped".to_string(), "stationary".to_string()];
        let rows = vec![
            row(Kind::Rating, 1, "shaped", "comfort", "4"),
            row(Kind::Rating, 1, "shaped", "weight", "3"),
            row(Kind::Rating, 2, "stationary", "weight", "5"),
        ];
        let pr = Progress::of(&rows, "s1", &blocks).unwrap();
        assert_eq!(pr.first_incomplete(&p, 2), Some(2));
        let missing: Vec<&str> = pr.missing(&p, 2).map(|i| i.name.as_str()).collect();
        assert_eq!(missing, vec!["comfort"]);
        assert!(Progress::of(&rows, "s2", &blocks).unwrap().rated.is_empty());
        let e = Progress::of(&rows, "s1", &["stationary".into()]).unwrap_err();
        assert!(e.contains("block 1 was rated as \"shaped\""), "{e}");
        let zero = [row(Kind::Rating, 0, "shaped", "comfort", "4")];
        let e = Progress::of(&zero, "s1", &blocks).unwrap_err();
        assert!(e.contains("block 0 is not in the session"), "{e}");
    }
}
