//! The web UI's static files, embedded in the binary at build time (release) so the one binary
//! runs anywhere, including on an offline lab network: our own `web/static/`, and the three.js
//! files the UI imports (from `web/node_modules/three`, installed from the npm lock file by the
//! build script).

use axum::extract::Path;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use rust_embed::RustEmbed;

#[derive(RustEmbed)]
#[folder = "web/static/"]
struct Static;

#[derive(RustEmbed)]
#[folder = "web/node_modules/three/"]
#[include = "build/three.module.js"]
#[include = "build/three.core.js"]
#[include = "examples/jsm/controls/OrbitControls.js"]
#[include = "LICENSE"]
struct Three;

fn serve(data: Option<rust_embed::EmbeddedFile>, path: &str) -> Response {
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
        None => (StatusCode::NOT_FOUND, format!("no such file: /{path}")).into_response(),
    }
}

/// `GET /`.
pub async fn index() -> Response {
    serve(Static::get("index.html"), "index.html")
}

/// `GET /{path}`: our files, and three.js under `/vendor/three/`.
pub async fn file(Path(path): Path<String>) -> Response {
    match path.strip_prefix("vendor/three/") {
        Some(rest) => serve(Three::get(rest), &path),
        None => serve(Static::get(&path), &path),
    }
}
