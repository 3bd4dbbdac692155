//! The websocket server: openpi's protocol on a tokio runtime, one inference thread.
//!
//! Each connection gets the metadata frame, then answers one reply per request frame.
//! A bad request gets its reason as a text frame and a close with code 1011 (openpi's
//! server does the same), a frame over [`MAX_REQUEST_BYTES`] the same with 1009; the
//! other connections go on. Plain HTTP gets an HTTP answer: 200 on `GET /healthz`, 426
//! or 400 with the reason otherwise. Inference runs on one thread
//! that owns the model, so concurrent clients are served one request at a time in
//! arrival order, each with its own answer.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Instant;

use futures_util::{SinkExt, StreamExt};
use rmpv::Value;
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{mpsc, oneshot};
use tokio_tungstenite::tungstenite::protocol::CloseFrame;
use tokio_tungstenite::tungstenite::protocol::WebSocketConfig;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
use tokio_tungstenite::tungstenite::{Error as WsError, Message};
use vlia_core::Observation;
use vlia_heads::policy::{PolicyAnswer, VliaPolicy};

use super::numpy_msgpack::{NdArray, decode, encode};
use super::request::{Request, ServeSpec, parse};
use vlia_train::error::{Result, RunError};

/// The largest request frame (and message) a client may send: four 1080p cameras fit
/// with room to spare (4 x 1920 x 1080 x 3 bytes = 24.9 MB).
pub const MAX_REQUEST_BYTES: usize = 64 << 20;

/// What the server tells each client on connect (besides the spec).
#[derive(Clone, Debug)]
pub struct ServeInfo {
    pub horizon: usize,
    pub cot: bool,
    /// Intention tokens per answer (0 = the model predicts none).
    pub intention_tokens: usize,
    pub checkpoint: String,
    /// Seed of the flow noise, restarted for every request.
    pub seed: u64,
}

struct Job {
    observation: Observation,
    reply: oneshot::Sender<std::result::Result<PolicyAnswer, String>>,
}

struct Shared {
    spec: ServeSpec,
    metadata: Vec<u8>,
    jobs: mpsc::Sender<Job>,
}

