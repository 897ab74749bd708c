//! Integers on the wire. JSON Schema's `integer` is a mathematical integer, so `2330.0` is one;
//! these deserializers accept any JSON number with an integral value in range, as the schema
//! promises, and refuse fractions.

use serde::{Deserialize, Deserializer, de::Error};

#[derive(Deserialize)]
#[serde(untagged)]
enum Number {
    U(u64),
    F(f64),
}

fn integral<'de, D: Deserializer<'de>>(n: Number) -> Result<u64, D::Error> {
    match n {
        Number::U(u) => Ok(u),
        // Below 2^64 and integral: exact as a u64 (an f64 this large is an integer already).
        Number::F(f) if f >= 0.0 && f.fract() == 0.0 && f < 18_446_744_073_709_551_616.0 => {
            Ok(f as u64)
        }
        Number::F(f) => Err(D::Error::custom(format!(
            "expected a non-negative integer, got {f}"
        ))),
    }
}

/// A `u64` written as any integral JSON number.
pub fn u64<'de, D: Deserializer<'de>>(d: D) -> Result<u64, D::Error> {
    integral::<D>(Number::deserialize(d)?)
}

/// An optional `u64` written as any integral JSON number (or null).
pub fn opt_u64<'de, D: Deserializer<'de>>(d: D) -> Result<Option<u64>, D::Error> {
    Option::<Number>::deserialize(d)?
        .map(integral::<D>)
        .transpose()
}

/// An optional `usize` written as any integral JSON number (or null).
pub fn opt_usize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<usize>, D::Error> {
    opt_u64(d)?
        .map(|u| usize::try_from(u).map_err(|_| D::Error::custom("integer out of range")))
        .transpose()
}
