//! A server no client can starve (issue 11), each attack reproduced against the real binary:
//! a WebSocket PING flood from a client that never reads, a stalled observer, a blind
//! operator, a slowloris, more connections than the open-file limit, a page of another
//! origin, a rebinding host name, wrong tokens, duplicate keys, and HTTPS with a self-signed
//! certificate checked by its printed fingerprint.

mod common;

use common::*;
use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

/// A raw TCP socket with a small receive buffer (so that a client that never reads stalls the
/// server's writes quickly).
async fn small_buffer_socket(addr: &str) -> TcpStream {
    let addr: std::net::SocketAddr = addr.parse().expect("address");
    let socket = socket2::Socket::new(
        socket2::Domain::IPV4,
        socket2::Type::STREAM,
        Some(socket2::Protocol::TCP),
    )
    .expect("socket");
    socket.set_recv_buffer_size(4096).expect("small buffer");
    socket.connect(&addr.into()).expect("connect");
    socket.set_nonblocking(true).expect("non-blocking");
    TcpStream::from_std(socket.into()).expect("tokio socket")
}

async fn state_json(server: &Server) -> Value {
    let (_, body) = http_get(server, "/api/state").await;
    serde_json::from_str(&body).expect("state is JSON")
}

async fn health(server: &Server) -> Value {
    let (_, body) = http_get(server, "/healthz").await;
    serde_json::from_str(&body).expect("health is JSON")
}

