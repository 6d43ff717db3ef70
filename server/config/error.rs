//! Config errors that name file, line and field: the path of a field (`unit[1].arm.reach`),
//! one problem found, and the error the loader returns, with the line of each problem looked up
//! in the file's text.

use super::file::Config;
use std::fmt;
use std::path::{Path, PathBuf};

/// One step of a path to a config value, for error messages and line lookup.
#[derive(Clone, Debug, PartialEq)]
pub enum PathStep {
    /// A table key.
    Key(String),
    /// An index into an array of tables (e.g. the n-th `[[unit]]`).
    Index(usize),
}

/// A path to a config value, e.g. `unit[1].arm.reach.max_radius`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FieldPath(pub Vec<PathStep>);

impl FieldPath {
    /// Path made of table keys only.
    pub fn keys(keys: &[&str]) -> Self {
        FieldPath(
            keys.iter()
                .map(|k| PathStep::Key((*k).to_string()))
                .collect(),
        )
    }

    /// Path of a field of the `index`-th unit, e.g. `unit(1, &["arm", "reach"])`.
    pub fn unit(index: usize, keys: &[&str]) -> Self {
        let mut steps = vec![PathStep::Key("unit".into()), PathStep::Index(index)];
        steps.extend(keys.iter().map(|k| PathStep::Key((*k).to_string())));
        FieldPath(steps)
    }
}

impl fmt::Display for FieldPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut first = true;
        for step in &self.0 {
            match step {
                PathStep::Key(k) => {
                    if !first {
                        f.write_str(".")?;
                    }
                    f.write_str(k)?;
                }
                PathStep::Index(i) => write!(f, "[{i}]")?,
            }
            first = false;
        }
        Ok(())
    }
}

/// One problem found in a config.
#[derive(Clone, Debug, PartialEq)]
pub struct ConfigIssue {
    /// Where: the field's path (empty for the whole file).
    pub path: FieldPath,
    /// The unit concerned, when there is one (its id, or its index when the id is the problem).
    pub unit: Option<String>,
    /// What is wrong and what to do about it.
    pub message: String,
}

/// A config that could not be read, parsed or validated.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{file}: cannot read the config file: {source}")]
    Io {
        /// The file.
        file: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The TOML is malformed or a field has the wrong type or name.
    #[error("{file}:{line}: {message}")]
    Parse {
        /// The file.
        file: PathBuf,
        /// 1-based line.
        line: usize,
        /// What the parser said.
        message: String,
    },
    /// The TOML is well formed but describes an invalid system.
    #[error("{}", format_issues(.file, .issues))]
    Invalid {
        /// The file.
        file: PathBuf,
        /// Each problem with its line (when the field is present in the file).
        issues: Vec<(Option<usize>, ConfigIssue)>,
    },
}

fn format_issues(file: &Path, issues: &[(Option<usize>, ConfigIssue)]) -> String {
    let mut out = String::new();
    for (i, (line, issue)) in issues.iter().enumerate() {
        if i > 0 {
            out.push('\n');
        }
        match line {
            Some(l) => out.push_str(&format!("{}:{l}: {issue}", file.display())),
            None => out.push_str(&format!("{}: {issue}", file.display())),
        }
    }
    out
}

impl fmt::Display for ConfigIssue {
    /// `unit `husky`: arm.reach.max_radius: must be > 0` — the path relative to the unit when
    /// the issue names one.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(unit) = &self.unit {
            write!(f, "unit `{unit}`: ")?;
        }
        let steps = &self.path.0;
        let relative = match (steps.first(), steps.get(1)) {
            (Some(PathStep::Key(k)), Some(PathStep::Index(_)))
                if k == "unit" && self.unit.is_some() =>
            {
                &steps[2..]
            }
            _ => &steps[..],
        };
        if relative.is_empty() {
            write!(f, "{}", self.message)
        } else {
            write!(f, "{}: {}", FieldPath(relative.to_vec()), self.message)
        }
    }
}

