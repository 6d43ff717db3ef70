//! Test harness shared by the integration tests: the real `coop-teleop` binary on a free port,
//! and WebSocket clients (an operator that streams commands at 50 Hz like the browser does, and
//! observers that read the state stream).
#![allow(dead_code)]

pub mod rosbridge;

use futures_util::stream::{SplitSink, SplitStream};
use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream, connect_async_with_config};

pub const TOKEN: &str = "test-token-1234";
/// A resource of `setrlimit` (`libc::RLIMIT_NOFILE`, …).
pub type Resource = libc::__rlimit_resource_t;
type Ws = WebSocketStream<MaybeTlsStream<TcpStream>>;

/// A running console (killed on drop).
pub struct Server {
    child: Child,
    pub addr: String,
    /// The Foxglove feed's address, when the server serves one.
    pub foxglove: Option<String>,
}

/// The binary's stdout, line by line.
type StdoutLines = std::io::Lines<BufReader<std::process::ChildStdout>>;

/// Spawns `command` (the binary with its arguments) from the repository root with `warn` logs,
/// stderr inherited and stdout piped for the caller to read its start-up lines from.
fn spawn(mut command: Command) -> (Child, StdoutLines) {
    let mut child = command
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start the coop-teleop binary");
    let stdout = child.stdout.take().expect("stdout");
    (child, BufReader::new(stdout).lines())
}

/// Keeps draining stdout so the child never blocks on a full pipe.
fn drain(lines: StdoutLines) {
    std::thread::spawn(move || for _ in lines {});
}

impl Server {
    /// Starts `coop-teleop serve` with `config` (relative to the repository root) on a free port.
    pub fn start(config: &str) -> Server {
        Server::start_with(&["serve", "--config", config])
    }

    /// The paper's simulation, recording into `dir` from the start (`serve --record`).
    pub fn start_recording(dir: &std::path::Path) -> Server {
        let dir_arg = dir.display().to_string();
        Server::start_with(&[
            "serve",
            "--config",
            "config/sim-paper.toml",
            "--record",
            &dir_arg,
        ])
    }

    /// Starts the binary with these arguments plus a free port and the test token.
    pub fn start_with(args: &[&str]) -> Server {
        Server::start_limited(args, &[])
    }

    /// As [`Server::start_with`], with these resource limits (soft and hard) set on the
    /// process, e.g. `(libc::RLIMIT_NOFILE, 256)` or `(libc::RLIMIT_FSIZE, bytes)`.
    pub fn start_limited(args: &[&str], limits: &[(Resource, u64)]) -> Server {
        let mut command = Command::new(env!("CARGO_BIN_EXE_coop-teleop"));
        if !limits.is_empty() {
            use std::os::unix::process::CommandExt;
            let limits = limits.to_vec();
            // SAFETY: setrlimit is async-signal-safe and touches only its argument.
            unsafe {
                command.pre_exec(move || {
                    for &(resource, limit) in &limits {
                        let lim = libc::rlimit {
                            rlim_cur: limit,
                            rlim_max: limit,
                        };
                        if libc::setrlimit(resource, &lim) != 0 {
                            return Err(std::io::Error::last_os_error());
                        }
                    }
                    Ok(())
                });
            }
        }
        command
            .args(args)
            .args(["--bind", "127.0.0.1:0", "--operator-token", TOKEN]);
        let (child, mut lines) = spawn(command);
        let mut addr = None;
        let mut foxglove = None;
        let mut operator_line = None;
        for line in lines.by_ref() {
            let line = line.expect("read stdout");
            if let Some(a) = line.strip_prefix("listening on http://") {
                addr = Some(a.trim().to_string());
            }
            if let Some(f) = line.strip_prefix("foxglove feed: ws://") {
                foxglove = f.split_whitespace().next().map(str::to_string);
            }
            if line.starts_with("operator: ") {
                operator_line = Some(line);
                break;
            }
        }
        let addr = addr.expect("the server prints `listening on http://ADDR`");
        let op = operator_line.expect("the server prints the operator line");
        assert_eq!(op, format!("operator: http://{addr}/?token={TOKEN}"));
        drain(lines);
        Server {
            child,
            addr,
            foxglove,
        }
    }

