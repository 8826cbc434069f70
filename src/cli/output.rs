//! Printing results: JSON for machines (`--json`), aligned text for people.
//!
//! The text form of a JSON answer shows every number: `key: value` lines
//! (keys aligned), lists of scalars inline, and lists of records, or maps
//! of name to record (`behaviors: {"run": {…}, "walk": {…}}`), as a
//! [`Table`]. Everything goes to stdout through [`emit`], so a reader
//! that stops early (`| head`) ends the command quietly instead of
//! panicking in `println!`.

use std::io::Write;

use anyhow::Context;
use serde_json::{Map, Number, Value};

use super::table::Table;

/// How a subcommand prints.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Output {
    Text,
    Json,
}

impl Output {
    #[must_use]
    pub fn from_flag(json: bool) -> Self {
        if json { Output::Json } else { Output::Text }
    }

    /// Prints `value`: pretty JSON, or [`text`].
    ///
    /// # Errors
    /// Stdout cannot be written ([`is_broken_pipe`] says whether its
    /// reader just went away).
    pub fn print(self, value: &Value) -> anyhow::Result<()> {
        match self {
            Output::Json => {
                let json = serde_json::to_string_pretty(value).context("encoding the JSON")?;
                emit(&format!("{json}\n"))
            }
            Output::Text => emit(&text(value)),
        }
    }
}

/// Writes `text` to stdout.
///
/// # Errors
/// Stdout cannot be written; see [`is_broken_pipe`].
pub fn emit(text: &str) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes()).and_then(|()| out.flush()).context("writing to stdout")
}

/// `println!` through [`emit`], for lines printed as they come.
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::cli::output::emit(&format!("{}\n", format_args!($($arg)*)))
    };
}
pub(crate) use outln;