/// Problems found in a section checked on its own (no file to point into), e.g. one robot's
/// rosbridge section or the NatNet settings of `coop-teleop natnet`.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub struct Issues(pub Vec<ConfigIssue>);

impl fmt::Display for Issues {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, issue) in self.0.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{issue}")?;
        }
        Ok(())
    }
}

/// Parses a config from text; `file` is used in error messages only.
pub fn parse(text: &str, file: &Path) -> Result<Config, ConfigError> {
    toml::from_str::<Config>(text).map_err(|e| {
        let line = e.span().map(|s| line_of_offset(text, s.start)).unwrap_or(1);
        ConfigError::Parse {
            file: file.to_path_buf(),
            line,
            message: e.message().trim().to_string(),
        }
    })
}

/// Reads and parses a config file (no semantic validation).
pub fn read(file: &Path) -> Result<(Config, String), ConfigError> {
    let text = std::fs::read_to_string(file).map_err(|source| ConfigError::Io {
        file: file.to_path_buf(),
        source,
    })?;
    let config = parse(&text, file)?;
    Ok((config, text))
}

/// Turns validation issues into an error with a line number for each issue whose field (or the
/// nearest enclosing table present in the file) can be found in `text`.
pub(crate) fn invalid(file: &Path, text: &str, issues: Vec<ConfigIssue>) -> ConfigError {
    let doc = text.parse::<toml_edit::Document<String>>().ok();
    let issues = issues
        .into_iter()
        .map(|issue| {
            let line = doc
                .as_ref()
                .and_then(|d| span_of(d, &issue.path))
                .map(|offset| line_of_offset(text, offset));
            (line, issue)
        })
        .collect();
    ConfigError::Invalid {
        file: file.to_path_buf(),
        issues,
    }
}

fn line_of_offset(text: &str, offset: usize) -> usize {
    text.as_bytes()[..offset.min(text.len())]
        .iter()
        .filter(|b| **b == b'\n')
        .count()
        + 1
}

/// Byte offset of the deepest item of `path` present in the document.
fn span_of(doc: &toml_edit::Document<String>, path: &FieldPath) -> Option<usize> {
    let mut item: &toml_edit::Item = doc.as_item();
    let mut best: Option<usize> = None;
    for step in &path.0 {
        let next = match step {
            PathStep::Key(k) => item.get(k.as_str()),
            PathStep::Index(i) => item.get(*i),
        };
        match next {
            Some(n) => {
                if let Some(span) = n.span() {
                    best = Some(span.start);
                } else if let Some(t) = n.as_table() {
                    // Tables opened with a header have no value span; use their first key.
                    if let Some(span) = t.span() {
                        best = Some(span.start);
                    }
                }
                item = n;
            }
            None => break,
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_field_is_an_error_with_a_line() {
        let text = "name = \"x\"\n[control]\nrate_hz = 100\nratehz = 3\n";
        let err = parse(text, Path::new("x.toml")).expect_err("unknown field");
        match err {
            ConfigError::Parse { line, message, .. } => {
                assert_eq!(line, 4, "{message}");
                assert!(message.contains("ratehz"), "{message}");
            }
            other => panic!("unexpected {other}"),
        }
    }

    #[test]
    fn line_lookup_finds_nested_unit_fields() {
        let text = "[[unit]]\nid = \"a\"\n[unit.arm]\nreach = { max_radius = 1.0 }\n\n[[unit]]\nid = \"b\"\n[unit.arm.reach]\nmax_radius = -1\n";
        let doc = text.parse::<toml_edit::Document<String>>().expect("toml");
        let path = FieldPath::unit(1, &["arm", "reach", "max_radius"]);
        let line = span_of(&doc, &path).map(|o| line_of_offset(text, o));
        assert_eq!(line, Some(9));
        let path = FieldPath::unit(0, &["arm", "reach", "max_radius"]);
        assert_eq!(
            span_of(&doc, &path).map(|o| line_of_offset(text, o)),
            Some(4)
        );
    }
}
