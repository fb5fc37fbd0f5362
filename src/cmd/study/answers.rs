//! Where a session's answers come from: the terminal (a prompt per question, asked again on bad
//! input), the rating page in a browser ([`super::web`]) or a tablet over OSC (docs/design.md, *User study*: `/study/ask...` out,
//! `/study/rating s i`, `/study/choice s`, `/study/comment s` in, each acknowledged or refused
//! with the reason on the tablet's address). Either way an answer is handed to the caller's
//! `store`, which keeps it on disk, before it is acknowledged: an acknowledged answer is never
//! lost. An answer `store` could not keep (a full disk, say) is refused with the reason and asked
//! again.

use std::io::{BufRead, Write};
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use rosc::{OscMessage, OscType};
use thirdarm_study::protocol::Item;

use super::web::WebPage;
use crate::cmd::daemon_link::{messages, send_to};

/// How often the tablet is asked again for what is still missing (a tablet that joined late or
/// lost a datagram catches up).
const ASK_AGAIN: Duration = Duration::from_secs(3);

/// Where an answer is kept before its acknowledgement; an `Err` refuses it (with the reason)
/// and asks it again.
pub type Store<'a, T> = dyn FnMut(&T) -> anyhow::Result<()> + 'a;

/// The source of a session's answers.
pub enum Answers {
    /// Prompts on stdout, answers on stdin.
    Terminal,
    /// A tablet over OSC.
    Tablet(Tablet),
    /// The rating page in a browser.
    Web(WebPage),
}

impl Answers {
    /// Ask `items` of `subject`'s `block` (of `condition`) until each is answered;
    /// `store(item, value)` keeps each answer before it is acknowledged.
    pub fn ratings(
        &mut self,
        (subject, block, condition): (&str, u32, &str),
        items: &[&Item],
        store: &mut dyn FnMut(&Item, i64) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        match self {
            Answers::Terminal => {
                println!("Ratings for block {block} ({condition}):");
                for item in items {
                    let prompt = format!(
                        "{} ({}-{}): {} ",
                        item.name, item.min, item.max, item.question
                    );
                    ask(&prompt, |s| rating(item, s), |v: &i64| store(item, *v))?;
                }
                Ok(())
            }
            Answers::Tablet(t) => {
                let context = vec![
                    OscType::String(subject.into()),
                    OscType::Int(block as i32),
                    OscType::String(condition.into()),
                ];
                t.ratings(context, items, store)
            }
            Answers::Web(w) => w.ratings((subject, block, condition), items, store),
        }
    }

    /// The forced choice among `options`, kept by `store` before it is acknowledged.
    pub fn choice(
        &mut self,
        options: &[&str],
        store: &mut Store<'_, String>,
    ) -> anyhow::Result<()> {
        match self {
            Answers::Terminal => ask(
                &format!(
                    "Which moving condition did you prefer? ({}) ",
                    options.join(", ")
                ),
                |s| {
                    options
                        .iter()
                        .find(|o| **o == s)
                        .map(|o| o.to_string())
                        .ok_or_else(|| format!("please answer one of {}", options.join(", ")))
                },
                store,
            ),
            Answers::Tablet(t) => t.choice(options, store),
            Answers::Web(w) => w.choice(options, store),
        }
    }

    /// The free comment (may be empty), kept by `store` before it is acknowledged.
    pub fn comment(&mut self, store: &mut Store<'_, String>) -> anyhow::Result<()> {
        match self {
            Answers::Terminal => ask(
                "Any comment? (one line, may be empty) ",
                |s| Ok(s.to_owned()),
                store,
            ),
            Answers::Tablet(t) => t.comment(store),
            Answers::Web(w) => w.comment(store),
        }
    }

    /// Answers refused so far (malformed, out of range, not asked).
    pub fn refused(&self) -> usize {
        match self {
            Answers::Terminal => 0,
            Answers::Tablet(t) => t.refused,
            Answers::Web(w) => w.refused,
        }
    }

