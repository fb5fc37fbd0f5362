//! `docs/guide.md` cannot rot: its command blocks are run here, in order, in a scratch directory
//! laid out like the repository (its `examples/`, `config/`, `deploy/`, `docs/` and the built
//! binary as `target/release/thirdarm`, which is also first on the `PATH`). A block's kind is its
//! info string:
//!
//! | kind | what the test does |
//! |---|---|
//! | `sh build` | checked to be the one build line (`cargo build --release --locked`), which `.ci/run` runs |
//! | `sh daemon` | started in the background, until the next plain block stops it as Ctrl-C does |
//! | `sh client` | run while the daemon runs: Pd until it prints `thirdarm: demo done`, `beat.py` until its notes are played, anything else until it exits |
//! | `sh` | run as one script (`sh -e`), the daemon stopped first; it must succeed |
//! | `sh dxl servos=IDS` | run against `thirdarm sim --servos IDS` (set up at `config/thirdarm.toml`'s baud rate), whose pty stands for `/dev/ttyUSB0` |
//! | `sh dxl factory=N` | run against `thirdarm sim --factory N`, N new servos; each time the script asks to connect the next servo, the test plugs one in and presses Enter |
//! | `sh install` | run with `sudo` dropped and every absolute path moved under a scratch root; then the unit as installed there passes `systemd-analyze verify` and names nothing the steps did not install |
//! | `sh hardware` | not run (udev, systemd, the journal): only `sudo install`, `sudo udevadm`, `sudo systemctl` and `journalctl` lines may be there; the udev rule is checked by `udevadm verify` where it exists, else parsed |

mod common;

use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use common::process::{start_sim_at, stderr_lines, Reaped};
use common::tools::{program, repo};

/// One fenced block of the guide.
#[derive(Debug)]
struct Block {
    info: String,
    body: String,
    line: usize,
}

fn blocks(text: &str) -> Vec<Block> {
    let mut out = Vec::new();
    let mut open: Option<Block> = None;
    for (i, l) in text.lines().enumerate() {
        match (&mut open, l.strip_prefix("```")) {
            (None, Some(info)) => {
                open = Some(Block {
                    info: info.trim().into(),
                    body: String::new(),
                    line: i + 1,
                })
            }
            (Some(_), Some("")) => out.push(open.take().unwrap()),
            (Some(b), _) => {
                b.body.push_str(l);
                b.body.push('\n');
            }
            (None, None) => {}
        }
    }
    assert!(open.is_none(), "an unclosed block: {open:?}");
    out
}

/// Watch the live view at `addr` as Foxglove would, for a second: the shoulder's link angle
/// comes, every message valid against its schema.
fn watch(addr: &str, at: &str) {
    let Some(client) = common::viewer::client_dir() else {
        return;
    };
    let url = format!("ws://{addr}");
    let v = common::viewer::Viewer::start(
        &client,
        &url,
        1.0,
        common::viewer::Mode::Read,
        &["/joint/shoulder/link"],
    );
    let got = v.report();
    let link = &got["topics"]["/joint/shoulder/link"];
    assert!(
        link["count"].as_u64().unwrap() >= 20,
        "{at}: live at {url}: {link}"
    );
    assert_eq!(link["invalid"], 0, "{at}: {link}");
}

