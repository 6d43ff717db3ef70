//! The README's protocol section against the protocol's types (issue 9): every example in it
//! is checked field for field, both ways, against the JSON Schema generated from
//! `server/protocol/` — no documented field the server does not send, no field the server sends
//! undocumented, every message type shown — and validated against that schema; every client
//! example decodes with the server's own decoder. Then the real server, over real sockets, sends
//! messages that validate against the same schema, and serves it at `GET /api/schema`.
//!
//! Examples are fenced `json` blocks right after a marker line: `<!-- protocol: server -->`
//! (server → client messages), `<!-- protocol: server fragment TYPE.FIELD -->` (one field of a
//! server message shown a second time, e.g. `state.safety` when frozen), `<!-- protocol: client
//! -->` (client → server, one per line), or `<!-- protocol: http PATH -->` (the body of
//! `GET PATH`).

mod common;

use coop_teleop::protocol::{ClientMessage, schema};
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};

/// The examples of one marker kind, each with the README line its block starts on.
#[derive(Default)]
struct Examples {
    server: Vec<(usize, Value)>,
    /// `(line, message type, field, value)`.
    fragments: Vec<(usize, String, String, Value)>,
    client: Vec<(usize, String, Value)>,
    http: Vec<(usize, String, Value)>,
}

fn readme_examples() -> Examples {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/README.md");
    let text = std::fs::read_to_string(path).expect("README.md is readable");
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Examples::default();
    let mut i = 0;
    while i < lines.len() {
        let line = lines[i].trim();
        let Some(marker) = line
            .strip_prefix("<!-- protocol:")
            .and_then(|l| l.strip_suffix("-->"))
        else {
            i += 1;
            continue;
        };
        let marker = marker.trim().to_owned();
        assert_eq!(
            lines.get(i + 1).map(|l| l.trim()),
            Some("```json"),
            "README line {}: a protocol marker must be followed by a ```json block",
            i + 1
        );
        let start = i + 2;
        let end = (start..lines.len())
            .find(|&j| lines[j].trim() == "```")
            .unwrap_or_else(|| panic!("README line {}: unterminated ```json block", i + 2));
        let block = lines[start..end].join("\n");
        let line_no = start + 1;
        if marker == "client" {
            for (k, l) in lines[start..end].iter().enumerate() {
                if l.trim().is_empty() {
                    continue;
                }
                let v: Value = serde_json::from_str(l)
                    .unwrap_or_else(|e| panic!("README line {}: not JSON: {e}", line_no + k));
                out.client.push((line_no + k, l.to_string(), v));
            }
        } else {
            let values: Vec<Value> = serde_json::Deserializer::from_str(&block)
                .into_iter::<Value>()
                .collect::<Result<_, _>>()
                .unwrap_or_else(|e| panic!("README line {line_no}: not JSON: {e}"));
            assert!(!values.is_empty(), "README line {line_no}: empty example");
            if marker == "server" {
                out.server.extend(values.into_iter().map(|v| (line_no, v)));
            } else if let Some(at) = marker.strip_prefix("server fragment ") {
                let (tag, field) = at
                    .trim()
                    .split_once('.')
                    .unwrap_or_else(|| panic!("README line {}: fragment of TYPE.FIELD", i + 1));
                out.fragments.extend(
                    values
                        .into_iter()
                        .map(|v| (line_no, tag.to_owned(), field.to_owned(), v)),
                );
            } else if let Some(path) = marker.strip_prefix("http ") {
                out.http.extend(
                    values
                        .into_iter()
                        .map(|v| (line_no, path.trim().to_owned(), v)),
                );
            } else {
                panic!("README line {}: unknown protocol marker `{marker}`", i + 1);
            }
        }
        i = end + 1;
    }
    out
}

/// Every key path of a JSON value: `a.b`, arrays as `a[]`, objects inside arrays as `a[].b`.
fn value_paths(v: &Value, at: &str, out: &mut BTreeSet<String>) {
    match v {
        Value::Object(map) => {
            for (k, child) in map {
                let p = if at.is_empty() {
                    k.clone()
                } else {
                    format!("{at}.{k}")
                };
                out.insert(p.clone());
                value_paths(child, &p, out);
            }
        }
        Value::Array(items) => {
            for item in items {
                value_paths(item, &format!("{at}[]"), out);
            }
        }
        _ => {}
    }
}

/// Resolves `#/$defs/Name` in `root`.
fn resolve<'a>(root: &'a Value, reference: &str) -> &'a Value {
    let name = reference
        .strip_prefix("#/$defs/")
        .unwrap_or_else(|| panic!("unexpected $ref {reference}"));
    &root["$defs"][name]
}

