//! The web UI's static files, embedded in the binary at build time (release) so the one binary
//! runs anywhere, including on an offline lab network: our own `web/static/`, and the npm
//! libraries the UI imports, vendored in `web/vendor/three/` (three.js) and `web/vendor/uplot/`
//! (uPlot, the plot panel's charts) — version, source and SHA-256 of each file in the folder's
//! README.md and SHA256SUMS; `web/vendor/update-three.sh VERSION` and `update-uplot.sh VERSION`
//! replace them — so building needs neither Node.js nor a network.
//!
//! Served light: every text file gzip-compressed once (on its first request, then kept), with a
//! strong `ETag` (its SHA-256) answered by `304 Not Modified`. `index.html` names every other
//! file under a content-hashed prefix — `/s/HASH/…` for ours, `/vendor/three/HASH/…` and
//! `/vendor/uplot/HASH/…` for the libraries, each HASH covering its whole folder — so those are cached for a year
//! (`immutable`) and a new build changes their URLs; relative imports between the modules keep
//! to the same prefix. `index.html` itself, and the plain paths (`/js/main.js`), are
//! revalidated on every load (`no-cache`).

use axum::extract::Path;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use rust_embed::RustEmbed;
use std::borrow::Cow;
use std::collections::HashMap;
use std::io::Write;
use std::sync::{Arc, OnceLock};

#[derive(RustEmbed)]
#[folder = "web/static/"]
struct Static;

#[derive(RustEmbed)]
#[folder = "web/vendor/three/"]
#[include = "build/three.module.js"]
#[include = "build/three.core.js"]
#[include = "examples/jsm/controls/OrbitControls.js"]
#[include = "LICENSE"]
struct Three;

#[derive(RustEmbed)]
#[folder = "web/vendor/uplot/"]
#[include = "dist/uPlot.esm.js"]
#[include = "dist/uPlot.min.css"]
#[include = "LICENSE"]
struct Uplot;

/// How long a file under a content-hashed path may be cached.
const IMMUTABLE: &str = "public, max-age=31536000, immutable";
/// Files under their plain paths, and `index.html`: ask every time (cheap with the ETag).
const REVALIDATE: &str = "no-cache";

/// Which embedded folder a file comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum Folder {
    Static,
    Three,
    Uplot,
}

impl Folder {
    fn get(self, path: &str) -> Option<rust_embed::EmbeddedFile> {
        match self {
            Folder::Static => Static::get(path),
            Folder::Three => Three::get(path),
            Folder::Uplot => Uplot::get(path),
        }
    }

    fn files(self) -> Vec<Cow<'static, str>> {
        match self {
            Folder::Static => Static::iter().collect(),
            Folder::Three => Three::iter().collect(),
            Folder::Uplot => Uplot::iter().collect(),
        }
    }

    /// The first 12 hex digits of the SHA-256 over every file of the folder (path and hash).
    fn hash(self) -> &'static str {
        static HASHES: OnceLock<[String; 3]> = OnceLock::new();
        let [ours, three, uplot] =
            HASHES.get_or_init(|| [Folder::Static, Folder::Three, Folder::Uplot].map(folder_hash));
        match self {
            Folder::Static => ours,
            Folder::Three => three,
            Folder::Uplot => uplot,
        }
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn folder_hash(folder: Folder) -> String {
    let mut files = folder.files();
    files.sort();
    let mut ctx = ring::digest::Context::new(&ring::digest::SHA256);
    for path in files {
        if let Some(file) = folder.get(&path) {
            ctx.update(path.as_bytes());
            ctx.update(&file.metadata.sha256_hash());
        }
    }
    let mut h = hex(ctx.finish().as_ref());
    h.truncate(12);
    h
}

