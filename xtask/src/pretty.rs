//! JSON text for `results.json`: objects and arrays of objects indented as `to_string_pretty`
//! does, arrays of numbers (and arrays of arrays of numbers, such as paths) on one line, so that
//! the file stays small and diffs stay readable. The numbers are serde_json's own text.

use serde_json::Value;

/// A scalar, or an array of scalars.
fn is_flat(v: &Value) -> bool {
    match v {
        Value::Object(_) => false,
        Value::Array(items) => items
            .iter()
            .all(|x| !matches!(x, Value::Object(_) | Value::Array(_))),
        _ => true,
    }
}

fn write(v: &Value, indent: usize, out: &mut String) {
    let pad = |out: &mut String, n: usize| out.extend(std::iter::repeat_n(' ', n));
    match v {
        Value::Object(map) if !map.is_empty() => {
            out.push_str("{\n");
            for (k, (key, item)) in map.iter().enumerate() {
                pad(out, indent + 2);
                out.push_str(&Value::String(key.clone()).to_string());
                out.push_str(": ");
                write(item, indent + 2, out);
                out.push_str(if k + 1 < map.len() { ",\n" } else { "\n" });
            }
            pad(out, indent);
            out.push('}');
        }
        Value::Array(items) if !items.iter().all(is_flat) => {
            out.push_str("[\n");
            for (k, item) in items.iter().enumerate() {
                pad(out, indent + 2);
                write(item, indent + 2, out);
                out.push_str(if k + 1 < items.len() { ",\n" } else { "\n" });
            }
            pad(out, indent);
            out.push(']');
        }
        flat => out.push_str(&flat.to_string()),
    }
}

/// `v` as text, with a final newline.
pub fn to_text(v: &Value) -> String {
    let mut out = String::new();
    write(v, 0, &mut out);
    out.push('\n');
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use serde_json::json;

    /// The text parses back to the same value, numbers included, and numeric arrays are inline.
    #[test]
    fn text_round_trips_and_keeps_number_arrays_on_one_line() {
        let v = json!({
            "a": 1.25,
            "path": [[0.1, 2.0], [3.000000001, -4.5e-7]],
            "rows": [{"x": [1, 2, 3]}, {"y": null, "z": "text \"quoted\""}],
            "empty": {},
            "none": [],
        });
        let text = super::to_text(&v);
        assert_eq!(serde_json::from_str::<serde_json::Value>(&text).unwrap(), v);
        assert!(
            text.contains("\"path\": [[0.1,2.0],[3.000000001,-4.5e-7]]"),
            "{text}"
        );
        assert!(text.contains("\"x\": [1,2,3]"), "{text}");
        assert!(text.ends_with("}\n"));
    }
}