/// Every key path a schema allows, the union over its alternatives (`oneOf`, `anyOf`,
/// `allOf`, `$ref`, `items`, `properties`).
fn schema_paths(root: &Value, node: &Value, at: &str, depth: usize, out: &mut BTreeSet<String>) {
    assert!(depth < 64, "schema recursion at {at}");
    let Value::Object(node) = node else {
        return; // `true`: anything, no named keys
    };
    if let Some(Value::String(r)) = node.get("$ref") {
        schema_paths(root, resolve(root, r), at, depth + 1, out);
    }
    for key in ["oneOf", "anyOf", "allOf"] {
        if let Some(Value::Array(alternatives)) = node.get(key) {
            for a in alternatives {
                schema_paths(root, a, at, depth + 1, out);
            }
        }
    }
    if let Some(Value::Object(props)) = node.get("properties") {
        for (k, child) in props {
            let p = if at.is_empty() {
                k.clone()
            } else {
                format!("{at}.{k}")
            };
            out.insert(p.clone());
            schema_paths(root, child, &p, depth + 1, out);
        }
    }
    if let Some(items) = node.get("items") {
        schema_paths(root, items, &format!("{at}[]"), depth + 1, out);
    }
    if let Some(Value::Array(items)) = node.get("prefixItems") {
        for item in items {
            schema_paths(root, item, &format!("{at}[]"), depth + 1, out);
        }
    }
}

/// The schema of property `field` of `node` (following `$ref` and `allOf`).
fn field_subschema(root: &Value, node: &Value, field: &str) -> Value {
    if let Some(p) = node.get("properties").and_then(|p| p.get(field)) {
        return p.clone();
    }
    if let Some(Value::String(r)) = node.get("$ref") {
        let found = field_subschema(root, resolve(root, r), field);
        if !found.is_null() {
            return found;
        }
    }
    if let Some(Value::Array(all)) = node.get("allOf") {
        for a in all {
            let found = field_subschema(root, a, field);
            if !found.is_null() {
                return found;
            }
        }
    }
    Value::Null
}

/// The alternatives of a tagged union schema, by their `type` tag.
fn variants(root: &Value) -> BTreeMap<String, &Value> {
    root["oneOf"]
        .as_array()
        .expect("a tagged union is a oneOf")
        .iter()
        .map(|alt| {
            let tag = alt["properties"]["type"]["const"]
                .as_str()
                .expect("each alternative has a const type tag");
            (tag.to_owned(), alt)
        })
        .collect()
}

/// Fails with both differences when the documented paths differ from the schema's.
fn assert_same_paths(what: &str, documented: &BTreeSet<String>, schema: &BTreeSet<String>) {
    let undocumented: Vec<_> = schema.difference(documented).collect();
    let unknown: Vec<_> = documented.difference(schema).collect();
    assert!(
        undocumented.is_empty() && unknown.is_empty(),
        "README protocol section out of date for {what}:\n  sent but not in the README \
         example: {undocumented:?}\n  in the README but not in the protocol types: {unknown:?}"
    );
}

/// Every message type of the tagged union `root` is shown, no other, each with exactly the
/// fields its type has.
fn assert_every_variant_documented(
    side: &str,
    root: &Value,
    documented: &BTreeMap<String, BTreeSet<String>>,
) {
    let variants = variants(root);
    let shown: BTreeSet<&String> = documented.keys().collect();
    let typed: BTreeSet<&String> = variants.keys().collect();
    assert_eq!(
        shown, typed,
        "every {side} message type is shown in the README, no other"
    );
    for (tag, alt) in &variants {
        let mut allowed = BTreeSet::new();
        schema_paths(root, alt, "", 0, &mut allowed);
        assert_same_paths(
            &format!("{side} message `{tag}`"),
            &documented[tag],
            &allowed,
        );
    }
}

fn validator(schema: &Value) -> jsonschema::Validator {
    jsonschema::validator_for(schema).expect("the generated schema is a valid JSON Schema")
}

fn assert_valid(what: &str, validator: &jsonschema::Validator, v: &Value) {
    let errors: Vec<String> = validator
        .iter_errors(v)
        .map(|e| format!("{} at {}", e, e.instance_path()))
        .collect();
    assert!(
        errors.is_empty(),
        "{what} does not match the protocol schema:\n  {}",
        errors.join("\n  ")
    );
}

#[test]
fn every_server_message_in_the_readme_matches_the_types_both_ways() {
    let examples = readme_examples();
    let schema = schema();
    let root = &schema["server"];
    let check = validator(root);
    let mut documented: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (line, v) in &examples.server {
        let tag = v["type"]
            .as_str()
            .unwrap_or_else(|| panic!("README line {line}: a server message has a `type`"));
        assert_valid(&format!("README line {line} (`{tag}`)"), &check, v);
        value_paths(v, "", documented.entry(tag.to_owned()).or_default());
    }
    for (line, tag, field, v) in &examples.fragments {
        // Shown inside its message, the fragment is validated and counted as part of it.
        let whole = serde_json::json!({ field.as_str(): v });
        let paths = documented.entry(tag.clone()).or_default();
        let mut inside = BTreeSet::new();
        value_paths(&whole, "", &mut inside);
        paths.extend(inside);
        let variant = variants(root)
            .get(tag)
            .map(|alt| (*alt).clone())
            .unwrap_or_else(|| panic!("README line {line}: no server message `{tag}`"));
        let mut field_schema = BTreeSet::new();
        schema_paths(root, &variant, "", 0, &mut field_schema);
        assert!(
            field_schema.contains(field.as_str()),
            "README line {line}: `{tag}` has no field `{field}`"
        );
        let sub_schema = field_subschema(root, &variant, field);
        let mut with_defs = sub_schema.clone();
        if let (Some(obj), Some(defs)) = (with_defs.as_object_mut(), root.get("$defs")) {
            obj.insert("$defs".into(), defs.clone());
        }
        assert_valid(
            &format!("README line {line} (`{tag}.{field}`)"),
            &validator(&with_defs),
            v,
        );
    }
    assert_every_variant_documented("server", root, &documented);
}