/// `index.html` with every local URL under its content-hashed prefix.
fn index_html() -> &'static str {
    static INDEX: OnceLock<String> = OnceLock::new();
    INDEX.get_or_init(|| {
        let Some(file) = Static::get("index.html") else {
            return String::from(
                "<!doctype html><title>coop-teleop</title><p>index.html is missing from this build",
            );
        };
        let html = String::from_utf8_lossy(&file.data);
        let ours = Folder::Static.hash();
        let three = Folder::Three.hash();
        let uplot = Folder::Uplot.hash();
        let html = html
            .replace("\"/vendor/three/", &format!("\"/vendor/three/{three}/"))
            .replace("\"/vendor/uplot/", &format!("\"/vendor/uplot/{uplot}/"))
            .replace("src=\"/js/", &format!("src=\"/s/{ours}/js/"));
        ours_stylesheets(&html, ours)
    })
}

/// Every `href="/FILE"` of ours (not under `/vendor/`) as `href="/s/HASH/FILE"`.
fn ours_stylesheets(html: &str, ours: &str) -> String {
    const HREF: &str = "href=\"/";
    let mut out = String::with_capacity(html.len() + 64);
    let mut rest = html;
    while let Some(at) = rest.find(HREF) {
        let (head, tail) = rest.split_at(at + HREF.len());
        out.push_str(head);
        if !tail.starts_with("vendor/") && !tail.starts_with('"') {
            out.push_str(&format!("s/{ours}/"));
        }
        rest = tail;
    }
    out.push_str(rest);
    out
}

/// Whether a file of this MIME type is worth compressing.
fn compressible(mime: &str) -> bool {
    mime.starts_with("text/")
        || mime.contains("javascript")
        || mime.contains("json")
        || mime.contains("svg")
}

/// Whether the request's `Accept-Encoding` takes gzip (`gzip;q=0` refuses it).
fn accepts_gzip(headers: &HeaderMap) -> bool {
    headers
        .get_all(header::ACCEPT_ENCODING)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|item| {
            let mut parts = item.split(';');
            let name = parts.next().unwrap_or("").trim();
            let refused = parts.any(|p| {
                p.trim()
                    .strip_prefix("q=")
                    .and_then(|q| q.trim().parse::<f64>().ok())
                    .is_some_and(|q| q <= 0.0)
            });
            (name.eq_ignore_ascii_case("gzip") || name == "*") && !refused
        })
}

fn gzip(data: &[u8]) -> Option<Vec<u8>> {
    let mut enc = flate2::write::GzEncoder::new(
        Vec::with_capacity(data.len() / 3),
        flate2::Compression::best(),
    );
    enc.write_all(data).ok()?;
    enc.finish().ok()
}

/// The gzip of an embedded file, made once and kept (per content: a debug build reads the
/// files from disk, and an edited file is compressed anew); `None` when it would not be smaller.
fn gzipped(folder: Folder, path: &str, sha256: [u8; 32], data: &[u8]) -> Option<Arc<Vec<u8>>> {
    type Key = (Folder, String, [u8; 32]);
    type Cache = std::sync::Mutex<HashMap<Key, Arc<OnceLock<Option<Arc<Vec<u8>>>>>>>;
    static CACHE: OnceLock<Cache> = OnceLock::new();
    let slot = {
        let mut map = CACHE
            .get_or_init(Default::default)
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        Arc::clone(map.entry((folder, path.to_string(), sha256)).or_default())
    };
    // Compressed outside the map's lock: other files are served meanwhile.
    slot.get_or_init(|| gzip(data).filter(|z| z.len() < data.len()).map(Arc::new))
        .clone()
}

/// A file's body, headers and status for this request.
fn respond(
    body: Cow<'static, [u8]>,
    mime: &str,
    etag: String,
    cache: &'static str,
    gz: Option<Arc<Vec<u8>>>,
    request: &HeaderMap,
) -> Response {
    let etag = format!("\"{etag}\"");
    let mut headers = HeaderMap::new();
    let text = |s: &str| HeaderValue::from_str(s).unwrap_or_else(|_| HeaderValue::from_static(""));
    headers.insert(header::CONTENT_TYPE, text(mime));
    headers.insert(header::CACHE_CONTROL, HeaderValue::from_static(cache));
    headers.insert(header::ETAG, text(&etag));
    if compressible(mime) {
        headers.insert(header::VARY, HeaderValue::from_static("accept-encoding"));
    }
    let matches = request
        .get_all(header::IF_NONE_MATCH)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|t| t.trim() == etag || t.trim() == "*");
    if matches {
        return (StatusCode::NOT_MODIFIED, headers).into_response();
    }
    match gz {
        Some(z) if accepts_gzip(request) => {
            headers.insert(header::CONTENT_ENCODING, HeaderValue::from_static("gzip"));
            (headers, z.as_ref().clone()).into_response()
        }
        _ => (headers, body.into_owned()).into_response(),
    }
}