    /// Every answer is given: a page says so.
    pub fn finished(&self) {
        if let Answers::Web(w) = self {
            w.done();
        }
    }
}

/// A subject measure asked in the terminal (any text but an empty one), kept by `store`.
pub fn measure(name: &str, question: &str, store: &mut Store<'_, String>) -> anyhow::Result<()> {
    let given = |s: &str| {
        if s.is_empty() {
            Err("please give a value".into())
        } else {
            Ok(s.to_owned())
        }
    };
    ask(&format!("{name}: {question} "), given, store)
}

/// A rating as typed: a whole number within the item's scale.
pub(super) fn rating(item: &Item, s: &str) -> Result<i64, String> {
    let v: i64 = s.parse().map_err(|_| {
        if s.is_empty() {
            "no answer".to_string()
        } else {
            format!("\"{s}\" is not a whole number")
        }
    })?;
    if (item.min..=item.max).contains(&v) {
        Ok(v)
    } else {
        Err(format!(
            "{v} is outside {}'s scale {}-{}",
            item.name, item.min, item.max
        ))
    }
}

/// Prompt on stdout and read stdin lines until `parse` accepts one and `store` keeps it; the
/// reason is shown and the question put again otherwise.
fn ask<T>(
    prompt: &str,
    parse: impl Fn(&str) -> Result<T, String>,
    mut store: impl FnMut(&T) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let stdin = std::io::stdin();
    loop {
        print!("{prompt}");
        std::io::stdout().flush()?;
        let mut line = String::new();
        if stdin.lock().read_line(&mut line)? == 0 {
            bail!(
                "the terminal's input ended before every answer was given; the answers given \
                 are kept: run the same command again to resume"
            );
        }
        match parse(line.trim()).map(|v| store(&v).map_err(|e| not_saved(&e))) {
            Ok(Ok(())) => return Ok(()),
            Ok(Err(why)) | Err(why) => println!("  {why}: please answer again"),
        }
    }
}

/// Why an answer could not be kept, as said to the one who gave it.
fn not_saved(e: &anyhow::Error) -> String {
    format!("not saved ({e:#})")
}

/// A tablet on the network: asked on its address, answering to the runner's port.
pub struct Tablet {
    socket: UdpSocket,
    tablet: SocketAddr,
    refused: usize,
}

/// What became of a message from the tablet.
enum Taken {
    /// Accepted; everything asked is answered.
    Done,
    /// Accepted or refused; more is asked.
    More,
    /// Not an answer to what is asked now.
    NotAsked,
}

impl Tablet {
    /// Listen on `listen` for the tablet at `tablet`.
    pub fn bind(listen: SocketAddr, tablet: SocketAddr) -> anyhow::Result<Tablet> {
        let socket = UdpSocket::bind(listen)
            .with_context(|| format!("listening for the tablet on {listen}"))?;
        socket.set_read_timeout(Some(Duration::from_millis(100)))?;
        Ok(Tablet {
            socket,
            tablet,
            refused: 0,
        })
    }

    fn send(&self, addr: &str, args: Vec<OscType>) -> anyhow::Result<()> {
        send_to(&self.socket, self.tablet, addr, args).context("sending to the tablet")
    }

    fn refuse(&mut self, what: &str, why: String) -> anyhow::Result<()> {
        self.refused += 1;
        eprintln!("refused {what} from the tablet: {why}");
        self.send(
            "/study/refused",
            vec![OscType::String(what.into()), OscType::String(why)],
        )
    }

