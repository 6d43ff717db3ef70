//! The web UI's static files, embedded in the binary at build time (release) so the one binary
//! runs anywhere, including on an offline lab network: our own `web/static/`, and the three.js
//! files the UI imports, vendored in `web/vendor/three/` (version, source and SHA-256 of each in
//! its README.md and SHA256SUMS; `web/vendor/update-three.sh VERSION` replaces them), so building
//! needs neither Node.js nor a network.

use axum::extract::Path;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use rust_embed::RustEmbed;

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

fn serve(data: Option<rust_embed::EmbeddedFile>) -> Response {
    match data {
        Some(file) => {
            let mime = file.metadata.mimetype().to_string();
            (
                [
                    (header::CONTENT_TYPE, mime),
                    (header::CACHE_CONTROL, "no-cache".to_string()),
                ],
                file.data.into_owned(),
            )
                .into_response()
        }
        // The path is not echoed back: nothing a client sends is reflected into a page.
        None => (StatusCode::NOT_FOUND, "no such file\n").into_response(),
    }
}

/// SHA-256 (base64) of each inline `<script>` of `index.html` (its import map), for the
/// Content-Security-Policy: the page's only inline script, allowed by hash, not wholesale.
pub(super) fn inline_script_hashes() -> Vec<String> {
    use base64::Engine;
    let Some(index) = Static::get("index.html") else {
        return Vec::new();
    };
    let html = String::from_utf8_lossy(&index.data);
    let mut hashes = Vec::new();
    let mut rest = html.as_ref();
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
pub(super) async fn index() -> Response {
    serve(Static::get("index.html"))
}

/// `GET /{path}`: our files, and three.js under `/vendor/three/`.
pub(super) async fn file(Path(path): Path<String>) -> Response {
    match path.strip_prefix("vendor/three/") {
        Some(rest) => serve(Three::get(rest)),
        None => serve(Static::get(&path)),
    }
}

#[cfg(test)]
mod tests {
    use super::Three;
    use std::collections::BTreeSet;

    /// Every vendored three.js file, as the server embeds it, still has the SHA-256 recorded in
    /// `web/vendor/three/SHA256SUMS`, and every file served under `/vendor/three/` is recorded:
    /// an accidental edit, or a file changed without `update-three.sh`, fails CI.
    #[test]
    fn vendored_three_matches_its_checksums() {
        let sums_path = concat!(env!("CARGO_MANIFEST_DIR"), "/web/vendor/three/SHA256SUMS");
        let sums = std::fs::read_to_string(sums_path).expect("read web/vendor/three/SHA256SUMS");
        let mut recorded = BTreeSet::new();
        let mut wrong = Vec::new();
        for line in sums.lines().filter(|l| !l.trim().is_empty()) {
            let (want, path) = line
                .split_once("  ")
                .unwrap_or_else(|| panic!("not a `sha256sum` line in SHA256SUMS: {line:?}"));
            let file = Three::get(path)
                .unwrap_or_else(|| panic!("SHA256SUMS lists {path}, which is not embedded"));
            let got: String = file
                .metadata
                .sha256_hash()
                .iter()
                .map(|b| format!("{b:02x}"))
                .collect();
            if got != want {
                wrong.push(format!("{path}: recorded {want}, found {got}"));
            }
            recorded.insert(path.to_string());
        }
        assert!(
            wrong.is_empty(),
            "vendored three.js files differ from web/vendor/three/SHA256SUMS (re-vendor with \
             `web/vendor/update-three.sh VERSION` instead of editing them):\n{}",
            wrong.join("\n")
        );
        let embedded: BTreeSet<String> = Three::iter().map(|p| p.into_owned()).collect();
        assert_eq!(
            embedded, recorded,
            "the files embedded from web/vendor/three/ and those in its SHA256SUMS differ"
        );
    }
}