/// Serves an embedded file (compressed where it pays), or a 404.
async fn serve(folder: Folder, path: String, cache: &'static str, request: HeaderMap) -> Response {
    let Some(file) = folder.get(&path) else {
        // The path is not echoed back: nothing a client sends is reflected into a page.
        return (StatusCode::NOT_FOUND, "no such file\n").into_response();
    };
    let mime = file.metadata.mimetype().to_string();
    let sha256 = file.metadata.sha256_hash();
    let etag = hex(&sha256);
    let gz = if compressible(&mime) {
        let data = file.data.clone();
        tokio::task::spawn_blocking(move || gzipped(folder, &path, sha256, &data))
            .await
            .ok()
            .flatten()
    } else {
        None
    };
    respond(file.data, &mime, etag, cache, gz, &request)
}

/// SHA-256 (base64) of each inline `<script>` of `index.html` (its import map), for the
/// Content-Security-Policy: the page's only inline script, allowed by hash, not wholesale.
pub(super) fn inline_script_hashes() -> Vec<String> {
    use base64::Engine;
    let html = index_html();
    let mut hashes = Vec::new();
    let mut rest = html;
    while let Some(open) = rest.find("<script") {
        rest = &rest[open..];
        let Some(tag_end) = rest.find('>') else { break };
        let tag = &rest[..tag_end];
        let body_start = tag_end + 1;
        let Some(close) = rest[body_start..].find("</script>") else {
            break;
        };
        if !tag.contains("src=") {
            let body = &rest[body_start..body_start + close];
            let digest = ring::digest::digest(&ring::digest::SHA256, body.as_bytes());
            hashes.push(base64::engine::general_purpose::STANDARD.encode(digest.as_ref()));
        }
        rest = &rest[body_start + close..];
    }
    hashes
}

/// `GET /`.
pub(super) async fn index(request: HeaderMap) -> Response {
    let html = index_html();
    let digest = ring::digest::digest(&ring::digest::SHA256, html.as_bytes());
    let gz = {
        static GZ: OnceLock<Option<Arc<Vec<u8>>>> = OnceLock::new();
        GZ.get_or_init(|| gzip(html.as_bytes()).map(Arc::new))
            .clone()
    };
    respond(
        Cow::Borrowed(html.as_bytes()),
        "text/html; charset=utf-8",
        hex(digest.as_ref()),
        REVALIDATE,
        gz,
        &request,
    )
}