#[test]
fn every_client_message_in_the_readme_decodes_and_matches_the_types_both_ways() {
    let examples = readme_examples();
    let schema = schema();
    let root = &schema["client"];
    let check = validator(root);
    let mut documented: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (line, text, v) in &examples.client {
        if let Err(e) = ClientMessage::decode(text) {
            panic!("README line {line}: the server refuses its own example: {e}");
        }
        assert_valid(&format!("README line {line}"), &check, v);
        let tag = v["type"].as_str().unwrap_or_default().to_owned();
        value_paths(v, "", documented.entry(tag).or_default());
    }
    assert_every_variant_documented("client", root, &documented);
}

#[test]
fn every_http_body_in_the_readme_matches_the_types_both_ways() {
    let examples = readme_examples();
    let schema = schema();
    let bodies = schema["http"].as_object().expect("http schemas");
    let mut documented: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (line, path, v) in &examples.http {
        let root = bodies
            .get(path)
            .unwrap_or_else(|| panic!("README line {line}: no schema for `GET {path}`"));
        assert_valid(
            &format!("README line {line} (`GET {path}`)"),
            &validator(root),
            v,
        );
        value_paths(v, "", documented.entry(path.clone()).or_default());
    }
    for (path, root) in bodies {
        let shown = documented
            .get(path)
            .unwrap_or_else(|| panic!("the README shows no example of `GET {path}`"));
        let mut allowed = BTreeSet::new();
        schema_paths(root, root, "", 0, &mut allowed);
        assert_same_paths(&format!("`GET {path}`"), shown, &allowed);
    }
}

#[test]
fn a_client_message_the_schema_does_not_describe_is_refused_by_the_decoder() {
    // The decoder and the schema agree on what is not part of the protocol, too.
    let schema = schema();
    let check = validator(&schema["client"]);
    for text in [
        r#"{"type":"command","seq":1,"axes":[0,0,0,0,0,0],"deadman":true,"speed":2}"#,
        r#"{"type":"teleport"}"#,
        r#"{"type":"claim","token":7}"#,
        r#"{"type":"select","group":"five"}"#,
    ] {
        let v: Value = serde_json::from_str(text).expect("JSON");
        assert!(!check.is_valid(&v), "the schema accepts {text}");
        assert!(
            ClientMessage::decode(text).is_err(),
            "the decoder accepts {text}"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_real_server_sends_what_the_schema_describes_and_serves_it() {
    use common::*;
    let server = Server::start("config/fixed-and-mobile.toml");
    let schema = schema();

    let (status, body) = http_get(&server, "/api/schema").await;
    assert_eq!(status, 200);
    let served: Value = serde_json::from_str(&body).expect("schema is JSON");
    assert_eq!(
        served, schema,
        "GET /api/schema serves the protocol's schema"
    );

    let server_check = validator(&schema["server"]);
    for (path, root) in schema["http"].as_object().expect("http schemas") {
        let (status, body) = http_get(&server, path).await;
        assert_eq!(status, 200, "GET {path}");
        let v: Value = serde_json::from_str(&body).expect("JSON body");
        assert_valid(&format!("GET {path}"), &validator(root), &v);
    }
    let (_, body) = http_get(&server, "/api/state").await;
    let state: Value = serde_json::from_str(&body).expect("state is JSON");
    assert_valid("GET /api/state", &server_check, &state);

    // Every message type the server sends, from the real thing.
    let mut op = Operator::connect(&server).await;
    op.select(1, &["dingo.base"]).await;
    op.arm_and_drive([0.5, 0.0, 0.0, 0.0, 0.0, 0.3]).await;
    let mut observer = connect(&server.ws_url("role=observer")).await;
    assert_valid("hello", &server_check, &observer.hello);
    let moving = observer
        .state_where(5.0, "motion", |s| {
            s["motion"]["active"] == Value::Bool(true)
        })
        .await;
    assert_valid("a state while moving", &server_check, &moving);
    observer
        .send(serde_json::json!({"type": "ping", "t": 1.5}))
        .await;
    assert_valid("pong", &server_check, &observer.frame("pong").await);
    observer.send(serde_json::json!({"type": "reset"})).await;
    assert_valid("error", &server_check, &observer.error("read_only").await);
    op.client.send(serde_json::json!({"type": "estop"})).await;
    assert_valid("ack", &server_check, &op.client.frame("ack").await);
    op.client.send(serde_json::json!({"type": "release"})).await;
    assert_valid("role", &server_check, &op.client.frame("role").await);
}
