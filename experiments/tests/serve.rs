//! `vlia serve`: openpi's websocket protocol, tested with a Rust websocket client (every
//! rule of the protocol and each bad-input class) and with PyPI's real `openpi-client`
//! against the `vlia serve` binary.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};

mod common;
use std::sync::OnceLock;

use rmpv::Value;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
use tokio_tungstenite::tungstenite::{Message, connect};
use vlia_serve::numpy_msgpack::{NdArray, decode, encode, get};
use vlia_serve::server::{RunningServer, start};
use vlia_serve::{ServeOptions, open};

const MICRO_MODEL_SIZE: &str = include_str!("fixtures/micro_model_size.toml");
const HORIZON: usize = 8;
const ALOHA_STATE: usize = 14;

/// A micro checkpoint trained by the binary, once per test process (its folder lives in
/// the static, so it outlasts every test and is left behind).
fn checkpoint() -> &'static Path {
    static CHECKPOINT: OnceLock<(common::ScratchDir, PathBuf)> = OnceLock::new();
    let (_, checkpoint) = CHECKPOINT.get_or_init(|| {
        let dir = common::fresh_dir("serve");
        common::train(
            &dir,
            "serve",
            &format!(
                r#"
[run]
name = "serve"
output_dir = "{}"
[model]
preset = "tiny"
horizon = {HORIZON}
[model.size]
{MICRO_MODEL_SIZE}
[train]
pretrain_steps = 4
steps = 4
batch_size = 4
warmup_steps = 1
checkpoint_every = 4
[world]
image_size = 32
human_on_task_clips = 2
human_wild_clips = 2
robot_demos = 2
"#,
                dir.display()
            ),
        );
        let checkpoint = dir.join("serve/checkpoints/step_0000008.safetensors");
        (dir, checkpoint)
    });
    checkpoint
}

fn server() -> RunningServer {
    let registry = vlia_embodiments::builtin_registry();
    let device = burn::prelude::Device::flex();
    let (policy, spec, info) = open(
        &registry,
        checkpoint(),
        None,
        &device,
        &ServeOptions::default(),
    )
    .unwrap();
    start(policy, spec, info, "127.0.0.1:0").unwrap()
}

type Socket = tokio_tungstenite::tungstenite::WebSocket<
    tokio_tungstenite::tungstenite::stream::MaybeTlsStream<TcpStream>,
>;

/// Connects and returns the socket with the metadata frame.
fn client(server: &RunningServer) -> (Socket, Value) {
    let (mut ws, _) = connect(format!("ws://{}", server.addr)).unwrap();
    let metadata = match ws.read().unwrap() {
        Message::Binary(b) => decode(&b).unwrap(),
        other => panic!("expected the metadata frame, got {other:?}"),
    };
    (ws, metadata)
}

fn map(entries: Vec<(&str, Value)>) -> Value {
    Value::Map(
        entries
            .into_iter()
            .map(|(k, v)| (Value::from(k), v))
            .collect(),
    )
}

/// An ALOHA observation as openpi's ALOHA clients send it: CHW uint8 cameras.
fn aloha_observation(width: usize, height: usize) -> Vec<(&'static str, Value)> {
    let image: Vec<u8> = (0..3 * width * height)
        .map(|i| (i * 7 % 251) as u8)
        .collect();
    let camera = |data: Vec<u8>| NdArray::from_u8(vec![3, height, width], data).to_value();
    vec![
        (
            "images",
            map(vec![
                ("cam_high", camera(image.clone())),
                ("cam_left_wrist", camera(image)),
            ]),
        ),
        (
            "state",
            NdArray::from_f32(vec![ALOHA_STATE], &[0.1; ALOHA_STATE]).to_value(),
        ),
        ("prompt", Value::from("put the red cube on the plate")),
    ]
}

fn ask(ws: &mut Socket, request: &Value) -> Value {
    ws.send(Message::Binary(encode(request).into())).unwrap();
    match ws.read().unwrap() {
        Message::Binary(b) => decode(&b).unwrap(),
        other => panic!("expected a reply, got {other:?}"),
    }
}

