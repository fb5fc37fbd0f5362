//! `thirdarm study run`: one subject's session, from enrolment to the last comment, resumable.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::Path;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{bail, Context};
use ident::estimate::Method;
use ident::identify;
use ident::read::{read_log, JointFilter};
use rosc::OscType;
use thirdarm_daemon::config::IpRange;
use thirdarm_log::EventMsg;
use thirdarm_study::protocol::{Calibration, Protocol, Shaping, Step};
use thirdarm_study::table::{Kind, Progress, Row};

use super::answers::{self, Answers, Tablet};
use super::dir::StudyDir;
use super::web::WebPage;
use super::RunArgs;
use crate::cmd::daemon_link::{self, Active, DaemonLink};
use crate::outcome::{CmdError, CmdResult};

/// The hosts `--web-allow` names, or this host only; a listen address other hosts can reach
/// needs the list, as `osc.allow` does.
fn web_allow(listen: SocketAddr, hosts: Option<&[String]>) -> Result<Vec<IpRange>, CmdError> {
    let Some(hosts) = hosts else {
        if !listen.ip().is_loopback() {
            return Err(CmdError::Invalid(format!(
                "--web {listen} serves the rating page to the network, where anyone could \
                 answer for the subject: name the tablets with --web-allow (e.g. --web-allow \
                 192.168.1.30 or 192.168.1.0/24), or serve on 127.0.0.1"
            )));
        }
        return Ok(IpRange::LOOPBACK.to_vec());
    };
    hosts
        .iter()
        .map(|h| {
            h.parse::<IpRange>().map_err(|why| {
                CmdError::Invalid(format!(
                    "--web-allow: {why}; give an address (192.168.1.30) or a CIDR range \
                     (192.168.1.0/24)"
                ))
            })
        })
        .collect()
}

