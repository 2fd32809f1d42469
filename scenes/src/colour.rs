//! sRGB colours written as `"#rrggbb"` in scene files.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// An 8-bit sRGB colour.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Colour {
    /// Red.
    pub r: u8,
    /// Green.
    pub g: u8,
    /// Blue.
    pub b: u8,
}

impl Colour {
    /// A colour from its components.
    pub const fn rgb(r: u8, g: u8, b: u8) -> Self {
        Colour { r, g, b }
    }

    /// Each component multiplied by `k` (clamped), e.g. a darker shade for a pattern.
    pub fn scaled(self, k: f64) -> Self {
        let f = |c: u8| (c as f64 * k).round().clamp(0.0, 255.0) as u8;
        Colour::rgb(f(self.r), f(self.g), f(self.b))
    }

    /// Components as floats in 0..=1 (still sRGB-encoded).
    pub fn to_f32(self) -> [f32; 3] {
        [
            self.r as f32 / 255.0,
            self.g as f32 / 255.0,
            self.b as f32 / 255.0,
        ]
    }
}

impl fmt::Display for Colour {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "#{:02x}{:02x}{:02x}", self.r, self.g, self.b)
    }
}

/// Why a string is not a colour.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid colour {0:?}: write it as \"#rrggbb\", e.g. \"#b03a2e\"")]
pub struct ParseColourError(pub String);

impl FromStr for Colour {
    type Err = ParseColourError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let hex = s
            .strip_prefix('#')
            .filter(|h| h.len() == 6 && h.chars().all(|c| c.is_ascii_hexdigit()))
            .ok_or_else(|| ParseColourError(s.to_string()))?;
        let byte = |i: usize| u8::from_str_radix(&hex[i..i + 2], 16).expect("checked hex digits");
        Ok(Colour::rgb(byte(0), byte(2), byte(4)))
    }
}

impl Serialize for Colour {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for Colour {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_prints_hex() {
        let c: Colour = "#B03a2E".parse().unwrap();
        assert_eq!(c, Colour::rgb(0xb0, 0x3a, 0x2e));
        assert_eq!(c.to_string(), "#b03a2e");
        assert!("b03a2e".parse::<Colour>().is_err());
        assert!("#b03a2".parse::<Colour>().is_err());
        assert!("#b03a2g".parse::<Colour>().is_err());
    }
}