fn field<'a>(value: &'a Value, name: &str) -> &'a Value {
    match value {
        Value::Map(m) => get(m, name).unwrap_or_else(|| panic!("no `{name}` in {value}")),
        _ => panic!("{value} is not a map"),
    }
}

fn array(value: &Value) -> NdArray {
    NdArray::from_value(value).unwrap().unwrap()
}

#[test]
fn metadata_then_native_actions_and_gaze_in_the_requests_pixels() {
    let server = server();
    let (mut ws, metadata) = client(&server);
    assert_eq!(
        field(&metadata, "action_horizon").as_u64(),
        Some(HORIZON as u64)
    );
    assert_eq!(
        field(&metadata, "default_embodiment").as_str(),
        Some("aloha")
    );
    assert_eq!(field(&metadata, "cot").as_bool(), Some(true));
    assert_eq!(field(&metadata, "intention_tokens").as_u64(), Some(2));
    let Value::Array(embodiments) = field(&metadata, "embodiments") else {
        panic!("embodiments");
    };
    assert!(
        embodiments
            .iter()
            .any(|e| field(e, "name").as_str() == Some("aloha")
                && field(e, "action_dim").as_u64() == Some(14))
    );

    // 128x96 is letterboxed into the model's 32x32 (scaled to 32x24, 4 px bars).
    let reply = ask(&mut ws, &map(aloha_observation(128, 96)));
    let actions = array(field(&reply, "actions"));
    assert_eq!(actions.dtype, "<f4");
    assert_eq!(actions.shape, vec![HORIZON, 14]);
    assert!(actions.to_f32().unwrap().iter().all(|v| v.is_finite()));
    let gaze = field(&reply, "gaze");
    let point = array(field(gaze, "point")).to_f32().unwrap();
    assert!(
        (-1.0..=129.0).contains(&point[0]) && (-17.0..=113.0).contains(&point[1]),
        "{point:?} should be in (or within the bars around) the 128x96 image"
    );
    assert_eq!(array(field(gaze, "tokens")).shape, vec![2]);
    assert_eq!(field(gaze, "given").as_bool(), Some(false));
    let timing = field(&reply, "server_timing");
    assert!(field(timing, "infer_ms").as_f64().unwrap() > 0.0);

    // A second request reports the first one's total time, as openpi's server does.
    let second = ask(&mut ws, &map(aloha_observation(32, 32)));
    assert!(
        field(field(&second, "server_timing"), "prev_total_ms")
            .as_f64()
            .unwrap()
            > 0.0
    );
}

#[test]
fn a_steering_gaze_is_acted_on_and_echoed_in_the_requests_pixels() {
    let server = server();
    let (mut ws, _) = client(&server);
    // The noise restarts for every request: the same observation, the same answer; so a
    // different answer under steering comes from the intention alone.
    let plain = map(aloha_observation(128, 96));
    let actions = |reply: &Value| array(field(reply, "actions")).to_f32().unwrap();
    assert_eq!(
        actions(&ask(&mut ws, &plain)),
        actions(&ask(&mut ws, &plain))
    );
    let mut answers = Vec::new();
    for target in [[20.0f32, 30.0], [100.0, 70.0]] {
        let mut request = aloha_observation(128, 96);
        request.push(("gaze", NdArray::from_f32(vec![2], &target).to_value()));
        let reply = ask(&mut ws, &map(request));
        let gaze = field(&reply, "gaze");
        assert_eq!(field(gaze, "given").as_bool(), Some(true));
        let point = array(field(gaze, "point")).to_f32().unwrap();
        // The reply is the centre of the bin the given point fell in (32 bins over 32
        // model pixels = 4 request pixels per bin here).
        assert!(
            (point[0] - target[0]).abs() <= 2.0 && (point[1] - target[1]).abs() <= 2.0,
            "asked for {target:?}, acted on {point:?}"
        );
        answers.push(actions(&reply));
    }
    assert_ne!(
        answers[0], answers[1],
        "the expert's chunk ignored the steering"
    );
}

