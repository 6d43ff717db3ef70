//! `config::from_text` on a shipped config with a few edits the input chooses, so that most
//! inputs still parse and the fuzzer spends its time in validation and planning rather than in
//! the TOML parser: a number, string or key replaced, a value replaced, a line deleted, copied
//! or inserted, a `[[unit]]` block copied. Numbers come from a list of edge values
//! (`EDGE_NUMBERS`: 0, −0, subnormals, 1e154 whose square overflows, 1e308, integer limits;
//! and nan, ±inf) or are any `f64` or `i64`; keys from every field name of the file format (read from `server/config/*.rs`) and
//! the shipped configs. The properties are the `config` target's (`check_config`).

#![no_main]

use arbitrary::{Result, Unstructured};
use coop_teleop_fuzz::{EDGE_NUMBERS, check_config};
use libfuzzer_sys::fuzz_target;
use std::path::Path;
use std::sync::OnceLock;

/// The shipped configs, the starting points.
const SHIPPED: [(&str, &str); 6] = [
    (
        "config/fixed-and-mobile.toml",
        include_str!("../../config/fixed-and-mobile.toml"),
    ),
    ("config/large.toml", include_str!("../../config/large.toml")),
    (
        "config/legged-optitrack.toml",
        include_str!("../../config/legged-optitrack.toml"),
    ),
    (
        "config/legged-sim.toml",
        include_str!("../../config/legged-sim.toml"),
    ),
    (
        "config/sim-paper.toml",
        include_str!("../../config/sim-paper.toml"),
    ),
    (
        "config/two-fixed-arms.toml",
        include_str!("../../config/two-fixed-arms.toml"),
    ),
];

/// The file format's structs: every `pub field:` in them is a key a config may use.
const FORMAT: [&str; 3] = [
    include_str!("../../server/config/file.rs"),
    include_str!("../../server/config/unit.rs"),
    include_str!("../../server/config/localisation.rs"),
];

/// TOML's non-finite numbers, beyond `EDGE_NUMBERS`.
const NON_FINITE: [&str; 4] = ["nan", "-nan", "inf", "-inf"];

/// Strings beyond the shipped configs' own.
const EDGE_STRINGS: [&str; 8] = [
    "",
    " ",
    "x",
    "/",
    "127.0.0.1:0",
    "ws://[::1]:9090",
    "aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa",
    "é\u{0}\u{202e}",
];

/// What edits draw from.
struct Vocabulary {
    keys: Vec<String>,
    strings: Vec<String>,
    values: Vec<String>,
}

fn vocabulary() -> &'static Vocabulary {
    static V: OnceLock<Vocabulary> = OnceLock::new();
    V.get_or_init(|| {
        let mut keys: Vec<String> = vec!["unit".into()];
        for source in FORMAT {
            for line in source.lines() {
                let field = line.trim_start().strip_prefix("pub ").and_then(|l| {
                    let (name, _) = l.split_once(':')?;
                    name.chars()
                        .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
                        .then(|| name.to_string())
                });
                keys.extend(field);
            }
        }
        let mut strings: Vec<String> = EDGE_STRINGS.iter().map(|s| s.to_string()).collect();
        let mut values: Vec<String> = EDGE_NUMBERS
            .iter()
            .chain(&NON_FINITE)
            .map(|s| s.to_string())
            .collect();
        for (_, text) in SHIPPED {
            for line in text.lines() {
                for t in tokens(line) {
                    let s = &line[t.start..t.end];
                    match t.kind {
                        Kind::Key => keys.push(s.to_string()),
                        Kind::Str => strings.push(s.trim_matches('"').to_string()),
                        Kind::Number => {}
                    }
                }
                if let Some((_, value)) = line.split_once(" = ") {
                    values.push(value.to_string());
                }
            }
        }
        for v in [&mut keys, &mut strings, &mut values] {
            v.sort();
            v.dedup();
        }
        Vocabulary {
            keys,
            strings,
            values,
        }
    })
}

#[derive(Clone, Copy, PartialEq)]
enum Kind {
    /// A bare or dotted key (followed by `=`).
    Key,
    /// A basic string, quotes included.
    Str,
    /// A number (or nan / inf).
    Number,
}

#[derive(Clone, Copy)]
struct Token {
    kind: Kind,
    start: usize,
    end: usize,
}

/// The keys, strings and numbers of one line (comments skipped).
fn tokens(line: &str) -> Vec<Token> {
    let bytes = line.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        let c = bytes[i];
        if c == b'#' {
            break;
        }
        if c == b'"' {
            let start = i;
            i += 1;
            while i < bytes.len() && bytes[i] != b'"' {
                i += if bytes[i] == b'\\' { 2 } else { 1 };
            }
            i = (i + 1).min(bytes.len());
            out.push(Token {
                kind: Kind::Str,
                start,
                end: i,
            });
            continue;
        }
        let word = |b: u8| b.is_ascii_alphanumeric() || b"_+-.".contains(&b);
        if word(c) {
            let start = i;
            while i < bytes.len() && word(bytes[i]) {
                i += 1;
            }
            let rest = line[i..].trim_start();
            let w = &line[start..i];
            let numeric = w.trim_start_matches(['+', '-']);
            let kind = if rest.starts_with('=') {
                Some(Kind::Key)
            } else if numeric.starts_with(|c: char| c.is_ascii_digit())
                || numeric == "nan"
                || numeric == "inf"
            {
                Some(Kind::Number)
            } else {
                None
            };
            out.extend(kind.map(|kind| Token {
                kind,
                start,
                end: i,
            }));
            continue;
        }
        i += 1;
    }
    out
}