/// Run a `study run --web` line and answer its whole session on the page in headless
/// Chromium, as a subject would (every item the middle of its scale); the answers land in the
/// study's table.
fn rate_on_the_page(sandbox: &Sandbox, line: &str, at: &str) {
    let Some(python) = common::tools::python_with("selenium", "selenium") else {
        return;
    };
    if common::tools::program("chromedriver", "chromium-driver").is_none() {
        return;
    }
    // Its progress (the page's address among it) is on stdout: read it with the stderr.
    let mut runner = Running::spawn(&mut sandbox.command(&format!("exec {line} 1>&2")));
    let seen = runner.wait_line("rating page on http://", Duration::from_secs(60));
    let addr = seen
        .last()
        .and_then(|l| l.split("rating page on http://").nth(1))
        .and_then(|r| r.split('/').next())
        .unwrap()
        .to_string();
    let out = Command::new(python)
        .arg(repo().join("tests/clients/web_rating.py"))
        .arg(format!("http://{addr}/"))
        .arg(r#"{"default": 3, "comment": "from the guide"}"#)
        .stderr(Stdio::inherit())
        .output()
        .unwrap();
    assert!(out.status.success(), "{at}: the page's session failed");
    let status = runner.child.wait().unwrap();
    assert!(status.success(), "{at}: the runner finished: {status}");
    let table = std::fs::read_to_string(sandbox.at().join("study/ratings.csv")).unwrap();
    let ratings = table.lines().filter(|l| l.contains(",rating,")).count();
    assert_eq!(ratings, 9, "{at}: three blocks of three items: {table}");
    assert!(table.contains("from the guide"), "{at}: {table}");
}

/// The command lines of a block (comments and blank lines left out).
fn lines(body: &str) -> Vec<&str> {
    body.lines()
        .map(|l| l.split(" #").next().unwrap().trim())
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .collect()
}

/// A process with its stderr lines on a channel.
struct Running {
    child: Reaped,
    lines: mpsc::Receiver<String>,
}

impl Running {
    fn spawn(cmd: &mut Command) -> Running {
        let mut child = cmd
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let rx = stderr_lines(&mut child);
        Running {
            child: Reaped(child),
            lines: rx,
        }
    }

    /// Wait at most `timeout` for a stderr line containing `text`; the lines seen, that one
    /// last.
    fn wait_line(&mut self, text: &str, timeout: Duration) -> Vec<String> {
        let deadline = Instant::now() + timeout;
        let mut seen = Vec::new();
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(l) if l.contains(text) => {
                    seen.push(l);
                    return seen;
                }
                Ok(l) => seen.push(l),
                Err(_) => panic!("no line with {text:?} within {timeout:?}: {seen:#?}"),
            }
        }
    }
}

/// The scratch directory the guide runs in.
struct Sandbox {
    dir: tempfile::TempDir,
    path: String,
}

impl Sandbox {
    fn new() -> Sandbox {
        let dir = tempfile::tempdir().unwrap();
        for d in ["examples", "config", "deploy", "docs"] {
            std::os::unix::fs::symlink(repo().join(d), dir.path().join(d)).unwrap();
        }
        let bin = dir.path().join("target/release");
        std::fs::create_dir_all(&bin).unwrap();
        std::os::unix::fs::symlink(env!("CARGO_BIN_EXE_thirdarm"), bin.join("thirdarm")).unwrap();
        let path = format!(
            "{}:{}",
            bin.display(),
            std::env::var("PATH").unwrap_or_default()
        );
        Sandbox { dir, path }
    }

    fn at(&self) -> &Path {
        self.dir.path()
    }

    fn command(&self, script: &str) -> Command {
        let mut c = Command::new("sh");
        c.args(["-e", "-c", script])
            .current_dir(self.at())
            .env("PATH", &self.path)
            .env("NO_COLOR", "1");
        c
    }

    /// Run `script` to completion; its stdout. Fails the test when it fails.
    fn run(&self, script: &str, what: &str) -> String {
        let out = self.command(script).output().unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout).to_string();
        assert!(
            out.status.success(),
            "{what} failed:\n{script}\nstdout:\n{stdout}\nstderr:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        stdout
    }
}

/// The real arm's baud rate (`config/thirdarm.toml`), which the guide's servos are set up for.
fn arm_baud() -> u32 {
    thirdarm_daemon::config::Config::load(&repo().join("config/thirdarm.toml"))
        .unwrap()
        .bus
        .baud
}