/// Waits up to `secs` for `pred` on `/healthz`; returns the seconds it took.
async fn health_within(
    server: &Server,
    secs: f64,
    what: &str,
    pred: impl Fn(&Value) -> bool,
) -> f64 {
    let start = Instant::now();
    loop {
        let h = health(server).await;
        if pred(&h) {
            return start.elapsed().as_secs_f64();
        }
        assert!(
            start.elapsed().as_secs_f64() < secs,
            "{what} not within {secs} s: {h}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_ping_flood_from_a_client_that_never_reads_leaves_memory_bounded() {
    let server = Server::start("config/sim-paper.toml");
    let before = server.rss_bytes();
    let tcp = small_buffer_socket(&server.addr).await;
    let (ws, _) = tokio_tungstenite::client_async(server.ws_url("role=observer"), tcp)
        .await
        .expect("handshake");
    let (mut sink, _never_read) = ws.split();
    let payload = vec![7u8; 125];
    let start = Instant::now();
    let mut sent = 0u64;
    while start.elapsed() < Duration::from_secs(4) {
        let ping = sink.send(Message::Ping(payload.clone().into()));
        match tokio::time::timeout(Duration::from_millis(500), ping).await {
            Ok(Ok(())) => sent += 1,
            // The server stopped reading us or closed: the flood is over.
            Ok(Err(_)) => break,
            Err(_) => tokio::time::sleep(Duration::from_millis(10)).await,
        }
    }
    let grown = server.rss_bytes().saturating_sub(before);
    assert!(
        grown < 64 << 20,
        "{sent} pings grew the server by {} MB",
        grown >> 20
    );
    // And the flooder is gone (closed for flooding, or when its writes stalled).
    health_within(&server, 12.0, "the flooder dropped", |h| {
        h["observers"] == 0
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_observer_that_stops_reading_is_dropped() {
    let server = Server::start("config/sim-paper.toml");
    let tcp = small_buffer_socket(&server.addr).await;
    let (_ws, _) = tokio_tungstenite::client_async(server.ws_url("role=observer"), tcp)
        .await
        .expect("handshake");
    // Never read again: no pongs, and the states pile up.
    health_within(&server, 3.0, "the observer counted", |h| {
        h["observers"] == 1
    })
    .await;
    let took = health_within(&server, 14.0, "the stalled observer dropped", |h| {
        h["observers"] == 0
    })
    .await;
    // The README documents 10 s without a pong (or 5 s stuck on a write).
    assert!(took < 13.0, "dropped after {took:.1} s");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_blind_operator_loses_the_role_within_about_a_second_and_motion_stops() {
    let server = Server::start("config/sim-paper.toml");
    let tcp = small_buffer_socket(&server.addr).await;
    let (ws, _) = tokio_tungstenite::client_async(
        server.ws_url(&format!("role=operator&token={TOKEN}")),
        tcp,
    )
    .await
    .expect("handshake");
    let (mut sink, mut stream) = ws.split();
    // Read the hello and a state like a good client, select a base, and drive it.
    let hello = loop {
        let Some(Ok(Message::Text(t))) = stream.next().await else {
            panic!("no hello");
        };
        let v: Value = serde_json::from_str(&t).expect("JSON");
        if v["type"] == "hello" {
            break v;
        }
    };
    assert_eq!(hello["role"], "operator");
    let send = |v: Value| Message::Text(v.to_string().into());
    sink.send(send(
        json!({"type": "select", "group": 1, "targets": ["dingo.base"]}),
    ))
    .await
    .expect("select");
    let mut seq = 0u64;
    let mut command = |deadman: bool| {
        seq += 1;
        send(
            json!({"type": "command", "seq": seq, "axes": [0.6, 0, 0, 0, 0, 0], "deadman": deadman}),
        )
    };
    // Arm (deadman released once), then hold it, reading for a second so pongs go back.
    for _ in 0..5 {
        sink.send(command(false)).await.expect("command");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let reading = tokio::spawn(async move {
        let until = Instant::now() + Duration::from_secs(1);
        while Instant::now() < until {
            if tokio::time::timeout(Duration::from_millis(100), stream.next())
                .await
                .is_err()
            {
                continue;
            }
        }
        stream // then never read again
    });
    let mut moving = false;
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(1) {
        sink.send(command(true)).await.expect("command");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let _stream = reading.await.expect("reader");
    for _ in 0..25 {
        sink.send(command(true)).await.expect("command");
        tokio::time::sleep(Duration::from_millis(20)).await;
        moving |= state_json(&server).await["motion"]["active"] == true;
    }
    assert!(moving, "the operator was driving before going blind");
    // Blind now: keeps sending the deadman held, reads nothing.
    let blind_at = Instant::now();
    let mut lost = None;
    while blind_at.elapsed() < Duration::from_secs(4) {
        let _ = tokio::time::timeout(Duration::from_millis(50), sink.send(command(true))).await;
        tokio::time::sleep(Duration::from_millis(20)).await;
        let s = state_json(&server).await;
        if s["operator"]["connected"] == false && s["motion"]["active"] == false {
            lost = Some(blind_at.elapsed().as_secs_f64());
            break;
        }
    }
    let lost = lost.expect("the blind operator kept the role and the motion for 4 s");
    assert!(
        lost < 2.5,
        "the role and the motion lasted {lost:.2} s after going blind"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_observer_that_claims_the_role_keeps_it_while_it_answers_pings() {
    // Observers are pinged every 2 s, the operator every 0.2 s: a new operator must be
    // judged from its first operator ping, not by how long ago it answered an observer's.
    let server = Server::start("config/sim-paper.toml");
    let mut first = connect(&server.ws_url("role=observer")).await;
    first.state().await;
    let mut second = connect(&server.ws_url("role=observer")).await;
    second.state().await;
    // Past the operator timeout since the observers' first (answered) ping.
    tokio::time::sleep(Duration::from_millis(1600)).await;
    first.send(json!({"type": "claim", "token": TOKEN})).await;
    assert_eq!(first.frame("role").await["role"], "operator");
    let session = first.hello["session"].clone();
    second
        .state_where(2.0, "the claiming operator", |s| {
            s["operator"]["session"] == session
        })
        .await;
    let start = Instant::now();
    while start.elapsed() < Duration::from_millis(2500) {
        let s = second.state().await;
        assert_eq!(
            s["operator"]["session"],
            session,
            "the new operator lost the role after {:.2} s: {}",
            start.elapsed().as_secs_f64(),
            s["operator"]
        );
    }
    assert!(
        !first.others.iter().any(|v| v["type"] == "role"),
        "no second role message: {:?}",
        first.others
    );
    // Taken over the same way, after the same wait, the other observer keeps it too.
    tokio::time::sleep(Duration::from_millis(1600)).await;
    second
        .send(json!({"type": "claim", "token": TOKEN, "takeover": true}))
        .await;
    assert_eq!(second.frame("role").await["role"], "operator");
    let session = second.hello["session"].clone();
    second
        .state_where(2.0, "the taking-over operator", |s| {
            s["operator"]["session"] == session
        })
        .await;
    let start = Instant::now();
    while start.elapsed() < Duration::from_millis(2500) {
        let s = second.state().await;
        assert_eq!(s["operator"]["session"], session, "{}", s["operator"]);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_slowloris_is_closed_after_the_header_timeout() {
    let server = Server::start("config/sim-paper.toml");
    let mut s = TcpStream::connect(&server.addr).await.expect("connect");
    let start = Instant::now();
    let header = b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Slow: ";
    let mut closed = None;
    for byte in header.iter().chain(std::iter::repeat(&b'a')) {
        if s.write_all(&[*byte]).await.is_err() {
            closed = Some(start.elapsed());
            break;
        }
        let mut buf = [0u8; 256];
        if let Ok(r) = tokio::time::timeout(Duration::from_millis(250), s.read(&mut buf)).await {
            // EOF, an error, or a 408: closed.
            let _ = r;
            closed = Some(start.elapsed());
            break;
        }
        if start.elapsed() > Duration::from_secs(12) {
            break;
        }
    }
    let closed = closed.expect("a header sent byte by byte kept the connection for 12 s");
    assert!(closed < Duration::from_secs(9), "closed after {closed:?}");
    // A WebSocket frame header promising 1 MiB, then 10 bytes: the connection does not live on.
    let (ws, _) = tokio_tungstenite::connect_async(server.ws_url("role=observer"))
        .await
        .expect("handshake");
    let mut tcp = match ws.into_inner() {
        tokio_tungstenite::MaybeTlsStream::Plain(t) => t,
        _ => panic!("plain TCP"),
    };
    // FIN + text, masked, 64-bit length 1 MiB, mask key, 10 bytes.
    let mut frame = vec![0x81, 0xFF];
    frame.extend_from_slice(&(1u64 << 20).to_be_bytes());
    frame.extend_from_slice(&[1, 2, 3, 4]);
    frame.extend_from_slice(&[0u8; 10]);
    tcp.write_all(&frame).await.expect("write");
    health_within(&server, 3.0, "the half frame's observer counted", |h| {
        h["observers"] == 1
    })
    .await;
    health_within(&server, 15.0, "the half-frame connection dropped", |h| {
        h["observers"] == 0
    })
    .await;
    let mut rest = Vec::new();
    let _ = tokio::time::timeout(Duration::from_secs(2), tcp.read_to_end(&mut rest)).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn more_connections_than_the_open_file_limit_still_let_the_operator_in() {
    let server = Server::start_limited(
        &["serve", "--config", "config/sim-paper.toml"],
        &[(libc::RLIMIT_NOFILE, 1024)],
    );
    let mut held = Vec::new();
    for _ in 0..1100 {
        match tokio::time::timeout(Duration::from_secs(2), TcpStream::connect(&server.addr)).await {
            Ok(Ok(s)) => held.push(s),
            _ => break,
        }
    }
    assert!(held.len() >= 1000, "only {} connections opened", held.len());
    let (status, _) = http_get(&server, "/healthz").await;
    assert_eq!(
        status,
        200,
        "/healthz answers with {} connections held",
        held.len()
    );
    let mut op = connect(&server.ws_url(&format!("role=operator&token={TOKEN}"))).await;
    assert_eq!(op.hello["role"], "operator", "{}", op.hello);
    let s = op.state().await;
    assert!(s["seq"].as_u64().is_some());
    let h = health(&server).await;
    assert!(
        h["connections"]["max"]
            .as_u64()
            .is_some_and(|m| m <= 1024 - 64),
        "the cap leaves descriptors free: {h}"
    );
    drop(held);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pages_of_another_origin_and_rebinding_host_names_are_refused() {
    let server = Server::start("config/sim-paper.toml");
    let mut request = server
        .ws_url(&format!("role=operator&token={TOKEN}"))
        .into_client_request()
        .expect("request");
    request
        .headers_mut()
        .insert("Origin", "http://evil.example".parse().expect("header"));
    let refused = tokio_tungstenite::connect_async(request).await;
    match refused {
        Err(tokio_tungstenite::tungstenite::Error::Http(r)) => assert_eq!(r.status(), 403),
        other => panic!("a foreign origin got {other:?}"),
    }
    // The console's own origin is fine.
    let mut request = server
        .ws_url("role=observer")
        .into_client_request()
        .expect("request");
    let own = format!("http://{}", server.addr);
    request
        .headers_mut()
        .insert("Origin", own.parse().expect("header"));
    assert!(tokio_tungstenite::connect_async(request).await.is_ok());
    // A host name that is not this console's (DNS rebinding) gets nothing.
    let (status, body) = http_get_with(&server, "/api/state", &["Host: evil.example:8080"]).await;
    assert_eq!(status, 421, "{body}");
    assert!(!body.contains("\"tick\""), "{body}");
    // Security headers on every response, and no path echoed in a 404.
    let (status, head, body) = http_request(&server, "/no/such/echo-marker", &[]).await;
    assert_eq!(status, 404);
    assert!(!body.contains("echo-marker"), "{body}");
    let head = head.to_ascii_lowercase();
    for h in [
        "content-security-policy: default-src 'self'",
        "x-frame-options: deny",
        "x-content-type-options: nosniff",
    ] {
        assert!(head.contains(h), "missing `{h}` in {head}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn wrong_tokens_are_throttled_per_address_and_short_tokens_refused_at_start() {
    let server = Server::start("config/sim-paper.toml");
    let mut messages = Vec::new();
    for _ in 0..6 {
        let mut c = connect(&server.ws_url("role=operator&token=wrong-token-000")).await;
        messages.push(c.error("unauthorized").await["message"].to_string());
    }
    assert!(messages[0].contains("wrong operator token"), "{messages:?}");
    assert!(
        messages[5].contains("too many wrong tokens"),
        "{messages:?}"
    );
    // Even the right token waits out the block.
    let mut c = connect(&server.ws_url(&format!("role=operator&token={TOKEN}"))).await;
    assert_eq!(c.hello["role"], "observer");
    assert!(
        c.error("unauthorized").await["message"]
            .to_string()
            .contains("try again")
    );
    // A one-character token does not start a console.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_coop-teleop"))
        .args(["serve", "--bind", "127.0.0.1:0", "--operator-token", "x"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("at least") || err.contains("12 to 256"),
        "{err}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn duplicate_keys_are_refused_and_change_nothing() {
    let server = Server::start("config/sim-paper.toml");
    let mut op = Operator::connect(&server).await;
    op.client
        .send_raw(Message::Text(r#"{"type":"reset","type":"estop"}"#.into()))
        .await;
    let e = op.client.error("bad_message").await;
    assert!(e["message"].to_string().contains("duplicate"), "{e}");
    let s = op.client.state().await;
    assert_eq!(s["safety"]["estop"], false, "the duplicate latched nothing");
}

mod tls {
    //! A client that trusts exactly the certificate whose fingerprint the server printed.
    use std::sync::Arc;
    use tokio_rustls::rustls::client::danger::{
        HandshakeSignatureValid, ServerCertVerified, ServerCertVerifier,
    };
    use tokio_rustls::rustls::pki_types::{CertificateDer, ServerName, UnixTime};
    use tokio_rustls::rustls::{self, DigitallySignedStruct, SignatureScheme};

    #[derive(Debug)]
    pub struct Pinned(pub String, pub Arc<rustls::crypto::CryptoProvider>);

    impl ServerCertVerifier for Pinned {
        fn verify_server_cert(
            &self,
            cert: &CertificateDer<'_>,
            _: &[CertificateDer<'_>],
            _: &ServerName<'_>,
            _: &[u8],
            _: UnixTime,
        ) -> Result<ServerCertVerified, rustls::Error> {
            let digest = ring::digest::digest(&ring::digest::SHA256, cert.as_ref());
            let hex: Vec<String> = digest.as_ref().iter().map(|b| format!("{b:02X}")).collect();
            if hex.join(":") == self.0 {
                Ok(ServerCertVerified::assertion())
            } else {
                Err(rustls::Error::General("fingerprint mismatch".into()))
            }
        }

        fn verify_tls12_signature(
            &self,
            message: &[u8],
            cert: &CertificateDer<'_>,
            dss: &DigitallySignedStruct,
        ) -> Result<HandshakeSignatureValid, rustls::Error> {
            rustls::crypto::verify_tls12_signature(
                message,
                cert,
                dss,
                &self.1.signature_verification_algorithms,
            )
        }

        fn verify_tls13_signature(
            &self,
            message: &[u8],
            cert: &CertificateDer<'_>,
            dss: &DigitallySignedStruct,
        ) -> Result<HandshakeSignatureValid, rustls::Error> {
            rustls::crypto::verify_tls13_signature(
                message,
                cert,
                dss,
                &self.1.signature_verification_algorithms,
            )
        }

        fn supported_verify_schemes(&self) -> Vec<SignatureScheme> {
            self.1.signature_verification_algorithms.supported_schemes()
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn https_with_a_self_signed_certificate_checked_by_its_printed_fingerprint() {
    use std::io::BufRead;
    use std::sync::Arc;
    use tokio_rustls::rustls;
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_coop-teleop"))
        .args([
            "serve",
            "--bind",
            "127.0.0.1:0",
            "--operator-token",
            TOKEN,
            "--tls",
            "self-signed",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("RUST_LOG", "warn")
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("start");
    let stdout = child.stdout.take().expect("stdout");
    let mut addr = None;
    let mut fingerprint = None;
    for line in std::io::BufReader::new(stdout).lines() {
        let line = line.expect("line");
        if let Some(a) = line.strip_prefix("listening on https://") {
            addr = Some(a.trim().to_string());
        }
        if let Some(f) = line.strip_prefix("TLS certificate SHA-256 fingerprint: ") {
            fingerprint = Some(f.trim().to_string());
            break;
        }
    }
    let (addr, fingerprint) = (
        addr.expect("https address"),
        fingerprint.expect("fingerprint"),
    );
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let config = rustls::ClientConfig::builder_with_provider(Arc::clone(&provider))
        .with_safe_default_protocol_versions()
        .expect("versions")
        .dangerous()
        .with_custom_certificate_verifier(Arc::new(tls::Pinned(fingerprint, provider)))
        .with_no_client_auth();
    let connector = tokio_rustls::TlsConnector::from(Arc::new(config));
    let tcp = TcpStream::connect(&addr).await.expect("connect");
    let name = rustls::pki_types::ServerName::try_from("localhost").expect("name");
    let mut tls = connector
        .connect(name, tcp)
        .await
        .expect("TLS handshake, fingerprint pinned");
    tls.write_all(
        format!("GET /healthz HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n").as_bytes(),
    )
    .await
    .expect("write");
    let mut body = Vec::new();
    let _ = tls.read_to_end(&mut body).await;
    let text = String::from_utf8_lossy(&body);
    assert!(text.starts_with("HTTP/1.1 200"), "{text}");
    assert!(text.contains("\"control_loop\":\"running\""), "{text}");
    // Plain HTTP on the TLS port gets nothing.
    let mut plain = TcpStream::connect(&addr).await.expect("connect");
    plain
        .write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
        .await
        .expect("write");
    let mut buf = Vec::new();
    let _ = tokio::time::timeout(Duration::from_secs(6), plain.read_to_end(&mut buf)).await;
    assert!(!String::from_utf8_lossy(&buf).contains("running"));
    let _ = child.kill();
    let _ = child.wait();
}
