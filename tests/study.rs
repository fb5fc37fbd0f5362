//! `thirdarm study` end to end: sessions on the simulated arm answered by a simulated panel of
//! scripted subjects over OSC, the answers in the CSV and the daemon's log, the order of
//! conditions counterbalanced, a killed session resumed, the terminal's prompts, and
//! `study summary --json` against `scipy.stats` on the same data (docs/design.md, *User study*).

mod common;

use std::collections::BTreeMap;
use std::io::Write;
use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use rosc::{OscMessage, OscPacket, OscType};
use serde_json::Value;

const BIN: &str = env!("CARGO_BIN_EXE_thirdarm");

/// Three conditions, two items, a short block: one subject's session takes a few seconds.
const PROTOCOL: &str = r#"
name = "test"
counterbalance = "latin"
conditions = ["stationary", "unshaped", "shaped"]
joints = ["shoulder"]
block_s = 1.5
rest_s = 0.2
[[step]]
at = 0.1
joint = "shoulder"
angle = 1.2
[[step]]
at = 0.8
joint = "shoulder"
angle = 0.0
[[item]]
name = "comfort"
question = "How comfortable was the arm?"
[[item]]
name = "weight"
question = "How satisfied are you with its weight?"
[[measure]]
name = "biceps_cm"
question = "Biceps circumference (cm)?"
"#;

/// What each scripted subject answers: per condition (stationary, unshaped, shaped) the
/// ratings of comfort and weight, the preferred moving condition and the biceps measure. The
/// shaped-unshaped differences of the subjects' comfort scores (1.5, 1, 0.5, 1, -0.5, 2) have
/// tied absolute values, so the exact p counts ties.
const PANEL: [(&str, [[i64; 2]; 3], &str, &str); 6] = [
    ("p1", [[4, 4], [2, 3], [4, 4]], "shaped", "31.5"),
    ("p2", [[5, 4], [3, 3], [4, 4]], "shaped", "29"),
    ("p3", [[3, 4], [3, 3], [3, 4]], "unshaped", "35"),
    ("p4", [[4, 5], [2, 4], [4, 4]], "shaped", "27.5"),
    ("p5", [[4, 4], [4, 4], [4, 3]], "unshaped", "33"),
    ("p6", [[5, 5], [1, 3], [3, 5]], "shaped", "30"),
];

/// The scripted answer of `subject` for `item` in `condition`.
fn scripted(subject: &str, condition: &str, item: &str) -> i64 {
    let (_, r, _, _) = PANEL.iter().find(|p| p.0 == subject).unwrap();
    let c = ["stationary", "unshaped", "shaped"]
        .iter()
        .position(|c| *c == condition)
        .unwrap();
    r[c][usize::from(item == "weight")]
}

