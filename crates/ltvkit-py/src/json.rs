//! Python values to and from the JSON form of the library's parameters, grids and diagnostics
//! (`serde_json::Value`). Floats cross as f64, unchanged; numpy arrays and scalars are taken
//! as the Python values they hold.

use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use pyo3::IntoPyObjectExt;
use serde_json::{Map, Number, Value};

use crate::error::raise;

/// How deep lists and dicts may nest: deeper than any parameter, grid or configuration.
const MAX_DEPTH: usize = 32;

/// `obj` as JSON; `name` (the keyword argument, e.g. `lambda_`) names it in errors.
pub fn to_json(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Value> {
    nested(obj, name, 0)
}

fn nested(obj: &Bound<'_, PyAny>, name: &str, depth: usize) -> PyResult<Value> {
    if depth > MAX_DEPTH {
        return Err(raise(format!(
            "{name}: nested more than {MAX_DEPTH} levels deep"
        )));
    }
    if obj.is_none() {
        return Ok(Value::Null);
    }
    if obj.is_instance_of::<PyBool>() {
        return Ok(Value::Bool(obj.extract()?));
    }
    if obj.is_instance_of::<PyInt>() {
        return int(obj, name);
    }
    if obj.is_instance_of::<PyFloat>() {
        return float(obj.extract()?, name);
    }
    if let Ok(s) = obj.cast::<PyString>() {
        return Ok(Value::String(s.extract::<String>()?));
    }
    if let Ok(dict) = obj.cast::<PyDict>() {
        let mut map = Map::new();
        for (key, value) in dict.iter() {
            let key: String = key.extract().map_err(|_| {
                raise(format!(
                    "{name}: keys must be strings, got {}",
                    key.repr().map_or("?".into(), |r| r.to_string())
                ))
            })?;
            let value = nested(&value, &format!("{name}.{key}"), depth + 1)?;
            map.insert(key, value);
        }
        return Ok(Value::Object(map));
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        let items = obj
            .try_iter()?
            .enumerate()
            .map(|(i, item)| nested(&item?, &format!("{name}[{i}]"), depth + 1))
            .collect::<PyResult<Vec<Value>>>()?;
        return Ok(Value::Array(items));
    }
    let numpy = obj.py().import("numpy")?;
    if obj.is_instance(&numpy.getattr("ndarray")?)?
        || obj.is_instance(&numpy.getattr("generic")?)?
    {
        // Widened to a dtype whose `tolist` gives Python numbers (a long double's gives long
        // doubles again).
        let kind: String = obj.getattr("dtype")?.getattr("kind")?.extract()?;
        let dtype = match kind.as_str() {
            "f" => "float64",
            "i" => "int64",
            "u" => "uint64",
            "b" => "bool",
            _ => {
                return Err(raise(format!(
                    "{name}: expected numbers, got an array of dtype {}",
                    obj.getattr("dtype")?.str()?
                )))
            }
        };
        let values = numpy
            .call_method1("asarray", (obj, dtype))?
            .call_method0("tolist")?;
        return nested(&values, name, depth + 1);
    }
    Err(raise(format!(
        "{name}: unsupported value of type {}",
        obj.get_type().name()?
    )))
}

fn int(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Value> {
    if let Ok(v) = obj.extract::<i64>() {
        return Ok(Value::Number(v.into()));
    }
    if let Ok(v) = obj.extract::<u64>() {
        return Ok(Value::Number(v.into()));
    }
    Err(raise(format!(
        "{name}: integer {} out of range",
        obj.str()?
    )))
}

fn float(v: f64, name: &str) -> PyResult<Value> {
    Number::from_f64(v)
        .map(Value::Number)
        .ok_or_else(|| raise(format!("{name}: must be finite, got {v}")))
}

/// JSON as Python: objects as dicts, arrays as lists, numbers as int or float.
pub fn to_python<'py>(py: Python<'py>, value: &Value) -> PyResult<Bound<'py, PyAny>> {
    match value {
        Value::Null => Ok(py.None().into_bound(py)),
        Value::Bool(b) => b.into_bound_py_any(py),
        Value::Number(n) => match (n.as_i64(), n.as_u64()) {
            (Some(i), _) => i.into_bound_py_any(py),
            (None, Some(u)) => u.into_bound_py_any(py),
            _ => n.as_f64().unwrap_or(f64::NAN).into_bound_py_any(py),
        },
        Value::String(s) => s.into_bound_py_any(py),
        Value::Array(items) => {
            let list = PyList::empty(py);
            for item in items {
                list.append(to_python(py, item)?)?;
            }
            Ok(list.into_any())
        }
        Value::Object(map) => {
            let dict = PyDict::new(py);
            for (key, item) in map {
                dict.set_item(key, to_python(py, item)?)?;
            }
            Ok(dict.into_any())
        }
    }
}

/// The keyword arguments of a method as its JSON parameters: `lambda_` is `lambda` (a Python
/// keyword), a value of None leaves the default.
pub fn settings(kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Value> {
    let mut map = Map::new();
    if let Some(kwargs) = kwargs {
        for (key, value) in kwargs.iter() {
            let key: String = key.extract()?;
            if value.is_none() {
                continue;
            }
            let value = to_json(&value, &key)?;
            let key = if key == "lambda_" {
                "lambda".to_string()
            } else {
                key
            };
            if map.insert(key.clone(), value).is_some() {
                return Err(raise(format!(
                    "{key}: given twice (as `lambda` and `lambda_`)"
                )));
            }
        }
    }
    Ok(Value::Object(map))
}
