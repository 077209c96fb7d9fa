//! `f64` fields where `+inf` means "no limit" (e.g. [`crate::SqpSettings::time_limit`]): JSON has no
//! infinity, so they are written as `null` and `null` reads back as `+inf`, which makes a settings
//! file round-trip exactly. Use with `#[serde(with = "crate::serde_inf")]` and
//! `#[schemars(with = "Option<f64>")]`.
use serde::{Deserialize, Deserializer, Serializer};

/// Writes `+inf` as `null`, any other value as a number.
///
/// # Errors
/// Those of the serializer.
pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    if *v == f64::INFINITY {
        s.serialize_none()
    } else {
        s.serialize_some(v)
    }
}

/// Reads `null` as `+inf`, a number as itself.
///
/// # Errors
/// Those of the deserializer.
pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::INFINITY))
}