/// Run a session.
pub fn run(args: RunArgs) -> CmdResult {
    let text = std::fs::read_to_string(&args.protocol)
        .map_err(|e| CmdError::Invalid(format!("cannot read {}: {e}", args.protocol.display())))?;
    let protocol = Protocol::parse(&text)
        .map_err(|e| CmdError::Invalid(format!("{}: {e}", args.protocol.display())))?;
    if args.subject.is_empty()
        || !args
            .subject
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
    {
        return Err(CmdError::Invalid(format!(
            "--subject \"{}\": use letters, digits, '-' and '_' only",
            args.subject
        )));
    }
    for c in &protocol.conditions {
        if let Shaping::Type(kind) = Protocol::shaping(c) {
            let named = kind.parse::<shaper::ShaperType>().map(|k| k.name());
            if named != Ok(kind.as_str()) {
                return Err(CmdError::Invalid(format!(
                    "{}: condition \"{c}\" is neither stationary, unshaped, shaped, \
                     shaped-fitted nor a shaper type ({})",
                    args.protocol.display(),
                    shaper::ShaperType::NAMES
                )));
            }
        }
    }
    let mut given = BTreeMap::new();
    for m in &args.measure {
        let Some((name, value)) = m.split_once('=') else {
            return Err(CmdError::Invalid(format!(
                "--measure {m}: expected NAME=VALUE"
            )));
        };
        if !protocol.measures.iter().any(|x| x.name == name) {
            let names: Vec<&str> = protocol.measures.iter().map(|x| x.name.as_str()).collect();
            return Err(CmdError::Invalid(format!(
                "--measure {m}: the protocol's measures are {}",
                names.join(", ")
            )));
        }
        given.insert(name.to_owned(), value.to_owned());
    }

    let dir = StudyDir::open(&args.dir)?;
    for repair in dir.repaired() {
        eprintln!("{repair}");
    }
    let enrolment = dir.enrol(&args.subject, &protocol)?;
    let order: Vec<usize> = enrolment
        .order
        .iter()
        .map(|c| protocol.conditions.iter().position(|p| p == c))
        .collect::<Option<_>>()
        .ok_or_else(|| {
            CmdError::Invalid(format!(
                "subject {} was enrolled with the order {:?}, which names conditions the \
                 protocol does not have",
                args.subject, enrolment.order
            ))
        })?;
    let blocks = protocol.blocks(&order);
    let progress = Progress::of(&dir.rows()?, &args.subject, &blocks).map_err(CmdError::Invalid)?;
    let first = progress.first_incomplete(&protocol, blocks.len());
    println!(
        "study {}: subject {} (enrolment {}, {}), blocks {}{}",
        protocol.name,
        args.subject,
        enrolment.number,
        enrolment.counterbalance,
        blocks.join(" "),
        match first {
            Some(1) | None if progress.rated.is_empty() => String::new(),
            Some(b) => format!("; resuming at block {b}"),
            None => "; every block is rated".into(),
        }
    );

    if args.plan {
        return Ok(());
    }
    let mut answers = match (args.tablet, args.tablet_listen, args.web) {
        (Some(tablet), Some(listen), _) => Answers::Tablet(Tablet::bind(listen, tablet)?),
        (_, _, Some(listen)) => {
            let allow = web_allow(listen, args.web_allow.as_deref())?;
            let page = WebPage::bind(listen, allow.clone())?;
            println!(
                "rating page on http://{}/ for {}",
                page.local_addr(),
                allow
                    .iter()
                    .map(ToString::to_string)
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            Answers::Web(page)
        }
        _ => Answers::Terminal,
    };
    let mut link = if args.sim {
        let any = SocketAddr::from(([127, 0, 0, 1], 0));
        DaemonLink::start_sim(
            args.replies.unwrap_or(any),
            &dir.path().join("logs"),
            None,
            false,
        )?
    } else {
        let default = SocketAddr::from(([127, 0, 0, 1], 7401));
        DaemonLink::connect(args.daemon, args.replies.unwrap_or(default))?
    };
    link.wait_ready()?;
    link.begin(&EventMsg::StudySession {
        subject: args.subject.clone(),
        protocol: text.clone(),
        order: enrolment.order.join(","),
        counterbalance: enrolment.counterbalance.clone(),
    })?;
    let start = link.state.clone();
    let joints: Vec<String> = if protocol.joints.is_empty() {
        start
            .iter()
            .filter(|(_, a)| a.kind != "none")
            .map(|(j, _)| j.clone())
            .collect()
    } else {
        protocol.joints.clone()
    };
    if let Some(j) = joints.iter().find(|j| !start.contains_key(*j)) {
        return Err(CmdError::Invalid(format!(
            "joints: the daemon has no joint {j}; it has {}",
            start.keys().cloned().collect::<Vec<_>>().join(", ")
        )));
    }
    if joints.is_empty()
        && protocol
            .conditions
            .iter()
            .any(|c| Protocol::shaping(c) != Shaping::Still)
    {
        return Err(CmdError::Invalid(
            "no joint of the daemon has a shaper to switch: name `joints` in the protocol and \
             give them a shaper in the daemon's config"
                .into(),
        ));
    }

    let session = Session {
        protocol: &protocol,
        subject: &args.subject,
        dir: &dir,
    };
    let mut given_now = 0;
    for m in &protocol.measures {
        if progress.measures.contains(&m.name) {
            continue;
        }
        let mut keep = |v: &String| session.keep(&link, Kind::Subject, 0, "", &m.name, v);
        match given.get(&m.name) {
            Some(v) => keep(v)?,
            None => answers::measure(&m.name, &m.question, &mut keep)?,
        }
    }

    let fitted = match &protocol.calibration {
        Some(cal)
            if blocks
                .iter()
                .any(|c| Protocol::shaping(c) == Shaping::Fitted) =>
        {
            let log = args
                .daemon_log
                .as_deref()
                .or(link.sim_log())
                .map(Path::to_owned);
            Some(fitted_model(
                &mut link,
                &session,
                cal,
                log.as_deref(),
                &start,
            )?)
        }
        _ => None,
    };
    for (i, condition) in blocks.iter().enumerate() {
        let block = i as u32 + 1;
        let missing: Vec<_> = progress.missing(&protocol, block).collect();
        if missing.is_empty() {
            continue;
        }
        let targets = targets(
            Protocol::shaping(condition),
            &joints,
            &start,
            fitted.as_ref(),
        );
        link.switch(&targets)?;
        println!("block {block} of {}: {condition}", blocks.len());
        play(&link, &session, block, condition, &protocol.steps)?;
        let rest_until = Instant::now() + Duration::from_secs_f64(protocol.rest_s);
        let mut store = |item: &thirdarm_study::protocol::Item, value: i64| {
            session.keep(
                &link,
                Kind::Rating,
                block,
                condition,
                &item.name,
                &value.to_string(),
            )?;
            given_now += 1;
            Ok(())
        };
        answers.ratings((&args.subject, block, condition), &missing, &mut store)?;
        std::thread::sleep(rest_until.saturating_duration_since(Instant::now()));
    }
    let moving = protocol.moving();
    if moving.len() >= 2 && !progress.chose {
        answers.choice(&moving, &mut |c: &String| {
            session.keep(&link, Kind::Choice, 0, "", "", c)
        })?;
    }
    if !progress.commented {
        answers.comment(&mut |c: &String| session.keep(&link, Kind::Comment, 0, "", "", c))?;
    }
    answers.finished();
    // Back to the design the session began with.
    link.switch(&targets(Shaping::Start, &joints, &start, None))?;
    let log = link.sim_log().map(|p| p.display().to_string());
    link.stop()?;
    println!(
        "subject {} done: {given_now} ratings given in this session, {} refused; answers in {}{}",
        args.subject,
        answers.refused(),
        dir.ratings().display(),
        log.map(|l| format!("; daemon log {l}")).unwrap_or_default()
    );
    Ok(())
}

/// What every answer needs to be kept.
struct Session<'a> {
    protocol: &'a Protocol,
    subject: &'a str,
    dir: &'a StudyDir,
}

