//! The config reference: every key of an experiment config with its type, default and
//! doc comment, generated from the config types (their JSON Schema, through `schemars`),
//! so the reference cannot drift from the code. `vlia config-reference` prints it;
//! `docs/config.md` is its output.

use serde_json::{Map, Value};

use crate::config::ExperimentConfig;

/// The reference as Markdown: one table per section.
pub fn markdown() -> String {
    let schema = serde_json::to_value(schemars::schema_for!(ExperimentConfig))
        .expect("a JSON Schema serialises");
    let defs = schema
        .get("$defs")
        .and_then(Value::as_object)
        .cloned()
        .unwrap_or_default();
    let mut sections = Vec::new();
    walk(&schema, "", None, &defs, &mut sections);
    let mut out = String::from(
        "# Config reference\n\nEvery key of an experiment TOML (`vlia train`, `vlia eval`, an ablation's `[base]`), generated from the config types by `vlia config-reference`. An absent key takes its default; a key not listed here is an error.\n",
    );
    for (section, rows) in sections {
        if rows.is_empty() {
            continue;
        }
        out.push_str(&format!(
            "\n## `{section}`\n\n| key | type | default | |\n|---|---|---|---|\n"
        ));
        for row in rows {
            out.push_str(&row);
            out.push('\n');
        }
    }
    out
}

/// The schema `schema` points at (`$ref` into `$defs`), else itself.
fn resolve<'a>(schema: &'a Value, defs: &'a Map<String, Value>) -> &'a Value {
    match schema.get("$ref").and_then(Value::as_str) {
        Some(r) => r
            .strip_prefix("#/$defs/")
            .and_then(|name| defs.get(name))
            .unwrap_or(schema),
        None => {
            // `Option<T>` and documented fields wrap the reference.
            for key in ["anyOf", "allOf"] {
                if let Some(list) = schema.get(key).and_then(Value::as_array)
                    && let Some(inner) = list.iter().find(|s| s.get("$ref").is_some())
                {
                    return resolve(inner, defs);
                }
            }
            schema
        }
    }
}

/// Whether `schema` is a section of its own (a table with keys).
fn is_table(schema: &Value) -> bool {
    schema.get("properties").is_some()
}

/// Adds the rows of `schema`'s keys under `prefix` to `sections`.
fn walk(
    schema: &Value,
    prefix: &str,
    defaults: Option<&Value>,
    defs: &Map<String, Value>,
    sections: &mut Vec<(String, Vec<String>)>,
) {
    let Some(properties) = schema.get("properties").and_then(Value::as_object) else {
        return;
    };
    let required: Vec<&str> = schema
        .get("required")
        .and_then(Value::as_array)
        .map(|r| r.iter().filter_map(Value::as_str).collect())
        .unwrap_or_default();
    let section = if prefix.is_empty() {
        "(top level)".to_string()
    } else {
        prefix.to_string()
    };
    let index = sections.len();
    sections.push((section, Vec::new()));
    for (key, field) in properties {
        let path = if prefix.is_empty() {
            key.clone()
        } else {
            format!("{prefix}.{key}")
        };
        let target = resolve(field, defs);
        let default = field
            .get("default")
            .or_else(|| defaults.and_then(|d| d.get(key)));
        if is_table(target) {
            walk(target, &path, default, defs, sections);
            continue;
        }
        let description = field
            .get("description")
            .or_else(|| target.get("description"))
            .and_then(Value::as_str)
            .unwrap_or("")
            .replace('\n', " ")
            .replace('|', "\\|");
        let default = match default {
            Some(d) => format!("`{}`", toml_text(d)),
            None if required.contains(&key.as_str()) => "required".to_string(),
            // Optional keys are not serialised when unset, so have no default; a flag or
            // count left out while off (so that adding it renamed no run folder) has that
            // off value.
            None => format!("`{}`", left_out_when_off(target).unwrap_or("absent")),
        };
        sections[index].1.push(format!(
            "| `{path}` | {} | {default} | {description} |",
            type_text(field, defs)
        ));
    }
}

/// The off value of a key that cannot be absent (a plain boolean or integer, no null in
/// its type) yet is not serialised by default: `false` or `0`.
fn left_out_when_off(schema: &Value) -> Option<&'static str> {
    match schema.get("type").and_then(Value::as_str)? {
        "boolean" => Some("false"),
        "integer" => Some("0"),
        _ => None,
    }
}

