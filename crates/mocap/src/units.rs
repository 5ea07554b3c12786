//! Length units of recordings and their conversion to metres.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// A length unit a recording's coordinates can be in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LengthUnit {
    Millimetre,
    Centimetre,
    Metre,
    Inch,
}

impl LengthUnit {
    /// Metres per unit: p_metres = p × `metres_per_unit()`.
    pub fn metres_per_unit(self) -> f64 {
        match self {
            LengthUnit::Millimetre => 1e-3,
            LengthUnit::Centimetre => 1e-2,
            LengthUnit::Metre => 1.0,
            LengthUnit::Inch => 0.0254,
        }
    }

    /// Parses the spellings used by C3D `POINT:UNITS`, Motive's "Length Units" and users:
    /// `mm`, `millimeter(s)`, `millimetre(s)`, `cm`, `centimeter(s)`, `m`, `meter(s)`,
    /// `metre(s)`, `in`, `inch`, `inches` (case-insensitive, surrounding blanks ignored).
    pub fn parse(text: &str) -> Option<LengthUnit> {
        let t = text.trim().trim_matches('\0').trim().to_ascii_lowercase();
        match t.as_str() {
            "mm" | "millimeter" | "millimeters" | "millimetre" | "millimetres" => {
                Some(LengthUnit::Millimetre)
            }
            "cm" | "centimeter" | "centimeters" | "centimetre" | "centimetres" => {
                Some(LengthUnit::Centimetre)
            }
            "m" | "meter" | "meters" | "metre" | "metres" => Some(LengthUnit::Metre),
            "in" | "inch" | "inches" => Some(LengthUnit::Inch),
            _ => None,
        }
    }

    /// The short symbol (`mm`, `cm`, `m`, `in`).
    pub fn symbol(self) -> &'static str {
        match self {
            LengthUnit::Millimetre => "mm",
            LengthUnit::Centimetre => "cm",
            LengthUnit::Metre => "m",
            LengthUnit::Inch => "in",
        }
    }
}

impl fmt::Display for LengthUnit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.symbol())
    }
}

impl FromStr for LengthUnit {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        LengthUnit::parse(s)
            .ok_or_else(|| format!("unknown length unit `{s}` (expected mm, cm, m or in)"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_vendor_spellings() {
        assert_eq!(LengthUnit::parse("mm"), Some(LengthUnit::Millimetre));
        assert_eq!(
            LengthUnit::parse(" Millimeters "),
            Some(LengthUnit::Millimetre)
        );
        assert_eq!(LengthUnit::parse("Meters"), Some(LengthUnit::Metre));
        assert_eq!(LengthUnit::parse("m\0\0"), Some(LengthUnit::Metre));
        assert_eq!(
            LengthUnit::parse("Centimeters"),
            Some(LengthUnit::Centimetre)
        );
        assert_eq!(LengthUnit::parse("furlong"), None);
        assert!((LengthUnit::Inch.metres_per_unit() - 0.0254).abs() < 1e-15);
    }
}