/// A `dxl factory=N` block: `script` runs against `thirdarm sim --factory N` at `link`; each
/// time it asks for the next servo (`[k/N] connect ...` on stderr), the test plugs one in
/// (SIGUSR1 to the simulator, from the second on) and presses Enter. It must succeed, having
/// asked for all N.
fn walk_through(sandbox: &Sandbox, script: &str, n: &str, link: &Path, at: &str) {
    use std::io::Write as _;
    let mut sim = Running::spawn(
        Command::new(env!("CARGO_BIN_EXE_thirdarm"))
            .args(["sim", "--link"])
            .arg(link)
            .args(["--factory", n]),
    );
    sim.wait_line("servo 1 of", Duration::from_secs(20));
    let mut child = sandbox
        .command(script)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let lines = stderr_lines(&mut child);
    let mut stdin = child.stdin.take().unwrap();
    let mut child = Reaped(child);
    let mut asked = 0;
    let mut said = Vec::new();
    while let Ok(line) = lines.recv_timeout(Duration::from_secs(60)) {
        if line.starts_with('[') && line.contains("] connect the servo") {
            asked += 1;
            if asked > 1 {
                let pid = nix::unistd::Pid::from_raw(sim.child.id() as i32);
                nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGUSR1).unwrap();
                sim.wait_line(
                    &format!("servo {asked} of {n} plugged in"),
                    Duration::from_secs(20),
                );
            }
            writeln!(stdin).unwrap();
        }
        said.push(line);
    }
    let status = child.wait().unwrap();
    assert!(
        status.success(),
        "{at} failed:\n{script}\nstderr:\n{}",
        said.join("\n")
    );
    assert_eq!(
        asked.to_string(),
        n,
        "{at}: asked for each servo: {said:#?}"
    );
}

/// The OSC replies to `127.0.0.1:7401` (the default `osc.reply`) while a client runs that does
/// not listen itself; how many `/arm/note/played` came within `timeout` once `want` had.
fn count_played(socket: &UdpSocket, want: usize, timeout: Duration) -> usize {
    socket
        .set_read_timeout(Some(Duration::from_millis(50)))
        .unwrap();
    let deadline = Instant::now() + timeout;
    let mut played = 0;
    let mut buf = [0u8; 4096];
    while played < want && Instant::now() < deadline {
        let Ok(n) = socket.recv(&mut buf) else {
            continue;
        };
        let Ok((_, packet)) = rosc::decoder::decode_udp(&buf[..n]) else {
            continue;
        };
        if let rosc::OscPacket::Message(m) = packet {
            played += usize::from(m.addr == "/arm/note/played");
        }
    }
    played
}

fn stop(daemon: &mut Option<Running>) {
    if let Some(mut d) = daemon.take() {
        let pid = nix::unistd::Pid::from_raw(d.child.id() as i32);
        nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGINT).unwrap();
        let deadline = Instant::now() + Duration::from_secs(20);
        let status = loop {
            if let Some(s) = d.child.try_wait().unwrap() {
                break s;
            }
            assert!(
                Instant::now() < deadline,
                "the daemon did not stop on Ctrl-C"
            );
            std::thread::sleep(Duration::from_millis(20));
        };
        assert!(status.success(), "the daemon exited {status}");
    }
}

fn client(sandbox: &Sandbox, line: &str, block: &Block) {
    if line.starts_with("pd ") {
        let mut pd = Running::spawn(&mut sandbox.command(&format!("exec {line}")));
        pd.wait_line("thirdarm: demo done", Duration::from_secs(60));
    } else if line.contains("examples/osc/beat.py") {
        let replies =
            UdpSocket::bind("127.0.0.1:7401").expect("the default osc.reply port is free");
        let out = sandbox.run(line, &format!("guide.md:{}", block.line));
        let sent: usize = out
            .split_whitespace()
            .nth(1)
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("beat.py says how many notes it sent: {out}"));
        let played = count_played(&replies, sent, Duration::from_secs(15));
        assert_eq!(played, sent, "every note beat.py sent was played");
    } else {
        sandbox.run(line, &format!("guide.md:{}", block.line));
    }
}