/// The text frame and close code a bad request gets.
fn refusal(server: &RunningServer, frame: Message) -> (String, CloseCode) {
    let (mut ws, _) = client(server);
    ws.send(frame).unwrap();
    let text = match ws.read().unwrap() {
        Message::Text(t) => t.to_string(),
        other => panic!("expected an error text frame, got {other:?}"),
    };
    let code = loop {
        match ws.read() {
            Ok(Message::Close(Some(close))) => break close.code,
            Ok(_) => continue,
            Err(e) => panic!("expected a close frame, got {e}"),
        }
    };
    (text, code)
}

#[test]
fn bad_requests_are_refused_with_1011_and_the_reason_while_others_are_served() {
    let server = server();
    let without = |key: &str| {
        let mut r = aloha_observation(32, 32);
        r.retain(|(k, _)| *k != key);
        Message::Binary(encode(&map(r)).into())
    };
    let with = |key: &'static str, value: Value| {
        let mut r = aloha_observation(32, 32);
        r.retain(|(k, _)| *k != key);
        r.push((key, value));
        Message::Binary(encode(&map(r)).into())
    };
    let mut nan_state = [0.0f32; ALOHA_STATE];
    nan_state[3] = f32::NAN;
    let float_image = map(vec![(
        "cam_high",
        NdArray::from_f32(vec![3, 32, 32], &[0.5; 3 * 32 * 32]).to_value(),
    )]);
    let cases = [
        (without("state"), "missing key `state`"),
        (without("prompt"), "missing key `prompt`"),
        (without("images"), "missing key `images`"),
        (
            with("images", map(vec![("cam_low", Value::Nil)])),
            "missing image `images/cam_high`",
        ),
        (with("images", float_image), "expected uint8"),
        (
            with("state", NdArray::from_f32(vec![7], &[0.0; 7]).to_value()),
            "takes [14]",
        ),
        (
            with(
                "state",
                NdArray::from_f32(vec![ALOHA_STATE], &nan_state).to_value(),
            ),
            "`state[3]` is NaN",
        ),
        (
            with("embodiment", Value::from("g2")),
            "unknown embodiment `g2`",
        ),
        (
            with("gaze", NdArray::from_f32(vec![2], &[40.0, 5.0]).to_value()),
            "not a pixel of the 32x32 image",
        ),
        (
            Message::Binary(b"\x85\xa5state".to_vec().into()),
            "not valid msgpack",
        ),
        (Message::Text("{}".into()), "binary msgpack frames"),
        // Finite but far outside the training data: the model's answer overflows and is
        // refused instead of sent.
        (
            with(
                "state",
                NdArray::from_f32(vec![ALOHA_STATE], &[1e38; ALOHA_STATE]).to_value(),
            ),
            "nothing was sent",
        ),
        // A megabyte prompt is quoted by its start and length.
        (
            with("prompt", Value::from("cube ".repeat(200_000))),
            "... (1000000 bytes)",
        ),
    ];
    for (frame, expected) in cases {
        let (text, code) = refusal(&server, frame);
        assert!(text.contains(expected), "expected `{expected}` in: {text}");
        assert!(text.len() < 1000, "{} bytes of error text", text.len());
        assert_eq!(code, CloseCode::Error, "{text}");
    }
    // Still serving.
    let (mut ws, _) = client(&server);
    let reply = ask(&mut ws, &map(aloha_observation(32, 32)));
    assert_eq!(array(field(&reply, "actions")).shape, vec![HORIZON, 14]);
}

#[test]
fn concurrent_clients_each_get_their_own_answer_and_a_vanished_client_harms_none() {
    let server = server();
    // A client that sends a request and disconnects before the answer.
    {
        let (mut ws, _) = client(&server);
        ws.send(Message::Binary(
            encode(&map(aloha_observation(32, 32))).into(),
        ))
        .unwrap();
    }
    std::thread::scope(|scope| {
        for i in 0..8 {
            let server = &server;
            scope.spawn(move || {
                let (mut ws, _) = client(server);
                for round in 0..3 {
                    // Each client steers to its own pixel and must get that one back.
                    let target = [2.0 + 3.5 * i as f32, 30.0 - 4.0 * round as f32];
                    let mut request = aloha_observation(32, 32);
                    request.push(("gaze", NdArray::from_f32(vec![2], &target).to_value()));
                    let reply = ask(&mut ws, &map(request));
                    let point = array(field(field(&reply, "gaze"), "point"))
                        .to_f32()
                        .unwrap();
                    assert!(
                        (point[0] - target[0]).abs() <= 0.5 && (point[1] - target[1]).abs() <= 0.5,
                        "client {i} round {round}: asked {target:?}, got {point:?}"
                    );
                    assert_eq!(array(field(&reply, "actions")).shape, vec![HORIZON, 14]);
                }
            });
        }
    });
}

