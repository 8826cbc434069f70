//! Printing results: JSON for machines (`--json`), aligned text for people.

use serde_json::Value;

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

    /// Prints `value`: pretty JSON, or one `key: value` line per field.
    pub fn print(self, value: &Value) {
        match self {
            Output::Json => println!("{}", serde_json::to_string_pretty(value).unwrap_or_default()),
            Output::Text => print_text(value, 0),
        }
    }
}

fn print_text(value: &Value, indent: usize) {
    let pad = " ".repeat(indent);
    match value {
        Value::Object(map) => {
            for (key, v) in map {
                match v {
                    Value::Object(_) => {
                        println!("{pad}{key}:");
                        print_text(v, indent + 2);
                    }
                    Value::Array(items) if items.iter().any(|i| i.is_object() || i.is_array()) => {
                        println!("{pad}{key}: [{} items]", items.len());
                    }
                    _ => println!("{pad}{key}: {}", scalar(v)),
                }
            }
        }
        other => println!("{pad}{}", scalar(other)),
    }
}

fn scalar(value: &Value) -> String {
    match value {
        Value::Number(n) => match n.as_f64() {
            Some(f) if n.is_f64() => format!("{f:.4}"),
            _ => n.to_string(),
        },
        Value::String(s) => s.clone(),
        Value::Array(items) => items.iter().map(scalar).collect::<Vec<_>>().join(", "),
        Value::Null => "-".into(),
        other => other.to_string(),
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
