//! The websocket server: openpi's protocol on a tokio runtime, one inference thread.
//!
//! Each connection gets the metadata frame, then answers one reply per request frame.
//! A bad request gets its reason as a text frame and a close with code 1011 (openpi's
//! server does the same); the other connections go on. Inference runs on one thread
//! that owns the model, so concurrent clients are served one request at a time in
//! arrival order, each with its own answer.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Instant;

use futures_util::{SinkExt, StreamExt};
use rmpv::Value;
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{mpsc, oneshot};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::protocol::CloseFrame;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
use vlia_core::Observation;
use vlia_heads::policy::{PolicyAnswer, VliaPolicy};

use super::numpy_msgpack::{NdArray, decode, encode};
use super::request::{Request, ServeSpec, parse};
use vlia_train::error::{Result, RunError};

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

/// Answers `GET /healthz` with 200 OK (true), or leaves the stream untouched for the
/// websocket handshake. tungstenite refuses to send a success response to a request
/// that is not an upgrade, so the request head is peeked here and parsed by `httparse`.
async fn answer_health_check(stream: &mut TcpStream) -> bool {
    use tokio::io::AsyncWriteExt;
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
                let upgrade = request
                    .headers
                    .iter()
                    .any(|h| h.name.eq_ignore_ascii_case("upgrade"));
                if request.path == Some("/healthz") && !upgrade {
                    let _ = stream
                        .write_all(
                            b"HTTP/1.1 200 OK\r\nContent-Type: text/plain\r\nContent-Length: 3\r\nConnection: close\r\n\r\nOK\n",
                        )
                        .await;
                    let _ = stream.shutdown().await;
                    return true;
                }
                return false;
            }
            Ok(httparse::Status::Partial) if n < buf.len() => continue,
            _ => return false,
        }
    }
    false
}

async fn connection(mut stream: TcpStream, shared: Arc<Shared>) -> std::result::Result<(), ()> {
    let _ = stream.set_nodelay(true);
    if answer_health_check(&mut stream).await {
        return Ok(());
    }
    let ws = tokio_tungstenite::accept_async(stream)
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
                    "requests must be binary msgpack frames, got text".into(),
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
            Err(reason) => return refuse(&mut tx, reason).await,
        }
        prev_total_ms = Some(started.elapsed().as_secs_f64() * 1e3);
    }
    Ok(())
}

/// openpi's error behaviour: the reason as a text frame, then close with 1011.
async fn refuse<S>(tx: &mut S, reason: String) -> std::result::Result<(), ()>
where
    S: SinkExt<Message> + Unpin,
{
    let _ = tx
        .send(Message::Text(format!("vlia serve: {reason}").into()))
        .await;
    let _ = tx
        .send(Message::Close(Some(CloseFrame {
            code: CloseCode::Error,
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
