//! The study directory: `subjects.csv` (each subject's enrolment number and order of
//! conditions, fixed at enrolment) and `ratings.csv` (every answer, appended and fsynced as it
//! arrives, and a new file's directory fsynced too), so a session that is interrupted resumes
//! where it stopped. A write the interruption cut short leaves a torn last line: opening the
//! directory cuts it away, so that its answer is asked again and the next one starts a line of
//! its own.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use thirdarm_study::order::{latin_order, random_order};
use thirdarm_study::protocol::{Counterbalance, Protocol};
use thirdarm_study::table::{self, Row, HEADER};

/// The header of `subjects.csv`.
const SUBJECTS_HEADER: &str = "enrolment,subject,counterbalance,order";

/// A subject's place in the study.
#[derive(Debug, Clone, PartialEq)]
pub struct Enrolment {
    /// Enrolment number, from 0, in the order subjects first ran.
    pub number: usize,
    /// How the order was drawn: `latin ROW` or `random SEED`.
    pub counterbalance: String,
    /// The session's order of conditions (each once; the protocol's repeats repeat it).
    pub order: Vec<String>,
}

/// The study directory.
pub struct StudyDir {
    path: PathBuf,
    /// What opening it repaired, to say.
    repaired: Vec<String>,
}

impl StudyDir {
    /// The directory at `path`, created if missing, its tables' torn last lines cut away.
    pub fn open(path: &Path) -> anyhow::Result<StudyDir> {
        std::fs::create_dir_all(path).with_context(|| format!("creating {}", path.display()))?;
        let mut dir = StudyDir {
            path: path.to_owned(),
            repaired: Vec::new(),
        };
        for (file, what) in [
            (dir.ratings(), "its answer is asked again"),
            (dir.subjects(), "that subject is enrolled again"),
        ] {
            if let Some(cut) = repair(&file)? {
                dir.repaired.push(format!(
                    "{}: cut a torn last line ({cut} bytes of a write an interruption cut short); {what}",
                    file.display()
                ));
            }
        }
        Ok(dir)
    }

    /// What opening the directory repaired, one sentence each.
    pub fn repaired(&self) -> &[String] {
        &self.repaired
    }

    /// Its path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The answers table.
    pub fn ratings(&self) -> PathBuf {
        self.path.join("ratings.csv")
    }

    /// The enrolment table.
    fn subjects(&self) -> PathBuf {
        self.path.join("subjects.csv")
    }

    /// `subject`'s enrolment: as recorded, or the next number with its order drawn now (and
    /// recorded before the session starts, so a resumed session keeps its order).
    pub fn enrol(&self, subject: &str, protocol: &Protocol) -> anyhow::Result<Enrolment> {
        let path = self.subjects();
        let text = read_or_empty(&path)?;
        let mut count = 0;
        for (i, line) in text.lines().enumerate().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            let [number, id, counterbalance, order] = f[..] else {
                anyhow::bail!("{}:{}: expected {SUBJECTS_HEADER}", path.display(), i + 1);
            };
            count += 1;
            if id == subject {
                return Ok(Enrolment {
                    number: number
                        .parse()
                        .with_context(|| format!("{}:{}", path.display(), i + 1))?,
                    counterbalance: counterbalance.into(),
                    order: order.split(' ').map(str::to_owned).collect(),
                });
            }
        }
        let n = protocol.conditions.len();
        let (indices, counterbalance) = match protocol.counterbalance {
            Counterbalance::Latin => {
                let rows = thirdarm_study::order::balanced_latin_square(n).len();
                (latin_order(n, count), format!("latin {}", count % rows))
            }
            Counterbalance::Random => {
                let seed = protocol.seed.unwrap_or_else(clock_seed);
                (random_order(n, seed, count), format!("random {seed}"))
            }
        };
        let order: Vec<String> = indices
            .iter()
            .map(|&i| protocol.conditions[i].clone())
            .collect();
        let mut line = String::new();
        if text.is_empty() {
            line.push_str(SUBJECTS_HEADER);
            line.push('\n');
        }
        line.push_str(&format!(
            "{count},{subject},{counterbalance},{}\n",
            order.join(" ")
        ));
        append_synced(&path, &line)?;
        Ok(Enrolment {
            number: count,
            counterbalance,
            order,
        })
    }

    /// Every row of the answers table so far.
    pub fn rows(&self) -> anyhow::Result<Vec<Row>> {
        let path = self.ratings();
        table::parse(&read_or_empty(&path)?).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
    }

    /// Append one answer to the table and fsync it before returning: an answer acknowledged
    /// is on disk.
    pub fn append(&self, row: &Row) -> anyhow::Result<()> {
        let path = self.ratings();
        let fresh = !path.exists() || std::fs::metadata(&path)?.len() == 0;
        let mut text = String::new();
        if fresh {
            text.push_str(HEADER);
            text.push('\n');
        }
        text.push_str(&row.to_csv());
        append_synced(&path, &text)
    }
}

fn read_or_empty(path: &Path) -> anyhow::Result<String> {
    match std::fs::read_to_string(path) {
        Ok(t) => Ok(t),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(String::new()),
        Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
    }
}

