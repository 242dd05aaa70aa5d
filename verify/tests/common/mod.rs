//! Helpers shared by the integration tests of `formation-verify`.

use formation_verify::Report;
use serde_json::Value;

/// The report as JSON without its timings (`elapsed_ms`): what must be equal for
/// the same inputs and seed, whatever the run.
pub fn strip(r: &Report) -> Value {
    fn walk(v: &mut Value) {
        match v {
            Value::Object(m) => {
                m.remove("elapsed_ms");
                m.values_mut().for_each(walk);
            }
            Value::Array(a) => a.iter_mut().for_each(walk),
            _ => {}
        }
    }
    let mut v = serde_json::to_value(r).unwrap();
    walk(&mut v);
    v
}