fn write_protocol(dir: &Path, text: &str) -> PathBuf {
    let path = dir.join("protocol.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// A simulated panel: a tablet on a UDP socket answering the runner's asks from the script,
/// after sending, once per session, a rating that is not an integer, an out-of-range one, one
/// for an unknown item and one without its value (each must come back refused). `hold` is a (block, item) it does not answer.
struct Panel {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    refused: Arc<AtomicUsize>,
    bad_sent: Arc<AtomicUsize>,
    thread: Option<JoinHandle<()>>,
}

impl Panel {
    fn start(hold: Option<(i32, &'static str)>) -> Panel {
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        socket
            .set_read_timeout(Some(Duration::from_millis(50)))
            .unwrap();
        let addr = socket.local_addr().unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let refused = Arc::new(AtomicUsize::new(0));
        let bad_sent = Arc::new(AtomicUsize::new(0));
        let (s, r, b) = (stop.clone(), refused.clone(), bad_sent.clone());
        let thread = std::thread::spawn(move || panel(&socket, hold, &s, &r, &b));
        Panel {
            addr,
            stop,
            refused,
            bad_sent,
            thread: Some(thread),
        }
    }
}

impl Drop for Panel {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn send(socket: &UdpSocket, to: SocketAddr, addr: &str, args: Vec<OscType>) {
    let bytes = rosc::encoder::encode(&OscPacket::Message(OscMessage {
        addr: addr.into(),
        args,
    }))
    .unwrap();
    socket.send_to(&bytes, to).unwrap();
}

fn panel(
    socket: &UdpSocket,
    hold: Option<(i32, &str)>,
    stop: &AtomicBool,
    refused: &AtomicUsize,
    bad_sent: &AtomicUsize,
) {
    let s = |v: &str| OscType::String(v.into());
    let mut block: Option<(String, i32, String)> = None;
    // The subject the malformed ratings were last sent for: once per session.
    let mut bad_for: Option<String> = None;
    let mut buf = [0u8; 65_536];
    while !stop.load(Ordering::Relaxed) {
        let Ok((n, runner)) = socket.recv_from(&mut buf) else {
            continue;
        };
        let Ok((_, OscPacket::Message(m))) = rosc::decoder::decode_udp(&buf[..n]) else {
            continue;
        };
        match (m.addr.as_str(), &m.args[..]) {
            (
                "/study/ask/block",
                [OscType::String(subject), OscType::Int(b), OscType::String(c)],
            ) => {
                block = Some((subject.clone(), *b, c.clone()));
            }
            ("/study/ask", [OscType::String(item), ..]) => {
                let (subject, b, condition) = block.clone().expect("a block before its items");
                if hold == Some((b, item.as_str())) {
                    continue;
                }
                if bad_for.as_ref() != Some(&subject) {
                    bad_for = Some(subject.clone());
                    for args in [
                        vec![s(item), s("four")],
                        vec![s(item), OscType::Int(9)],
                        vec![s("smell"), OscType::Int(3)],
                        vec![s(item)],
                    ] {
                        send(socket, runner, "/study/rating", args);
                        bad_sent.fetch_add(1, Ordering::Relaxed);
                    }
                }
                let v = scripted(&subject, &condition, item);
                send(
                    socket,
                    runner,
                    "/study/rating",
                    vec![s(item), OscType::Int(v as i32)],
                );
            }
            ("/study/ask/choice", _) => {
                let (subject, _, _) = block.clone().unwrap();
                let choice = PANEL.iter().find(|p| p.0 == subject).unwrap().2;
                send(socket, runner, "/study/choice", vec![s(choice)]);
            }
            ("/study/ask/comment", _) => {
                send(
                    socket,
                    runner,
                    "/study/comment",
                    vec![s("less recoil, \"smoother\"")],
                );
            }
            ("/study/refused", _) => {
                refused.fetch_add(1, Ordering::Relaxed);
            }
            _ => {}
        }
    }
}

/// `thirdarm study run` for `subject` on the simulated arm, answered by `panel`.
fn session(dir: &Path, protocol: &Path, subject: &str, panel: &Panel) -> Command {
    let biceps = PANEL.iter().find(|p| p.0 == subject).map_or("30", |p| p.3);
    let mut cmd = Command::new(BIN);
    cmd.args(["study", "run"])
        .arg(protocol)
        .args(["--subject", subject, "--sim", "--replies", "127.0.0.1:0"])
        .arg("--dir")
        .arg(dir)
        .args(["--tablet", &panel.addr.to_string()])
        .args(["--tablet-listen", "127.0.0.1:0"])
        .args(["--measure", &format!("biceps_cm={biceps}")])
        .env("NO_COLOR", "1")
        .stdin(Stdio::null());
    cmd
}

/// `thirdarm study run` for `subject` on the simulated arm, answered on the terminal with
/// `typed`: its standard output, once it succeeded.
fn typed_session(dir: &Path, protocol: &Path, subject: &str, typed: &[u8]) -> String {
    let mut child = Command::new(BIN)
        .args(["study", "run"])
        .arg(protocol)
        .args(["--subject", subject, "--sim", "--replies", "127.0.0.1:0"])
        .arg("--dir")
        .arg(dir)
        .env("NO_COLOR", "1")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(typed).unwrap();
    ok(child.wait_with_output().unwrap())
}

fn ok(out: Output) -> String {
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{}\nstdout:\n{stdout}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

/// The rows of a study's answers table (header skipped), parsed with the study crate.
fn rows(dir: &Path) -> Vec<thirdarm_study::table::Row> {
    let text = std::fs::read_to_string(dir.join("ratings.csv")).unwrap_or_default();
    thirdarm_study::table::parse(&text).unwrap()
}

/// The order of conditions enrolled per subject, from subjects.csv.
fn orders(dir: &Path) -> Vec<(String, String, Vec<String>)> {
    std::fs::read_to_string(dir.join("subjects.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (
                f[1].to_owned(),
                f[2].to_owned(),
                f[3].split(' ').map(str::to_owned).collect(),
            )
        })
        .collect()
}

/// The daemon's logs in `dir/logs`, in the order they were written (by their names' stamps).
fn logs(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir.join("logs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    files.sort();
    files
}

/// The study_* events of every log in `dir/logs`.
fn logged(dir: &Path) -> Vec<Value> {
    let mut out = Vec::new();
    for f in logs(dir) {
        let log = common::read_mcap(&f);
        out.extend(
            common::events(&log)
                .iter()
                .map(|e| e.value.clone())
                .filter(|v| v["kind"].as_str().unwrap().starts_with("study_")),
        );
    }
    out
}

/// The Python with scipy: `THIRDARM_PYTHON` (CI's venv), else `python3`. Missing, it fails the
/// test under `CI=true` and skips the comparison loudly otherwise.
fn python_with_scipy() -> Option<String> {
    let python = std::env::var("THIRDARM_PYTHON").unwrap_or_else(|_| "python3".into());
    let ok = Command::new(&python)
        .args(["-c", "import scipy.stats"])
        .status()
        .is_ok_and(|s| s.success());
    if ok {
        return Some(python);
    }
    let why = format!("no scipy ({python} -c 'import scipy.stats' failed)");
    assert!(
        std::env::var("CI").as_deref() != Ok("true"),
        "{why}: CI must provide it (.ci/run installs scipy in its venv)"
    );
    eprintln!("SKIPPED the scipy comparison: {why}; set THIRDARM_PYTHON to a python with scipy");
    None
}

/// scipy's numbers on the answers table `csv`, paired as shaped vs unshaped comfort.
const SCIPY: &str = r#"
import csv, json, sys
from scipy import stats
rows = [r for r in csv.DictReader(open(sys.argv[1])) if r["kind"] == "rating"]
out = {"items": {}, "comfort": {}}
def t_interval(xs):
    m = sum(xs) / len(xs)
    lo, hi = stats.t.interval(0.95, len(xs) - 1, loc=m, scale=stats.sem(xs))
    return [m, lo, hi]
conds, items, subjects = [], [], []
for r in rows:
    for v, l in ((r["condition"], conds), (r["item"], items), (r["subject"], subjects)):
        if v not in l: l.append(v)
for c in conds:
    for i in items:
        xs = [float(r["value"]) for r in rows if r["condition"] == c and r["item"] == i]
        out["items"][c + "/" + i] = t_interval(xs)
comfort = {c: {} for c in conds}
for c in conds:
    for s in subjects:
        xs = [float(r["value"]) for r in rows if r["condition"] == c and r["subject"] == s]
        if xs: comfort[c][s] = sum(xs) / len(xs)
    out["comfort"][c] = t_interval(list(comfort[c].values()))
both = [s for s in subjects if s in comfort["shaped"] and s in comfort["unshaped"]]
x = [comfort["shaped"][s] for s in both]
y = [comfort["unshaped"][s] for s in both]
if len(both) <= 25:
    w = stats.wilcoxon(x, y, method=stats.PermutationMethod())
else:
    w = stats.wilcoxon(x, y, method="approx")
out["wilcoxon"] = [float(w.statistic), float(w.pvalue)]
choices = {}
for r in csv.DictReader(open(sys.argv[1])):
    if r["kind"] == "choice": choices[r["subject"]] = r["value"]
k = sum(1 for v in choices.values() if v == sys.argv[2])
ci = stats.binomtest(k, len(choices)).proportion_ci(method="wilson")
out["wilson"] = [k, len(choices), ci.low, ci.high]
measure = {}
for r in csv.DictReader(open(sys.argv[1])):
    if r["kind"] == "subject": measure[r["subject"]] = float(r["value"])
ms = [s for s in subjects if s in measure and s in comfort["shaped"]]
out["spearman"] = float(stats.spearmanr([measure[s] for s in ms], [comfort["shaped"][s] for s in ms]).statistic) if ms else None
print(json.dumps(out))
"#;

/// `study summary --json` of `files` and scipy's numbers on `csv` agree.
fn compare_with_scipy(csv: &Path, files: &[&Path], preferred: &str) {
    let mut cmd = Command::new(BIN);
    cmd.args(["study", "summary", "--json"]).args(files);
    let ours: Value = serde_json::from_str(&ok(cmd.output().unwrap())).unwrap();
    let Some(python) = python_with_scipy() else {
        return;
    };
    let out = Command::new(python)
        .args(["-c", SCIPY])
        .arg(csv)
        .arg(preferred)
        .output()
        .unwrap();
    let theirs: Value = serde_json::from_str(&ok(out)).unwrap();
    let close = |a: &Value, b: &Value, what: &str| {
        let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
        assert!(
            (a - b).abs() <= 1e-9 * b.abs().max(1.0),
            "{what}: ours {a}, scipy {b}"
        );
    };
    for i in ours["items"].as_array().unwrap() {
        let key = format!(
            "{}/{}",
            i["condition"].as_str().unwrap(),
            i["item"].as_str().unwrap()
        );
        let t = &theirs["items"][&key];
        for (f, j) in [("mean", 0), ("lo", 1), ("hi", 2)] {
            close(&i[f], &t[j], &format!("{key} {f}"));
        }
    }
    for c in ours["comfort"].as_array().unwrap() {
        let t = &theirs["comfort"][c["condition"].as_str().unwrap()];
        for (f, j) in [("mean", 0), ("lo", 1), ("hi", 2)] {
            close(&c[f], &t[j], &format!("comfort {} {f}", c["condition"]));
        }
    }
    let w = &ours["paired"]["wilcoxon"];
    close(
        &w["statistic"],
        &theirs["wilcoxon"][0],
        "Wilcoxon statistic",
    );
    close(&w["p"], &theirs["wilcoxon"][1], "Wilcoxon p");
    let p = ours["preference"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["condition"] == preferred)
        .unwrap();
    close(&p["k"], &theirs["wilson"][0], "preferred k");
    close(&p["n"], &theirs["wilson"][1], "preferred n");
    close(&p["lo"], &theirs["wilson"][2], "Wilson low");
    close(&p["hi"], &theirs["wilson"][3], "Wilson high");
    if let Some(rho) = theirs["spearman"].as_f64() {
        let ours = ours["correlations"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["condition"] == "shaped")
            .unwrap();
        close(&ours["rho"], &Value::from(rho), "Spearman");
    }
}

#[test]
fn a_six_subject_study_runs_unattended_and_summarises_like_scipy() {
    let _one = common::process::one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("study");
    let protocol = write_protocol(tmp.path(), PROTOCOL);
    let panel = Panel::start(None);
    for (subject, ..) in PANEL {
        let out = ok(session(&dir, &protocol, subject, &panel).output().unwrap());
        assert!(
            out.contains(&format!(
                "subject {subject} done: 6 ratings given in this session, 4 refused"
            )),
            "{out}"
        );
    }
    // Every malformed rating was refused on the tablet's address, and counted.
    assert!(common::wait_for(Duration::from_secs(2), || {
        panel.refused.load(Ordering::Relaxed) == panel.bad_sent.load(Ordering::Relaxed)
    }));
    assert_eq!(panel.bad_sent.load(Ordering::Relaxed), 4 * PANEL.len());

    // The order over the 6 subjects is a balanced Latin square.
    let enrolled = orders(&dir);
    assert_eq!(enrolled.len(), 6);
    let names = ["stationary", "unshaped", "shaped"];
    let mut position = BTreeMap::new();
    let mut pairs = BTreeMap::new();
    for (i, (subject, counterbalance, order)) in enrolled.iter().enumerate() {
        assert_eq!(
            (subject.as_str(), counterbalance.clone()),
            (PANEL[i].0, format!("latin {i}"))
        );
        for (p, c) in order.iter().enumerate() {
            *position.entry((p, c.clone())).or_insert(0) += 1;
        }
        for w in order.windows(2) {
            *pairs.entry((w[0].clone(), w[1].clone())).or_insert(0) += 1;
        }
    }
    assert_eq!(position.len(), 9, "{position:?}");
    assert!(position.values().all(|&k| k == 2), "{position:?}");
    assert_eq!(pairs.len(), 6, "{pairs:?}");
    assert!(pairs.values().all(|&k| k == 2), "{pairs:?}");

    // The CSV holds every rating, as scripted, in each subject's order of blocks.
    let table = rows(&dir);
    let ratings: Vec<_> = table
        .iter()
        .filter(|r| r.kind == thirdarm_study::table::Kind::Rating)
        .collect();
    assert_eq!(ratings.len(), 6 * 3 * 2);
    for r in &ratings {
        let (_, _, order) = enrolled.iter().find(|e| e.0 == r.subject).unwrap();
        assert_eq!(r.condition, order[r.block as usize - 1], "{r:?}");
        assert_eq!(
            r.value,
            scripted(&r.subject, &r.condition, &r.item).to_string(),
            "{r:?}"
        );
    }
    // So does the daemon's log, and the blocks' boundaries are in it in the same order.
    let events = logged(&dir);
    let logged_ratings: Vec<(String, i64, String, String, i64)> = events
        .iter()
        .filter(|e| e["kind"] == "study_rating")
        .map(|e| {
            (
                e["subject"].as_str().unwrap().to_owned(),
                e["block"].as_i64().unwrap(),
                e["condition"].as_str().unwrap().to_owned(),
                e["item"].as_str().unwrap().to_owned(),
                e["value"].as_i64().unwrap(),
            )
        })
        .collect();
    let csv_ratings: Vec<(String, i64, String, String, i64)> = ratings
        .iter()
        .map(|r| {
            (
                r.subject.clone(),
                i64::from(r.block),
                r.condition.clone(),
                r.item.clone(),
                r.value.parse().unwrap(),
            )
        })
        .collect();
    assert_eq!(logged_ratings, csv_ratings);
    for (subject, _, order) in &enrolled {
        let starts: Vec<&str> = events
            .iter()
            .filter(|e| {
                e["kind"] == "study_block"
                    && e["phase"] == "start"
                    && e["subject"] == subject.as_str()
            })
            .map(|e| e["condition"].as_str().unwrap())
            .collect();
        assert_eq!(starts, order.iter().map(String::as_str).collect::<Vec<_>>());
        let session = events
            .iter()
            .find(|e| e["kind"] == "study_session" && e["subject"] == subject.as_str())
            .unwrap();
        assert_eq!(session["protocol"], PROTOCOL);
        assert_eq!(session["order"], order.join(","));
    }
    for kind in ["study_choice", "study_comment", "study_subject"] {
        assert_eq!(
            events.iter().filter(|e| e["kind"] == kind).count(),
            6,
            "{kind}"
        );
    }
    assert!(names.iter().all(|n| enrolled[0].2.contains(&n.to_string())));

    // The summary of the logs equals that of the table, and both what scipy computes.
    let csv = dir.join("ratings.csv");
    let summary = |files: Vec<PathBuf>| -> (Value, Value) {
        let mut cmd = Command::new(BIN);
        cmd.args(["study", "summary", "--json"]).args(files);
        let mut v: Value = serde_json::from_str(&ok(cmd.output().unwrap())).unwrap();
        let o = v.as_object_mut().unwrap();
        o.remove("blocks");
        let physics = o.remove("physics").unwrap();
        (v, physics)
    };
    let logs = logs(&dir);
    assert_eq!(logs.len(), 6);
    let (of_logs, physics) = summary(logs.clone());
    let (of_csv, none) = summary(vec![csv.clone()]);
    assert_eq!(of_logs, of_csv);
    assert_eq!(
        none,
        serde_json::json!([]),
        "a table has no logs to measure"
    );
    // The physics per condition, from the same logs: the same script shaped rings a twentieth
    // of what it rings unshaped, for the shaper's delay; standing still moves nothing.
    let of = |c: &str| {
        physics
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["condition"] == c)
            .unwrap_or_else(|| panic!("{c} in {physics}"))
            .clone()
    };
    let (shaped, unshaped) = (of("shaped"), of("unshaped"));
    eprintln!(
        "physics: shaped {shaped}, unshaped {unshaped}, stationary {}",
        of("stationary")
    );
    assert_eq!(of("stationary")["moves"], 0);
    // The moves whose shaped command settled within their block (a return interrupts the
    // first move of a short block before it does).
    assert!(shaped["moves"].as_u64().unwrap() >= 3, "{shaped}");
    let (rs, ru) = (
        shaped["residual_rms_pct"].as_f64().unwrap(),
        unshaped["residual_rms_pct"].as_f64().unwrap(),
    );
    // docs/design.md, *User study*: about 0.14 % against 13 %, 0.66 s of penalty.
    assert!(
        rs <= 0.5 && ru >= 8.0 && rs / ru <= 0.05,
        "shaped residual {rs} % vs unshaped {ru} %"
    );
    let penalty = shaped["penalty_s"].as_f64().unwrap();
    assert!((penalty - 0.664).abs() <= 0.02, "{shaped}");
    assert!(
        unshaped["penalty_s"].as_f64().unwrap().abs() < 0.01,
        "{unshaped}"
    );

    let s = of_csv;
    assert_eq!(s["paired"]["wilcoxon"]["method"], "exact");
    compare_with_scipy(&csv, &[&csv], "unshaped");

    // The SVG charts.
    let svg = tmp.path().join("svg");
    let mut cmd = Command::new(BIN);
    cmd.args(["study", "summary"])
        .arg(&csv)
        .arg("--svg")
        .arg(&svg);
    let text = ok(cmd.output().unwrap());
    assert!(text.contains("unshaped         2 of 6 = 33 %"), "{text}");
    for f in ["comfort.svg", "preference.svg"] {
        let s = std::fs::read_to_string(svg.join(f)).unwrap();
        assert!(s.contains("shaped") && s.contains("unshaped"), "{f}");
    }
}

/// A table of `n` subjects' comfort in two conditions, for the normal approximation: many
/// ties, and W+ far from W- (at n = 40, p about 0.016), so that the variance and its tie
/// correction show in p.
fn big_table(n: usize) -> String {
    let mut s = String::from(thirdarm_study::table::HEADER);
    s.push('\n');
    for i in 0..n {
        let a = 1 + (i * 7 + 3) % 5;
        let b = 1 + (3 * i * i + 1) % 5;
        s.push_str(&format!("s{i},rating,1,shaped,comfort,{a},0\n"));
        s.push_str(&format!("s{i},rating,2,unshaped,comfort,{b},0\n"));
        let choice = if i % 3 == 0 { "unshaped" } else { "shaped" };
        s.push_str(&format!("s{i},choice,0,,,{choice},0\n"));
        s.push_str(&format!(
            "s{i},subject,0,,biceps_cm,{},0\n",
            25 + (i * 11) % 13
        ));
    }
    s
}

#[test]
fn above_25_pairs_the_summary_is_the_tie_corrected_normal_approximation_of_scipy() {
    let tmp = tempfile::tempdir().unwrap();
    let csv = tmp.path().join("ratings.csv");
    std::fs::write(&csv, big_table(40)).unwrap();
    let mut cmd = Command::new(BIN);
    cmd.args(["study", "summary", "--json"]).arg(&csv);
    let v: Value = serde_json::from_str(&ok(cmd.output().unwrap())).unwrap();
    let w = &v["paired"]["wilcoxon"];
    assert_eq!(w["method"], "normal");
    assert!(w["n"].as_u64().unwrap() > 25);
    let p = w["p"].as_f64().unwrap();
    assert!(
        w["w_plus"] != w["w_minus"] && (0.005..0.05).contains(&p),
        "{w}"
    );
    compare_with_scipy(&csv, &[&csv], "unshaped");
}

#[test]
fn the_same_seed_gives_the_same_random_order() {
    let tmp = tempfile::tempdir().unwrap();
    let text = PROTOCOL.replace(
        "counterbalance = \"latin\"",
        "counterbalance = \"random\"\nseed = 7",
    );
    let protocol = write_protocol(tmp.path(), &text);
    let plan = |dir: &Path, subject: &str| {
        let out = Command::new(BIN)
            .args(["study", "run"])
            .arg(&protocol)
            .args(["--subject", subject, "--plan", "--dir"])
            .arg(dir)
            .output()
            .unwrap();
        ok(out)
    };
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    for s in ["p1", "p2", "p3", "p4", "p5", "p6"] {
        let (pa, pb) = (plan(&a, s), plan(&b, s));
        assert_eq!(pa, pb);
        assert!(pa.contains("random 7"), "{pa}");
    }
    let (oa, ob) = (orders(&a), orders(&b));
    assert_eq!(oa, ob);
    assert!(oa.iter().all(|(_, cb, _)| cb == "random 7"));
    let distinct: std::collections::BTreeSet<_> = oa.iter().map(|o| o.2.clone()).collect();
    assert!(distinct.len() > 1, "six subjects, one order: {oa:?}");
    // A condition that is no shaper type is refused before anything runs.
    let bad = write_protocol(
        &tmp.path().join("a"),
        &text.replace("\"shaped\"]", "\"zvv\"]"),
    );
    let out = Command::new(BIN)
        .args(["study", "run"])
        .arg(&bad)
        .args(["--subject", "p9", "--plan", "--dir"])
        .arg(&a)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("condition \"zvv\" is neither"), "{err}");
    // Planning again keeps the enrolment.
    assert_eq!(plan(&a, "p1"), plan(&b, "p1"));
    assert_eq!(orders(&a).len(), 6);
}

#[test]
fn a_killed_session_resumes_at_its_first_incomplete_block_and_loses_no_rating() {
    let _one = common::process::one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("study");
    let protocol = write_protocol(tmp.path(), PROTOCOL);
    // The panel answers block 2's comfort but never its weight: the session waits there.
    let held = Panel::start(Some((2, "weight")));
    let mut child: Child = session(&dir, &protocol, "p1", &held)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let has_block_2 = || {
        rows(&dir)
            .iter()
            .any(|r| r.block == 2 && r.item == "comfort")
    };
    let seen = common::wait_for(Duration::from_secs(30), has_block_2);
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(seen, "block 2 was not rated within 30 s");
    // The runner's daemon is told to stop when the runner dies: it finishes its log.
    let finished = || {
        logs(&dir).first().is_some_and(|f| {
            std::fs::read(f).is_ok_and(|b| b.len() > 8 && b.ends_with(mcap::MAGIC))
        })
    };
    assert!(
        common::wait_for(Duration::from_secs(10), finished),
        "the killed runner's daemon did not finish its log: {:?}",
        logs(&dir)
    );
    let before = rows(&dir);
    assert_eq!(
        before
            .iter()
            .filter(|r| r.kind == thirdarm_study::table::Kind::Rating)
            .count(),
        3
    );
    drop(held);

    let panel = Panel::start(None);
    let out = ok(session(&dir, &protocol, "p1", &panel).output().unwrap());
    assert!(out.contains("resuming at block 2"), "{out}");
    assert!(out.contains("3 ratings given in this session"), "{out}");
    // The resumed session played block 2 again, and block 3, not block 1.
    let resumed = logs(&dir);
    assert_eq!(resumed.len(), 2, "{resumed:?}");
    let played: Vec<i64> = common::events(&common::read_mcap(&resumed[1]))
        .iter()
        .filter(|e| e.value["kind"] == "study_block" && e.value["phase"] == "start")
        .map(|e| e.value["block"].as_i64().unwrap())
        .collect();
    assert_eq!(played, [2, 3]);
    let after = rows(&dir);
    assert_eq!(
        &after[..before.len()],
        &before[..],
        "an answer given was changed or lost"
    );
    let mut rated: Vec<(u32, String)> = after
        .iter()
        .filter(|r| r.kind == thirdarm_study::table::Kind::Rating)
        .map(|r| (r.block, r.item.clone()))
        .collect();
    rated.sort();
    let expected: Vec<(u32, String)> = (1..=3)
        .flat_map(|b| ["comfort", "weight"].map(|i| (b, i.to_owned())))
        .collect();
    assert_eq!(rated, expected, "each rating exactly once");
    // The subject data was not asked again.
    assert_eq!(
        after
            .iter()
            .filter(|r| r.kind == thirdarm_study::table::Kind::Subject)
            .count(),
        1
    );
}

#[test]
fn bad_terminal_input_is_asked_again() {
    let _one = common::process::one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let text = r#"
name = "still"
counterbalance = "latin"
conditions = ["stationary"]
block_s = 0.5
[[item]]
name = "comfort"
question = "How comfortable?"
[[measure]]
name = "biceps_cm"
question = "Biceps (cm)?"
"#;
    let protocol = write_protocol(tmp.path(), text);
    let dir = tmp.path().join("study");
    // Measure: empty, then 31. Rating: empty, text, out of range, then 4. Comment.
    let out = typed_session(&dir, &protocol, "t1", b"\n31\n\nfour\n9\n4\nfine\n");
    for reason in [
        "please give a value: please answer again",
        "no answer: please answer again",
        "\"four\" is not a whole number: please answer again",
        "9 is outside comfort's scale 1-5: please answer again",
    ] {
        assert!(out.contains(reason), "missing {reason:?} in {out}");
    }
    let r = rows(&dir);
    let values: Vec<(&str, &str)> = r
        .iter()
        .map(|r| (r.item.as_str(), r.value.as_str()))
        .collect();
    assert_eq!(
        values,
        vec![("biceps_cm", "31"), ("comfort", "4"), ("", "fine")]
    );
}

#[test]
fn the_calibration_fits_the_simulated_mount_and_shaped_fitted_runs_its_shaper() {
    let _one = common::process::one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let text = r#"
name = "fitted"
counterbalance = "latin"
conditions = ["unshaped", "shaped-fitted"]
joints = ["shoulder"]
block_s = 1.5
[[step]]
at = 0.1
joint = "shoulder"
angle = 1.0
[[item]]
name = "comfort"
question = "How comfortable?"
[calibration]
joint = "shoulder"
amplitude = 0.5
moves = 2
hold_s = 1.5
"#;
    let protocol = write_protocol(tmp.path(), text);
    let dir = tmp.path().join("study");
    let session = |input: &[u8]| typed_session(&dir, &protocol, "c1", input);
    session(b"4\n3\nunshaped\n\n");
    let r = rows(&dir);
    let kept = |k: &str| r.iter().find(|r| r.item == k).unwrap().value.clone();
    // The simulated mount is the built-in config's sim.mount_wn 9.62 rad/s, mount_zeta 0.094.
    let wn: f64 = kept("fitted_wn").parse().unwrap();
    let zeta: f64 = kept("fitted_zeta").parse().unwrap();
    eprintln!("calibration fitted wn {wn} rad/s, zeta {zeta}");
    assert!((wn - 9.62).abs() < 0.02 * 9.62, "wn {wn}");
    assert!((zeta - 0.094).abs() < 0.1 * 0.094, "zeta {zeta}");
    // The shaped-fitted block ran with that design on the shoulder: the daemon logged the change.
    let events = {
        let logs = logs(&dir);
        let [log] = &logs[..] else { panic!("{logs:?}") };
        common::events(&common::read_mcap(log)).to_vec()
    };
    let block_start = events
        .iter()
        .find(|e| e.value["kind"] == "study_block" && e.value["condition"] == "shaped-fitted")
        .unwrap()
        .log_time;
    let change = events
        .iter()
        .rev()
        .find(|e| e.value["kind"] == "shaper_change" && e.log_time < block_start)
        .unwrap();
    assert_eq!(change.value["shaper"], kept("fitted_shaper").as_str());
    assert_eq!(change.value["enabled"], true);
    let logged_wn = change.value["wn"].as_f64().unwrap();
    assert!((logged_wn - wn).abs() < 1e-5 * wn, "{logged_wn} vs {wn}");

    // Run again: nothing is asked (no input), the kept fit is used, no block, choice or comment
    // is played or asked again, and nothing is added to the table.
    let again = session(b"");
    assert!(again.contains("every block is rated"), "{again}");
    assert_eq!(rows(&dir), r, "the table is unchanged");
    let logs = logs(&dir);
    assert_eq!(logs.len(), 2, "{logs:?}");
    let second = common::read_mcap(&logs[1]);
    let study: Vec<&str> = common::events(&second)
        .iter()
        .filter_map(|e| e.value["kind"].as_str())
        .filter(|k| k.starts_with("study_") && *k != "study_session")
        .collect();
    assert!(
        study.is_empty(),
        "the second session played or asked {study:?}"
    );
}

/// The `sh` blocks' command lines of docs/study.md, in order.
fn walkthrough() -> Vec<String> {
    let doc = include_str!("../docs/study.md");
    let mut out = Vec::new();
    let mut in_sh = false;
    for line in doc.lines() {
        match line.trim() {
            "```sh" => in_sh = true,
            "```" => in_sh = false,
            l if in_sh && !l.is_empty() => out.push(l.to_owned()),
            _ => {}
        }
    }
    out
}

/// `arg` with a `*` in its file name expanded against `cwd`, like a shell (sorted).
fn glob(cwd: &Path, arg: &str) -> Vec<String> {
    let Some((dir, pattern)) = arg.rsplit_once('/').filter(|(_, p)| p.contains('*')) else {
        return vec![arg.to_owned()];
    };
    let (pre, post) = pattern.split_once('*').unwrap();
    let mut names: Vec<String> = std::fs::read_dir(cwd.join(dir))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(pre) && n.ends_with(post))
        .map(|n| format!("{dir}/{n}"))
        .collect();
    names.sort();
    names
}

#[test]
fn the_walkthrough_runs_as_written() {
    let _one = common::process::one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let examples = tmp.path().join("examples/study");
    std::fs::create_dir_all(&examples).unwrap();
    for f in ["protocol.toml", "rehearsal.toml"] {
        let from = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("examples/study")
            .join(f);
        std::fs::copy(from, examples.join(f)).unwrap();
        // The samples are valid protocols.
        thirdarm_study::protocol::Protocol::parse(
            &std::fs::read_to_string(examples.join(f)).unwrap(),
        )
        .unwrap_or_else(|e| panic!("{f}: {e}"));
    }
    let commands = walkthrough();
    assert_eq!(commands.len(), 6, "{commands:#?}");
    // The rehearsal's three blocks, three items each, then the choice and the comment.
    let answers = format!("{}shaped\nless recoil\n", "4\n".repeat(9));
    for c in &commands {
        let words: Vec<&str> = c.split_whitespace().collect();
        assert_eq!(words[0], "thirdarm", "{c}");
        let args: Vec<String> = words[1..]
            .iter()
            .flat_map(|a| glob(tmp.path(), a))
            .collect();
        let mut child = Command::new(BIN)
            .args(&args)
            .current_dir(tmp.path())
            .env("NO_COLOR", "1")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let _ = child.stdin.take().unwrap().write_all(answers.as_bytes());
        let out = child.wait_with_output().unwrap();
        assert!(
            out.status.success(),
            "{c}: {}\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let r = rows(&tmp.path().join("study"));
    assert_eq!(
        r.iter()
            .filter(|r| r.kind == thirdarm_study::table::Kind::Rating)
            .count(),
        9
    );
    for f in ["comfort.svg", "preference.svg"] {
        assert!(tmp.path().join("study/figures").join(f).exists(), "{f}");
    }
}
