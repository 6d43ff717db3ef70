//! The web console in a real browser: starts the real `coop-teleop` binary on a free port and
//! runs `node web/tests/browser.mjs <base-url> <token> <artifact-dir> <tuned-url> <tuned-json>
//! <mortal-url> <mortal-pid> <record-dir>` (headless Chromium through playwright-core), which loads the
//! operator and observer pages and checks them end to end, at desktop, tablet and phone sizes.
//! A second console runs the paper's simulation with the rules the UI takes from `hello` changed
//! from their defaults ([`TUNED`]): the page must follow them. A third one is there to be killed
//! (browser.mjs sends it SIGKILL): the page must show it lost the server. The first one records
//! into a temporary `<record-dir>` when the page's record toggle asks (`[record] dir`).
//! Needs Node.js 20+ with npm (the preflight runs `npm ci` in `web/` when playwright-core is
//! missing or older than `web/package-lock.json`) and Chromium (`CHROMIUM` or
//! `/usr/bin/chromium`): a missing one fails the test with what to install — never a skip.
//! The operator view's screenshot is kept as `tests/artifacts/operator-view.png`, and one per
//! layout as `tests/artifacts/layout-WxH.png`.
//! A second test records a short session (`serve --record`), serves it with `coop-teleop
//! replay` and runs `node web/tests/replay.mjs <replay-url> <artifact-dir>`: the timeline, play,
//! pause and seek in the page (screenshots `tests/artifacts/replay-WxH.png`). A third starts
//! two rosbridge test peers as the drivers of two mobile manipulators localised by their
//! odometry and runs `node web/tests/odometry.mjs <base-url> <token> <artifact-dir>
//! <starts-json>`: the drift flagged on every page, re-anchoring asked, refused while driving,
//! done at rest (screenshots `tests/artifacts/odometry-*.png`). They run one after the other.

mod common;

use common::rosbridge::{Flavour, Peer, ideal_arm, odometry_unit};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The whole browser run; browser.mjs itself takes well under a minute.
const NODE_TIMEOUT: Duration = Duration::from_secs(180);

/// The second console's changes to `config/sim-paper.toml` (table, key, value): a watchdog, a
/// command rate (well above the 100 Hz the page once capped it at) and strain thresholds that
/// are not the defaults (0.2 s, 50 Hz, 6 and 15 mm), so a UI that copies those fails.
const TUNED: [(&str, &str, &str); 4] = [
    ("control", "watchdog_s", "0.15"),
    ("server", "command_rate_hz", "150"),
    ("control.strain", "warn_m", "0.000001"),
    ("control.strain", "freeze_m", "0.03"),
];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn chromium() -> PathBuf {
    let path = std::env::var_os("CHROMIUM")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/usr/bin/chromium"));
    assert!(
        path.exists(),
        "Chromium not found at {}: the browser test needs it. Install it \
         (`apt-get install -y chromium`) or point CHROMIUM at a Chromium binary.",
        path.display()
    );
    path
}

fn node_ok(root: &Path) {
    let version = Command::new("node").arg("--version").output();
    assert!(
        version.as_ref().is_ok_and(|o| o.status.success()),
        "Node.js (`node`) is needed to drive the browser test: install Node.js 20 or newer with \
         npm (Debian/Ubuntu: `sudo apt-get install nodejs npm`)"
    );
    npm_ci_if_stale(&root.join("web"));
}

/// Installs the browser test's driver (playwright-core, the only npm package) from
/// `web/package-lock.json` with `npm ci` when it is missing or the lock file changed since the
/// last install (npm writes `node_modules/.package-lock.json` on every install). Needs npm and
/// the npm registry (or an npm cache) then; building and running the console never do.
fn npm_ci_if_stale(web: &Path) {
    let marker = web.join("node_modules/playwright-core/package.json");
    let modified = |p: &Path| p.metadata().and_then(|m| m.modified()).ok();
    let installed = modified(&web.join("node_modules/.package-lock.json"));
    let lock = modified(&web.join("package-lock.json"));
    let stale = !marker.exists()
        || installed.is_none()
        || matches!((installed, lock), (Some(i), Some(l)) if i < l);
    if !stale {
        return;
    }
    let npm = if cfg!(windows) { "npm.cmd" } else { "npm" };
    let output = Command::new(npm)
        .args(["ci", "--no-audit", "--no-fund", "--loglevel=error"])
        .current_dir(web)
        .output();
    match output {
        Ok(o) if o.status.success() && marker.exists() => {}
        Ok(o) => panic!(
            "`npm ci` in web/ failed ({}): the browser test needs playwright-core from \
             web/package-lock.json; check access to the npm registry, then rerun.\n{}{}",
            o.status,
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        ),
        Err(e) => panic!(
            "cannot run `npm` ({e}): the browser test installs playwright-core with it. Install \
             Node.js 20+ with npm (Debian/Ubuntu: `sudo apt-get install nodejs npm`)"
        ),
    }
}