    /// Starts `coop-teleop replay FILE` (plus `extra` arguments) on a free port.
    pub fn start_replay(file: &std::path::Path, extra: &[&str]) -> Server {
        let mut command = Command::new(env!("CARGO_BIN_EXE_coop-teleop"));
        command
            .arg("replay")
            .arg(file)
            .args(extra)
            .args(["--bind", "127.0.0.1:0"]);
        let (child, mut lines) = spawn(command);
        let addr = lines
            .by_ref()
            .map_while(Result::ok)
            .find_map(|l| {
                l.strip_prefix("listening on http://")
                    .map(|a| a.trim().to_string())
            })
            .expect("the replay prints `listening on http://ADDR`");
        drain(lines);
        Server {
            child,
            addr,
            foxglove: None,
        }
    }

    /// The server's process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// The server's resident memory, bytes (from /proc).
    pub fn rss_bytes(&self) -> u64 {
        let status = std::fs::read_to_string(format!("/proc/{}/status", self.pid()))
            .expect("read /proc/PID/status");
        status
            .lines()
            .find_map(|l| l.strip_prefix("VmRSS:"))
            .and_then(|v| v.split_whitespace().next())
            .and_then(|kb| kb.parse::<u64>().ok())
            .map(|kb| kb * 1024)
            .expect("VmRSS in /proc/PID/status")
    }

    pub fn url(&self, path: &str) -> String {
        format!("http://{}{}", self.addr, path)
    }

    pub fn ws_url(&self, query: &str) -> String {
        format!("ws://{}/ws?{}", self.addr, query)
    }

    /// Sends SIGTERM and waits for a clean exit.
    pub fn terminate(self) -> std::process::ExitStatus {
        self.signal_and_wait("TERM")
    }

    /// Sends the signal `name` (`"HUP"`, `"QUIT"`, ...) and waits for the process to exit.
    pub fn signal_and_wait(mut self, name: &str) -> std::process::ExitStatus {
        self.signal(name);
        let status = self.child.wait().expect("wait for the server");
        std::mem::forget(self);
        status
    }