/// A frame whose header announces more than the server's limit is refused as soon as
/// the header arrives: the reason names the limit and the close code is 1009.
#[test]
fn an_oversize_frame_is_closed_with_1009_and_the_limit() {
    let server = server();
    let (mut ws, _) = client(&server);
    // A masked binary frame header with a 64-bit payload length of limit + 1; no payload.
    let length = (vlia_serve::server::MAX_REQUEST_BYTES as u64 + 1).to_be_bytes();
    let mut header = vec![0x82, 0xff];
    header.extend_from_slice(&length);
    header.extend_from_slice(&[1, 2, 3, 4]);
    match ws.get_mut() {
        tokio_tungstenite::tungstenite::stream::MaybeTlsStream::Plain(tcp) => {
            tcp.write_all(&header).unwrap()
        }
        _ => unreachable!("the test connects without TLS"),
    }
    let text = match ws.read().unwrap() {
        Message::Text(t) => t.to_string(),
        other => panic!("expected the reason, got {other:?}"),
    };
    assert!(text.contains("limit of 64 MiB"), "{text}");
    let code = loop {
        match ws.read() {
            Ok(Message::Close(Some(close))) => break close.code,
            Ok(_) => continue,
            Err(e) => panic!("expected a close frame, got {e}"),
        }
    };
    assert_eq!(code, CloseCode::Size);
}

fn plain_http(server: &RunningServer, request: &[u8]) -> String {
    let mut stream = TcpStream::connect(server.addr).unwrap();
    stream.write_all(request).unwrap();
    let mut response = String::new();
    stream.read_to_string(&mut response).unwrap();
    response
}

#[test]
fn plain_http_gets_an_http_answer_with_the_reason() {
    let server = server();
    let healthz = plain_http(&server, b"GET /healthz HTTP/1.1\r\nHost: localhost\r\n\r\n");
    assert!(healthz.starts_with("HTTP/1.1 200 OK"), "{healthz}");
    assert!(healthz.ends_with("\r\n\r\nOK\n"), "{healthz}");
    let cases: [(&[u8], &str, &str); 4] = [
        (
            b"GET / HTTP/1.1\r\nHost: localhost\r\n\r\n",
            "426 Upgrade Required",
            "websocket policy server",
        ),
        (
            b"POST / HTTP/1.1\r\nHost: localhost\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\r\n",
            "400 Bad Request",
            "a GET request, not POST",
        ),
        (
            b"GET / HTTP/1.1\r\nHost: localhost\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Version: 13\r\n\r\n",
            "400 Bad Request",
            "`Sec-WebSocket-Key` header is missing",
        ),
        (
            b"\x16\x03\x01\x02\x00\x01\x00\x01\xfc\x03\x03",
            "400 Bad Request",
            "not an HTTP request",
        ),
    ];
    for (request, status, reason) in cases {
        let response = plain_http(&server, request);
        assert!(
            response.starts_with(&format!("HTTP/1.1 {status}")),
            "{response}"
        );
        assert!(response.contains(reason), "{response}");
    }
    // Still serving websocket clients.
    let (mut ws, _) = client(&server);
    let reply = ask(&mut ws, &map(aloha_observation(32, 32)));
    assert_eq!(array(field(&reply, "actions")).shape, vec![HORIZON, 14]);
}

#[test]
fn the_real_openpi_client_drives_vlia_serve() {
    let served = common::serve(checkpoint());
    common::openpi_client_check(
        &served,
        "openpi_client_check.py",
        "openpi-client check passed",
    );
}
