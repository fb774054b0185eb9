//! `--set key=value` hyperparameters and `--grid` tuning grids as the JSON objects the method
//! registry reads: the method's serde form decides which keys exist and what they accept, so no
//! code here is specific to a method.

use serde_json::{Map, Number, Value};

use crate::error::{CliError, CliResult};
use ltvkit::tune::{LogGrid, MAX_GRID_POINTS};

/// The `key=value` pairs of the command line (`--set a=1 --set b=2` or `--set a=1,b=2`) as a
/// JSON object over the method's `defaults` (which tell which keys are optional sections):
/// numbers, `true`/`false`, strings; `a.b=1` sets field `b` of section `a`; `a=true` turns an
/// optional section on with its defaults, `a=false` off.
pub fn hyperparameters(context: &str, raw: &[String], defaults: &Value) -> CliResult<Value> {
    let mut object = Map::new();
    let mut seen: Vec<String> = Vec::new();
    for item in raw.iter().flat_map(|r| r.split(',')) {
        let item = item.trim();
        if item.is_empty() {
            continue;
        }
        let Some((key, text)) = item.split_once('=') else {
            bail!("{context}: --set `{item}` is not of the form key=value");
        };
        let (key, text) = (key.trim(), text.trim());
        if seen.iter().any(|k| k == key) {
            bail!("{context}: --set key `{key}` is given twice");
        }
        seen.push(key.to_string());
        if text.parse::<f64>().is_ok_and(|v| !v.is_finite()) {
            bail!("{context}: --set {key}={text}: expected a finite number");
        }
        let value = scalar(text);
        match key.split_once('.') {
            Some((section, field)) => {
                let entry = object
                    .entry(section.to_string())
                    .or_insert_with(|| Value::Object(Map::new()));
                match entry {
                    Value::Object(fields) => {
                        fields.insert(field.to_string(), value);
                    }
                    _ => bail!(
                        "{context}: --set {key}={text} contradicts an earlier --set {section}"
                    ),
                }
            }
            None => {
                let optional_section = matches!(defaults.get(key), Some(Value::Null))
                    || matches!(defaults.get(key), Some(Value::Object(_)));
                let value = match (value, optional_section) {
                    (Value::Bool(true), true) => Value::Object(Map::new()),
                    (Value::Bool(false), true) => Value::Null,
                    (value, _) => value,
                };
                match (object.get(key), &value) {
                    // `a=true` after `a.b=..`: the section is on already.
                    (Some(Value::Object(_)), Value::Object(_)) => {}
                    (Some(_), _) => bail!(
                        "{context}: --set {key}={text} contradicts an earlier --set {key}.* key"
                    ),
                    (None, _) => {
                        object.insert(key.to_string(), value);
                    }
                }
            }
        }
    }
    Ok(Value::Object(object))
}

/// `true` / `false` / numbers / anything else as a JSON string.
fn scalar(text: &str) -> Value {
    match text {
        "true" => Value::Bool(true),
        "false" => Value::Bool(false),
        _ => {
            if let Ok(i) = text.parse::<u64>() {
                Value::from(i)
            } else if let Ok(i) = text.parse::<i64>() {
                Value::from(i)
            } else if let Some(n) = text.parse::<f64>().ok().and_then(Number::from_f64) {
                Value::Number(n)
            } else {
                Value::String(text.to_string())
            }
        }
    }
}

/// A `--grid` as the JSON object of the method's grid: `key=spec` pairs separated by `;`, or one
/// bare spec for the grid's first field (`defaults` gives the fields in order). A spec is
/// `a:b:n` (n values log-spaced from 10^a to 10^b) or a comma-separated list `4,6,8`.
pub fn grid(text: &str, defaults: &Value) -> CliResult<Value> {
    let Value::Object(fields) = defaults else {
        bail!("--grid: this method has no tuning grid");
    };
    let mut object = Map::new();
    for part in text.split(';').map(str::trim).filter(|p| !p.is_empty()) {
        let (key, spec) = match part.split_once('=') {
            Some((key, spec)) => (key.trim().to_string(), spec.trim()),
            None => match fields.keys().next() {
                Some(first) => (first.clone(), part),
                None => bail!("--grid: this method has no tuning grid"),
            },
        };
        let Some(default) = fields.get(&key) else {
            let known: Vec<&str> = fields.keys().map(String::as_str).collect();
            bail!(
                "--grid `{text}`: unknown grid key `{key}` (this method sweeps {})",
                known.join(", ")
            );
        };
        let value = spec_value(spec, text)?;
        // The default says what the key is: a log grid (an object) or a list of values.
        match (default, &value) {
            (Value::Object(_), Value::Array(_)) => bail!(
                "--grid `{text}`: `{key}` is a log grid: expected a:b:n (log10 bounds and the \
                 number of points), e.g. -6:6:25"
            ),
            (Value::Array(_), Value::Object(_)) => bail!(
                "--grid `{text}`: `{key}` is a list: expected comma-separated values, e.g. 4,6,8"
            ),
            _ => {}
        }
        object.insert(key, value);
    }
    Ok(Value::Object(object))
}