impl Session<'_> {
    /// Keep one answer: appended to the table (fsynced), then sent to the daemon's log.
    fn keep(
        &self,
        link: &DaemonLink,
        kind: Kind,
        block: u32,
        condition: &str,
        item: &str,
        value: &str,
    ) -> anyhow::Result<()> {
        self.dir.append(&Row {
            subject: self.subject.into(),
            kind,
            block,
            condition: condition.into(),
            item: item.into(),
            value: value.into(),
            unix_time: unix_now(),
        })?;
        let subject = self.subject.to_owned();
        link.annotate(&match kind {
            Kind::Subject => EventMsg::StudySubject {
                subject,
                measure: item.into(),
                value: value.into(),
            },
            Kind::Rating => EventMsg::StudyRating {
                subject,
                block: i64::from(block),
                condition: condition.into(),
                item: item.into(),
                value: value.parse().unwrap_or(0),
            },
            Kind::Choice => EventMsg::StudyChoice {
                subject,
                condition: value.into(),
            },
            Kind::Comment => EventMsg::StudyComment {
                subject,
                comment: value.into(),
            },
        })
    }
}

/// The state of each switched joint in a condition (`Still`: as they are; the arm does not
/// move). `fitted` is the calibration's shaper, for `Fitted`.
fn targets(
    shaping: Shaping,
    joints: &[String],
    start: &BTreeMap<String, Active>,
    fitted: Option<&Active>,
) -> BTreeMap<String, Active> {
    joints
        .iter()
        .filter_map(|j| {
            let s = start.get(j)?.clone();
            let t = match &shaping {
                Shaping::Still => return None,
                Shaping::Off => Active {
                    enabled: false,
                    ..s
                },
                Shaping::Start => Active { enabled: true, ..s },
                Shaping::Fitted => fitted.expect("calibrated before the blocks").clone(),
                // A type at the mode the joint runs when the session begins, fixed.
                Shaping::Type(kind) => Active {
                    kind: kind.clone(),
                    enabled: true,
                    scheduled: false,
                    ..s
                },
            };
            Some((j.clone(), t))
        })
        .collect()
}

/// One block: its boundaries labelled and logged, the script played (a stationary block holds
/// still as long), the arm homed at its end.
fn play(
    link: &DaemonLink,
    session: &Session<'_>,
    block: u32,
    condition: &str,
    steps: &[Step],
) -> anyhow::Result<()> {
    let s = |v: &str| OscType::String(v.into());
    let boundary = |phase: &str| {
        link.annotate(&EventMsg::StudyBlock {
            subject: session.subject.into(),
            block: i64::from(block),
            condition: condition.into(),
            phase: phase.into(),
        })
    };
    link.send("/arm/condition", vec![s(condition)])?;
    boundary("start")?;
    let t0 = Instant::now();
    if Protocol::shaping(condition) != Shaping::Still {
        for step in steps {
            let due = t0 + Duration::from_secs_f64(step.at);
            std::thread::sleep(due.saturating_duration_since(Instant::now()));
            match (&step.joint, step.angle, step.note) {
                (Some(j), Some(angle), _) => {
                    let mut args = vec![OscType::Float(angle as f32)];
                    if let Some(v) = step.velocity {
                        args.push(OscType::Float(v as f32));
                    }
                    link.send(&format!("/arm/{j}/angle"), args)?;
                }
                (_, _, Some(note)) => link.send(
                    "/arm/note",
                    vec![
                        OscType::Int(note),
                        OscType::Int(step.note_velocity.unwrap_or(100)),
                    ],
                )?,
                _ => unreachable!("the protocol's check allows moves and notes only"),
            }
        }
    }
    let end = t0 + Duration::from_secs_f64(session.protocol.block_s);
    std::thread::sleep(end.saturating_duration_since(Instant::now()));
    boundary("end")?;
    link.send("/arm/home", vec![])?;
    Ok(())
}

