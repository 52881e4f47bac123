//! `summary.json`: what a run measured, with error bars, and how it was run.
//!
//! For every thermo column: the mean and its standard error over the production part
//! of the run (rows with step > equilibration), by block averaging
//! ([`fpmd_core::stats::block_average`]).

use fpmd_core::stats::block_average;
use serde_json::{json, Map, Value};

/// Means and standard errors of every column over rows with `step > equilibration`.
pub fn column_statistics(columns: &[String], rows: &[Vec<f64>], equilibration: u64) -> Value {
    let production: Vec<&Vec<f64>> = rows.iter().filter(|r| r[0] > equilibration as f64).collect();
    let mut out = Map::new();
    for (k, name) in columns.iter().enumerate().skip(2) {
        let x: Vec<f64> = production.iter().map(|r| r[k]).collect();
        let e = block_average(&x);
        out.insert(
            name.clone(),
            json!({ "mean": finite(e.mean), "stderr": finite(e.stderr), "samples": e.samples }),
        );
    }
    Value::Object(out)
}

/// JSON has no NaN: write null.
pub fn finite(x: f64) -> Value {
    if x.is_finite() {
        json!(x)
    } else {
        Value::Null
    }
}
