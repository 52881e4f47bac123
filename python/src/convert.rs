//! Conversions between Python objects and TOML values, and between the core's
//! storage-ordered particle arrays and numpy arrays in tag order.

use fpmd_core::math::VectorOps;
use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyArrayDyn, PyArrayLikeDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyMapping, PyString, PyTuple};

/// A Python value (from a configuration dict) as a TOML value; `key` is its dotted
/// place in the configuration, for messages.
pub fn toml_value(obj: &Bound<'_, PyAny>, key: &str) -> PyResult<toml::Value> {
    let place = if key.is_empty() { "the configuration" } else { key };
    if let Ok(b) = obj.cast::<PyBool>() {
        return Ok(toml::Value::Boolean(b.is_true()));
    }
    if obj.is_instance_of::<PyInt>() {
        return match obj.extract::<i64>() {
            Ok(i) => Ok(toml::Value::Integer(i)),
            Err(_) => Err(PyValueError::new_err(format!(
                "{place} = {}: too large for a TOML integer (64 bits)",
                obj.repr()?
            ))),
        };
    }
    if let Ok(f) = obj.cast::<PyFloat>() {
        return Ok(toml::Value::Float(f.value()));
    }
    if let Ok(s) = obj.cast::<PyString>() {
        return Ok(toml::Value::String(s.extract::<String>()?));
    }
    if obj.is_none() {
        return Err(PyValueError::new_err(format!(
            "{place} = None: TOML has no null; leave the key out to take its default"
        )));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        return table(d.iter(), key);
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        let mut items = vec![];
        for (k, item) in obj.try_iter()?.enumerate() {
            items.push(toml_value(&item?, &format!("{key}[{k}]"))?);
        }
        return Ok(toml::Value::Array(items));
    }
    if let Ok(m) = obj.cast::<PyMapping>() {
        let items = m.items()?;
        let pairs: Vec<(Bound<'_, PyAny>, Bound<'_, PyAny>)> =
            items.iter().map(|kv| kv.extract()).collect::<PyResult<_>>()?;
        return table(pairs.into_iter(), key);
    }
    // numpy arrays and scalars (np.int64, np.bool_, ...): their plain Python form.
    if obj.hasattr("tolist")? && obj.hasattr("dtype")? {
        return toml_value(&obj.call_method0("tolist")?, key);
    }
    Err(PyValueError::new_err(format!(
        "{place} = {}: a {} cannot be written in TOML; use str, int, float, bool, list or dict",
        obj.repr()?,
        obj.get_type().name()?
    )))
}

fn table<'py>(items: impl Iterator<Item = (Bound<'py, PyAny>, Bound<'py, PyAny>)>, key: &str) -> PyResult<toml::Value> {
    let mut t = toml::Table::new();
    for (k, v) in items {
        let Ok(name) = k.cast::<PyString>() else {
            return Err(PyTypeError::new_err(format!(
                "{}: the key {} is not a string; configuration keys are strings",
                if key.is_empty() { "the configuration" } else { key },
                k.repr()?
            )));
        };
        let name = name.extract::<String>()?;
        let sub = if key.is_empty() {
            name.clone()
        } else {
            format!("{key}.{name}")
        };
        t.insert(name, toml_value(&v, &sub)?);
    }
    Ok(toml::Value::Table(t))
}

/// A TOML value as plain Python objects (dict, list, str, int, float, bool).
pub fn py_value<'py>(py: Python<'py>, v: &toml::Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        toml::Value::String(s) => PyString::new(py, s).into_any(),
        toml::Value::Integer(i) => i.into_pyobject(py)?.into_any(),
        toml::Value::Float(f) => PyFloat::new(py, *f).into_any(),
        toml::Value::Boolean(b) => PyBool::new(py, *b).to_owned().into_any(),
        toml::Value::Datetime(d) => PyString::new(py, &d.to_string()).into_any(),
        toml::Value::Array(a) => {
            let list = PyList::empty(py);
            for item in a {
                list.append(py_value(py, item)?)?;
            }
            list.into_any()
        }
        toml::Value::Table(t) => {
            let d = PyDict::new(py);
            for (k, item) in t {
                d.set_item(k, py_value(py, item)?)?;
            }
            d.into_any()
        }
    })
}

/// Storage-ordered vectors as a flat row-major array in tag order (`LEN` values per
/// particle).
pub fn by_tag<V: VectorOps>(items: &[V], tags: &[u32]) -> Vec<f64> {
    let mut out = vec![0.0; items.len() * V::LEN];
    for (x, &t) in items.iter().zip(tags) {
        for k in 0..V::LEN {
            out[t as usize * V::LEN + k] = x[k];
        }
    }
    out
}

