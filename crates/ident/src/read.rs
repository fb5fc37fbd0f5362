//! Reading the daemon's MCAP logs, finished or cut short by a crash, into per-joint time series.
//!
//! The file is scanned record by record with the `mcap` crate's sans-IO linear reader, chunks whole:
//! a chunk is decoded only once it is complete, so a file killed mid-write yields everything up to
//! its last whole chunk, and [`Truncation`] says how many bytes after that were lost.

use std::collections::{BTreeMap, HashMap};

use mcap::records::Record;
use thirdarm_log::{linear, parse_joint_topic, CommandMsg, JointStream, LinkMsg, StateMsg};

use crate::error::IdentError;

/// A sampled signal: times (s since the first message of the file) and values.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Series {
    /// Sample times (s), non-decreasing.
    pub t: Vec<f64>,
    /// Sample values (rad).
    pub y: Vec<f64>,
}

impl Series {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    fn push(&mut self, t: f64, y: f64) {
        self.t.push(t);
        self.y.push(y);
    }

    /// Put the samples in time order (messages of one topic may be logged slightly out of order,
    /// e.g. IMU samples stamped on arrival); a no-op when they already are.
    fn sort_by_time(&mut self) {
        if self.t.windows(2).all(|w| w[0] <= w[1]) {
            return;
        }
        let mut pairs: Vec<(f64, f64)> =
            self.t.iter().copied().zip(self.y.iter().copied()).collect();
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        (self.t, self.y) = pairs.into_iter().unzip();
    }

    /// The samples with `start <= t < end`, as slices.
    pub fn window(&self, start: f64, end: f64) -> (&[f64], &[f64]) {
        let a = self.t.partition_point(|&x| x < start);
        let b = self.t.partition_point(|&x| x < end);
        (&self.t[a..b], &self.y[a..b])
    }
}

/// What the log holds for one joint.
#[derive(Debug, Clone, Default)]
pub struct JointLog {
    /// `/joint/{name}/command` `reference` (rad).
    pub reference: Series,
    /// `/joint/{name}/command` `shaped` (rad): what the servo was sent.
    pub shaped: Series,
    /// `/joint/{name}/link` `angle` (rad).
    pub link: Series,
    /// `/joint/{name}/state` `position` (rad): the fallback response when there is no link topic.
    pub position: Series,
}

/// How much of a file was lost because it ends without its summary (a crash or a copy cut short).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Truncation {
    /// Bytes read up to the end of the last whole record.
    pub bytes_read: u64,
    /// Bytes after it that could not be used.
    pub bytes_lost: u64,
    /// What the reader found at the cut.
    pub reason: String,
}

/// A log as read: per-joint series and what could not be used.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// Per joint name.
    pub joints: BTreeMap<String, JointLog>,
    /// Set when the file was not finished.
    pub truncation: Option<Truncation>,
    /// Messages on joint topics that did not decode (counted, not fatal).
    pub malformed: u64,
    /// `log_time` of the first message (ns since the Unix epoch): time zero of every [`Series`].
    pub t0_ns: u64,
}

/// Which joints to decode (the others are skipped without parsing their JSON).
#[derive(Debug, Clone, Copy, Default)]
pub enum JointFilter<'a> {
    /// Every joint.
    #[default]
    All,
    /// Only this one.
    Only(&'a str),
}

/// Read an MCAP log from memory. `progress(done, total)` is called every few chunks with bytes.
///
/// `path` only names the file in error messages.
pub fn read_log(
    path: &str,
    bytes: &[u8],
    filter: JointFilter<'_>,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<Recording, IdentError> {
    let total = bytes.len() as u64;
    let mut sink = Sink {
        filter,
        ..Sink::default()
    };
    let mut records = 0u64;
    let scan = linear::scan(bytes, |record, fed| {
        sink.record(record);
        records += 1;
        if records.is_multiple_of(64) {
            progress(fed as u64, total);
        }
    })
    .map_err(|e| IdentError::NotMcap {
        path: path.into(),
        reason: e.0,
    })?;
    let good_end = scan.good_end;
    let cut = scan.cut;
    progress(total, total);
    let truncation = cut.map(|reason| Truncation {
        bytes_read: good_end as u64,
        bytes_lost: total - good_end as u64,
        reason,
    });
    if sink.messages == 0 {
        let lost = truncation
            .as_ref()
            .map(|t| format!(" ({} bytes lost: {})", t.bytes_lost, t.reason))
            .unwrap_or_default();
        return Err(IdentError::Empty {
            path: path.into(),
            lost,
        });
    }
    let mut joints = sink.joints;
    for log in joints.values_mut() {
        for s in [
            &mut log.reference,
            &mut log.shaped,
            &mut log.link,
            &mut log.position,
        ] {
            s.sort_by_time();
        }
    }
    Ok(Recording {
        joints,
        truncation,
        malformed: sink.malformed,
        t0_ns: sink.t0_ns.unwrap_or(0),
    })
}

/// Accumulates decoded messages.
#[derive(Default)]
struct Sink<'a> {
    filter: JointFilter<'a>,
    /// channel id -> (joint, stream) for the joint channels we decode.
    channels: HashMap<u16, Option<(String, JointStream)>>,
    joints: BTreeMap<String, JointLog>,
    t0_ns: Option<u64>,
    messages: u64,
    malformed: u64,
}

