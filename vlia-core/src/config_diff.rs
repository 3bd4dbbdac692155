//! Which keys two configs disagree on, with both values: for refusing to resume or
//! evaluate a checkpoint with a config that changes what its weights mean, and saying
//! exactly what to fix.

use serde::Serialize;
use serde_json::Value;

/// One key on which two configs differ, values as TOML-like text (`absent` when unset).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Difference {
    /// Dotted path, e.g. `data.delta_actions` or `embodiments`.
    pub key: String,
    pub left: String,
    pub right: String,
}

impl std::fmt::Display for Difference {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {} vs {}", self.key, self.left, self.right)
    }
}

/// Every leaf key on which `left` and `right` (two values that serialise to objects: whole
/// experiment configs, model sizes) differ, in key order. Lists (such as `embodiments`)
/// are compared whole.
pub fn differences<T: Serialize>(left: &T, right: &T) -> Vec<Difference> {
    let as_value = |c: &T| serde_json::to_value(c).expect("configs serialise");
    let mut out = Vec::new();
    walk("", Some(&as_value(left)), Some(&as_value(right)), &mut out);
    out
}

/// The differences whose key is `prefix` itself or lies under it (`model` matches
/// `model.cot` but not `models`).
pub fn under<'a>(found: &'a [Difference], prefix: &str) -> impl Iterator<Item = &'a Difference> {
    found.iter().filter(move |d| {
        d.key == prefix
            || d.key
                .strip_prefix(prefix)
                .is_some_and(|rest| rest.starts_with('.'))
    })
}

fn text(value: Option<&Value>) -> String {
    match value {
        None | Some(Value::Null) => "absent".to_string(),
        Some(Value::String(s)) => format!("\"{s}\""),
        Some(v) => v.to_string(),
    }
}

fn walk(path: &str, left: Option<&Value>, right: Option<&Value>, out: &mut Vec<Difference>) {
    if let (Some(Value::Object(l)), Some(Value::Object(r))) = (left, right) {
        let mut keys: Vec<&String> = l.keys().chain(r.keys()).collect();
        keys.sort();
        keys.dedup();
        for key in keys {
            let child = if path.is_empty() {
                key.clone()
            } else {
                format!("{path}.{key}")
            };
            walk(&child, l.get(key), r.get(key), out);
        }
    } else if left != right {
        out.push(Difference {
            key: path.to_string(),
            left: text(left),
            right: text(right),
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Clone, Serialize)]
    struct Data {
        delta_actions: bool,
        fps: f64,
    }

    #[derive(Clone, Serialize)]
    struct Config {
        data: Data,
        learning_rate: f64,
        embodiments: Vec<String>,
        tokenizer: Option<String>,
    }

    #[test]
    fn differences_name_each_key_with_both_values() {
        let a = Config {
            data: Data {
                delta_actions: true,
                fps: 30.0,
            },
            learning_rate: 1e-4,
            embodiments: vec!["aloha".into()],
            tokenizer: None,
        };
        assert!(differences(&a, &a).is_empty());
        let mut b = a.clone();
        b.data.delta_actions = false;
        b.learning_rate = 0.5;
        b.embodiments.push("human_hands".into());
        b.tokenizer = Some("t.json".into());
        let found = differences(&a, &b);
        let keys: Vec<&str> = found.iter().map(|d| d.key.as_str()).collect();
        assert_eq!(
            keys,
            [
                "data.delta_actions",
                "embodiments",
                "learning_rate",
                "tokenizer"
            ]
        );
        assert_eq!(found[0].to_string(), "data.delta_actions: true vs false");
        assert_eq!(found[3].to_string(), "tokenizer: absent vs \"t.json\"");
        assert_eq!(under(&found, "data").count(), 1);
        assert_eq!(under(&found, "data.delta_actions").count(), 1);
        assert_eq!(under(&found, "data.delta").count(), 0);
    }
}
