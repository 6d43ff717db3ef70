//! `coop-teleop loadtest` against the real console with tiny phases: it finishes, reports every
//! phase with sane figures, finds the console's process by its port, and never moves anything.
//! No timing is asserted (machines are noisy); what the server does under each attack is the
//! tool's to report, not this test's to judge.

mod common;

use common::{Server, TOKEN};
use serde_json::Value;
use std::process::Command;

fn loadtest(server: &Server, extra: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_coop-teleop"))
        .args(["loadtest", "--url", &server.url(""), "--token", TOKEN])
        .args(["--observers", "5", "--slowloris", "5", "--phase-secs", "1"])
        // The PING flood grows today's server by a few hundred MB/s: keep it small here.
        .args(["--max-rss-mb", "300"])
        .args(extra)
        .env("RUST_LOG", "warn")
        .output()
        .expect("run coop-teleop loadtest")
}

#[test]
fn every_phase_is_measured_and_reported() {
    let server = Server::start("config/sim-paper.toml");
    let out = loadtest(&server, &["--json"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "loadtest failed: {stderr}");
    let report: Value = serde_json::from_slice(&out.stdout).expect("one JSON object");

    let phases = report["phases"].as_array().expect("phases");
    let names: Vec<&str> = phases.iter().filter_map(|p| p["phase"].as_str()).collect();
    assert_eq!(
        names,
        [
            "quiet",
            "observers",
            "stalled",
            "flood",
            "blind",
            "slowloris",
            "quiet after"
        ]
    );
    assert!(report["pid"].as_u64().is_some_and(|p| p > 0), "{report}");
    assert!(report["machine"]["nproc"].as_u64().is_some_and(|n| n >= 1));
    assert_eq!(report["server"]["command_rate_hz"], 50.0);
    assert!(
        report["sleeper"]["detail"]
            .as_str()
            .is_some_and(|d| !d.is_empty()),
        "the machine sleeper says what scheduling it got: {report}"
    );

    let quiet = &phases[0];
    assert!(
        quiet["state_rate_hz"].as_f64().is_some_and(|r| r > 0.0),
        "{quiet}"
    );
    assert!(
        quiet["rtt_ms"]["p50"].as_f64().is_some_and(|r| r > 0.0),
        "{quiet}"
    );
    assert!(quiet["rss_mb"].as_f64().is_some_and(|r| r > 0.0), "{quiet}");
    assert!(
        quiet["cpu_pct"].as_f64().is_some_and(|c| c >= 0.0),
        "{quiet}"
    );
    assert_eq!(quiet["ratios"]["rtt_p50"], 1.0);

    for p in phases {
        let name = &p["phase"];
        assert!(p["secs"].as_f64().is_some_and(|s| s >= 1.0), "{name}: {p}");
        assert!(p["overruns"].as_u64().is_some(), "{name}: {p}");
        assert!(p["machine_missed"].as_u64().is_some(), "{name}: {p}");
        assert!(p["commands_sent"].as_u64().is_some(), "{name}: {p}");
        assert!(p["notes"].as_array().is_some(), "{name}: {p}");
        // Only deadman-released commands: nothing ever moved.
        assert_eq!(p["motion_states"], 0, "{name}: {p}");
    }
    let observers = &phases[1]["details"]["observers"];
    assert_eq!(observers["connected"], 5, "{observers}");
    assert!(phases[1]["state_rate_hz"].as_f64().is_some_and(|r| r > 0.0));
    let flooder = &phases[3]["details"]["flooders"][0];
    assert!(flooder["sent"].as_u64().is_some_and(|n| n > 0), "{flooder}");
    let blind = &phases[4]["details"]["blind_operator"];
    assert!(blind["took_over_at_s"].as_f64().is_some(), "{blind}");
    assert!(
        blind["commands_sent"].as_u64().is_some_and(|n| n > 0),
        "{blind}"
    );
    let slow = &phases[5]["details"]["slowloris"];
    assert_eq!(slow["connected"], 5, "{slow}");

    // The probe is the operator again at the end, and the console still serves.
    let after = &phases[6];
    assert!(after["rtt_ms"]["p50"].as_f64().is_some(), "{after}");
    assert!(
        after["state_rate_hz"].as_f64().is_some_and(|r| r > 0.0),
        "{after}"
    );
    assert!(server.terminate().success());
}

#[test]
fn prints_a_table_and_refuses_a_wrong_token() {
    let server = Server::start("config/sim-paper.toml");
    let out = loadtest(&server, &["--phases", "observers"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("| phase "), "{text}");
    for row in ["| quiet ", "| observers ", "| quiet after "] {
        assert!(text.contains(row), "no row {row:?}:\n{text}");
    }
    assert!(text.contains("(×1.00)"), "{text}");
    assert!(
        text.contains("- observers: 5/5 observers connected"),
        "{text}"
    );

    let wrong = Command::new(env!("CARGO_BIN_EXE_coop-teleop"))
        .args([
            "loadtest",
            "--url",
            &server.url(""),
            "--token",
            "not-the-token",
        ])
        .output()
        .expect("run coop-teleop loadtest");
    assert!(!wrong.status.success());
    let err = String::from_utf8_lossy(&wrong.stderr);
    assert!(err.contains("refused"), "{err}");
}
