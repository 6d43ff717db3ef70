//! Build script with one job: rebuild when a file under `web/static/` or `web/vendor/` is added
//! or removed, so a release binary never embeds (rust-embed) a stale list of web UI files. Edits
//! to existing files are tracked by the compiler already; a new file is not. It runs no tools:
//! building needs neither Node.js nor a network (three.js is vendored in `web/vendor/three/`).

fn main() {
    println!("cargo:rerun-if-changed=web/static");
    println!("cargo:rerun-if-changed=web/vendor");
}
