//! The rating page of `study run --web ADDR`: the session's questions in any tablet's browser,
//! served by the runner itself (HTTP/1 with `axum` on a tokio thread of its own; one page of
//! HTML and script, no build step).
//!
//! The page asks what the runner asks now (`GET /state`: the block and the items still
//! missing, the choice, the comment, or "wait") and posts each answer (`POST /answer`). The
//! runner checks it by the rules the OSC tablet has, keeps it on disk, and only then answers the
//! post: an answer the page shows as saved is on disk. An answer out of the item's scale, not
//! asked now, or that could not be kept is refused with the reason, which the page shows. Hosts
//! outside the allowed ones get 403 and are named once on stderr.

use std::net::{IpAddr, SocketAddr};
use std::sync::{mpsc, Arc, Mutex};
use std::time::Duration;

use anyhow::Context;
use axum::extract::{ConnectInfo, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use serde::{Deserialize, Serialize};
use thirdarm_daemon::config::{ForeignHosts, IpRange};
use thirdarm_daemon::server_thread::ServerThread;
use thirdarm_study::protocol::Item;
use tokio::sync::oneshot;

use super::answers::{rating, Store};

/// The page: HTML, style and script in one file.
const PAGE: &str = include_str!("web.html");

/// How long a post waits for the runner's verdict before the page is told to try again (the
/// runner answers at once unless the disk hangs).
const VERDICT_WITHIN: Duration = Duration::from_secs(20);

/// One item as the page shows it.
#[derive(Debug, Clone, Serialize)]
struct AskedItem {
    name: String,
    question: String,
    min: i64,
    max: i64,
}

/// What the page shows now.
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
enum Asked {
    /// Nothing to answer: the arm moves, or the session has not come to a question yet.
    Wait { message: String },
    /// The items of a block still missing, and those answered.
    Ratings {
        subject: String,
        block: u32,
        condition: String,
        items: Vec<AskedItem>,
        answered: Vec<(String, i64)>,
    },
    /// The forced choice.
    Choice { options: Vec<String> },
    /// The free comment.
    Comment,
    /// The session is over.
    Done,
}

/// What the page posts.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
enum Answer {
    Rating {
        item: String,
        value: serde_json::Value,
    },
    Choice {
        condition: String,
    },
    Comment {
        text: String,
    },
}

/// The page's state: what is asked, with a number that changes with it.
#[derive(Debug)]
struct Shown {
    seq: u64,
    asked: Asked,
}

/// An answer on its way to the runner, with where its verdict goes.
struct Posted {
    answer: Answer,
    verdict: oneshot::Sender<Result<String, String>>,
}

/// What the HTTP side shares.
struct Server {
    shown: Mutex<Shown>,
    posted: mpsc::Sender<Posted>,
    allow: Vec<IpRange>,
    foreign: Mutex<ForeignHosts>,
}

/// The rating page, served while the session runs.
pub struct WebPage {
    server: Arc<Server>,
    posted: mpsc::Receiver<Posted>,
    /// Answers refused so far.
    pub refused: usize,
    addr: SocketAddr,
    /// Stops the server when the page goes.
    _thread: ServerThread,
}

impl WebPage {
    /// Serve the page on `listen` to the hosts of `allow`. Binding errors are returned here.
    pub fn bind(listen: SocketAddr, allow: Vec<IpRange>) -> anyhow::Result<WebPage> {
        let socket = std::net::TcpListener::bind(listen)
            .with_context(|| format!("serving the rating page on {listen}"))?;
        socket.set_nonblocking(true)?;
        let addr = socket.local_addr()?;
        let (tx, posted) = mpsc::channel();
        let server = Arc::new(Server {
            shown: Mutex::new(Shown {
                seq: 0,
                asked: Asked::Wait {
                    message: "The session is starting.".into(),
                },
            }),
            posted: tx,
            allow,
            foreign: Mutex::new(ForeignHosts::default()),
        });
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()?;
        let app = Router::new()
            .route("/", get(page))
            .route("/state", get(state))
            .route("/answer", axum::routing::post(answer))
            .layer(axum::middleware::from_fn_with_state(server.clone(), admit))
            .with_state(server.clone());
        let thread = ServerThread::spawn("study-web", runtime, move |stopped| async move {
            let Ok(listener) = tokio::net::TcpListener::from_std(socket) else {
                eprintln!("the rating page's socket could not be used");
                return;
            };
            let service = app.into_make_service_with_connect_info::<SocketAddr>();
            let _ = axum::serve(listener, service)
                .with_graceful_shutdown(async {
                    let _ = stopped.await;
                })
                .await;
        })?;
        Ok(WebPage {
            server,
            posted,
            refused: 0,
            addr,
            _thread: thread,
        })
    }

    /// Where the page is served (the port chosen when `listen` asked for 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    fn show(&self, asked: Asked) {
        let mut s = self.server.shown.lock().unwrap_or_else(|e| e.into_inner());
        s.seq += 1;
        s.asked = asked;
    }

    /// Show what `state` asks and take posted answers until `take` has all it asked for. `take`
    /// returns the verdict (the words the page shows, or the reason it is refused) and whether
    /// everything asked is answered.
    fn wait<S>(
        &mut self,
        state: &mut S,
        ask: impl Fn(&S) -> Asked,
        mut take: impl FnMut(&mut S, &Answer) -> (Result<String, String>, bool),
    ) -> anyhow::Result<()> {
        // Posts made while nothing was asked, or about the question before, are not answers
        // to this one.
        while let Ok(stale) = self.posted.try_recv() {
            let _ = stale
                .verdict
                .send(Err("the question changed: please answer again".into()));
        }
        self.show(ask(state));
        loop {
            let p = self
                .posted
                .recv()
                .context("the rating page's server stopped")?;
            let (verdict, done) = take(state, &p.answer);
            if let Err(why) = &verdict {
                self.refused += 1;
                eprintln!("refused an answer from the rating page: {why}");
            }
            if done {
                self.show(Asked::Wait {
                    message: "Thank you. Please wait for the next part.".into(),
                });
            } else if verdict.is_ok() {
                self.show(ask(state));
            }
            let _ = p.verdict.send(verdict);
            if done {
                return Ok(());
            }
        }
    }

    /// Ask `items` of `subject`'s `block` (of `condition`) until each is answered; `store` keeps
    /// each before the page is told it is saved.
    pub fn ratings(
        &mut self,
        (subject, block, condition): (&str, u32, &str),
        items: &[&Item],
        store: &mut dyn FnMut(&Item, i64) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        let mut missing: Vec<&Item> = items.to_vec();
        let mut answered: Vec<(String, i64)> = Vec::new();
        let mut state = (&mut missing, &mut answered);
        let ask =
            |(missing, answered): &(&mut Vec<&Item>, &mut Vec<(String, i64)>)| Asked::Ratings {
                subject: subject.into(),
                block,
                condition: condition.into(),
                items: missing
                    .iter()
                    .map(|i| AskedItem {
                        name: i.name.clone(),
                        question: i.question.clone(),
                        min: i.min,
                        max: i.max,
                    })
                    .collect(),
                answered: answered.to_vec(),
            };
        self.wait(&mut state, ask, |(missing, answered), a| {
            let Answer::Rating { item, value } = a else {
                return (
                    Err(format!("{} is not asked now: rate block {block}", kind(a))),
                    false,
                );
            };
            let Some(at) = missing.iter().position(|i| i.name == *item) else {
                let asked: Vec<&str> = missing.iter().map(|i| i.name.as_str()).collect();
                let why = format!(
                    "item \"{item}\" is not asked now: rate {}",
                    asked.join(", ")
                );
                return (Err(why), false);
            };
            let it = missing[at];
            let typed = match value {
                serde_json::Value::Number(n) => n.to_string(),
                serde_json::Value::String(s) => s.clone(),
                other => return (Err(format!("{other} is not a whole number")), false),
            };
            let v = match rating(it, &typed) {
                Ok(v) => v,
                Err(why) => return (Err(why), false),
            };
            if let Err(e) = store(it, v) {
                return (Err(format!("not saved ({e:#})")), false);
            }
            missing.remove(at);
            answered.push((item.clone(), v));
            (Ok(format!("saved: {item} {v}")), missing.is_empty())
        })
    }

    /// The forced choice among `options`, kept by `store` before the page is told.
    pub fn choice(
        &mut self,
        options: &[&str],
        store: &mut Store<'_, String>,
    ) -> anyhow::Result<()> {
        let ask = |_: &()| Asked::Choice {
            options: options.iter().map(|o| o.to_string()).collect(),
        };
        self.wait(&mut (), ask, |(), a| {
            let Answer::Choice { condition } = a else {
                return (
                    Err(format!("{} is not asked now: choose a condition", kind(a))),
                    false,
                );
            };
            if !options.contains(&condition.as_str()) {
                let why = format!("\"{condition}\" is not one of {}", options.join(", "));
                return (Err(why), false);
            }
            match store(condition) {
                Ok(()) => (Ok(format!("saved: {condition}")), true),
                Err(e) => (Err(format!("not saved ({e:#})")), false),
            }
        })
    }

    /// The free comment (may be empty), kept by `store` before the page is told.
    pub fn comment(&mut self, store: &mut Store<'_, String>) -> anyhow::Result<()> {
        self.wait(
            &mut (),
            |_| Asked::Comment,
            |(), a| {
                let Answer::Comment { text } = a else {
                    return (
                        Err(format!("{} is not asked now: leave a comment", kind(a))),
                        false,
                    );
                };
                match store(text) {
                    Ok(()) => (Ok("saved: your comment".into()), true),
                    Err(e) => (Err(format!("not saved ({e:#})")), false),
                }
            },
        )
    }

    /// The session is over: the page says so.
    pub fn done(&self) {
        self.show(Asked::Done);
    }
}