/// A running server; dropping it stops it.
pub struct RunningServer {
    pub addr: SocketAddr,
    shutdown: Option<oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl RunningServer {
    /// Blocks until the server stops (it only stops when dropped, or on a fatal error).
    pub fn wait(mut self) {
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for RunningServer {
    fn drop(&mut self) {
        if let Some(s) = self.shutdown.take() {
            let _ = s.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Binds `addr` (port 0 = any free port) and serves `policy`.
pub fn start(
    policy: VliaPolicy,
    spec: ServeSpec,
    info: ServeInfo,
    addr: &str,
) -> Result<RunningServer> {
    let listener = std::net::TcpListener::bind(addr)
        .map_err(|e| RunError::Invalid(format!("cannot listen on {addr}: {e}")))?;
    listener
        .set_nonblocking(true)
        .map_err(|e| RunError::Invalid(format!("{addr}: {e}")))?;
    let local = listener
        .local_addr()
        .map_err(|e| RunError::Invalid(format!("{addr}: {e}")))?;
    let (jobs, queue) = mpsc::channel::<Job>(64);
    let seed = info.seed;
    std::thread::Builder::new()
        .name("vlia-infer".into())
        .spawn(move || infer_loop(policy, seed, queue))
        .map_err(|e| RunError::Invalid(format!("inference thread: {e}")))?;
    let shared = Arc::new(Shared {
        metadata: encode(&metadata(&spec, &info)),
        spec,
        jobs,
    });
    let (shutdown, stop) = oneshot::channel();
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .thread_name("vlia-serve")
        .enable_all()
        .build()
        .map_err(|e| RunError::Invalid(format!("tokio runtime: {e}")))?;
    let thread = std::thread::Builder::new()
        .name("vlia-accept".into())
        .spawn(move || {
            runtime.block_on(async move {
                let listener = match TcpListener::from_std(listener) {
                    Ok(l) => l,
                    Err(e) => {
                        eprintln!("vlia serve: {e}");
                        return;
                    }
                };
                tokio::select! {
                    _ = accept_loop(listener, shared) => {}
                    _ = stop => {}
                }
            });
        })
        .map_err(|e| RunError::Invalid(format!("server thread: {e}")))?;
    Ok(RunningServer {
        addr: local,
        shutdown: Some(shutdown),
        thread: Some(thread),
    })
}

fn infer_loop(mut policy: VliaPolicy, seed: u64, mut queue: mpsc::Receiver<Job>) {
    while let Some(job) = queue.blocking_recv() {
        // The same flow noise for every request: an observation gets the same answer
        // whenever and from whichever client it comes.
        policy.reseed(seed);
        // A panic inside the model answers that request with an error instead of taking
        // the server down (the policy holds no state a panic could leave half-written
        // besides its noise generator).
        let answer = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            policy.act(&job.observation)
        }))
        .map_err(|panic| {
            let what = panic
                .downcast_ref::<String>()
                .map(String::as_str)
                .or_else(|| panic.downcast_ref::<&str>().copied())
                .unwrap_or("no message");
            format!("inference panicked: {what}")
        })
        .and_then(|answer| answer.map_err(|e| e.to_string()));
        // The client may have gone; its answer is then dropped.
        let _ = job.reply.send(answer);
    }
}

async fn accept_loop(listener: TcpListener, shared: Arc<Shared>) {
    loop {
        match listener.accept().await {
            Ok((stream, _)) => {
                let shared = shared.clone();
                tokio::spawn(async move {
                    let _ = connection(stream, shared).await;
                });
            }
            Err(e) => eprintln!("vlia serve: accept failed: {e}"),
        }
    }
}

/// Writes a plain-text HTTP answer and closes the stream (best effort: the client may
/// already be gone).
async fn write_plain_answer(stream: &mut TcpStream, status: &str, body: &str) {
    use tokio::io::AsyncWriteExt;
    let answer = format!(
        "HTTP/1.1 {status}\r\nContent-Type: text/plain\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}\n",
        body.len() + 1
    );
    let _ = stream.write_all(answer.as_bytes()).await;
    let _ = stream.shutdown().await;
}

/// Answers plain HTTP itself (true): `GET /healthz` with 200 OK, any other request that
/// is not a well-formed websocket upgrade with 426 or 400 and the reason; or leaves the
/// stream untouched for the websocket handshake (false). tungstenite answers neither
/// (it refuses to send a success response to a request that is not an upgrade, and
/// closes a bad handshake without a response), so the request head is peeked here and
/// parsed by `httparse`.
async fn answer_plain_http(stream: &mut TcpStream) -> bool {
    let mut buf = [0u8; 4096];
    let mut seen = 0;
    for _ in 0..50 {
        let Ok(n) = stream.peek(&mut buf).await else {
            return false;
        };
        if n == 0 || n == seen {
            // Nothing new yet: give the client a moment to send the rest of its head.
            tokio::time::sleep(std::time::Duration::from_millis(2)).await;
        }
        seen = n;
        let mut headers = [httparse::EMPTY_HEADER; 32];
        let mut request = httparse::Request::new(&mut headers);
        match request.parse(&buf[..n]) {
            Ok(httparse::Status::Complete(_)) => {
                let Some((status, body)) = plain_http_answer(&request) else {
                    return false;
                };
                write_plain_answer(stream, status, &body).await;
                return true;
            }
            Ok(httparse::Status::Partial) if n < buf.len() => continue,
            Ok(httparse::Status::Partial) => return false,
            Err(e) => {
                let body = format!(
                    "vlia serve: not an HTTP request ({e}); this is a websocket policy server (openpi's protocol)"
                );
                write_plain_answer(stream, "400 Bad Request", &body).await;
                return true;
            }
        }
    }
    false
}

/// The status line and body for a request head that is not a websocket handshake the
/// server can accept; `None` for one it can.
fn plain_http_answer(request: &httparse::Request) -> Option<(&'static str, String)> {
    let header = |name: &str| {
        request
            .headers
            .iter()
            .find(|h| h.name.eq_ignore_ascii_case(name))
            .map(|h| String::from_utf8_lossy(h.value).trim().to_ascii_lowercase())
    };
    let upgrade = header("upgrade");
    if upgrade.is_none() {
        if request.path == Some("/healthz") {
            return Some(("200 OK", "OK".into()));
        }
        return Some((
            "426 Upgrade Required",
            "vlia serve: this is a websocket policy server (openpi's protocol): connect with a websocket client such as openpi-client's WebsocketClientPolicy; GET /healthz answers 200 while it is up".into(),
        ));
    }
    let problem = if request.method != Some("GET") {
        Some(format!(
            "a websocket handshake is a GET request, not {}",
            request.method.unwrap_or("?")
        ))
    } else if upgrade.as_deref() != Some("websocket") {
        Some("the `Upgrade` header must be `websocket`".into())
    } else if !header("connection").is_some_and(|c| c.split(',').any(|t| t.trim() == "upgrade")) {
        Some("the `Connection` header must include `Upgrade`".into())
    } else if header("sec-websocket-key").is_none() {
        Some("the `Sec-WebSocket-Key` header is missing".into())
    } else if header("sec-websocket-version").as_deref() != Some("13") {
        Some("`Sec-WebSocket-Version` must be 13".into())
    } else {
        None
    };
    problem.map(|p| {
        (
            "400 Bad Request",
            format!("vlia serve: bad websocket handshake: {p}"),
        )
    })
}

async fn connection(mut stream: TcpStream, shared: Arc<Shared>) -> std::result::Result<(), ()> {
    let _ = stream.set_nodelay(true);
    if answer_plain_http(&mut stream).await {
        return Ok(());
    }
    let config = WebSocketConfig::default()
        .max_message_size(Some(MAX_REQUEST_BYTES))
        .max_frame_size(Some(MAX_REQUEST_BYTES));
    let ws = tokio_tungstenite::accept_async_with_config(stream, Some(config))
        .await
        .map_err(|_| ())?;
    let (mut tx, mut rx) = ws.split();
    tx.send(Message::Binary(shared.metadata.clone().into()))
        .await
        .map_err(|_| ())?;
    let mut prev_total_ms: Option<f64> = None;
    while let Some(message) = rx.next().await {
        let started = Instant::now();
        let frame = match message {
            Ok(Message::Binary(b)) => b,
            Ok(Message::Text(_)) => {
                return refuse(
                    &mut tx,
                    CloseCode::Error,
                    "requests must be binary msgpack frames, got text".into(),
                )
                .await;
            }
            Err(WsError::Capacity(e)) => {
                return refuse(
                    &mut tx,
                    CloseCode::Size,
                    format!(
                        "the request is larger than the server's limit of {} MiB per frame ({e})",
                        MAX_REQUEST_BYTES >> 20
                    ),
                )
                .await;
            }
            Ok(Message::Close(_)) | Err(_) => return Ok(()),
            Ok(_) => continue,
        };
        match answer(&frame, &shared, prev_total_ms, started).await {
            Ok(reply) => tx
                .send(Message::Binary(reply.into()))
                .await
                .map_err(|_| ())?,
            Err(reason) => return refuse(&mut tx, CloseCode::Error, reason).await,
        }
        prev_total_ms = Some(started.elapsed().as_secs_f64() * 1e3);
    }
    Ok(())
}

/// openpi's error behaviour: the reason as a text frame, then close with `code` (1011
/// for a bad request, 1009 for one too large).
async fn refuse<S>(tx: &mut S, code: CloseCode, reason: String) -> std::result::Result<(), ()>
where
    S: SinkExt<Message> + Unpin,
{
    let _ = tx
        .send(Message::Text(format!("vlia serve: {reason}").into()))
        .await;
    let _ = tx
        .send(Message::Close(Some(CloseFrame {
            code,
            reason: "bad request; the reason is in the previous frame".into(),
        })))
        .await;
    Err(())
}

async fn answer(
    frame: &[u8],
    shared: &Shared,
    prev_total_ms: Option<f64>,
    started: Instant,
) -> std::result::Result<Vec<u8>, String> {
    let request = parse(&decode(frame)?, &shared.spec)?;
    let steered = request.observation.intention.is_some();
    let (reply, answer) = oneshot::channel();
    let Request { observation } = request;
    let infer_started = Instant::now();
    shared
        .jobs
        .send(Job { observation, reply })
        .await
        .map_err(|_| "the inference thread has stopped".to_string())?;
    let answer = answer
        .await
        .map_err(|_| "the inference thread has stopped".to_string())??;
    let infer_ms = infer_started.elapsed().as_secs_f64() * 1e3;

    let actions = &answer.output.actions;
    // A finite input far outside the training data (a state of 1e38) can overflow the
    // model: such actions are refused, never sent to a robot.
    for (t, step) in actions.iter().enumerate() {
        if let Some(d) = step.iter().position(|v| !v.is_finite()) {
            return Err(format!(
                "the model's action {t} holds {} at dimension {d}: the request's state or images are likely far outside what the model was trained on; nothing was sent",
                step[d]
            ));
        }
    }
    let dims = actions.first().map_or(0, Vec::len);
    let flat: Vec<f32> = actions.iter().flatten().copied().collect();
    let mut reply = vec![
        (
            Value::from("actions"),
            NdArray::from_f32(vec![actions.len(), dims], &flat).to_value(),
        ),
        (
            Value::from("gaze"),
            match answer.output.gaze {
                Some(p) => {
                    let tokens: Vec<i32> =
                        answer.intention_tokens.iter().map(|&t| t as i32).collect();
                    Value::Map(vec![
                        (
                            Value::from("point"),
                            NdArray::from_f32(vec![2], &[p.x, p.y]).to_value(),
                        ),
                        (
                            Value::from("tokens"),
                            NdArray::from_i32(vec![tokens.len()], &tokens).to_value(),
                        ),
                        (Value::from("given"), Value::from(steered)),
                    ])
                }
                None => Value::Nil,
            },
        ),
    ];
    let mut timing = vec![(Value::from("infer_ms"), Value::from(infer_ms))];
    if let Some(prev) = prev_total_ms {
        timing.push((Value::from("prev_total_ms"), Value::from(prev)));
    }
    timing.push((
        Value::from("server_ms"),
        Value::from(started.elapsed().as_secs_f64() * 1e3),
    ));
    reply.push((Value::from("server_timing"), Value::Map(timing)));
    Ok(encode(&Value::Map(reply)))
}

fn metadata(spec: &ServeSpec, info: &ServeInfo) -> Value {
    let embodiments = spec
        .embodiments
        .iter()
        .map(|e| {
            Value::Map(vec![
                (Value::from("name"), Value::from(e.name.as_str())),
                (Value::from("state_dim"), Value::from(e.state_dim as u64)),
                (Value::from("action_dim"), Value::from(e.action_dim as u64)),
            ])
        })
        .collect();
    Value::Map(vec![
        (Value::from("server"), Value::from("vlia serve")),
        (Value::from("embodiments"), Value::Array(embodiments)),
        (
            Value::from("default_embodiment"),
            Value::from(spec.default_embodiment.as_str()),
        ),
        (
            Value::from("action_horizon"),
            Value::from(info.horizon as u64),
        ),
        (
            Value::from("image_keys"),
            Value::Array(
                std::iter::once(&spec.image_key)
                    .chain(&spec.views)
                    .map(|key| Value::from(key.as_str()))
                    .collect(),
            ),
        ),
        (
            Value::from("image_size"),
            Value::Array(vec![
                Value::from(u64::from(spec.image_size.height)),
                Value::from(u64::from(spec.image_size.width)),
            ]),
        ),
        (Value::from("cot"), Value::from(info.cot)),
        (
            Value::from("intention_tokens"),
            Value::from(info.intention_tokens as u64),
        ),
        (
            Value::from("checkpoint"),
            Value::from(info.checkpoint.as_str()),
        ),
    ])
}