/// A flat row-major array as a read-only numpy array of shape (n, width), or (n,) if
/// `flat`.
pub fn array2(py: Python<'_>, data: Vec<f64>, width: usize, flat: bool) -> Bound<'_, PyAny> {
    let n = data.len().checked_div(width).unwrap_or(0);
    let a = if flat {
        Array1::from(data).into_pyarray(py).into_any()
    } else {
        Array2::from_shape_vec((n, width), data)
            .expect("n × width values")
            .into_pyarray(py)
            .into_any()
    };
    read_only(a)
}

/// A fresh array marked read-only: an element assignment such as
/// `sim.positions[0, 0] += 0.1` would change a copy and nothing else, so it raises
/// instead of passing silently.
fn read_only(a: Bound<'_, PyAny>) -> Bound<'_, PyAny> {
    let flags = PyDict::new(a.py());
    flags.set_item("write", false).expect("a str key");
    a.call_method("setflags", (), Some(&flags))
        .expect("numpy arrays take setflags(write=False)");
    a
}

/// Integers as a read-only numpy int64 array of shape (n, width), or (n,) if `flat`.
pub fn int_array2(py: Python<'_>, data: Vec<i64>, width: usize, flat: bool) -> Bound<'_, PyAny> {
    let n = data.len().checked_div(width).unwrap_or(0);
    let a = if flat {
        Array1::from(data).into_pyarray(py).into_any()
    } else {
        Array2::from_shape_vec((n, width), data)
            .expect("n × width values")
            .into_pyarray(py)
            .into_any()
    };
    read_only(a)
}

/// An array-like of `n` rows of `width` numbers, flattened in row order. With
/// `allow_flat`, shape (n,) is accepted when width = 1.
pub fn read_rows(obj: &Bound<'_, PyAny>, what: &str, n: usize, width: usize, allow_flat: bool) -> PyResult<Vec<f64>> {
    let arr: PyArrayLikeDyn<'_, f64, numpy::AllowTypeChange> = obj.extract().map_err(|_| {
        PyTypeError::new_err(format!(
            "{what}: expected an array of numbers of shape ({n}, {width}), got {}",
            obj.get_type().name().map(|s| s.to_string()).unwrap_or_default()
        ))
    })?;
    let shape = arr.shape().to_vec();
    let ok = shape == [n, width] || (allow_flat && width == 1 && shape == [n]);
    if !ok {
        let want = if allow_flat && width == 1 {
            format!("({n},)")
        } else {
            format!("({n}, {width})")
        };
        return Err(PyValueError::new_err(format!(
            "{what}: expected an array of shape {want} (one row per particle, in tag order), got shape {shape:?}"
        )));
    }
    let data: Vec<f64> = arr.as_array().iter().copied().collect();
    if let Some(k) = data.iter().position(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{what}: the value for particle {} is not finite ({})",
            k / width,
            data[k]
        )));
    }
    Ok(data)
}

/// An array-like of `n` integers.
pub fn read_ints(obj: &Bound<'_, PyAny>, what: &str, n: usize) -> PyResult<Vec<i64>> {
    let np = obj.py().import("numpy")?;
    let a = np.call_method1("asarray", (obj,))?;
    let kind: String = a.getattr("dtype")?.getattr("kind")?.extract()?;
    if !matches!(kind.as_str(), "i" | "u" | "b") {
        return Err(PyTypeError::new_err(format!(
            "{what}: expected an array of {n} integers, got dtype {}",
            a.getattr("dtype")?.str()?
        )));
    }
    let arr = a
        .call_method1("astype", ("int64",))?
        .cast_into::<PyArrayDyn<i64>>()
        .map_err(|_| PyTypeError::new_err(format!("{what}: expected an array of {n} integers")))?;
    if arr.shape() != [n] {
        return Err(PyValueError::new_err(format!(
            "{what}: expected an array of shape ({n},) (one entry per particle, in tag order), got shape {:?}",
            arr.shape()
        )));
    }
    Ok(arr.readonly().as_array().iter().copied().collect())
}

/// Merge `patch` into `base`: tables key by key, arrays of the same length entry by
/// entry, anything else replaced.
pub fn merge_into(base: &mut toml::Value, patch: toml::Value) {
    match (base, patch) {
        (toml::Value::Table(b), toml::Value::Table(p)) => {
            for (k, v) in p {
                match b.get_mut(&k) {
                    Some(slot) => merge_into(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (toml::Value::Array(b), toml::Value::Array(p)) if b.len() == p.len() => {
            for (slot, v) in b.iter_mut().zip(p) {
                merge_into(slot, v);
            }
        }
        (slot, v) => *slot = v,
    }
}
