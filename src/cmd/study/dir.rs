//! The study directory: `subjects.csv` (each subject's enrolment number and order of
//! conditions, fixed at enrolment) and `ratings.csv` (every answer, appended and fsynced as it
//! arrives), so a session that is interrupted resumes where it stopped.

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
}

impl StudyDir {
    /// The directory at `path`, created if missing.
    pub fn open(path: &Path) -> anyhow::Result<StudyDir> {
        std::fs::create_dir_all(path).with_context(|| format!("creating {}", path.display()))?;
        Ok(StudyDir {
            path: path.to_owned(),
        })
    }

    /// Its path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The answers table.
    pub fn ratings(&self) -> PathBuf {
        self.path.join("ratings.csv")
    }

    /// `subject`'s enrolment: as recorded, or the next number with its order drawn now (and
    /// recorded before the session starts, so a resumed session keeps its order).
    pub fn enrol(&self, subject: &str, protocol: &Protocol) -> anyhow::Result<Enrolment> {
        let path = self.path.join("subjects.csv");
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

fn append_synced(path: &Path, text: &str) -> anyhow::Result<()> {
    let mut f: File = OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .with_context(|| format!("opening {}", path.display()))?;
    f.write_all(text.as_bytes())
        .and_then(|()| f.sync_data())
        .with_context(|| format!("writing {}", path.display()))
}

/// A seed from the clock, for a random order whose protocol names none (it is recorded).
fn clock_seed() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}
