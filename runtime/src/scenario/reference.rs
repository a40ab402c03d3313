//! The scenario file's reference, generated from the serde types: their JSON Schema (from
//! `schemars`, which reads the same `#[serde]` attributes the loader obeys and the fields' doc
//! comments), and a Markdown page made from it with one table per section. `executive schema
//! --format md|json` prints them; docs/reference/scenario.md is the Markdown (a test compares).

use super::ScenarioSpec;
use serde_json::{Map, Value};
use std::fmt::Write as _;

/// The JSON Schema of a scenario file (draft 2020-12), for editors and validators.
pub fn json_schema() -> Value {
    serde_json::to_value(schemars::schema_for!(ScenarioSpec)).unwrap_or(Value::Null)
}

/// One section's table: its TOML header and its rows.
struct Section {
    header: String,
    about: String,
    rows: Vec<[String; 4]>,
}

/// The reference as Markdown.
pub fn markdown() -> String {
    let schema = json_schema();
    let defs = schema
        .get("$defs")
        .and_then(Value::as_object)
        .cloned()
        .unwrap_or_default();
    let mut sections = Vec::new();
    walk(
        &defs,
        &schema,
        "",
        "(top level)".into(),
        "Keys outside any section.",
        &mut sections,
    );
    let mut out = String::from(
        "# Scenario file reference\n\n\
         Generated from the Rust types that read the file (`executive schema --format md >\n\
         docs/reference/scenario.md`; a test fails when this page differs from the output). \
         `executive schema --format json` prints the same as a JSON Schema, for an editor's TOML \
         support. How to write a scenario, and what the checks before a run refuse: \
         [../scenarios.md](../scenarios.md).\n\n\
         Units are in the key's name (`_m`, `_deg`, `_s`, `_ms`, `_us`, `_hz`, `_px`, `_kg`, \
         `_nm`) or in its meaning. A key that is not listed is refused, as is a value of another \
         type; \"required\" keys have no default. Every value is checked before anything runs, \
         and an error names the key.\n",
    );
    for s in &sections {
        let _ = write!(out, "\n## `{}`\n\n", s.header);
        if !s.about.is_empty() {
            let _ = write!(out, "{}\n\n", s.about);
        }
        out.push_str("| key | type | default | meaning |\n|---|---|---|---|\n");
        for [key, ty, default, meaning] in &s.rows {
            let _ = writeln!(out, "| `{key}` | {ty} | {default} | {} |", cell(meaning));
        }
    }
    out
}

/// A table cell: one line, pipes escaped.
fn cell(text: &str) -> String {
    text.split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
        .replace('|', "\\|")
}

/// Follows a `$ref` into `$defs`.
fn resolve<'a>(defs: &'a Map<String, Value>, schema: &'a Value) -> &'a Value {
    match schema
        .get("$ref")
        .and_then(Value::as_str)
        .and_then(|r| r.strip_prefix("#/$defs/"))
    {
        Some(name) => defs.get(name).unwrap_or(schema),
        None => schema,
    }
}

/// The schema of an `Option<T>`'s T, or the schema itself.
fn non_null<'a>(defs: &'a Map<String, Value>, schema: &'a Value) -> &'a Value {
    if let Some(any) = schema.get("anyOf").and_then(Value::as_array) {
        let rest: Vec<&Value> = any
            .iter()
            .filter(|s| s.get("type").and_then(Value::as_str) != Some("null"))
            .collect();
        if rest.len() == 1 {
            return resolve(defs, rest[0]);
        }
    }
    resolve(defs, schema)
}

fn description(schema: &Value) -> String {
    schema
        .get("description")
        .and_then(Value::as_str)
        .unwrap_or("")
        .to_string()
}

/// A struct: a schema with properties.
fn is_table(schema: &Value) -> bool {
    schema.get("properties").is_some()
}

/// An enum of tables, told apart by a tag key (`mode = "exact"`, `from = "truth"`).
fn variants(schema: &Value) -> Option<&Vec<Value>> {
    schema
        .get("oneOf")
        .and_then(Value::as_array)
        .filter(|v| v.iter().all(is_table))
}

/// The tag key and value of one variant of a tagged enum.
fn tag_of(variant: &Value) -> Option<(String, String)> {
    let props = variant.get("properties")?.as_object()?;
    props.iter().find_map(|(k, v)| {
        v.get("const")
            .and_then(Value::as_str)
            .map(|c| (k.clone(), c.to_string()))
    })
}