/// Every token of `kind` in the document, as (line, token).
fn all(lines: &[String], kind: Kind) -> Vec<(usize, Token)> {
    lines
        .iter()
        .enumerate()
        .flat_map(|(n, l)| tokens(l).into_iter().map(move |t| (n, t)))
        .filter(|(_, t)| t.kind == kind)
        .collect()
}

fn pick<'a, T>(u: &mut Unstructured<'_>, items: &'a [T]) -> Result<Option<&'a T>> {
    if items.is_empty() {
        return Ok(None);
    }
    Ok(items.get(u.choose_index(items.len())?))
}

/// A number: an edge value, or any `f64` or `i64`, in TOML.
fn number(u: &mut Unstructured<'_>) -> Result<String> {
    Ok(match u.int_in_range(0..=3)? {
        0 => {
            let v: f64 = u.arbitrary()?;
            match (v.is_nan(), v.is_infinite()) {
                (true, _) => "nan".into(),
                (_, true) if v > 0.0 => "inf".into(),
                (_, true) => "-inf".into(),
                _ => format!("{v:e}"),
            }
        }
        1 => u.arbitrary::<i64>()?.to_string(),
        2 => NON_FINITE[u.choose_index(NON_FINITE.len())?].into(),
        _ => EDGE_NUMBERS[u.choose_index(EDGE_NUMBERS.len())?].into(),
    })
}

/// A string literal.
fn string(u: &mut Unstructured<'_>, v: &Vocabulary) -> Result<String> {
    let s: String = if u.arbitrary()? {
        u.arbitrary()?
    } else {
        pick(u, &v.strings)?.cloned().unwrap_or_default()
    };
    Ok(serde_json::to_string(&s).unwrap_or_else(|_| "\"\"".into()))
}

/// Replaces `token` of line `n` with `with`.
fn replace(lines: &mut [String], (n, t): (usize, Token), with: &str) {
    lines[n].replace_range(t.start..t.end, with);
}

/// One edit.
fn edit(lines: &mut Vec<String>, u: &mut Unstructured<'_>) -> Result<()> {
    let v = vocabulary();
    match u.int_in_range(0..=7)? {
        0 => {
            if let Some(&at) = pick(u, &all(lines, Kind::Number))? {
                let n = number(u)?;
                replace(lines, at, &n);
            }
        }
        1 => {
            if let Some(&at) = pick(u, &all(lines, Kind::Str))? {
                let s = string(u, v)?;
                replace(lines, at, &s);
            }
        }
        2 => {
            if let (Some(&at), Some(key)) = (pick(u, &all(lines, Kind::Key))?, pick(u, &v.keys)?) {
                replace(lines, at, key);
            }
        }
        3 => {
            let entries: Vec<usize> = (0..lines.len())
                .filter(|&n| lines[n].contains(" = "))
                .collect();
            if let Some(&n) = pick(u, &entries)? {
                let value = match u.int_in_range(0..=2)? {
                    0 => number(u)?,
                    1 => string(u, v)?,
                    _ => pick(u, &v.values)?.cloned().unwrap_or_default(),
                };
                if let Some((key, _)) = lines[n].split_once(" = ") {
                    lines[n] = format!("{key} = {value}");
                }
            }
        }
        4 => {
            if !lines.is_empty() {
                let n = u.choose_index(lines.len())?;
                lines.remove(n);
            }
        }
        5 => {
            if !lines.is_empty() {
                let from = u.choose_index(lines.len())?;
                let to = u.choose_index(lines.len() + 1)?;
                let line = lines[from].clone();
                lines.insert(to, line);
            }
        }
        6 => {
            let to = u.choose_index(lines.len() + 1)?;
            let key = pick(u, &v.keys)?.cloned().unwrap_or_default();
            let value = match u.arbitrary()? {
                true => number(u)?,
                false => pick(u, &v.values)?.cloned().unwrap_or_default(),
            };
            lines.insert(to, format!("{key} = {value}"));
        }
        _ => {
            let starts: Vec<usize> = (0..lines.len())
                .filter(|&n| lines[n].trim() == "[[unit]]")
                .collect();
            if let Some(&start) = pick(u, &starts)? {
                let end = starts
                    .iter()
                    .copied()
                    .find(|&s| s > start)
                    .unwrap_or(lines.len());
                let block: Vec<String> = lines[start..end].to_vec();
                lines.extend(block);
            }
        }
    }
    Ok(())
}

fn edited(u: &mut Unstructured<'_>) -> Result<(&'static str, String)> {
    let (name, text) = SHIPPED[u.choose_index(SHIPPED.len())?];
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    for _ in 0..u.int_in_range(1..=4)? {
        edit(&mut lines, u)?;
    }
    Ok((name, lines.join("\n")))
}

fuzz_target!(|data: &[u8]| {
    let mut u = Unstructured::new(data);
    if let Ok((name, text)) = edited(&mut u) {
        check_config(&text, Path::new(name));
    }
});