/// Append `text` to `path` and fsync it; a file this creates has its directory fsynced too, so
/// that the file itself survives a crash, not only its data.
fn append_synced(path: &Path, text: &str) -> anyhow::Result<()> {
    let created = !path.exists();
    let mut f: File = OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .with_context(|| format!("opening {}", path.display()))?;
    f.write_all(text.as_bytes())
        .and_then(|()| f.sync_data())
        .with_context(|| format!("writing {}", path.display()))?;
    if created {
        sync_dir(path)?;
    }
    Ok(())
}

/// Fsync the directory holding `path`.
fn sync_dir(path: &Path) -> anyhow::Result<()> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty());
    let dir = dir.unwrap_or(Path::new("."));
    File::open(dir)
        .and_then(|d| d.sync_all())
        .with_context(|| format!("syncing the directory {}", dir.display()))
}

/// Cut `path`'s torn last record (a write cut short: no newline after it), if it has one, and
/// fsync; how many bytes were cut.
fn repair(path: &Path) -> anyhow::Result<Option<usize>> {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    // A write cut inside a multi-byte character leaves it invalid: that is in the torn record.
    let text = match std::str::from_utf8(&bytes) {
        Ok(t) => t,
        Err(e) => std::str::from_utf8(&bytes[..e.valid_up_to()]).unwrap_or_default(),
    };
    let keep = table::complete_len(text);
    if keep == bytes.len() {
        return Ok(None);
    }
    let f = OpenOptions::new()
        .write(true)
        .open(path)
        .with_context(|| format!("opening {} to repair it", path.display()))?;
    f.set_len(keep as u64)
        .and_then(|()| f.sync_all())
        .with_context(|| format!("cutting the torn last line of {}", path.display()))?;
    Ok(Some(bytes.len() - keep))
}

/// A seed from the clock, for a random order whose protocol names none (it is recorded).
fn clock_seed() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use thirdarm_study::table::Kind;

    fn row(i: u32, value: &str) -> Row {
        Row {
            subject: "s1".into(),
            kind: if i < 3 { Kind::Rating } else { Kind::Comment },
            block: i.min(2),
            condition: if i < 3 {
                "shaped".into()
            } else {
                String::new()
            },
            item: if i < 3 {
                format!("item{i}")
            } else {
                String::new()
            },
            value: value.into(),
            unix_time: 1.25 + f64::from(i),
        }
    }

    /// A table cut at every byte of its last row (a comment with a quoted newline and a
    /// two-byte character) opens readable with every answer but the torn one, and the next
    /// answer lands on a line of its own.
    #[test]
    fn a_torn_last_line_is_cut_at_open_and_the_next_answer_starts_a_line() {
        let rows = [
            row(1, "4"),
            row(2, "5"),
            row(3, "lighter, \"calmer\"\nand smooth ó"),
        ];
        let full: String = std::iter::once(format!("{HEADER}\n"))
            .chain(rows.iter().map(Row::to_csv))
            .collect();
        let last = rows[2].to_csv().len();
        for cut in full.len() - last + 1..full.len() {
            let tmp = tempfile::tempdir().unwrap();
            std::fs::write(tmp.path().join("ratings.csv"), &full.as_bytes()[..cut]).unwrap();
            let dir = StudyDir::open(tmp.path()).unwrap();
            assert_eq!(dir.repaired().len(), 1, "cut at {cut}");
            assert_eq!(dir.rows().unwrap(), rows[..2], "cut at {cut}");
            dir.append(&rows[2]).unwrap();
            assert_eq!(dir.rows().unwrap(), rows, "cut at {cut}");
        }
        // Whole, nothing is cut.
        let tmp = tempfile::tempdir().unwrap();
        std::fs::write(tmp.path().join("ratings.csv"), &full).unwrap();
        assert!(StudyDir::open(tmp.path()).unwrap().repaired().is_empty());
    }

    /// The same for the enrolment table: a subject whose line was torn is enrolled again, with
    /// the same number and order.
    #[test]
    fn a_torn_enrolment_is_cut_and_the_subject_enrolled_again() {
        let protocol = Protocol::parse(
            "name = \"t\"\nconditions = [\"a\", \"b\", \"c\"]\nblock_s = 1\ncounterbalance = \"latin\"\n[[item]]\nname = \"x\"\nquestion = \"q\"\n",
        )
        .unwrap();
        let tmp = tempfile::tempdir().unwrap();
        let dir = StudyDir::open(tmp.path()).unwrap();
        let first = dir.enrol("s1", &protocol).unwrap();
        let second = dir.enrol("s2", &protocol).unwrap();
        let path = tmp.path().join("subjects.csv");
        let full = std::fs::read(&path).unwrap();
        let s2_line = format!(
            "1,s2,{},{}\n",
            second.counterbalance,
            second.order.join(" ")
        );
        for cut in full.len() - s2_line.len() + 1..full.len() {
            std::fs::write(&path, &full[..cut]).unwrap();
            let dir = StudyDir::open(tmp.path()).unwrap();
            assert_eq!(dir.repaired().len(), 1, "cut at {cut}");
            assert_eq!(dir.enrol("s1", &protocol).unwrap(), first);
            assert_eq!(dir.enrol("s2", &protocol).unwrap(), second, "cut at {cut}");
        }
    }
}