/// A short type: `integer`, `string`, `one of "a", "b"`, `[number]`, `table` ...
fn type_text(schema: &Value, defs: &Map<String, Value>) -> String {
    let s = resolve(schema, defs);
    let variants: Vec<String> = s
        .get("oneOf")
        .or_else(|| s.get("anyOf"))
        .and_then(Value::as_array)
        .map(|list| {
            list.iter()
                .flat_map(|v| {
                    let v = resolve(v, defs);
                    if let Some(c) = v.get("const") {
                        vec![c.to_string()]
                    } else if let Some(e) = v.get("enum").and_then(Value::as_array) {
                        e.iter().map(Value::to_string).collect()
                    } else if let Some(kind) = v.pointer("/properties/kind/const") {
                        vec![format!("{{ kind = {kind} }}")]
                    } else {
                        match v.get("type").and_then(Value::as_str) {
                            Some("null") => Vec::new(),
                            _ => vec![type_text(v, defs)],
                        }
                    }
                })
                .collect()
        })
        .unwrap_or_default();
    if !variants.is_empty() {
        return if variants.len() == 1 {
            variants[0].clone()
        } else {
            format!("one of {}", variants.join(", "))
        };
    }
    if let Some(e) = s.get("enum").and_then(Value::as_array) {
        let names: Vec<String> = e.iter().map(Value::to_string).collect();
        return format!("one of {}", names.join(", "));
    }
    let kinds: Vec<&str> = match s.get("type") {
        Some(Value::String(t)) => vec![t.as_str()],
        Some(Value::Array(ts)) => ts.iter().filter_map(Value::as_str).collect(),
        _ => Vec::new(),
    };
    let kind = kinds.into_iter().find(|t| *t != "null").unwrap_or("value");
    match kind {
        "array" => match s.get("items") {
            Some(items) => format!("[{}]", type_text(items, defs)),
            None => "array".into(),
        },
        "object" => "table".into(),
        other => other.into(),
    }
}

/// A JSON value as it would be written in TOML.
fn toml_text(value: &Value) -> String {
    match value {
        Value::Null => "absent".into(),
        Value::Object(m) if m.is_empty() => "{}".into(),
        Value::Object(m) => {
            let inner: Vec<String> = m
                .iter()
                .map(|(k, v)| format!("{k} = {}", toml_text(v)))
                .collect();
            format!("{{ {} }}", inner.join(", "))
        }
        Value::Array(a) => {
            let inner: Vec<String> = a.iter().map(toml_text).collect();
            format!("[{}]", inner.join(", "))
        }
        // f32 fields serialise through f64: print the shortest form that reads back.
        Value::Number(n) if n.is_f64() => {
            let v = n.as_f64().unwrap_or_default();
            if f64::from(v as f32) == v {
                (v as f32).to_string()
            } else {
                v.to_string()
            }
        }
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    /// `docs/config.md` is what `vlia config-reference` prints: regenerate it with
    /// `cargo run --release -p experiments --bin vlia -- config-reference > docs/config.md`.
    #[test]
    fn the_committed_reference_is_current() {
        let committed =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/config.md"))
                .unwrap_or_default();
        let current = super::markdown();
        assert!(
            committed == current,
            "docs/config.md differs from the config types: regenerate it with `cargo run --release -p experiments --bin vlia -- config-reference > docs/config.md`"
        );
    }

    #[test]
    fn every_section_and_a_few_keys_are_there_with_defaults() {
        let text = super::markdown();
        for needle in [
            "## `model`",
            "## `train.lora`",
            "## `world`",
            "## `data.sources.robot`",
            "| `model.horizon` | integer | `16` |",
            "| `run.name` | string | required |",
            "| `train.learning_rate` | number | `0.0001` |",
            // Left out of serialised configs while off, yet never absent.
            "| `model.intention_point` | boolean | `false` |",
            "| `world.robot_demos_ood_position` | integer | `0` |",
            // Optional: absent is its own setting.
            "| `train.keep_every` | integer | `absent` |",
        ] {
            assert!(text.contains(needle), "`{needle}` missing from:\n{text}");
        }
    }
}