    /// Sends the signal `name` (`"STOP"`, `"CONT"`, ...) to the server.
    pub fn signal(&self, name: &str) {
        let sent = Command::new("kill")
            .args([&format!("-{name}"), &self.child.id().to_string()])
            .status()
            .expect("run kill");
        assert!(sent.success(), "kill -{name}");
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The `kind` of every event `/api/events` keeps, oldest first.
pub async fn event_kinds(server: &Server) -> Vec<String> {
    let (_, body) = http_get(server, "/api/events").await;
    let events: Value = serde_json::from_str(&body).expect("events JSON");
    events["events"]
        .as_array()
        .expect("events")
        .iter()
        .filter_map(|e| e["kind"].as_str().map(String::from))
        .collect()
}

/// Plain HTTP GET (status, body) without pulling in an HTTP client.
pub async fn http_get(server: &Server, path: &str) -> (u16, String) {
    http_get_with(server, path, &[]).await
}

/// Plain HTTP GET with extra header lines (`"Origin: …"`); a `Host:` among them replaces the
/// server's address.
pub async fn http_get_with(server: &Server, path: &str, headers: &[&str]) -> (u16, String) {
    let (status, _, body) = http_request(server, path, headers).await;
    (status, body)
}

/// Plain HTTP GET: status, the response head, the body.
pub async fn http_request(server: &Server, path: &str, headers: &[&str]) -> (u16, String, String) {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut s = TcpStream::connect(&server.addr).await.expect("connect");
    let host = if headers
        .iter()
        .any(|h| h.to_ascii_lowercase().starts_with("host:"))
    {
        String::new()
    } else {
        format!("Host: {}\r\n", server.addr)
    };
    let extra: String = headers.iter().map(|h| format!("{h}\r\n")).collect();
    let req = format!("GET {path} HTTP/1.1\r\n{host}{extra}Connection: close\r\n\r\n");
    s.write_all(req.as_bytes()).await.expect("write");
    let mut buf = Vec::new();
    s.read_to_end(&mut buf).await.expect("read");
    let text = String::from_utf8_lossy(&buf).to_string();
    let (head, body) = text.split_once("\r\n\r\n").unwrap_or((&text, ""));
    let status = head
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    let body = if head
        .to_ascii_lowercase()
        .contains("transfer-encoding: chunked")
    {
        dechunk(body)
    } else {
        body.to_string()
    };
    (status, head.to_string(), body)
}

fn dechunk(mut body: &str) -> String {
    let mut out = String::new();
    while let Some((size, rest)) = body.split_once("\r\n") {
        let n = usize::from_str_radix(size.trim(), 16).unwrap_or(0);
        if n == 0 || rest.len() < n {
            break;
        }
        out.push_str(&rest[..n]);
        body = rest[n..].trim_start_matches("\r\n");
    }
    out
}

/// A WebSocket client reading frames. A background task reads the socket all the time, as a
/// browser does (so the server's pings are answered while the test looks elsewhere), and
/// queues what arrives.
pub struct Client {
    pub hello: Value,
    sink: Arc<tokio::sync::Mutex<SplitSink<Ws, Message>>>,
    frames: tokio::sync::mpsc::UnboundedReceiver<Result<Value, String>>,
    reader: tokio::task::JoinHandle<()>,
    /// Frames other than `state` seen while waiting for something else.
    pub others: Vec<Value>,
}

pub async fn connect(url: &str) -> Client {
    // TCP_NODELAY, as browsers set on every WebSocket: without it Nagle holds a command behind
    // the client's own unacknowledged pong until the server's next state carries the ACK.
    let connecting = connect_async_with_config(url, None, true);
    let (ws, _) = tokio::time::timeout(Duration::from_secs(10), connecting)
        .await
        .expect("connect in time")
        .expect("websocket handshake");
    let (sink, stream) = ws.split();
    let (tx, mut frames) = tokio::sync::mpsc::unbounded_channel();
    let reader = tokio::spawn(read_frames(stream, tx));
    let hello = read_json(&mut frames).await;
    assert_eq!(hello["type"], "hello", "first frame is hello: {hello}");
    Client {
        hello,
        sink: Arc::new(tokio::sync::Mutex::new(sink)),
        frames,
        reader,
        others: Vec::new(),
    }
}

async fn read_frames(
    mut stream: SplitStream<Ws>,
    tx: tokio::sync::mpsc::UnboundedSender<Result<Value, String>>,
) {
    while let Some(frame) = stream.next().await {
        let item = match frame {
            Ok(Message::Text(t)) => {
                serde_json::from_str(&t).map_err(|e| format!("server sent non-JSON: {e}"))
            }
            Ok(Message::Close(c)) => Err(format!("server closed the connection: {c:?}")),
            Ok(_) => continue,
            Err(e) => Err(format!("frame error: {e}")),
        };
        let end = item.is_err();
        if tx.send(item).is_err() || end {
            return;
        }
    }
    let _ = tx.send(Err("stream ended".into()));
}

async fn read_json(
    frames: &mut tokio::sync::mpsc::UnboundedReceiver<Result<Value, String>>,
) -> Value {
    match tokio::time::timeout(Duration::from_secs(10), frames.recv()).await {
        Ok(Some(Ok(v))) => v,
        Ok(Some(Err(e))) => panic!("{e}"),
        Ok(None) => panic!("stream open"),
        Err(_) => panic!("a frame within 10 s"),
    }
}

impl Client {
    pub async fn send(&self, v: Value) {
        self.sink
            .lock()
            .await
            .send(Message::Text(v.to_string().into()))
            .await
            .expect("send");
    }

    /// Sends every message back to back and flushes once (a burst, as fast as the socket goes).
    pub async fn send_burst(&self, messages: impl IntoIterator<Item = Value>) {
        let mut sink = self.sink.lock().await;
        for v in messages {
            sink.feed(Message::Text(v.to_string().into()))
                .await
                .expect("send");
        }
        sink.flush().await.expect("flush");
    }

    pub async fn send_raw(&self, m: Message) {
        self.sink.lock().await.send(m).await.expect("send");
    }

    /// The next frame of any type.
    pub async fn next(&mut self) -> Value {
        read_json(&mut self.frames).await
    }

    /// The next `state` frame (other frames are kept in `others`).
    pub async fn state(&mut self) -> Value {
        loop {
            let v = self.next().await;
            if v["type"] == "state" {
                return v;
            }
            self.others.push(v);
        }
    }

    /// The first state satisfying `pred`, within `secs`.
    pub async fn state_where(
        &mut self,
        secs: f64,
        what: &str,
        mut pred: impl FnMut(&Value) -> bool,
    ) -> Value {
        let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(secs);
        loop {
            let s = tokio::time::timeout_at(deadline, self.state())
                .await
                .unwrap_or_else(|_| panic!("no state with {what} within {secs} s"));
            if pred(&s) {
                return s;
            }
        }
    }

    /// The first non-state frame of `ty` (including ones already seen), within 5 s.
    pub async fn frame(&mut self, ty: &str) -> Value {
        if let Some(i) = self.others.iter().position(|v| v["type"] == ty) {
            return self.others.remove(i);
        }
        let deadline = tokio::time::Instant::now() + Duration::from_secs(5);
        loop {
            let v = tokio::time::timeout_at(deadline, self.next())
                .await
                .unwrap_or_else(|_| panic!("no `{ty}` frame within 5 s"));
            if v["type"] == ty {
                return v;
            }
        }
    }

    /// The first `error` frame with `code`, within 5 s.
    /// The first frame (of any type, kept ones first) for which `pred` holds, within `secs`.
    pub async fn frame_where(
        &mut self,
        secs: f64,
        what: &str,
        mut pred: impl FnMut(&Value) -> bool,
    ) -> Value {
        if let Some(i) = self.others.iter().position(&mut pred) {
            return self.others.remove(i);
        }
        let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(secs);
        loop {
            let v = tokio::time::timeout_at(deadline, self.next())
                .await
                .unwrap_or_else(|_| panic!("no frame with {what} within {secs} s"));
            if pred(&v) {
                return v;
            }
            if v["type"] != "state" {
                self.others.push(v);
            }
        }
    }

    pub async fn error(&mut self, code: &str) -> Value {
        let deadline = tokio::time::Instant::now() + Duration::from_secs(5);
        loop {
            if let Some(i) = self
                .others
                .iter()
                .position(|v| v["type"] == "error" && v["code"] == code)
            {
                return self.others.remove(i);
            }
            let v = tokio::time::timeout_at(deadline, self.next())
                .await
                .unwrap_or_else(|_| {
                    panic!("no error `{code}` within 5 s; others: {:?}", self.others)
                });
            if v["type"] == "error" && v["code"] == code {
                return v;
            }
            self.others.push(v);
        }
    }

    pub async fn close(mut self) {
        let _ = self.sink.lock().await.close().await;
        while let Ok(Some(Ok(_))) =
            tokio::time::timeout(Duration::from_millis(200), self.frames.recv()).await
        {}
        self.reader.abort();
    }
}

impl Drop for Client {
    fn drop(&mut self) {
        self.reader.abort();
    }
}

/// What the operator's command stream sends every 20 ms.
#[derive(Clone, Copy, Debug)]
pub struct Stick {
    pub axes: [f64; 6],
    pub deadman: bool,
    pub sending: bool,
}

/// An operator client: a background task sends the current [`Stick`] at 50 Hz, as the browser
/// does; the test changes it and reads the stream.
pub struct Operator {
    pub client: Client,
    stick: Arc<Mutex<Stick>>,
    pub seq: Arc<AtomicU64>,
    task: tokio::task::JoinHandle<()>,
}

impl Operator {
    pub async fn connect(server: &Server) -> Operator {
        let client = connect(&server.ws_url(&format!("role=operator&token={TOKEN}"))).await;
        assert_eq!(client.hello["role"], "operator", "{}", client.hello);
        let stick = Arc::new(Mutex::new(Stick {
            axes: [0.0; 6],
            deadman: false,
            sending: true,
        }));
        let seq = Arc::new(AtomicU64::new(0));
        let (s, q, sink) = (
            Arc::clone(&stick),
            Arc::clone(&seq),
            Arc::clone(&client.sink),
        );
        let epoch = std::time::Instant::now();
        let task = tokio::spawn(async move {
            let mut every = tokio::time::interval(Duration::from_millis(20));
            loop {
                every.tick().await;
                let st = *s.lock().expect("stick");
                if !st.sending {
                    continue;
                }
                let n = q.fetch_add(1, Ordering::SeqCst) + 1;
                // `t`: the send time, as the browser sends it (its own clock, seconds).
                let t = epoch.elapsed().as_secs_f64();
                let msg = json!({"type": "command", "seq": n, "axes": st.axes,
                    "deadman": st.deadman, "t": t});
                if sink
                    .lock()
                    .await
                    .send(Message::Text(msg.to_string().into()))
                    .await
                    .is_err()
                {
                    return;
                }
            }
        });
        Operator {
            client,
            stick,
            seq,
            task,
        }
    }

    pub fn set(&self, axes: [f64; 6], deadman: bool) {
        let mut s = self.stick.lock().expect("stick");
        s.axes = axes;
        s.deadman = deadman;
        s.sending = true;
    }

    /// Stops sending commands (the socket stays open).
    pub fn silence(&self) {
        self.stick.lock().expect("stick").sending = false;
    }

    /// Sends a deadman release, waits until the server applied it, then presses the deadman
    /// with `axes`: the re-arm sequence every motion needs.
    pub async fn arm_and_drive(&mut self, axes: [f64; 6]) {
        self.set([0.0; 6], false);
        let released = self.seq.load(Ordering::SeqCst) + 2;
        self.client
            .state_where(5.0, "the release applied", |s| {
                s["operator"]["command_seq"]
                    .as_u64()
                    .is_some_and(|q| q >= released)
            })
            .await;
        self.set(axes, true);
        self.client
            .state_where(5.0, "the deadman active", |s| s["safety"]["active"] == true)
            .await;
    }

    pub async fn select(&mut self, group: u64, targets: &[&str]) -> Value {
        self.client
            .send(json!({"type": "select", "group": group, "targets": targets}))
            .await;
        let want: Vec<Value> = targets.iter().map(|t| json!(t)).collect();
        self.client
            .state_where(5.0, &format!("group {group}"), |s| {
                s["mode"]["group"] == group
                    && (want.is_empty() || s["mode"]["targets"].as_array() == Some(&want))
            })
            .await
    }

    pub async fn close(self) {
        self.task.abort();
        self.client.close().await;
    }
}

/// The one recording (`.mcap`) in `dir`.
pub fn the_recording(dir: &std::path::Path) -> std::path::PathBuf {
    let files: Vec<_> = std::fs::read_dir(dir)
        .expect("the recording directory exists")
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    assert_eq!(files.len(), 1, "one recording in {}", dir.display());
    files[0].clone()
}

/// Position `[x, y, z]` from a JSON array.
pub fn p3(v: &Value) -> [f64; 3] {
    let a = v.as_array().unwrap_or_else(|| panic!("not an array: {v}"));
    [0, 1, 2].map(|i| a[i].as_f64().expect("number"))
}

pub fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Base position of robot `i` in a state.
pub fn base_p(s: &Value, i: usize) -> [f64; 3] {
    p3(&s["robots"][i]["base"]["pose"]["p"])
}

/// EE position of robot `i` in a state.
pub fn ee_p(s: &Value, i: usize) -> [f64; 3] {
    p3(&s["robots"][i]["arm"]["ee"]["p"])
}

/// All base velocity commands zero.
pub fn bases_still(s: &Value) -> bool {
    s["robots"]
        .as_array()
        .expect("robots")
        .iter()
        .filter(|r| !r["base"].is_null())
        .all(|r| {
            r["base"]["cmd"]
                .as_array()
                .expect("cmd")
                .iter()
                .all(|v| v.as_f64() == Some(0.0))
        })
}