/// `GET /{path}`: our files (plain, or under `s/HASH/`), three.js under `vendor/three/` and
/// uPlot under `vendor/uplot/` (plain, or under `vendor/NAME/HASH/`). A hashed path with another
/// build's hash is a 404: the page that asks is stale and reloads.
pub(super) async fn file(Path(path): Path<String>, request: HeaderMap) -> Response {
    let hashed = |rest: &str, folder: Folder| {
        rest.split_once('/')
            .filter(|(h, _)| *h == folder.hash())
            .map(|(_, p)| p.to_string())
    };
    for (prefix, folder) in [
        ("vendor/three/", Folder::Three),
        ("vendor/uplot/", Folder::Uplot),
    ] {
        if let Some(rest) = path.strip_prefix(prefix) {
            return match hashed(rest, folder) {
                Some(p) => serve(folder, p, IMMUTABLE, request).await,
                None => serve(folder, rest.to_string(), REVALIDATE, request).await,
            };
        }
    }
    if let Some(rest) = path.strip_prefix("s/") {
        return match hashed(rest, Folder::Static) {
            Some(p) => serve(Folder::Static, p, IMMUTABLE, request).await,
            None => (StatusCode::NOT_FOUND, "no such file\n").into_response(),
        };
    }
    serve(Folder::Static, path, REVALIDATE, request).await
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeSet;

    /// Every file of a vendored library, as the server embeds it, still has the SHA-256
    /// recorded in its `SHA256SUMS`, and every file it serves is recorded.
    fn vendored_matches_its_checksums(folder: Folder, name: &str, script: &str) {
        let sums_path = format!(
            "{}/web/vendor/{name}/SHA256SUMS",
            env!("CARGO_MANIFEST_DIR")
        );
        let sums = std::fs::read_to_string(&sums_path)
            .unwrap_or_else(|e| panic!("read web/vendor/{name}/SHA256SUMS: {e}"));
        let mut recorded = BTreeSet::new();
        let mut wrong = Vec::new();
        for line in sums.lines().filter(|l| !l.trim().is_empty()) {
            let (want, path) = line
                .split_once("  ")
                .unwrap_or_else(|| panic!("not a `sha256sum` line in SHA256SUMS: {line:?}"));
            let file = folder
                .get(path)
                .unwrap_or_else(|| panic!("SHA256SUMS lists {path}, which is not embedded"));
            let got = hex(&file.metadata.sha256_hash());
            if got != want {
                wrong.push(format!("{path}: recorded {want}, found {got}"));
            }
            recorded.insert(path.to_string());
        }
        assert!(
            wrong.is_empty(),
            "vendored {name} files differ from web/vendor/{name}/SHA256SUMS (re-vendor with \
             `web/vendor/{script} VERSION` instead of editing them):\n{}",
            wrong.join("\n")
        );
        let embedded: BTreeSet<String> =
            folder.files().into_iter().map(|p| p.into_owned()).collect();
        assert_eq!(
            embedded, recorded,
            "the files embedded from web/vendor/{name}/ and those in its SHA256SUMS differ"
        );
    }

    /// three.js: an accidental edit, or a file changed without `update-three.sh`, fails CI.
    #[test]
    fn vendored_three_matches_its_checksums() {
        vendored_matches_its_checksums(Folder::Three, "three", "update-three.sh");
    }

    /// uPlot: an accidental edit, or a file changed without `update-uplot.sh`, fails CI.
    #[test]
    fn vendored_uplot_matches_its_checksums() {
        vendored_matches_its_checksums(Folder::Uplot, "uplot", "update-uplot.sh");
    }

    #[test]
    fn index_names_every_local_file_under_its_content_hash() {
        let html = index_html();
        let ours = Folder::Static.hash();
        let three = Folder::Three.hash();
        assert_eq!(ours.len(), 12);
        assert!(
            html.contains(&format!("src=\"/s/{ours}/js/main.js\"")),
            "{html}"
        );
        assert!(
            html.contains(&format!("href=\"/s/{ours}/style.css\"")),
            "{html}"
        );
        assert!(
            html.contains(&format!("href=\"/s/{ours}/panel.css\"")),
            "{html}"
        );
        assert!(
            html.contains(&format!("\"/vendor/three/{three}/build/three.module.js\"")),
            "{html}"
        );
        let uplot = Folder::Uplot.hash();
        assert!(
            html.contains(&format!("\"/vendor/uplot/{uplot}/dist/uPlot.esm.js\"")),
            "{html}"
        );
        assert!(
            html.contains(&format!(
                "href=\"/vendor/uplot/{uplot}/dist/uPlot.min.css\""
            )),
            "{html}"
        );
        assert_eq!(
            inline_script_hashes().len(),
            1,
            "the import map, hashed as served"
        );
    }

    #[test]
    fn gzip_is_taken_only_when_accepted() {
        let h = |v: &str| {
            let mut m = HeaderMap::new();
            m.insert(
                header::ACCEPT_ENCODING,
                HeaderValue::from_str(v).expect("header"),
            );
            m
        };
        assert!(accepts_gzip(&h("gzip, deflate, br, zstd")));
        assert!(accepts_gzip(&h("br;q=1.0, gzip;q=0.5")));
        assert!(!accepts_gzip(&h("gzip;q=0")));
        assert!(!accepts_gzip(&h("br")));
        assert!(!accepts_gzip(&HeaderMap::new()));
    }
}