    /// The next message from the tablet's host, or `None` after the read timeout. Datagrams
    /// from other hosts are ignored; undecodable ones refused.
    fn next(&mut self) -> anyhow::Result<Vec<OscMessage>> {
        let mut buf = [0u8; 65_536];
        let (n, from) = match self.socket.recv_from(&mut buf) {
            Ok(r) => r,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                return Ok(Vec::new())
            }
            Err(e) => return Err(e.into()),
        };
        if from.ip() != self.tablet.ip() {
            return Ok(Vec::new());
        }
        match rosc::decoder::decode_udp(&buf[..n]) {
            Ok((_, p)) => Ok(messages(p)),
            Err(e) => {
                self.refuse("", format!("not an OSC packet: {e}"))?;
                Ok(Vec::new())
            }
        }
    }

    /// Ask (at once, then every [`ASK_AGAIN`] for what `state` still lacks) and take the
    /// tablet's messages until `take` has all it asked for; what answers nothing asked is
    /// refused.
    fn wait<S>(
        &mut self,
        state: &mut S,
        ask: impl Fn(&Tablet, &S) -> anyhow::Result<()>,
        mut take: impl FnMut(&mut Tablet, &mut S, &OscMessage) -> anyhow::Result<Taken>,
    ) -> anyhow::Result<()> {
        ask(self, state)?;
        let mut asked = Instant::now();
        loop {
            for m in self.next()? {
                match take(self, state, &m)? {
                    Taken::Done => return Ok(()),
                    Taken::More => {}
                    Taken::NotAsked => {
                        let why = format!("{} is not asked now", m.addr);
                        self.refuse(&m.addr, why)?;
                    }
                }
            }
            if asked.elapsed() >= ASK_AGAIN {
                ask(self, state)?;
                asked = Instant::now();
            }
        }
    }

    /// Ask `items` of the block `context` names (`/study/ask/block` before the items, each
    /// time they are asked).
    fn ratings(
        &mut self,
        context: Vec<OscType>,
        items: &[&Item],
        store: &mut dyn FnMut(&Item, i64) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        let mut missing: Vec<&Item> = items.to_vec();
        let ask = |t: &Tablet, missing: &Vec<&Item>| {
            t.send("/study/ask/block", context.clone())?;
            for i in missing {
                t.send(
                    "/study/ask",
                    vec![
                        OscType::String(i.name.clone()),
                        OscType::String(i.question.clone()),
                        OscType::Int(i.min as i32),
                        OscType::Int(i.max as i32),
                    ],
                )?;
            }
            Ok(())
        };
        self.wait(&mut missing, ask, |t, missing, m| {
            if m.addr != "/study/rating" {
                return Ok(Taken::NotAsked);
            }
            let (name, value) = match &m.args[..] {
                [OscType::String(n), v] => match int(v) {
                    Some(v) => (n.as_str(), v),
                    None => {
                        t.refuse(&m.addr, format!("value must be an integer (i), got {v:?}"))?;
                        return Ok(Taken::More);
                    }
                },
                args => {
                    let why = format!("expects s i (item, value), got {} argument(s)", args.len());
                    t.refuse(&m.addr, why)?;
                    return Ok(Taken::More);
                }
            };
            let Some(at) = missing.iter().position(|i| i.name == name) else {
                let asked: Vec<&str> = missing.iter().map(|i| i.name.as_str()).collect();
                let why = format!(
                    "item \"{name}\" is not asked now: rate {}",
                    asked.join(", ")
                );
                t.refuse(&m.addr, why)?;
                return Ok(Taken::More);
            };
            let item = missing[at];
            if let Err(why) = rating(item, &value.to_string()) {
                t.refuse(&m.addr, why)?;
                return Ok(Taken::More);
            }
            if let Err(e) = store(item, value) {
                t.refuse(&m.addr, not_saved(&e))?;
                return Ok(Taken::More);
            }
            t.send(
                "/study/ack",
                vec![OscType::String(name.into()), OscType::Int(value as i32)],
            )?;
            missing.remove(at);
            Ok(if missing.is_empty() {
                Taken::Done
            } else {
                Taken::More
            })
        })
    }

    fn choice(&mut self, options: &[&str], store: &mut Store<'_, String>) -> anyhow::Result<()> {
        let mut chosen = false;
        let ask = |t: &Tablet, _: &bool| {
            t.send(
                "/study/ask/choice",
                options
                    .iter()
                    .map(|o| OscType::String(o.to_string()))
                    .collect(),
            )
        };
        self.wait(&mut chosen, ask, |t, chosen, m| {
            if m.addr != "/study/choice" {
                return Ok(Taken::NotAsked);
            }
            match &m.args[..] {
                [OscType::String(c)] if options.contains(&c.as_str()) => {
                    if let Err(e) = store(c) {
                        t.refuse(&m.addr, not_saved(&e))?;
                        return Ok(Taken::More);
                    }
                    t.send("/study/ack/choice", vec![OscType::String(c.clone())])?;
                    *chosen = true;
                    Ok(Taken::Done)
                }
                [OscType::String(c)] => {
                    let why = format!("\"{c}\" is not one of {}", options.join(", "));
                    t.refuse(&m.addr, why)?;
                    Ok(Taken::More)
                }
                args => {
                    let why = format!("expects s (condition), got {} argument(s)", args.len());
                    t.refuse(&m.addr, why)?;
                    Ok(Taken::More)
                }
            }
        })
    }

    fn comment(&mut self, store: &mut Store<'_, String>) -> anyhow::Result<()> {
        let ask = |t: &Tablet, _: &()| t.send("/study/ask/comment", vec![]);
        self.wait(&mut (), ask, |t, (), m| {
            if m.addr != "/study/comment" {
                return Ok(Taken::NotAsked);
            }
            match &m.args[..] {
                [OscType::String(c)] => {
                    if let Err(e) = store(c) {
                        t.refuse(&m.addr, not_saved(&e))?;
                        return Ok(Taken::More);
                    }
                    t.send("/study/ack/comment", vec![])?;
                    Ok(Taken::Done)
                }
                args => {
                    let why = format!("expects s (text), got {} argument(s)", args.len());
                    t.refuse(&m.addr, why)?;
                    Ok(Taken::More)
                }
            }
        })
    }
}