fn spec_value(spec: &str, text: &str) -> CliResult<Value> {
    if spec.contains(':') {
        let bad = || {
            CliError::new(format!(
                "--grid `{text}`: expected a:b:n (log10 bounds and the number of points), \
                 e.g. -6:6:25"
            ))
        };
        let parts: Vec<&str> = spec.split(':').map(str::trim).collect();
        let [a, b, n] = parts[..] else {
            return Err(bad());
        };
        let grid = LogGrid {
            start: a.parse().map_err(|_| bad())?,
            stop: b.parse().map_err(|_| bad())?,
            points: n.parse().map_err(|_| bad())?,
        };
        if !grid.start.is_finite() || !grid.stop.is_finite() {
            bail!("--grid `{text}`: the log10 bounds a and b must be finite numbers");
        }
        if grid.points == 0 || grid.points > MAX_GRID_POINTS {
            bail!(
                "--grid `{text}`: the number of points n must be between 1 and {MAX_GRID_POINTS}"
            );
        }
        return Ok(serde_json::to_value(grid).unwrap_or(Value::Null));
    }
    let values: Option<Vec<Value>> = spec
        .split(',')
        .map(|v| {
            let v = v.trim();
            v.parse::<u64>().map(Value::from).ok().or_else(|| {
                v.parse::<f64>()
                    .ok()
                    .and_then(Number::from_f64)
                    .map(Value::Number)
            })
        })
        .collect();
    match values {
        Some(v) if !v.is_empty() => Ok(Value::Array(v)),
        _ => bail!("--grid `{text}`: expected a comma-separated list of numbers, e.g. 4,6,8"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn set_pairs_become_the_json_of_the_parameters() {
        let defaults = json!({"lambda": 1.0, "refit": null, "order": "first"});
        let raw = vec!["lambda=2,order=second".to_string(), "refit.window=3".into()];
        let v = hyperparameters("c", &raw, &defaults).unwrap();
        assert_eq!(
            v,
            json!({"lambda": 2, "order": "second", "refit": {"window": 3}})
        );
        let on = hyperparameters("c", &["refit=true".into()], &defaults).unwrap();
        assert_eq!(on, json!({"refit": {}}));
        let err = hyperparameters("c", &["refit=false,refit.window=3".into()], &defaults);
        assert!(err
            .unwrap_err()
            .to_string()
            .contains("--set refit.window=3 contradicts an earlier --set refit"));
        let err = hyperparameters("c", &["refit.window=3,refit=false".into()], &defaults);
        assert!(err.unwrap_err().to_string().contains("contradicts"));
        let both = hyperparameters("c", &["refit.window=3,refit=true".into()], &defaults);
        assert_eq!(both.unwrap(), json!({"refit": {"window": 3}}));
        let err = hyperparameters("c", &["lambda=nan".into()], &defaults);
        assert!(err.unwrap_err().to_string().contains("finite number"));
        let err = hyperparameters("c", &["lambda".into()], &defaults);
        assert!(err.unwrap_err().to_string().contains("key=value"));
    }

    #[test]
    fn grids_are_log_specs_or_lists_for_named_or_first_fields() {
        let defaults = json!({"observer_order": [2], "sizes": [10]});
        let v = grid("2,4;sizes=10,20", &defaults).unwrap();
        assert_eq!(v, json!({"observer_order": [2, 4], "sizes": [10, 20]}));
        let log = grid("-1:1:3", &json!({"lambda": {}})).unwrap();
        assert_eq!(
            log,
            json!({"lambda": {"start": -1.0, "stop": 1.0, "points": 3}})
        );
        for bad in ["1:2", "a:2:3", "0:1:0", "4,x", "foo=1", "-6:6:25"] {
            let err = grid(bad, &defaults).unwrap_err();
            assert!(
                err.to_string().contains(&format!("--grid `{bad}`")),
                "{err}"
            );
        }
        // A list where a log grid is expected is an error, not three log-grid fields.
        let err = grid("1,10,100", &json!({"lambda": {}})).unwrap_err();
        assert!(err.to_string().contains("a:b:n"), "{err}");
    }
}