/// Whether `err` is stdout's reader having gone (`motioncost … | head`),
/// which ends a command successfully, as it would a C program's.
#[must_use]
pub fn is_broken_pipe(err: &anyhow::Error) -> bool {
    err.chain().any(|cause| {
        cause
            .downcast_ref::<std::io::Error>()
            .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// `value` as text for people.
#[must_use]
pub fn text(value: &Value) -> String {
    let mut out = String::new();
    block(&mut out, value, 0);
    out
}

/// Whether `value` fits on its key's line: a scalar, or a list of them.
fn is_inline(value: &Value) -> bool {
    match value {
        Value::Array(items) => items.iter().all(|i| !(i.is_array() || i.is_object())),
        Value::Object(map) => map.is_empty(),
        _ => true,
    }
}

/// Whether `value` can be one cell of a table row.
fn is_cell(value: &Value) -> bool {
    is_inline(value) || value.as_object().is_some_and(|m| m.values().all(is_inline))
}

fn block(out: &mut String, value: &Value, indent: usize) {
    let pad = " ".repeat(indent);
    match value {
        Value::Object(map) if is_record_map(map) => {
            let records: Vec<(&str, &Map<String, Value>)> =
                map.iter().filter_map(|(k, v)| Some((k.as_str(), v.as_object()?))).collect();
            out.push_str(&records_table(&records).indented(indent));
        }
        Value::Object(map) => {
            let inline_keys = map.iter().filter(|(_, v)| is_inline(v)).map(|(k, _)| k);
            let width = inline_keys.map(|k| k.chars().count()).max().unwrap_or(0);
            for (key, v) in map {
                if is_inline(v) {
                    let key = format!("{key}:");
                    out.push_str(&format!("{pad}{key:<w$} {}\n", inline(v), w = width + 1));
                } else {
                    out.push_str(&format!("{pad}{key}:\n"));
                    block(out, v, indent + 2);
                }
            }
        }
        Value::Array(items) => {
            let objects: Option<Vec<&Map<String, Value>>> =
                items.iter().map(Value::as_object).collect();
            if let Some(objects) = objects.filter(|o| !o.is_empty()) {
                let records: Vec<(&str, &Map<String, Value>)> =
                    objects.into_iter().map(|o| ("", o)).collect();
                out.push_str(&records_table(&records).indented(indent));
            } else if items.iter().all(|i| i.as_array().is_some_and(|r| r.iter().all(is_inline))) {
                let mut grid = Table::default();
                for row in items.iter().filter_map(Value::as_array) {
                    grid.row(row.iter().map(inline));
                }
                // The header row is empty: drop its line.
                let text = grid.indented(indent);
                out.push_str(text.split_once('\n').map_or("", |(_, rest)| rest));
            } else {
                for item in items {
                    out.push_str(&format!("{pad}- {}\n", compact(item)));
                }
            }
        }
        other => out.push_str(&format!("{pad}{}\n", inline(other))),
    }
}

/// A map of names to records of cells, e.g. a graph's behaviors.
fn is_record_map(map: &Map<String, Value>) -> bool {
    !map.is_empty()
        && map
            .values()
            .all(|v| v.as_object().is_some_and(|r| !r.is_empty() && r.values().all(is_cell)))
}

/// Records as a table: a first column of their names when they have
/// names, then one column per field in order of first appearance, a
/// nested record's fields as `field.sub`.
fn records_table(records: &[(&str, &Map<String, Value>)]) -> Table {
    let named = records.iter().any(|(name, _)| !name.is_empty());
    let mut columns: Vec<(String, Option<String>)> = Vec::new();
    for (_, record) in records {
        for (key, v) in *record {
            let subs: Vec<Option<String>> = match v.as_object() {
                Some(m) if !m.is_empty() && is_cell(v) => m.keys().cloned().map(Some).collect(),
                _ => vec![None],
            };
            for sub in subs {
                let column = (key.clone(), sub);
                if !columns.contains(&column) {
                    columns.push(column);
                }
            }
        }
    }
    let headers = columns.iter().map(|(key, sub)| match sub {
        Some(sub) => format!("{key}.{sub}"),
        None => key.clone(),
    });
    let mut table = Table::new(named.then(String::new).into_iter().chain(headers));
    for (name, record) in records {
        let cells = columns.iter().map(|(key, sub)| {
            let v = record.get(key);
            let v = match sub {
                Some(sub) => v.and_then(|v| v.get(sub)),
                None => v,
            };
            v.map_or(String::new(), |v| if is_inline(v) { inline(v) } else { compact(v) })
        });
        table.row(named.then(|| name.to_string()).into_iter().chain(cells));
    }
    table
}

/// A scalar, or a list of scalars joined by commas.
fn inline(value: &Value) -> String {
    match value {
        Value::Number(n) => number(n),
        Value::String(s) => s.clone(),
        Value::Array(items) if items.is_empty() => "none".into(),
        Value::Array(items) => items.iter().map(inline).collect::<Vec<_>>().join(", "),
        Value::Object(map) if map.is_empty() => "none".into(),
        Value::Null => "-".into(),
        other => compact(other),
    }
}

fn compact(value: &Value) -> String {
    serde_json::to_string(value).unwrap_or_default()
}

/// An integer as it is; a float to at most 4 decimals, trailing zeros
/// dropped (the JSON holds the figure to its own precision).
fn number(n: &Number) -> String {
    match n.as_f64() {
        Some(f) if n.is_f64() => {
            let text = format!("{f:.4}");
            let trimmed = text.trim_end_matches('0');
            let text = if trimmed.ends_with('.') { format!("{trimmed}0") } else { trimmed.into() };
            if text == "-0.0" { "0.0".into() } else { text }
        }
        _ => n.to_string(),
    }
}

/// A float rounded for output (keeps JSON readable and stable).
#[must_use]
pub fn round(value: f64, digits: i32) -> f64 {
    let scale = 10f64.powi(digits);
    (value * scale).round() / scale
}

/// Prints each warning about `what` on stderr, where a person sees it
/// beside any output format.
pub fn warn(what: &str, warnings: &[String]) {
    for w in warnings {
        eprintln!("warning: {what}: {w}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn scalars_align_and_lists_of_scalars_stay_inline() {
        let v = json!({ "class": "soldier", "fps": 30.0, "seconds": 31.433_0, "tags": [1, 2], "none": [] });
        assert_eq!(
            text(&v),
            "class:   soldier\nfps:     30.0\nseconds: 31.433\ntags:    1, 2\nnone:    none\n"
        );
    }

    #[test]
    fn lists_of_records_are_tables() {
        let v = json!({ "behaviors": [
            { "behavior": "walk", "seconds": 3.5, "reachable": true },
            { "behavior": "run", "seconds": null, "reachable": false },
        ], "best": "walk" });
        let t = text(&v);
        assert_eq!(
            t,
            "behaviors:\n  behavior  seconds  reachable\n  walk          3.5  true\n  run           -    false\nbest: walk\n"
        );
        assert!(!t.contains("items]"));
    }

    #[test]
    fn maps_of_records_are_tables_named_by_key() {
        let v = json!({ "behaviors": {
            "run": { "edges": 206, "frames": 943, "speed": { "min": 1.5, "max": 3.8 } },
            "walk": { "edges": 1473, "frames": 8429, "speed": { "min": 0.5, "max": 1.7 } },
        }});
        assert_eq!(
            text(&v),
            "behaviors:\n        edges  frames  speed.min  speed.max\n  run     206     943        1.5        3.8\n  walk   1473    8429        0.5        1.7\n"
        );
    }

    #[test]
    fn nested_objects_indent_and_grids_align() {
        let v = json!({ "stats": { "algorithm": "exact", "states": 12 }, "rows": [[1.0, null], [10.25, 2.0]] });
        assert_eq!(
            text(&v),
            "stats:\n  algorithm: exact\n  states:    12\nrows:\n   1.0   -\n  10.25  2.0\n"
        );
    }

    #[test]
    fn floats_print_short() {
        let n = |f: f64| number(&Number::from_f64(f).unwrap());
        assert_eq!([n(1.524), n(2.0), n(-0.00001), n(0.12345)], ["1.524", "2.0", "0.0", "0.1235"]);
        assert_eq!(number(&Number::from(7)), "7");
    }

    #[test]
    fn a_closed_stdout_is_a_broken_pipe() {
        let pipe = std::io::Error::from(std::io::ErrorKind::BrokenPipe);
        assert!(is_broken_pipe(&anyhow::Error::from(pipe).context("writing to stdout")));
        assert!(!is_broken_pipe(&anyhow::anyhow!("no")));
    }
}