/// An OSC integer, or an integral float (tablet apps send either).
fn int(v: &OscType) -> Option<i64> {
    match v {
        OscType::Int(i) => Some(i64::from(*i)),
        OscType::Long(i) => Some(*i),
        OscType::Float(f) if f.fract() == 0.0 && f.abs() < 1e9 => Some(*f as i64),
        OscType::Double(f) if f.fract() == 0.0 && f.abs() < 1e9 => Some(*f as i64),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::Arc;

    /// A tablet on loopback: its socket, and the runner's side bound to answer it.
    fn pair() -> (UdpSocket, Tablet) {
        let tablet = UdpSocket::bind("127.0.0.1:0").unwrap();
        tablet
            .set_read_timeout(Some(Duration::from_secs(5)))
            .unwrap();
        let runner =
            Tablet::bind("127.0.0.1:0".parse().unwrap(), tablet.local_addr().unwrap()).unwrap();
        (tablet, runner)
    }

    /// The tablet's next message with address `addr` (others skipped).
    fn expect(tablet: &UdpSocket, addr: &str) -> OscMessage {
        let mut buf = [0u8; 4096];
        loop {
            let (n, _) = tablet
                .recv_from(&mut buf)
                .expect("a message from the runner");
            let (_, p) = rosc::decoder::decode_udp(&buf[..n]).unwrap();
            if let Some(m) = messages(p).into_iter().find(|m| m.addr == addr) {
                return m;
            }
        }
    }

    /// Each answer is kept before it is acknowledged; one whose keeping fails is refused with
    /// the reason and asked again, and the next try is kept and acknowledged.
    #[test]
    fn an_answer_is_on_disk_before_its_ack_and_a_failed_write_is_refused_and_asked_again() {
        let (tablet, mut runner) = pair();
        let runner_addr = runner.socket.local_addr().unwrap();
        let tries = Arc::new(AtomicUsize::new(0));
        let kept = Arc::new(AtomicUsize::new(0));
        let (t2, k2) = (tries.clone(), kept.clone());
        let session = std::thread::spawn(move || {
            let mut store = |c: &String| {
                // The first try finds the disk full.
                if t2.fetch_add(1, Ordering::SeqCst) == 0 {
                    anyhow::bail!("No space left on device");
                }
                assert_eq!(c, "shaped");
                // A slow disk: an ack sent before the answer is kept would come first.
                std::thread::sleep(Duration::from_millis(100));
                k2.fetch_add(1, Ordering::SeqCst);
                Ok(())
            };
            runner.choice(&["shaped", "unshaped"], &mut store).unwrap();
            let mut comment = |c: &String| {
                assert_eq!(c, "smooth");
                std::thread::sleep(Duration::from_millis(100));
                k2.fetch_add(1, Ordering::SeqCst);
                Ok(())
            };
            runner.comment(&mut comment).unwrap();
            runner.refused
        });
        let send = |addr: &str, s: &str| {
            let m = OscMessage {
                addr: addr.into(),
                args: vec![OscType::String(s.into())],
            };
            let b = rosc::encoder::encode(&rosc::OscPacket::Message(m)).unwrap();
            tablet.send_to(&b, runner_addr).unwrap();
        };
        expect(&tablet, "/study/ask/choice");
        send("/study/choice", "shaped");
        let refused = expect(&tablet, "/study/refused");
        let why = format!("{:?}", refused.args);
        assert!(
            why.contains("not saved") && why.contains("No space left"),
            "{why}"
        );
        assert_eq!(kept.load(Ordering::SeqCst), 0, "refused, not kept");
        send("/study/choice", "shaped");
        expect(&tablet, "/study/ack/choice");
        assert_eq!(kept.load(Ordering::SeqCst), 1, "kept before the ack");
        expect(&tablet, "/study/ask/comment");
        send("/study/comment", "smooth");
        expect(&tablet, "/study/ack/comment");
        assert_eq!(kept.load(Ordering::SeqCst), 2, "kept before the ack");
        assert_eq!(session.join().unwrap(), 1);
        assert_eq!(tries.load(Ordering::SeqCst), 2);
    }

    /// The tablet's next message from the runner, whatever it is.
    fn next(tablet: &UdpSocket) -> OscMessage {
        let mut buf = [0u8; 4096];
        let (n, _) = tablet
            .recv_from(&mut buf)
            .expect("a message from the runner");
        let (_, p) = rosc::decoder::decode_udp(&buf[..n]).unwrap();
        messages(p).remove(0)
    }

    fn send(from: &UdpSocket, to: SocketAddr, addr: &str, args: Vec<OscType>) {
        send_to(from, to, addr, args).unwrap();
    }

    fn s(v: &str) -> OscType {
        OscType::String(v.into())
    }

    /// A block's ratings on the tablet, message by message: the block and each item asked (with
    /// its question and scale); each malformed answer refused with the address and the reason;
    /// a datagram from another host ignored; each good answer kept, then acknowledged with its
    /// item and value; what is still missing asked again after [`ASK_AGAIN`], and only that.
    #[test]
    fn a_blocks_ratings_are_asked_refused_kept_acknowledged_and_asked_again() {
        let (tablet, mut runner) = pair();
        let to = runner.socket.local_addr().unwrap();
        let kept = Arc::new(std::sync::Mutex::new(Vec::new()));
        let k2 = kept.clone();
        let item = |name: &str, question: &str| Item {
            name: name.into(),
            question: question.into(),
            min: 1,
            max: 5,
        };
        let session = std::thread::spawn(move || {
            let items = [
                item("comfort", "How comfortable?"),
                item("weight", "Its weight?"),
            ];
            let asked: Vec<&Item> = items.iter().collect();
            let mut store = |i: &Item, v: i64| {
                // A slow disk: an ack sent before the answer is kept would come first.
                std::thread::sleep(Duration::from_millis(100));
                k2.lock().unwrap().push((i.name.clone(), v));
                Ok(())
            };
            let context = vec![s("p1"), OscType::Int(2), s("shaped")];
            runner.ratings(context, &asked, &mut store).unwrap();
            runner.refused
        });
        let block = next(&tablet);
        assert_eq!(block.addr, "/study/ask/block");
        assert_eq!(block.args, [s("p1"), OscType::Int(2), s("shaped")]);
        for (name, question) in [("comfort", "How comfortable?"), ("weight", "Its weight?")] {
            let ask = next(&tablet);
            assert_eq!(ask.addr, "/study/ask");
            let scale = [OscType::Int(1), OscType::Int(5)];
            assert_eq!(ask.args, [&[s(name), s(question)][..], &scale].concat());
        }
        // Another host's datagram is not even refused.
        let stranger = UdpSocket::bind("127.0.0.2:0").unwrap();
        send(
            &stranger,
            to,
            "/study/rating",
            vec![s("comfort"), OscType::Int(1)],
        );
        for (addr, args, why) in [
            (
                "/study/rating",
                vec![s("comfort"), s("four")],
                "value must be an integer (i), got String(\"four\")",
            ),
            (
                "/study/rating",
                vec![s("comfort")],
                "expects s i (item, value), got 1 argument(s)",
            ),
            (
                "/study/rating",
                vec![s("comfort"), OscType::Int(9)],
                "9 is outside comfort's scale 1-5",
            ),
            (
                "/study/rating",
                vec![s("smell"), OscType::Int(3)],
                "item \"smell\" is not asked now: rate comfort, weight",
            ),
            (
                "/study/choice",
                vec![s("shaped")],
                "/study/choice is not asked now",
            ),
        ] {
            send(&tablet, to, addr, args);
            let refused = next(&tablet);
            assert_eq!(refused.addr, "/study/refused");
            assert_eq!(refused.args, [s(addr), s(why)]);
        }
        assert!(kept.lock().unwrap().is_empty(), "nothing kept yet");
        // An integral float is an integer (tablet apps send either).
        send(
            &tablet,
            to,
            "/study/rating",
            vec![s("comfort"), OscType::Float(4.0)],
        );
        let ack = next(&tablet);
        assert_eq!(
            (ack.addr.as_str(), &ack.args[..]),
            ("/study/ack", &[s("comfort"), OscType::Int(4)][..])
        );
        assert_eq!(*kept.lock().unwrap(), [("comfort".to_string(), 4)]);
        // Weight not answered: asked again, alone, after ASK_AGAIN.
        let before = Instant::now();
        let block = next(&tablet);
        assert!(before.elapsed() >= ASK_AGAIN - Duration::from_millis(500));
        assert_eq!(block.addr, "/study/ask/block");
        let ask = next(&tablet);
        assert_eq!(ask.args[0], s("weight"));
        send(
            &tablet,
            to,
            "/study/rating",
            vec![s("weight"), OscType::Int(2)],
        );
        let ack = next(&tablet);
        assert_eq!(ack.args, [s("weight"), OscType::Int(2)]);
        assert_eq!(session.join().unwrap(), 5);
        assert_eq!(kept.lock().unwrap().len(), 2);
    }

    /// The forced choice lists the options, refuses one that is not among them and acknowledges
    /// the chosen one by name.
    #[test]
    fn the_choice_lists_its_options_and_acknowledges_the_one_chosen() {
        let (tablet, mut runner) = pair();
        let to = runner.socket.local_addr().unwrap();
        let session = std::thread::spawn(move || {
            runner
                .choice(&["shaped", "unshaped"], &mut |_: &String| Ok(()))
                .unwrap();
        });
        let ask = next(&tablet);
        assert_eq!(ask.addr, "/study/ask/choice");
        assert_eq!(ask.args, [s("shaped"), s("unshaped")]);
        send(&tablet, to, "/study/choice", vec![s("stationary")]);
        let refused = next(&tablet);
        assert_eq!(
            refused.args,
            [
                s("/study/choice"),
                s("\"stationary\" is not one of shaped, unshaped")
            ]
        );
        send(&tablet, to, "/study/choice", vec![s("unshaped")]);
        let ack = next(&tablet);
        assert_eq!(ack.addr, "/study/ack/choice");
        assert_eq!(ack.args, [s("unshaped")]);
        session.join().unwrap();
    }
}