impl Sink<'_> {
    fn record(&mut self, record: Record<'_>) {
        match record {
            Record::Channel(ch) => {
                let wanted = parse_joint_topic(&ch.topic).and_then(|(joint, stream)| {
                    let keep = match self.filter {
                        JointFilter::All => true,
                        JointFilter::Only(j) => j == joint,
                    };
                    // The joint is listed even when filtered out, so errors can name it.
                    self.joints.entry(joint.to_string()).or_default();
                    keep.then(|| (joint.to_string(), stream))
                });
                self.channels.insert(ch.id, wanted);
            }
            Record::Message { header, data } => {
                self.messages += 1;
                let t0 = *self.t0_ns.get_or_insert(header.log_time);
                let Some(Some((joint, stream))) = self.channels.get(&header.channel_id) else {
                    return;
                };
                let t = (i128::from(header.log_time) - i128::from(t0)) as f64 * 1e-9;
                let log = self.joints.entry(joint.clone()).or_default();
                let ok = match stream {
                    JointStream::Command => serde_json::from_slice::<CommandMsg>(&data)
                        .map(|m| {
                            log.reference.push(t, m.reference);
                            log.shaped.push(t, m.shaped);
                        })
                        .is_ok(),
                    JointStream::Link => serde_json::from_slice::<LinkMsg>(&data)
                        .map(|m| log.link.push(t, m.angle))
                        .is_ok(),
                    JointStream::State => serde_json::from_slice::<StateMsg>(&data)
                        .map(|m| log.position.push(t, m.position))
                        .is_ok(),
                };
                if !ok {
                    self.malformed += 1;
                }
            }
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{write_log, SynthJoint};

    fn sample_log() -> Vec<u8> {
        let t: Vec<f64> = (0..3000).map(|k| k as f64 * 1e-3).collect();
        let y: Vec<f64> = t.iter().map(|&t| (7.8 * t).sin()).collect();
        write_log(&[SynthJoint {
            name: "shoulder",
            t: &t,
            command: &vec![0.5; t.len()],
            link: Some(&y),
            position: None,
        }])
        .unwrap()
    }

    #[test]
    fn reads_a_finished_file_whole() {
        let bytes = sample_log();
        let rec = read_log("x.mcap", &bytes, JointFilter::All, &mut |_, _| {}).unwrap();
        assert!(rec.truncation.is_none());
        let j = &rec.joints["shoulder"];
        assert_eq!(j.link.len(), 3000);
        assert_eq!(j.reference.len(), 3000);
        assert!((j.link.t[2999] - 2.999).abs() < 1e-9);
        assert!((j.link.y[100] - (0.78f64).sin()).abs() < 1e-12);
        assert!(j.position.is_empty());
    }

    #[test]
    fn a_truncated_file_yields_its_whole_chunks_and_the_loss() {
        let bytes = sample_log();
        let full = read_log("x.mcap", &bytes, JointFilter::All, &mut |_, _| {}).unwrap();
        // Cut in the middle: some chunks survive, the rest is reported lost.
        let cut = &bytes[..bytes.len() / 2];
        let rec = read_log("x.mcap", cut, JointFilter::All, &mut |_, _| {}).unwrap();
        let tr = rec.truncation.clone().expect("reported as truncated");
        assert_eq!(tr.bytes_read + tr.bytes_lost, cut.len() as u64);
        assert!(tr.bytes_lost > 0 && tr.bytes_read > 8);
        let n = rec.joints["shoulder"].link.len();
        assert!(n > 0 && n < full.joints["shoulder"].link.len(), "{n}");
        // What survives is a prefix of the full series.
        assert_eq!(
            rec.joints["shoulder"].link.y[..],
            full.joints["shoulder"].link.y[..n]
        );
    }

    #[test]
    fn rejects_what_is_not_mcap() {
        let err = read_log(
            "notes.txt",
            b"hello, this is text",
            JointFilter::All,
            &mut |_, _| {},
        )
        .unwrap_err();
        assert!(matches!(err, IdentError::NotMcap { .. }), "{err}");
        assert!(err.to_string().contains("notes.txt"));
        let err = read_log("empty", &[], JointFilter::All, &mut |_, _| {}).unwrap_err();
        assert!(matches!(err, IdentError::NotMcap { .. }), "{err}");
    }

    #[test]
    fn a_file_cut_before_any_chunk_is_empty() {
        let bytes = sample_log();
        let err = read_log("x.mcap", &bytes[..40], JointFilter::All, &mut |_, _| {}).unwrap_err();
        assert!(matches!(err, IdentError::Empty { .. }), "{err}");
        assert!(err.to_string().contains("bytes lost"), "{err}");
    }

    #[test]
    fn out_of_order_samples_are_sorted() {
        let mut s = Series {
            t: vec![0.0, 0.2, 0.1],
            y: vec![1.0, 3.0, 2.0],
        };
        s.sort_by_time();
        assert_eq!((s.t, s.y), (vec![0.0, 0.1, 0.2], vec![1.0, 2.0, 3.0]));
    }

    #[test]
    fn filtering_skips_other_joints_but_lists_them() {
        let bytes = sample_log();
        let rec = read_log("x.mcap", &bytes, JointFilter::Only("elbow"), &mut |_, _| {}).unwrap();
        assert!(rec.joints["shoulder"].link.is_empty());
    }
}
