//! `vlia serve` latency: the same inference in-process and over the websocket, with 1
//! and 8 concurrent loopback clients, for `tiny` and `small` (random weights: latency
//! does not depend on them). Prints p50/p99 per request and throughput; the difference
//! between the two p50s at one client is the protocol's overhead.
//!
//!   cargo bench -p experiments --bench serve_latency [-- tiny|small]

use std::time::{Duration, Instant};

use rmpv::Value;
use tokio_tungstenite::tungstenite::{Message, connect};
use vlia_serve::numpy_msgpack::{NdArray, decode, encode};
use vlia_serve::request::parse;
use vlia_serve::{ServeOptions, server, serving};
use vlia_train::{ProgressOutput, RunSetup, TrainedPolicy};

const REQUESTS: usize = 40;

fn config(preset: &str) -> String {
    format!(
        r#"
[run]
name = "serve-bench"
[model]
preset = "{preset}"
horizon = 16
[world]
image_size = 64
human_on_task_clips = 2
human_wild_clips = 2
robot_demos = 2
"#
    )
}

/// An ALOHA observation: a 224x224 CHW head camera (openpi's clients' size), letterboxed
/// by the server to the model's 64x64.
fn request() -> Value {
    let image: Vec<u8> = (0..3 * 224 * 224).map(|i| (i * 7 % 251) as u8).collect();
    let kv = |k: &str, v: Value| (Value::from(k), v);
    Value::Map(vec![
        kv(
            "images",
            Value::Map(vec![kv(
                "cam_high",
                NdArray::from_u8(vec![3, 224, 224], image).to_value(),
            )]),
        ),
        kv("state", NdArray::from_f32(vec![14], &[0.1; 14]).to_value()),
        kv("prompt", Value::from("put the red cube on the plate")),
    ])
}

/// The server's own (infer_ms, server_ms) of a reply.
fn server_ms(frame: &[u8]) -> (f64, f64) {
    let reply = decode(frame).unwrap();
    let timing = reply
        .as_map()
        .and_then(|m| vlia_serve::numpy_msgpack::get(m, "server_timing"))
        .and_then(Value::as_map)
        .unwrap();
    let ms = |k| {
        vlia_serve::numpy_msgpack::get(timing, k)
            .and_then(Value::as_f64)
            .unwrap()
    };
    (ms("infer_ms"), ms("server_ms"))
}

fn percentile(sorted: &[Duration], p: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i].as_secs_f64() * 1e3
}

fn report(what: &str, mut times: Vec<Duration>, wall: Duration) -> f64 {
    times.sort();
    let p50 = percentile(&times, 0.5);
    println!(
        "| {what} | {p50:.2} | {:.2} | {:.1} |",
        percentile(&times, 0.99),
        times.len() as f64 / wall.as_secs_f64()
    );
    p50
}

fn bench(preset: &str) {
    let registry = vlia_embodiments::builtin_registry();
    let config: vlia_train::config::ExperimentConfig = toml::from_str(&config(preset)).unwrap();
    let setup = RunSetup::new(&config, &registry).unwrap();
    let device = burn::prelude::Device::flex();
    let model = setup.init_model(&device).unwrap();
    let world = setup.generate_world(&ProgressOutput::Hidden).unwrap();
    let stats = setup.norm_stats(&mut setup.sources(world)).unwrap();
    let options = ServeOptions::default();
    let frame = encode(&request());
    let trained = TrainedPolicy {
        setup,
        model,
        stats,
        step: 0,
        device,
    };
    let (mut local_policy, local_spec, _) = serving(&trained, &options, preset).unwrap();
    let (policy, spec, info) = serving(&trained, &options, preset).unwrap();
    let running = server::start(policy, spec, info, "127.0.0.1:0").unwrap();
    let addr = running.addr;
    let connect_client = || {
        let (mut ws, _) = connect(format!("ws://{addr}")).unwrap();
        ws.read().unwrap(); // metadata
        ws
    };
    let round_trip = |ws: &mut Socket| -> (Duration, (f64, f64)) {
        let t = Instant::now();
        ws.send(Message::Binary(frame.clone().into())).unwrap();
        match ws.read().unwrap() {
            Message::Binary(b) => (t.elapsed(), server_ms(&b)),
            other => panic!("{other:?}"),
        }
    };

    // One client, alternating with the same work in-process (decode + parse + letterbox +
    // inference), so the machine's drift hits both alike.
    let mut ws = connect_client();
    let (mut local, mut remote, mut inside) = (Vec::new(), Vec::new(), Vec::new());
    let started = Instant::now();
    for _ in 0..REQUESTS {
        let t = Instant::now();
        let observation = parse(&decode(&frame).unwrap(), &local_spec)
            .unwrap()
            .observation;
        local_policy.act(&observation).unwrap();
        local.push(t.elapsed());
        let (time, server) = round_trip(&mut ws);
        remote.push(time);
        inside.push(server);
    }
    let wall = started.elapsed() / 2;
    println!("\n`{preset}`, {REQUESTS} requests per client, 224x224 CHW head camera -> 64x64:\n");
    println!("| path | p50 ms | p99 ms | requests/s |\n|---|---|---|---|");
    let in_process = report("in-process (parse + infer)", local, wall);
    let one_client = report(
        "websocket, 1 client (alternating with the above)",
        remote,
        wall,
    );
    inside.sort_by(|a, b| a.1.total_cmp(&b.1));
    let (infer, total) = inside[inside.len() / 2];
    println!(
        "\nserver side at 1 client, median: {total:.2} ms from frame in to reply encoded, {infer:.2} ms of it queued + inferring"
    );

    let clients = 8;
    let started = Instant::now();
    let times: Vec<Duration> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..clients)
            .map(|_| {
                scope.spawn(|| {
                    let mut ws = connect_client();
                    (0..REQUESTS)
                        .map(|_| round_trip(&mut ws).0)
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap())
            .collect()
    });
    println!("\n| path | p50 ms | p99 ms | requests/s |\n|---|---|---|---|");
    report(
        "websocket, 8 clients (served one at a time)",
        times,
        started.elapsed(),
    );
    println!(
        "\nprotocol overhead at 1 client (websocket p50 - in-process p50): {:.2} ms",
        one_client - in_process
    );
    drop(running);
}

type Socket = tokio_tungstenite::tungstenite::WebSocket<
    tokio_tungstenite::tungstenite::stream::MaybeTlsStream<std::net::TcpStream>,
>;

fn main() {
    let only = std::env::args()
        .skip(1)
        .find(|a| ["tiny", "small"].contains(&a.as_str()));
    for preset in ["tiny", "small"] {
        if only.as_deref().is_none_or(|o| o == preset) {
            bench(preset);
        }
    }
}
