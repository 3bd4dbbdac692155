//! Loading TOML configs with errors a person can act on: every problem names the file,
//! the line and column, the key path and what is wrong, with a suggestion for misspelt
//! keys.

use std::fmt;
use std::ops::Range;
use std::path::Path;

use serde::de::DeserializeOwned;

use crate::config::{ConfigProblem, Validate, did_you_mean};
use crate::registry::Registry;

/// A problem with its location in the file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LocatedProblem {
    pub key_path: String,
    /// 1-based line and column, when the key could be found in the file.
    pub line: Option<usize>,
    pub column: Option<usize>,
    pub message: String,
}

/// Everything wrong with one config file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ConfigError {
    /// The file (or other origin) the text came from.
    pub origin: String,
    pub problems: Vec<LocatedProblem>,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, p) in self.problems.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{}", self.origin)?;
            if let (Some(line), Some(col)) = (p.line, p.column) {
                write!(f, ":{line}:{col}")?;
            }
            if p.key_path.is_empty() {
                write!(f, ": {}", p.message)?;
            } else {
                write!(f, ": `{}`: {}", p.key_path, p.message)?;
            }
        }
        Ok(())
    }
}

impl std::error::Error for ConfigError {}

/// Reads, parses and validates a config file.
pub fn load_config<T: DeserializeOwned + Validate>(
    path: &Path,
    registry: &Registry,
) -> Result<T, ConfigError> {
    let origin = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
        origin: origin.clone(),
        problems: vec![LocatedProblem {
            key_path: String::new(),
            line: None,
            column: None,
            message: format!("cannot read the file: {e}"),
        }],
    })?;
    parse_config(&text, &origin, registry)
}

/// Parses and validates config text; `origin` names it in messages.
pub fn parse_config<T: DeserializeOwned + Validate>(
    text: &str,
    origin: &str,
    registry: &Registry,
) -> Result<T, ConfigError> {
    let fail = |problems| ConfigError {
        origin: origin.to_string(),
        problems,
    };
    let deserializer =
        toml::Deserializer::parse(text).map_err(|e| fail(vec![from_toml_error(text, &e, "")]))?;
    let config: T = serde_path_to_error::deserialize(deserializer).map_err(|e| {
        let path = e.path().to_string();
        let path = if path == "." { String::new() } else { path };
        fail(vec![from_toml_error(text, e.inner(), &path)])
    })?;
    let problems = config.validate(registry);
    if problems.is_empty() {
        Ok(config)
    } else {
        Err(fail(
            problems.into_iter().map(|p| locate(text, p)).collect(),
        ))
    }
}

/// A serde/TOML error as a located problem. For an unknown key the path is extended by
/// the key itself and a close match is suggested.
fn from_toml_error(text: &str, error: &toml::de::Error, path: &str) -> LocatedProblem {
    let mut message = error.message().trim().to_string();
    let mut key_path = path.to_string();
    if let Some((field, expected)) = parse_unknown(&message, "unknown field `") {
        // serde_path_to_error already ends the path with the unknown key; keep it once.
        if path != field && !path.ends_with(&format!(".{field}")) {
            key_path = join_path(path, &field);
        }
        message.push_str(&did_you_mean(&field, &expected));
    } else if let Some((variant, expected)) = parse_unknown(&message, "unknown variant `") {
        message.push_str(&did_you_mean(&variant, &expected));
    }
    let (line, column) = match error.span() {
        Some(span) => line_col(text, span.start),
        None => find_span(text, &key_path).map_or((None, None), |s| line_col(text, s.start)),
    };
    LocatedProblem {
        key_path,
        line,
        column,
        message,
    }
}

/// Adds the file location of a validation problem's key path.
fn locate(text: &str, problem: ConfigProblem) -> LocatedProblem {
    let (line, column) =
        find_span(text, &problem.key_path).map_or((None, None), |span| line_col(text, span.start));
    LocatedProblem {
        key_path: problem.key_path,
        line,
        column,
        message: problem.message,
    }
}

fn join_path(prefix: &str, key: &str) -> String {
    if prefix.is_empty() {
        key.to_string()
    } else {
        format!("{prefix}.{key}")
    }
}

/// From serde's "unknown field `x`, expected one of `a`, `b`" (or "expected `a`"), the
/// offending name and the expected names.
fn parse_unknown(message: &str, marker: &str) -> Option<(String, Vec<String>)> {
    let rest = message.strip_prefix(marker)?;
    let end = rest.find('`')?;
    let name = rest[..end].to_string();
    let expected = rest[end + 1..]
        .split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect();
    Some((name, expected))
}

/// 1-based line and column of a byte offset.
fn line_col(text: &str, offset: usize) -> (Option<usize>, Option<usize>) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (Some(line), Some(column))
}

/// One step of a key path.
enum Segment<'a> {
    Key(&'a str),
    Index(usize),
}

fn segments(path: &str) -> Vec<Segment<'_>> {
    let mut out = Vec::new();
    for part in path.split('.').filter(|p| !p.is_empty()) {
        let (key, mut rest) = part.split_once('[').map_or((part, ""), |(k, r)| (k, r));
        if !key.is_empty() {
            out.push(Segment::Key(key));
        }
        while let Some((index, tail)) = rest.split_once(']') {
            if let Ok(i) = index.parse() {
                out.push(Segment::Index(i));
            }
            rest = tail.strip_prefix('[').unwrap_or(tail);
        }
    }
    out
}

/// The span of the deepest part of `path` that exists in the document (the key itself
/// when it is there, else its closest present ancestor).
fn find_span(text: &str, path: &str) -> Option<Range<usize>> {
    let doc = toml_edit::Document::parse(text).ok()?;
    let mut best = None;
    let mut node = Node::Table(doc.as_table());
    for segment in segments(path) {
        let next = match (&node, segment) {
            (Node::Table(t), Segment::Key(k)) => t.get_key_value(k).map(|(key, item)| {
                best = key.span().or(best.clone());
                Node::Item(item)
            }),
            (Node::Item(item), Segment::Key(k)) => item
                .as_table_like()
                .and_then(|t| t.get_key_value(k))
                .map(|(key, item)| {
                    best = key.span().or(best.clone());
                    Node::Item(item)
                }),
            (Node::Item(item), Segment::Index(i)) => {
                if let Some(tables) = item.as_array_of_tables() {
                    tables.get(i).map(Node::Table)
                } else {
                    item.as_array().and_then(|a| a.get(i)).map(|v| {
                        best = v.span().or(best.clone());
                        Node::Value(v)
                    })
                }
            }
            (Node::Value(v), Segment::Key(k)) => v
                .as_inline_table()
                .and_then(|t| t.get_key_value(k))
                .map(|(key, item)| {
                    best = key.span().or(best.clone());
                    Node::Item(item)
                }),
            _ => None,
        };
        match next {
            Some(n) => node = n,
            None => break,
        }
    }
    best
}

enum Node<'a> {
    Table(&'a toml_edit::Table),
    Item(&'a toml_edit::Item),
    Value(&'a toml_edit::Value),
}
