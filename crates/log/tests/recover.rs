//! Recovery of a crashed log: a file written by the [`LogWriter`] and abandoned mid-chunk (the
//! writer forgotten, as a SIGKILL leaves it) comes back complete, with every message of its closed
//! chunks read through the summary and its indexes, and the original bytes kept beside it.

use std::fs::File;
use std::path::{Path, PathBuf};

use thirdarm_log::lock::try_lock_exclusive;
use thirdarm_log::recover::is_complete;
use thirdarm_log::{
    recover_file, CommandMsg, ConfigMsg, EventMsg, LogWriter, Outcome, RecoverError,
};

/// One message as a reader sees it.
type Msg = (String, u32, u64, u64, Vec<u8>);

/// A shoulder command of tick `i`: distinct values, so that a reordered or lost message shows.
fn command(i: u64) -> CommandMsg {
    CommandMsg {
        reference: i as f64 * 1e-3,
        shaped: i as f64 * 5e-4,
        goal: 2048 + i as i32,
    }
}

/// Write `closed` commands in closed chunks and `open` more in a chunk left open, then abandon the
/// writer without its summary. Returns the file.
fn crashed_log(dir: &Path, closed: u64, open: u64) -> PathBuf {
    let path = dir.join("thirdarm-20261215T000000Z.mcap");
    let mut w = LogWriter::create(
        File::create(&path).unwrap(),
        &["shoulder", "elbow"],
        1 << 20,
    )
    .unwrap();
    w.config(
        1,
        &ConfigMsg(serde_json::json!({ "joints": ["shoulder", "elbow"] })),
    )
    .unwrap();
    w.flush().unwrap();
    for i in 0..closed {
        w.command(0, 10 + i, &command(i)).unwrap();
        if i == closed / 2 {
            w.event(10 + i, 99, &EventMsg::Condition { label: "b".into() })
                .unwrap();
            w.flush().unwrap();
        }
    }
    w.flush().unwrap();
    for i in closed..closed + open {
        w.command(1, 10 + i, &command(i)).unwrap();
    }
    // A crash: no summary, no footer, the open chunk as far as it reached the file.
    std::mem::forget(w);
    path
}

/// Every message of a finished file, read the way summary-based readers read it: the chunk
/// indexes of the summary, each chunk streamed through its index.
fn read_by_summary(bytes: &[u8]) -> Vec<Msg> {
    let summary = mcap::Summary::read(bytes)
        .expect("the summary reads")
        .expect("the file has a summary");
    assert!(!summary.chunk_indexes.is_empty(), "chunk indexes");
    let mut out = Vec::new();
    for index in &summary.chunk_indexes {
        assert!(
            !index.message_index_offsets.is_empty(),
            "message indexes for chunk at {}",
            index.chunk_start_offset
        );
        for m in summary.stream_chunk(bytes, index).unwrap() {
            let m = m.unwrap();
            out.push((
                m.channel.topic.clone(),
                m.sequence,
                m.log_time,
                m.publish_time,
                m.data.into_owned(),
            ));
        }
    }
    assert_eq!(
        summary.stats.expect("statistics").message_count,
        out.len() as u64
    );
    out
}

#[test]
fn a_crashed_log_is_rewritten_complete_with_every_message_of_its_closed_chunks() {
    let dir = tempfile::tempdir().unwrap();
    let (closed, open) = (400, 50);
    let path = crashed_log(dir.path(), closed, open);
    let original = std::fs::read(&path).unwrap();
    assert!(!is_complete(&original));

    let Outcome::Recovered(r) = recover_file(&path).unwrap() else {
        panic!("recovered")
    };
    // The configuration, the commands and the condition; none of the open chunk.
    assert_eq!(r.messages, 1 + closed + 1);
    assert!(r.bytes_lost > 0, "the open chunk's header at least: {r:?}");
    let crashed = r.crashed.clone().unwrap();
    assert_eq!(
        crashed,
        dir.path().join("thirdarm-20261215T000000Z.mcap.crashed")
    );
    assert_eq!(std::fs::read(&crashed).unwrap(), original, "original kept");
    assert!(!dir
        .path()
        .join("thirdarm-20261215T000000Z.mcap.recovering")
        .exists());

    let bytes = std::fs::read(&path).unwrap();
    assert!(is_complete(&bytes));
    let msgs = read_by_summary(&bytes);
    let mut want: Vec<Msg> = vec![(
        "/config".into(),
        1,
        1,
        1,
        br#"{"joints":["shoulder","elbow"]}"#.to_vec(),
    )];
    let mut seq = 1;
    for i in 0..closed {
        seq += 1;
        want.push((
            "/joint/shoulder/command".into(),
            seq,
            10 + i,
            10 + i,
            serde_json::to_vec(&command(i)).unwrap(),
        ));
        if i == closed / 2 {
            seq += 1;
            want.push((
                "/events".into(),
                seq,
                10 + i,
                99,
                br#"{"kind":"condition","label":"b"}"#.to_vec(),
            ));
        }
    }
    assert_eq!(msgs.len(), want.len());
    for (got, want) in msgs.iter().zip(&want) {
        assert_eq!(got, want);
    }
    // The channels of the original file, every one, with their schemas.
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert_eq!(summary.channels.len(), 2 * 3 + 6);
    assert_eq!(summary.schemas.len(), 9);

    // Recovering again leaves it alone.
    assert_eq!(recover_file(&path).unwrap(), Outcome::Complete);
    assert_eq!(std::fs::read(&path).unwrap(), bytes);
}