/// Whether this client's tool is installed; the tools' absence fails under CI.
fn has_tool(line: &str) -> bool {
    let first = line.split_whitespace().next().unwrap();
    match first {
        "pd" => program("pd", "puredata-core").is_some(),
        "oscsend" => program("oscsend", "liblo-tools").is_some(),
        "/usr/bin/python3" => common::tools::debian_python_with("liblo", "python3-liblo").is_some(),
        _ => true,
    }
}

/// Move every absolute path of an install line under `root`, and drop `sudo`.
fn rooted(line: &str, root: &Path) -> String {
    line.strip_prefix("sudo ")
        .unwrap_or(line)
        .split_whitespace()
        .map(|w| match w.strip_prefix('/') {
            Some(rest) => root.join(rest).display().to_string(),
            None => w.to_string(),
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// The unit as installed under `root`: every path it names was installed, its user needs no
/// account, its groups exist, and `systemd-analyze verify` finds nothing to say about it.
fn check_unit(root: &Path) {
    let unit_path = root.join("etc/systemd/system/thirdarm.service");
    let unit = std::fs::read_to_string(&unit_path).expect("the unit is installed");
    let value = |key: &str| {
        unit.lines()
            .find_map(|l| l.strip_prefix(&format!("{key}=")))
            .map(str::trim)
    };
    let exec: Vec<&str> = value("ExecStart").unwrap().split_whitespace().collect();
    let mut named = vec![PathBuf::from(exec[0])];
    if let Some(i) = exec.iter().position(|w| *w == "--config") {
        named.push(PathBuf::from(exec[i + 1]));
    }
    for doc in value("Documentation").unwrap().split_whitespace() {
        let file = doc
            .strip_prefix("file://")
            .unwrap_or_else(|| panic!("Documentation= names a file the steps install: {doc}"));
        named.push(PathBuf::from(file));
    }
    for p in &named {
        let installed = root.join(p.strip_prefix("/").unwrap());
        assert!(
            installed.exists(),
            "the unit names {p:?}, which no step installs"
        );
    }
    assert_eq!(
        std::fs::read(root.join("usr/local/share/doc/thirdarm/guide.md")).unwrap(),
        std::fs::read(repo().join("docs/guide.md")).unwrap()
    );
    // No account to create: a dynamic user, in groups every Debian system has.
    assert_eq!(
        value("User"),
        None,
        "User= names an account no step creates"
    );
    assert_eq!(value("DynamicUser"), Some("yes"));
    let groups = std::fs::read_to_string("/etc/group").unwrap();
    for g in value("SupplementaryGroups")
        .unwrap_or("")
        .split_whitespace()
    {
        assert!(
            groups.lines().any(|l| l.starts_with(&format!("{g}:"))),
            "group {g} exists"
        );
    }
    let Some(analyze) = program("systemd-analyze", "systemd") else {
        return;
    };
    // The root's unit search path holds the host's units (the targets the unit orders against).
    let units = root.join("usr/lib/systemd");
    std::fs::create_dir_all(&units).unwrap();
    let host = ["/usr/lib/systemd/system", "/lib/systemd/system"]
        .into_iter()
        .find(|p| Path::new(p).is_dir())
        .expect("the host's systemd units");
    std::os::unix::fs::symlink(host, units.join("system")).unwrap();
    let out = Command::new(analyze)
        .arg("verify")
        .arg(format!("--root={}", root.display()))
        .arg("/etc/systemd/system/thirdarm.service")
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&out.stderr).to_string() + &String::from_utf8_lossy(&out.stdout);
    // Warnings about the unit (a typo in a key or a value) do not change the exit code: any line
    // about it fails the check.
    let about: Vec<&str> = text
        .lines()
        .filter(|l| l.contains("thirdarm.service"))
        .collect();
    assert!(
        out.status.success() && about.is_empty(),
        "systemd-analyze verify on the installed unit: {about:#?} ({})",
        out.status
    );
}

/// The udev rule: `udevadm verify` where the host's udevadm has it, and in any case a parse:
/// every line is `KEY[{attr}]OP"value"` pairs with keys and operators udev knows.
fn check_udev_rule() {
    let file = repo().join("deploy/99-thirdarm-ftdi.rules");
    let has_verify = Command::new("udevadm")
        .args(["verify", "--help"])
        .output()
        .is_ok_and(|o| o.status.success());
    if has_verify {
        let out = Command::new("udevadm")
            .arg("verify")
            .arg(&file)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "udevadm verify: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    } else {
        eprintln!("udevadm has no `verify` here (systemd < 253): the rule is parsed instead");
    }
    const MATCH: [&str; 6] = ["ACTION", "SUBSYSTEM", "DRIVER", "ATTR", "ATTRS", "KERNEL"];
    const ASSIGN: [&str; 5] = ["ATTR", "GROUP", "MODE", "SYMLINK", "OWNER"];
    let text = std::fs::read_to_string(&file).unwrap();
    let rules: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .collect();
    assert!(!rules.is_empty());
    for rule in rules {
        for pair in rule.split(", ") {
            let op_at = pair
                .find(['=', '!', '+'])
                .unwrap_or_else(|| panic!("{pair}"));
            let (key, rest) = pair.split_at(op_at);
            let (op, value) = ["==", "!=", "+=", "="]
                .iter()
                .find_map(|op| rest.strip_prefix(op).map(|v| (*op, v)))
                .unwrap_or_else(|| panic!("{pair}: no operator"));
            let name = key.split('{').next().unwrap();
            if key.contains('{') {
                assert!(key.ends_with('}'), "{pair}: attribute braces");
            }
            let known = if op == "==" || op == "!=" {
                MATCH.contains(&name)
            } else {
                ASSIGN.contains(&name)
            };
            assert!(known, "{pair}: udev has no {name} with {op}");
            assert!(
                value.len() >= 2 && value.starts_with('"') && value.ends_with('"'),
                "{pair}: the value is quoted"
            );
        }
    }
}

#[test]
fn every_command_of_the_guide_runs() {
    let _one = common::process::one_at_a_time();
    let text = std::fs::read_to_string(repo().join("docs/guide.md")).unwrap();
    let all = blocks(&text);
    let sandbox = Sandbox::new();
    let root = tempfile::tempdir().unwrap();
    let mut daemon: Option<Running> = None;
    let mut kinds = Vec::new();
    for b in &all {
        let at = format!("guide.md:{}", b.line);
        let (kind, arg) = b.info.split_once(' ').unwrap_or((b.info.as_str(), ""));
        if kind == "toml" {
            // A piece of configuration: it must be valid in a configuration as written.
            let text = format!("{}\n{}", common::BUILTIN_SIM, b.body);
            if let Err(e) = thirdarm_daemon::config::Config::parse_with(&text, &at, &[]) {
                panic!("{at}: the guide's configuration is refused: {e}");
            }
            kinds.push("toml".into());
            continue;
        }
        assert_eq!(
            kind, "sh",
            "{at}: every block is a shell or TOML block ({})",
            b.info
        );
        let (mode, param) = arg.split_once(' ').unwrap_or((arg, ""));
        kinds.push(mode.to_string());
        eprintln!(
            "{at}: {} {}",
            if mode.is_empty() { "sh" } else { mode },
            param
        );
        match mode {
            "build" => assert_eq!(lines(&b.body), ["cargo build --release --locked"], "{at}"),
            "daemon" => {
                stop(&mut daemon);
                let line = lines(&b.body).join("\n");
                let mut d = Running::spawn(&mut sandbox.command(&format!("exec {line}")));
                d.wait_line("thirdarm running", Duration::from_secs(20));
                if let Some(addr) = line.split("--foxglove ").nth(1) {
                    watch(addr.split(' ').next().unwrap(), &at);
                }
                daemon = Some(d);
            }
            "client" => {
                assert!(
                    daemon.is_some(),
                    "{at}: a client block needs the daemon running"
                );
                for line in lines(&b.body) {
                    if has_tool(line) {
                        client(&sandbox, line, b);
                    }
                }
            }
            "" => {
                stop(&mut daemon);
                let out = sandbox.run(&b.body, &at);
                eprint!("{out}");
            }
            "dxl" => {
                stop(&mut daemon);
                let link = sandbox.at().join("ttyUSB0");
                let script = b.body.replace("/dev/ttyUSB0", &link.display().to_string());
                match param.split_once('=') {
                    Some(("servos", ids)) => {
                        let baud = arm_baud().to_string();
                        let sim = start_sim_at(&link, &baud, &["--servos", ids]);
                        let out = sandbox.run(&script, &at);
                        drop(sim);
                        eprint!("{out}");
                    }
                    Some(("factory", n)) => walk_through(&sandbox, &script, n, &link, &at),
                    _ => panic!("{at}: dxl servos=IDS or dxl factory=N"),
                }
            }
            "web" => {
                stop(&mut daemon);
                rate_on_the_page(&sandbox, &lines(&b.body).join("\n"), &at);
            }
            "install" => {
                stop(&mut daemon);
                for line in lines(&b.body) {
                    assert!(line.starts_with("sudo "), "{at}: {line}");
                    sandbox.run(&rooted(line, root.path()), &at);
                }
                check_unit(root.path());
            }
            "hardware" => {
                for line in lines(&b.body) {
                    assert!(
                        [
                            "sudo install ",
                            "sudo udevadm ",
                            "sudo systemctl ",
                            "journalctl "
                        ]
                        .iter()
                        .any(|p| line.starts_with(p)),
                        "{at}: only hardware and host steps are left unrun: {line}"
                    );
                }
            }
            other => panic!("{at}: unknown block kind {other}"),
        }
    }
    stop(&mut daemon);
    check_udev_rule();
    for k in [
        "build", "daemon", "client", "", "dxl", "install", "hardware", "toml", "web",
    ] {
        assert!(
            kinds.iter().any(|x| x == k),
            "the guide has a `sh {k}` block"
        );
    }
    // What the run left: the report's files, the fitted configuration.
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(sandbox.at().join("report.json")).unwrap()).unwrap();
    let moves = report["moves"].as_array().unwrap();
    assert!(moves.iter().any(|m| m["shaping"]["enabled"] == false));
    // As the guide reads: the unshaped move's residual peak tens of percent of the move (about
    // 49 %), the shaped ones' about 1 % or less (0.15-0.95 % measured).
    let peaks = |enabled: bool| -> Vec<f64> {
        let of = moves.iter().filter(|m| m["shaping"]["enabled"] == enabled);
        of.filter_map(|m| m["residual"]["peak_pct"].as_f64())
            .collect()
    };
    let (shaped, unshaped) = (peaks(true), peaks(false));
    eprintln!("residual peaks, % of the move: shaped {shaped:?}, unshaped {unshaped:?}");
    assert!(
        !shaped.is_empty() && shaped.iter().all(|&p| p < 1.5),
        "{shaped:?}"
    );
    assert!(
        !unshaped.is_empty() && unshaped.iter().all(|&p| p >= 20.0),
        "{unshaped:?}"
    );
    assert!(!report["notes"].as_array().unwrap().is_empty());
    let svgs = std::fs::read_dir(sandbox.at().join("report"))
        .unwrap()
        .count();
    assert_eq!(svgs, moves.len(), "one SVG per move");
    let fitted = std::fs::read_to_string(sandbox.at().join("my-arm.toml")).unwrap();
    let line = fitted.lines().find(|l| l.starts_with("shaper = ")).unwrap();
    assert_ne!(
        line, "shaper = { type = \"zvd\", wn = 9.62, zeta = 0.1, enabled = true }",
        "the fitted shaper replaced the example's"
    );
}
