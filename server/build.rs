//! Build script: makes sure the web UI's npm dependencies (three.js, and playwright-core for the
//! browser tests) are installed from `web/package-lock.json` before the assets are embedded, so
//! `cargo run --release` on a fresh clone needs no separate build step. Runs `npm ci` only when
//! `web/node_modules` is missing or older than the lock file; it needs Node.js/npm (and the npm
//! registry, or an npm cache) the first time only.

use std::path::Path;
use std::process::Command;

fn main() {
    println!("cargo:rerun-if-changed=web/package-lock.json");
    println!("cargo:rerun-if-changed=web/package.json");
    println!("cargo:rerun-if-changed=web/static");
    let web = Path::new("web");
    let marker = web.join("node_modules/three/build/three.module.js");
    let lock = web.join("package-lock.json");
    // npm writes node_modules/.package-lock.json on every install: older than the lock file
    // means the lock changed since.
    let modified = |p: &Path| p.metadata().and_then(|m| m.modified()).ok();
    let installed = modified(&web.join("node_modules/.package-lock.json"));
    let stale = !marker.exists()
        || matches!((installed, modified(&lock)), (Some(i), Some(l)) if i < l)
        || installed.is_none();
    if !stale {
        return;
    }
    let npm = if cfg!(windows) { "npm.cmd" } else { "npm" };
    let status = Command::new(npm)
        .args(["ci", "--no-audit", "--no-fund", "--loglevel=error"])
        .current_dir(web)
        .status();
    match status {
        Ok(s) if s.success() && marker.exists() => {}
        Ok(s) => panic!(
            "`npm ci` in web/ failed ({s}): the web UI needs three.js from the npm registry. \
             Check network access to registry.npmjs.org, then rebuild."
        ),
        Err(e) => panic!(
            "cannot run `npm` ({e}): Node.js 18+ with npm is needed once to fetch three.js for the web UI \
             (Debian/Ubuntu: `sudo apt-get install nodejs npm`), then rebuild."
        ),
    }
}