#[test]
fn a_locked_file_is_left_alone() {
    let dir = tempfile::tempdir().unwrap();
    let path = crashed_log(dir.path(), 10, 5);
    let before = std::fs::read(&path).unwrap();
    let writer = File::open(&path).unwrap();
    assert!(try_lock_exclusive(&writer).unwrap());
    assert_eq!(recover_file(&path).unwrap(), Outcome::InUse);
    assert_eq!(std::fs::read(&path).unwrap(), before);
    drop(writer);
    assert!(matches!(
        recover_file(&path).unwrap(),
        Outcome::Recovered(_)
    ));
}

#[test]
fn a_file_without_a_complete_message_is_left_alone() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("new.mcap");
    File::create(&empty).unwrap();
    assert_eq!(recover_file(&empty).unwrap(), Outcome::Empty);
    let magic = dir.path().join("magic.mcap");
    std::fs::write(&magic, mcap::MAGIC).unwrap();
    assert_eq!(recover_file(&magic).unwrap(), Outcome::Empty);
    for p in [&empty, &magic] {
        let mut s = p.as_os_str().to_owned();
        s.push(".crashed");
        assert!(!Path::new(&s).exists());
    }
    let text = dir.path().join("text.mcap");
    std::fs::write(&text, "not an mcap file at all").unwrap();
    assert!(matches!(recover_file(&text), Err(RecoverError::NotMcap(_))));
    assert_eq!(std::fs::read(&text).unwrap(), b"not an mcap file at all");
}

#[test]
fn a_directory_scan_recovers_the_crashed_files_only() {
    let dir = tempfile::tempdir().unwrap();
    let crashed = crashed_log(dir.path(), 20, 5);
    let finished = dir.path().join("finished.mcap");
    let w = LogWriter::create(File::create(&finished).unwrap(), &["shoulder"], 1 << 20).unwrap();
    w.finish().unwrap();
    let busy = dir.path().join("busy.mcap");
    std::fs::copy(&crashed, &busy).unwrap();
    let holder = File::open(&busy).unwrap();
    assert!(try_lock_exclusive(&holder).unwrap());
    // Not `*.mcap`: never looked at.
    std::fs::write(dir.path().join("notes.txt"), "x").unwrap();

    let got: Vec<(String, Outcome)> = thirdarm_log::recover_dir(dir.path())
        .unwrap()
        .into_iter()
        .map(|(p, r)| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            let outcome = match r.unwrap() {
                Outcome::Recovered(r) => {
                    assert_eq!(r.messages, 1 + 20 + 1);
                    Outcome::Recovered(r)
                }
                o => o,
            };
            (name, outcome)
        })
        .collect();
    let names: Vec<(&str, &Outcome)> = got.iter().map(|(n, o)| (n.as_str(), o)).collect();
    assert_eq!(names.len(), 3, "{names:?}");
    assert_eq!(names[0], ("busy.mcap", &Outcome::InUse));
    assert_eq!(names[1], ("finished.mcap", &Outcome::Complete));
    assert_eq!(names[2].0, "thirdarm-20261215T000000Z.mcap");
    assert!(matches!(names[2].1, Outcome::Recovered(_)));
    // A second scan finds nothing more to do (the `.crashed` file is not `*.mcap`).
    drop(holder);
    let again: Vec<Outcome> = thirdarm_log::recover_dir(dir.path())
        .unwrap()
        .into_iter()
        .map(|(_, r)| r.unwrap())
        .collect();
    assert!(matches!(again[0], Outcome::Recovered(_)), "busy, now free");
    assert_eq!(again[1..], [Outcome::Complete, Outcome::Complete]);
}