/// The type in words.
fn type_name(defs: &Map<String, Value>, schema: &Value) -> String {
    let optional = schema
        .get("anyOf")
        .and_then(Value::as_array)
        .is_some_and(|a| {
            a.iter()
                .any(|s| s.get("type").and_then(Value::as_str) == Some("null"))
        })
        || schema
            .get("type")
            .and_then(Value::as_array)
            .is_some_and(|a| a.iter().any(|t| t == "null"));
    let s = non_null(defs, schema);
    let base = if let Some(one) = s.get("oneOf").and_then(Value::as_array) {
        if one.iter().all(|v| v.get("const").is_some()) {
            let names: Vec<String> = one
                .iter()
                .filter_map(|v| v.get("const").and_then(Value::as_str))
                .map(|c| format!("`\"{c}\"`"))
                .collect();
            format!("one of {}", names.join(", "))
        } else if one.iter().any(|v| is_table(resolve(defs, v))) {
            "table (see below)".into()
        } else {
            // A value or a word (`substeps`: a count or "auto").
            let names: Vec<String> = one
                .iter()
                .map(|v| match v.get("const").and_then(Value::as_str) {
                    Some(c) => format!("`\"{c}\"`"),
                    None => type_name(defs, v),
                })
                .collect();
            names.join(" or ")
        }
    } else if let Some(e) = s.get("enum").and_then(Value::as_array) {
        let names: Vec<String> = e
            .iter()
            .filter_map(Value::as_str)
            .map(|c| format!("`\"{c}\"`"))
            .collect();
        format!("one of {}", names.join(", "))
    } else if is_table(s) {
        "table (see below)".into()
    } else {
        let ty = match s.get("type") {
            Some(Value::String(t)) => t.clone(),
            Some(Value::Array(ts)) => ts
                .iter()
                .filter_map(Value::as_str)
                .find(|t| *t != "null")
                .unwrap_or("value")
                .to_string(),
            _ => "value".into(),
        };
        match ty.as_str() {
            "array" => {
                let item = s
                    .get("items")
                    .map_or("value".into(), |i| type_name(defs, i));
                match (
                    s.get("minItems").and_then(Value::as_u64),
                    s.get("maxItems").and_then(Value::as_u64),
                ) {
                    (Some(a), Some(b)) if a == b => format!("array of {a} × {item}"),
                    _ => format!("array of {item}"),
                }
            }
            "number" => "number".into(),
            "integer" => {
                if s.get("minimum").and_then(Value::as_f64) == Some(0.0) {
                    "integer ≥ 0".into()
                } else {
                    "integer".into()
                }
            }
            "boolean" => "boolean".into(),
            "string" => "string".into(),
            other => other.into(),
        }
    };
    if optional {
        format!("{base}, optional")
    } else {
        base
    }
}

/// A default value as TOML would write it.
fn toml_value(v: &Value) -> String {
    match v {
        Value::Null => "absent".into(),
        Value::Bool(b) => b.to_string(),
        Value::Number(n) => n.to_string(),
        Value::String(s) => format!("\"{s}\""),
        Value::Array(a) => format!(
            "[{}]",
            a.iter().map(toml_value).collect::<Vec<_>>().join(", ")
        ),
        Value::Object(_) => "see below".into(),
    }
}

/// The rows of one table, and the sections of the tables inside it after it.
/// `path` is the table's key path (empty at the top level), `header` its section's heading.
fn walk(
    defs: &Map<String, Value>,
    schema: &Value,
    path: &str,
    header: String,
    about: &str,
    sections: &mut Vec<Section>,
) {
    let schema = resolve(defs, schema);
    let required: Vec<&str> = schema
        .get("required")
        .and_then(Value::as_array)
        .map(|r| r.iter().filter_map(Value::as_str).collect())
        .unwrap_or_default();
    let Some(props) = schema.get("properties").and_then(Value::as_object) else {
        return;
    };
    let at = sections.len();
    sections.push(Section {
        header,
        about: about.to_string(),
        rows: Vec::new(),
    });
    let mut inner = Vec::new();
    for (key, prop) in props {
        let target = non_null(defs, prop);
        let meaning = {
            let own = description(prop);
            if own.is_empty() {
                description(target)
            } else {
                own
            }
        };
        let default = if required.contains(&key.as_str()) {
            "required".to_string()
        } else {
            prop.get("default").map_or("absent".into(), toml_value)
        };
        let child = if path.is_empty() {
            key.clone()
        } else {
            format!("{path}.{key}")
        };
        let mut ty = type_name(defs, prop);
        let mut meaning = meaning;
        if let Some(c) = prop.get("const").and_then(Value::as_str) {
            // The tag of a tagged table: it selects the form this section describes.
            ty = format!("`\"{c}\"`");
            meaning = "Selects this form of the table.".into();
        }
        // An array of tables: `[[faults]]`.
        let items = target.get("items").map(|i| resolve(defs, i));
        if let Some(item) = items.filter(|i| is_table(i)) {
            sections[at].rows.push([
                key.clone(),
                format!("array of tables `[[{child}]]`"),
                default,
                meaning.clone(),
            ]);
            let header = format!("[[{child}]]");
            inner.push((child, header, item.clone(), meaning));
            continue;
        }
        sections[at]
            .rows
            .push([key.clone(), ty, default, meaning.clone()]);
        if let Some(vs) = variants(target) {
            for v in vs {
                let (tag, value) = tag_of(v).unwrap_or_default();
                let about = format!("{meaning} With `{tag} = \"{value}\"`: {}", description(v));
                let header = format!("[{child}] {tag} = \"{value}\"");
                inner.push((child.clone(), header, v.clone(), about));
            }
        } else if is_table(target) {
            let header = format!("[{child}]");
            inner.push((child, header, target.clone(), meaning));
        }
    }
    for (child, header, schema, about) in inner {
        walk(defs, &schema, &child, header, &about, sections);
    }
}