/// `config/sim-paper.toml` with [`TUNED`] applied (a key replaced in its table, or added to it,
/// or the table added), written to `path` and accepted by `check-config`.
fn write_tuned_config(path: &Path) {
    let shipped = std::fs::read_to_string(root().join("config/sim-paper.toml"))
        .expect("read config/sim-paper.toml");
    let mut lines: Vec<String> = shipped.lines().map(str::to_string).collect();
    for (table, key, value) in TUNED {
        let header = format!("[{table}]");
        let setting = format!("{key} = {value}");
        let Some(at) = lines.iter().position(|l| l.trim() == header) else {
            lines.extend([String::new(), header, setting]);
            continue;
        };
        let end = (at + 1..lines.len())
            .find(|&i| lines[i].trim_start().starts_with('['))
            .unwrap_or(lines.len());
        let is_key = |l: &String| l.split('=').next().is_some_and(|k| k.trim() == key);
        match (at + 1..end).find(|&i| is_key(&lines[i])) {
            Some(i) => lines[i] = setting,
            None => lines.insert(at + 1, setting),
        }
    }
    std::fs::write(path, lines.join("\n") + "\n").expect("write the tuned config");
    let check = Command::new(env!("CARGO_BIN_EXE_coop-teleop"))
        .arg("check-config")
        .arg(path)
        .output()
        .expect("run coop-teleop check-config");
    assert!(
        check.status.success(),
        "check-config refuses the tuned config {}:\n{}{}",
        path.display(),
        String::from_utf8_lossy(&check.stdout),
        String::from_utf8_lossy(&check.stderr)
    );
}

/// [`TUNED`] as the JSON object browser.mjs checks against, `{"watchdog_s": 0.15, …}`.
fn tuned_json() -> String {
    let fields: serde_json::Map<String, serde_json::Value> = TUNED
        .iter()
        .map(|(_, key, value)| {
            let v: f64 = value.parse().expect("TUNED values are numbers");
            (key.to_string(), serde_json::json!(v))
        })
        .collect();
    serde_json::Value::Object(fields).to_string()
}

/// `config/sim-paper.toml` (what `serve` runs by default) with `[record] dir` set to `dir`.
fn write_recording_config(path: &Path, dir: &Path) {
    let shipped = std::fs::read_to_string(root().join("config/sim-paper.toml"))
        .expect("read config/sim-paper.toml");
    assert!(
        !shipped.lines().any(|l| l.trim() == "[record]"),
        "config/sim-paper.toml has a [record] table now: set its dir instead of adding one"
    );
    let dir = dir.to_str().expect("a UTF-8 temp path");
    std::fs::write(path, format!("{shipped}\n[record]\ndir = {dir:?}\n"))
        .expect("write the recording config");
}

/// One node script's run: how it ended (`None`: killed after [`NODE_TIMEOUT`]) and its output.
struct NodeRun {
    status: Option<std::process::ExitStatus>,
    stdout: String,
    stderr: String,
}

impl NodeRun {
    /// Fails the test unless the script passed; prints its log.
    fn passed(&self) {
        let (stdout, stderr) = (&self.stdout, &self.stderr);
        match self.status {
            Some(s) if s.success() => print!("{stdout}"),
            Some(s) => panic!("browser checks failed ({s}):\n{stdout}\n{stderr}"),
            None => panic!(
                "browser checks did not finish within {} s:\n{stdout}\n{stderr}",
                NODE_TIMEOUT.as_secs()
            ),
        }
    }
}

