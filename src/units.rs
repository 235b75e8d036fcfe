//! Quantities in case files: a bare number is SI; a string carries its unit
//! ("20 um", "500 m/s", "60 ns", "773 K", "1.2 GPa"). Conversion to SI
//! happens here, once, at input.

use serde::de::{self, Deserializer, Visitor};
use serde::Deserialize;
use std::fmt;

/// Parse `"<number> <unit>"` against a unit table of (name, factor, offset).
fn parse_with_units(s: &str, table: &[(&str, f64, f64)], what: &str) -> Result<f64, String> {
    let s = s.trim();
    let split = s
        .find(|c: char| !(c.is_ascii_digit() || matches!(c, '.' | '-' | '+' | 'e' | 'E')))
        .unwrap_or(s.len());
    let (num, unit) = s.split_at(split);
    let value: f64 = num
        .trim()
        .parse()
        .map_err(|_| format!("'{s}' is not a number with a unit of {what}"))?;
    let unit = unit.trim();
    if unit.is_empty() {
        return Ok(value);
    }
    for (name, factor, offset) in table {
        if *name == unit {
            return Ok(value * factor + offset);
        }
    }
    let allowed: Vec<&str> = table.iter().map(|t| t.0).collect();
    Err(format!(
        "unknown unit '{unit}' for {what}; allowed: {}",
        allowed.join(", ")
    ))
}

macro_rules! quantity {
    ($name:ident, $what:expr, $table:expr) => {
        #[doc = concat!("A ", $what, " in SI units.")]
        #[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
        pub struct $name(pub f64);

        impl<'de> Deserialize<'de> for $name {
            fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                struct V;
                impl<'de> Visitor<'de> for V {
                    type Value = $name;
                    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                        write!(
                            f,
                            "a {} (a number in SI, or a string such as \"{}\")",
                            $what, $table[0].0
                        )
                    }
                    fn visit_f64<E: de::Error>(self, v: f64) -> Result<$name, E> {
                        Ok($name(v))
                    }
                    fn visit_i64<E: de::Error>(self, v: i64) -> Result<$name, E> {
                        Ok($name(v as f64))
                    }
                    fn visit_u64<E: de::Error>(self, v: u64) -> Result<$name, E> {
                        Ok($name(v as f64))
                    }
                    fn visit_str<E: de::Error>(self, v: &str) -> Result<$name, E> {
                        parse_with_units(v, $table, $what)
                            .map($name)
                            .map_err(E::custom)
                    }
                }
                d.deserialize_any(V)
            }
        }
    };
}

quantity!(
    Length,
    "length",
    &[
        ("m", 1.0, 0.0),
        ("mm", 1e-3, 0.0),
        ("um", 1e-6, 0.0),
        ("µm", 1e-6, 0.0),
        ("nm", 1e-9, 0.0),
        ("cm", 1e-2, 0.0)
    ]
);
quantity!(
    Time,
    "time",
    &[
        ("s", 1.0, 0.0),
        ("ms", 1e-3, 0.0),
        ("us", 1e-6, 0.0),
        ("µs", 1e-6, 0.0),
        ("ns", 1e-9, 0.0)
    ]
);
quantity!(
    Speed,
    "speed",
    &[("m/s", 1.0, 0.0), ("km/s", 1e3, 0.0), ("mm/us", 1e3, 0.0)]
);
quantity!(
    Temperature,
    "temperature",
    &[("K", 1.0, 0.0), ("C", 1.0, 273.15), ("°C", 1.0, 273.15)]
);
quantity!(
    Pressure,
    "pressure",
    &[
        ("Pa", 1.0, 0.0),
        ("kPa", 1e3, 0.0),
        ("MPa", 1e6, 0.0),
        ("GPa", 1e9, 0.0)
    ]
);
quantity!(
    SurfaceEnergy,
    "surface energy",
    &[("J/m2", 1.0, 0.0), ("mJ/m2", 1e-3, 0.0)]
);

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Deserialize)]
    struct T {
        a: Length,
        b: Speed,
        c: Temperature,
        d: Time,
    }

    #[test]
    fn units_convert_to_si() {
        let t: T = toml::from_str("a = \"20 um\"\nb = 500\nc = \"20 C\"\nd = \"60 ns\"").unwrap();
        assert!((t.a.0 - 20e-6).abs() < 1e-18);
        assert_eq!(t.b.0, 500.0);
        assert!((t.c.0 - 293.15).abs() < 1e-12);
        assert!((t.d.0 - 60e-9).abs() < 1e-20);
    }

    #[test]
    fn wrong_unit_is_named() {
        let e = toml::from_str::<T>("a = \"20 m/s\"\nb = 1\nc = 1\nd = 1")
            .err()
            .unwrap();
        let msg = e.to_string();
        assert!(msg.contains("unknown unit 'm/s' for length"), "{msg}");
    }
}
