//! How a stored memory's configuration differs from the one an operator asks for (the
//! refusal of [`DurableMemory::open_or_create`](super::DurableMemory::open_or_create) names
//! every setting).

use crate::engine::{FIELD_NAMES, MAX_JOINTS, MemoryConfig};

use super::error::ConfigDifference;

/// Every setting in which `stored` differs from `requested`.
pub fn config_differences(
    stored: &MemoryConfig,
    requested: &MemoryConfig,
) -> Vec<ConfigDifference> {
    let mut out = Vec::new();
    let mut check = |setting: String, a: String, b: String| {
        if a != b {
            out.push(ConfigDifference {
                setting,
                stored: a,
                requested: b,
            });
        }
    };
    let name = |d: &dyn std::fmt::Debug| kebab(&format!("{d:?}"));
    check(
        "mode".into(),
        stored.mode.as_str().into(),
        requested.mode.as_str().into(),
    );
    // A derived setting's stored value is the one derived from the data; what must agree
    // is that it is derived.
    let setting = |derived: bool, v: f64| {
        if derived {
            "derived".to_string()
        } else {
            v.to_string()
        }
    };
    check(
        "radius".into(),
        setting(stored.derive.radius, stored.radius),
        setting(requested.derive.radius, requested.radius),
    );
    check(
        "capacity".into(),
        stored.capacity.to_string(),
        requested.capacity.to_string(),
    );
    check(
        "min_active".into(),
        stored.min_active.to_string(),
        requested.min_active.to_string(),
    );
    check(
        "reallocation".into(),
        name(&stored.reallocation),
        name(&requested.reallocation),
    );
    check(
        "learning_rate".into(),
        stored.learning_rate.to_string(),
        requested.learning_rate.to_string(),
    );
    check(
        "storage".into(),
        name(&stored.storage),
        name(&requested.storage),
    );
    check("read".into(), name(&stored.read), name(&requested.read));
    check(
        "fallback".into(),
        name(&stored.fallback),
        name(&requested.fallback),
    );
    let levels = |derived: bool| if derived { "derived" } else { "as given" }.to_string();
    check(
        "resolution".into(),
        levels(stored.derive.resolution),
        levels(requested.derive.resolution),
    );
    for (f, (a, b)) in stored.fields.iter().zip(&requested.fields).enumerate() {
        let field = FIELD_NAMES[f];
        check(
            format!("fields[{field}].min"),
            a.min.to_string(),
            b.min.to_string(),
        );
        check(
            format!("fields[{field}].max"),
            a.max.to_string(),
            b.max.to_string(),
        );
        // A derived joint resolution is the data's; that it is derived is checked above.
        let derived_joint = f < MAX_JOINTS && stored.derive.resolution;
        check(
            format!("fields[{field}].resolution"),
            setting(derived_joint, a.resolution),
            setting(derived_joint && requested.derive.resolution, b.resolution),
        );
    }
    check(
        "seed".into(),
        stored.seed.to_string(),
        requested.seed.to_string(),
    );
    check(
        "folds".into(),
        stored.folds.to_string(),
        requested.folds.to_string(),
    );
    check(
        "read_gain".into(),
        stored.read_gain.to_string(),
        requested.read_gain.to_string(),
    );
    check(
        "min_step".into(),
        setting(stored.derive.min_step, stored.min_step),
        setting(requested.derive.min_step, requested.min_step),
    );
    let limit = |m: Option<f64>| m.map_or_else(|| "derived".to_string(), |m| m.to_string());
    check(
        "max_step".into(),
        limit(stored.max_step),
        limit(requested.max_step),
    );
    check("jump".into(), name(&stored.jump), name(&requested.jump));
    out
}

/// `LeastRecentlyUsed` → `least-recently-used`, as in configuration files.
fn kebab(name: &str) -> String {
    let mut out = String::new();
    for (i, c) in name.chars().enumerate() {
        if c.is_ascii_uppercase() {
            if i > 0 {
                out.push('-');
            }
            out.push(c.to_ascii_lowercase());
        } else {
            out.push(c);
        }
    }
    out
}