/// Runs `node SCRIPT ARGS…` in `web/` with Chromium, killed after [`NODE_TIMEOUT`].
fn run_node(root: &Path, chromium: &Path, script: &str, args: &[String]) -> NodeRun {
    let mut node = Command::new("node")
        .arg(root.join(script))
        .args(args)
        .current_dir(root.join("web"))
        .env("CHROMIUM", chromium)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("run node {script}: {e}"));
    let mut out = node.stdout.take().expect("node stdout");
    let mut err = node.stderr.take().expect("node stderr");
    let out_reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = out.read_to_string(&mut s);
        s
    });
    let err_reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = err.read_to_string(&mut s);
        s
    });
    let started = Instant::now();
    let status = loop {
        if let Some(status) = node.try_wait().expect("wait for node") {
            break Some(status);
        }
        if started.elapsed() > NODE_TIMEOUT {
            let _ = node.kill();
            let _ = node.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    NodeRun {
        status,
        stdout: out_reader.join().unwrap_or_default(),
        stderr: err_reader.join().unwrap_or_default(),
    }
}

/// The browser runs one at a time: two Chromiums on a small machine would time each other out.
static ONE_BROWSER: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// What a browser test needs first: its turn, the repository, Chromium, Node with
/// playwright-core, and the artifact directory.
fn prepare() -> (
    std::sync::MutexGuard<'static, ()>,
    PathBuf,
    PathBuf,
    PathBuf,
) {
    let one = ONE_BROWSER
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let root = root();
    let chromium = chromium();
    node_ok(&root);
    let artifacts = root.join("tests/artifacts");
    std::fs::create_dir_all(&artifacts).expect("create tests/artifacts");
    (one, root, chromium, artifacts)
}

#[test]
fn web_console_in_headless_chromium() {
    let (_one, root, chromium, artifacts) = prepare();
    // The real binary on a free port (`serve --bind 127.0.0.1:0 --operator-token …`, address
    // read from its `listening on` line), killed on drop — also when this test fails.
    let record_dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("browser-recordings");
    let _ = std::fs::remove_dir_all(&record_dir);
    std::fs::create_dir_all(&record_dir).expect("create the recording directory");
    let recording_config = Path::new(env!("CARGO_TARGET_TMPDIR")).join("browser-recording.toml");
    write_recording_config(&recording_config, &record_dir);
    let server = common::Server::start(recording_config.to_str().expect("a UTF-8 temp path"));
    let base = server.url("");
    let tuned_config = Path::new(env!("CARGO_TARGET_TMPDIR")).join("browser-tuned.toml");
    write_tuned_config(&tuned_config);
    let tuned = common::Server::start(tuned_config.to_str().expect("a UTF-8 temp path"));
    let mortal = common::Server::start_with(&["serve"]);
    let token = common::TOKEN;

    let run = run_node(
        &root,
        &chromium,
        "web/tests/browser.mjs",
        &[
            base,
            token.to_string(),
            artifacts.display().to_string(),
            tuned.url(""),
            tuned_json(),
            mortal.url(""),
            mortal.pid().to_string(),
            record_dir.display().to_string(),
        ],
    );
    drop(server);
    drop(tuned);
    drop(mortal);
    run.passed();
    assert!(
        artifacts.join("operator-view.png").exists(),
        "the operator view screenshot was not written"
    );
}

/// Records a session in which the operator drives dingo.base forward for 2 s (`serve
/// --record`, SIGTERM), and returns the file.
fn record_a_drive(dir: &Path) -> PathBuf {
    let _ = std::fs::remove_dir_all(dir);
    let server = common::Server::start_recording(dir);
    tokio::runtime::Runtime::new()
        .expect("runtime")
        .block_on(async {
            let mut op = common::Operator::connect(&server).await;
            op.select(1, &["dingo.base"]).await;
            op.arm_and_drive([0.8, 0.0, 0.0, 0.0, 0.0, 0.0]).await;
            tokio::time::sleep(Duration::from_secs(2)).await;
            op.set([0.0; 6], false);
            tokio::time::sleep(Duration::from_millis(500)).await;
        });
    assert!(server.terminate().success(), "serve --record ends cleanly");
    common::the_recording(dir)
}

#[test]
fn replay_timeline_in_headless_chromium() {
    let (_one, root, chromium, artifacts) = prepare();
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("browser-replay");
    let file = record_a_drive(&dir);
    let replay = common::Server::start_replay(&file, &[]);
    let run = run_node(
        &root,
        &chromium,
        "web/tests/replay.mjs",
        &[replay.url(""), artifacts.display().to_string()],
    );
    drop(replay);
    run.passed();
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn odometry_console_in_headless_chromium() {
    let (_one, root, chromium, artifacts) = prepare();
    // Two drivers behind their own bridges (the test peer integrates the console's velocity
    // commands into odometry) and an ideal arm on each.
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    let starts = [
        ("husky", 0.5, [0.3, -0.4, 0.1]),
        ("dingo", -0.5, [0.3, 0.4, 0.1]),
    ];
    let peers = starts.map(|_| Peer::start(&rt, Flavour::Ros1));
    let mut text = String::from("name = \"odometry pair\"\n[localisation]\nsource = \"ros\"\n");
    for (peer, (id, y, ee)) in peers.iter().zip(starts) {
        peer.simulate_base(&format!("/{id}/cmd_vel"), &format!("/{id}/odom"));
        ideal_arm(peer, id, ee);
        text += &odometry_unit(id, y, peer);
    }
    let config = Path::new(env!("CARGO_TARGET_TMPDIR")).join("browser-odometry.toml");
    std::fs::write(&config, text).expect("write the odometry config");
    let server = common::Server::start(config.to_str().expect("a UTF-8 temp path"));
    let starts_json = serde_json::Value::Object(
        starts
            .iter()
            .map(|(id, y, _)| (id.to_string(), serde_json::json!([0.0, y])))
            .collect(),
    );
    let run = run_node(
        &root,
        &chromium,
        "web/tests/odometry.mjs",
        &[
            server.url(""),
            common::TOKEN.to_string(),
            artifacts.display().to_string(),
            starts_json.to_string(),
        ],
    );
    drop(server);
    run.passed();
}
