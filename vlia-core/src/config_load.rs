//! Loading TOML configs with errors a person can act on: every problem names the file,
//! the line and column, the key path and what is wrong, with a suggestion for misspelt
//! keys.

use std::fmt;
use std::ops::Range;
use std::path::Path;

use serde::de::DeserializeOwned;

use crate::config::{ConfigProblem, Validate};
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

/// " (did you mean `x`?)" when one of `candidates` is close to `name`, else "".
pub fn did_you_mean(name: &str, candidates: &[String]) -> String {
    candidates
        .iter()
        .map(|c| (strsim::damerau_levenshtein(name, c), c))
        .filter(|(d, c)| *d <= 2.max(c.len() / 4) && *d > 0)
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| format!(" (did you mean `{c}`?)"))
        .unwrap_or_default()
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ExperimentConfig;

    fn parse(text: &str) -> Result<ExperimentConfig, ConfigError> {
        // An empty registry is enough for syntax-level tests; embodiment checks use
        // `embodiments = [...]` only where noted.
        let mut registry = Registry::new();
        for name in ["human_hands", "aloha"] {
            registry
                .register(name, "test", &[crate::LayoutKind::ZeroPad], |_| {
                    Err(crate::CoreError::invalid("not built in this test"))
                })
                .unwrap();
        }
        parse_config(text, "test.toml", &registry)
    }

    #[test]
    fn misspelt_key_names_key_line_and_suggestion() {
        let err = parse("[run]\nname = \"x\"\n\n[model]\nhorizn = 8\n").unwrap_err();
        let p = &err.problems[0];
        assert_eq!(p.key_path, "model.horizn");
        assert_eq!((p.line, p.column), (Some(5), Some(1)));
        assert!(
            p.message.contains("did you mean `horizon`?"),
            "{}",
            p.message
        );
        assert!(
            err.to_string()
                .starts_with("test.toml:5:1: `model.horizn`: unknown field")
        );
    }

    #[test]
    fn invalid_values_are_all_reported_with_lines() {
        let text = "[run]\nname = \"x\"\n[model]\nhorizon = 0\nintention_dropout = 1.5\n[train]\nsteps = 10\nwarmup_steps = 20\n";
        let err = parse(text).unwrap_err();
        let found: Vec<_> = err
            .problems
            .iter()
            .map(|p| (p.key_path.as_str(), p.line))
            .collect();
        assert_eq!(
            found,
            vec![
                ("model.horizon", Some(4)),
                ("model.intention_dropout", Some(5)),
                ("train.warmup_steps", Some(8)),
            ]
        );
        assert!(err.problems[0].message.contains("at least 1, got 0"));
    }

    #[test]
    fn unknown_embodiment_and_layout_point_at_the_entry() {
        let text = "[run]\nname = \"x\"\n\n[[embodiments]]\nname = \"human_hands\"\n\n[[embodiments]]\nname = \"alloha\"\n";
        let err = parse(text).unwrap_err();
        let p = &err.problems[0];
        assert_eq!(p.key_path, "embodiments[1].name");
        assert_eq!(p.line, Some(8));
        assert!(p.message.contains("did you mean `aloha`?"), "{}", p.message);
        let text = "[run]\nname = \"x\"\n[[embodiments]]\nname = \"aloha\"\nlayout = \"aligned\"\n";
        let err = parse(text).unwrap_err();
        assert_eq!(err.problems[0].key_path, "embodiments[0].layout");
        assert_eq!(err.problems[0].line, Some(5));
        let text = "[run]\nname = \"x\"\n[[embodiments]]\nname = \"aloha\"\nlayout = \"padded\"\n";
        let err = parse(text).unwrap_err();
        assert_eq!(err.problems[0].key_path, "embodiments[0].layout");
        assert!(err.problems[0].message.contains("unknown variant `padded`"));
    }

    #[test]
    fn syntax_errors_type_errors_and_missing_sections() {
        let err = parse("[run\nname = 1").unwrap_err();
        assert_eq!(err.problems[0].line, Some(1));
        let err = parse("[run]\nname = \"x\"\nseed = \"seven\"\n").unwrap_err();
        assert_eq!(err.problems[0].key_path, "run.seed");
        assert_eq!(err.problems[0].line, Some(3));
        let err = parse("[model]\nhorizon = 4\n").unwrap_err();
        assert!(
            err.problems[0].message.contains("missing field `run`"),
            "{err}"
        );
        let err =
            parse("[run]\nname = \"x\"\n[model.intention_head]\nkind = \"axis_bins\"\nbins = 1\n")
                .unwrap_err();
        assert_eq!(err.problems[0].key_path, "model.intention_head.bins");
        assert_eq!(err.problems[0].line, Some(5));
        let err = parse("[run]\nname = \"x\"\n[model.intention_head]\nkind = \"grid_bins\"\nbins = 8\nextra = 2\n").unwrap_err();
        assert!(
            err.problems[0].message.contains("unknown field `extra`"),
            "{err}"
        );
    }

    #[test]
    fn robot_demo_seeds_may_not_overlap_evaluation_seeds() {
        let err =
            parse("[run]\nname = \"x\"\n[world]\nseed = 995\n[eval]\nseed = 1000\n").unwrap_err();
        assert_eq!(err.problems[0].key_path, "world.seed");
        assert_eq!(err.problems[0].line, Some(4));
        assert!(err.problems[0].message.contains("overlap"), "{err}");
        assert!(parse("[run]\nname = \"x\"\n[world]\nseed = 980\n").is_ok());
    }

    #[test]
    fn a_good_config_parses_with_defaults() {
        let c = parse("[run]\nname = \"ok\"\n").unwrap();
        assert_eq!(c.model.horizon, 16);
        assert_eq!(c.embodiments.len(), 2);
        assert!((c.model.lambda_intent - 0.1).abs() < 1e-12);
    }

    #[test]
    fn unreadable_file_is_a_config_error() {
        let err =
            load_config::<ExperimentConfig>(Path::new("/nonexistent/x.toml"), &Registry::new())
                .unwrap_err();
        assert!(
            err.to_string()
                .contains("/nonexistent/x.toml: cannot read the file")
        );
    }
}