/// The names under which the calibration's result is kept with the subject data (so a resumed
/// session does not calibrate again, and the summary correlates comfort with the fitted model).
const FITTED: [&str; 3] = ["fitted_shaper", "fitted_wn", "fitted_zeta"];

/// The wearer's shaper for `shaped-fitted`: as kept from an earlier run of the session, or from
/// the calibration block run now and the daemon's `log` fitted as `thirdarm ident fit` does.
fn fitted_model(
    link: &mut DaemonLink,
    session: &Session<'_>,
    cal: &Calibration,
    log: Option<&Path>,
    start: &BTreeMap<String, Active>,
) -> anyhow::Result<Active> {
    let kept: BTreeMap<String, String> = session
        .dir
        .rows()?
        .into_iter()
        .filter(|r| r.subject == session.subject && r.kind == Kind::Subject)
        .map(|r| (r.item, r.value))
        .collect();
    if let [Some(kind), Some(wn), Some(zeta)] = FITTED.map(|k| kept.get(k)) {
        return Ok(Active {
            kind: kind.clone(),
            wn: wn.parse()?,
            zeta: zeta.parse()?,
            enabled: true,
            scheduled: false,
        });
    }
    let Some(log) = log else {
        bail!(
            "the calibration fits the daemon's log: give its file with --daemon-log (its running \
             line names it)"
        );
    };
    let Some(now) = start.get(&cal.joint) else {
        bail!(
            "[calibration] joint {}: the daemon has no such joint",
            cal.joint
        );
    };
    let mut off = BTreeMap::new();
    off.insert(
        cal.joint.clone(),
        Active {
            enabled: false,
            ..now.clone()
        },
    );
    link.switch(&off)?;
    println!(
        "calibration: {} steps of {} rad on {}",
        cal.moves, cal.amplitude, cal.joint
    );
    let boundary = |phase: &str| {
        link.annotate(&EventMsg::StudyBlock {
            subject: session.subject.into(),
            block: 0,
            condition: "calibration".into(),
            phase: phase.into(),
        })
    };
    link.send(
        "/arm/condition",
        vec![OscType::String("calibration".into())],
    )?;
    boundary("start")?;
    let addr = format!("/arm/{}/angle", cal.joint);
    let hold = Duration::from_secs_f64(cal.hold_s);
    for _ in 0..cal.moves {
        for angle in [cal.rest + cal.amplitude, cal.rest] {
            link.send(&addr, vec![OscType::Float(angle as f32)])?;
            std::thread::sleep(hold);
        }
    }
    boundary("end")?;
    daemon_link::wait_flushed(log)?;
    let bytes = std::fs::read(log).with_context(|| format!("reading {}", log.display()))?;
    let shown = log.display().to_string();
    let rec = read_log(
        &shown,
        &bytes,
        JointFilter::Only(&cal.joint),
        &mut |_, _| {},
    )?;
    let id = identify(&rec, Some(&cal.joint), Method::default())?;
    let Some(r) = id.recommendation else {
        bail!(
            "calibration: no shaper could be designed for the fitted model (wn {} rad/s, zeta {})",
            id.wn,
            id.zeta
        );
    };
    println!(
        "calibration: wn {:.3} rad/s, zeta {:.4}: {} recommended",
        id.wn, id.zeta, r.shaper
    );
    let values = [r.shaper.to_string(), r.wn.to_string(), r.zeta.to_string()];
    for (k, v) in FITTED.iter().zip(&values) {
        session.keep(link, Kind::Subject, 0, "", k, v)?;
    }
    Ok(Active {
        kind: r.shaper.to_owned(),
        wn: r.wn as f32,
        zeta: r.zeta as f32,
        enabled: true,
        scheduled: false,
    })
}

fn unix_now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}