/// The kind of an answer, as the refusal names it.
fn kind(a: &Answer) -> &'static str {
    match a {
        Answer::Rating { .. } => "a rating",
        Answer::Choice { .. } => "a choice",
        Answer::Comment { .. } => "a comment",
    }
}

/// Every request from a host outside the allowed ones gets 403 (the host named on stderr the
/// first time); the others go on.
async fn admit(
    State(server): State<Arc<Server>>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    request: axum::extract::Request,
    next: axum::middleware::Next,
) -> Response {
    let ip: IpAddr = peer.ip().to_canonical();
    if server.allow.iter().any(|r| r.contains(ip)) {
        return next.run(request).await;
    }
    let seen = server
        .foreign
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .note(ip);
    if seen.is_some() {
        eprintln!("refused the rating page to {ip}: the host is not in --web-allow");
    }
    let text = format!(
        "{ip} may not answer this session: the runner admits only the hosts of --web-allow"
    );
    (StatusCode::FORBIDDEN, text).into_response()
}

async fn page() -> Response {
    (
        [
            (header::CONTENT_TYPE, "text/html; charset=utf-8"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        PAGE,
    )
        .into_response()
}

async fn state(State(server): State<Arc<Server>>) -> Response {
    let body = {
        let s = server.shown.lock().unwrap_or_else(|e| e.into_inner());
        serde_json::json!({ "seq": s.seq, "asked": s.asked })
    };
    json(StatusCode::OK, body)
}

async fn answer(State(server): State<Arc<Server>>, body: axum::body::Bytes) -> Response {
    let idle = matches!(
        server.shown.lock().unwrap_or_else(|e| e.into_inner()).asked,
        Asked::Wait { .. } | Asked::Done
    );
    if idle {
        let why = "nothing is asked now: please wait for the next question";
        return json(StatusCode::CONFLICT, serde_json::json!({ "refused": why }));
    }
    let answer: Answer = match serde_json::from_slice(&body) {
        Ok(a) => a,
        Err(e) => {
            let why = format!("not an answer: {e}");
            return json(
                StatusCode::BAD_REQUEST,
                serde_json::json!({ "refused": why }),
            );
        }
    };
    let (verdict, said) = oneshot::channel();
    let sent = server.posted.send(Posted { answer, verdict });
    if sent.is_err() {
        let why = "the session has ended";
        return json(StatusCode::GONE, serde_json::json!({ "refused": why }));
    }
    match tokio::time::timeout(VERDICT_WITHIN, said).await {
        Ok(Ok(Ok(saved))) => json(StatusCode::OK, serde_json::json!({ "saved": saved })),
        Ok(Ok(Err(why))) => json(
            StatusCode::UNPROCESSABLE_ENTITY,
            serde_json::json!({ "refused": why }),
        ),
        _ => json(
            StatusCode::SERVICE_UNAVAILABLE,
            serde_json::json!({ "refused": "the runner did not answer in time: please answer again" }),
        ),
    }
}

fn json(status: StatusCode, body: serde_json::Value) -> Response {
    (
        status,
        [
            (header::CONTENT_TYPE, "application/json"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        body.to_string(),
    )
        .into_response()
}
