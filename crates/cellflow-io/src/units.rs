//! Physical quantities in case files: `"1.2e-3 Pa*s"`, `"20 um"`, `"0.5 mm/s"`.
//!
//! A quantity is a number followed by a unit expression: atoms joined by `*`, `·`, `.`, a
//! space, or `/`, each atom an optionally prefixed unit with an optional integer exponent
//! (`m^3`, `s^-1`, `um2` is not accepted: write `um^2`). Recognised units (SI factors):
//! `m`, `s`, `g`, `Pa`, `N`, `J`, `P` (poise, 0.1 Pa·s), `K`, and `min`, `h`; prefixes
//! `p n u µ m c k`. `cP` is centipoise. The dimension is checked against what the key
//! expects, so `viscosity = "20 um"` is an error naming the key.
//!
//! Every quantity is converted to SI on parsing; the case layer then makes it
//! dimensionless with the case's length, velocity and density scales.

/// Physical dimension as exponents of (length, time, mass, temperature).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dim(pub i8, pub i8, pub i8, pub i8);

impl Dim {
    /// Dimensionless.
    pub const NONE: Dim = Dim(0, 0, 0, 0);
    /// Length (m).
    pub const LENGTH: Dim = Dim(1, 0, 0, 0);
    /// Time (s).
    pub const TIME: Dim = Dim(0, 1, 0, 0);
    /// Velocity (m/s).
    pub const VELOCITY: Dim = Dim(1, -1, 0, 0);
    /// Density (kg/m³).
    pub const DENSITY: Dim = Dim(-3, 0, 1, 0);
    /// Dynamic viscosity (Pa·s).
    pub const VISCOSITY: Dim = Dim(-1, -1, 1, 0);
    /// Pressure gradient or force per volume (Pa/m = N/m³).
    pub const PRESSURE_GRADIENT: Dim = Dim(-2, -2, 1, 0);
    /// Rate (1/s), e.g. a shear rate.
    pub const RATE: Dim = Dim(0, -1, 0, 0);
    /// Temperature (K).
    pub const TEMPERATURE: Dim = Dim(0, 0, 0, 1);
    /// Force (N).
    pub const FORCE: Dim = Dim(1, -2, 1, 0);
    /// Energy (J).
    pub const ENERGY: Dim = Dim(2, -2, 1, 0);
    /// Tension or 2D modulus (N/m).
    pub const TENSION: Dim = Dim(0, -2, 1, 0);
    /// Surface (membrane) viscosity (N·s/m).
    pub const SURFACE_VISCOSITY: Dim = Dim(0, -1, 1, 0);

    fn add(self, o: Dim, sign: i8) -> Dim {
        Dim(
            self.0 + sign * o.0,
            self.1 + sign * o.1,
            self.2 + sign * o.2,
            self.3 + sign * o.3,
        )
    }
    fn scale(self, k: i8) -> Dim {
        Dim(self.0 * k, self.1 * k, self.2 * k, self.3 * k)
    }

    /// A typical unit of this dimension, for messages.
    pub fn example(self) -> &'static str {
        match self {
            Dim::LENGTH => "um",
            Dim::TIME => "s",
            Dim::VELOCITY => "um/s",
            Dim::DENSITY => "kg/m^3",
            Dim::VISCOSITY => "Pa*s",
            Dim::PRESSURE_GRADIENT => "Pa/m",
            Dim::RATE => "1/s",
            Dim::TEMPERATURE => "K",
            Dim::FORCE => "pN",
            Dim::ENERGY => "J",
            Dim::TENSION => "N/m",
            Dim::SURFACE_VISCOSITY => "N*s/m",
            _ => "(dimensionless)",
        }
    }
}

fn base(sym: &str) -> Option<(f64, Dim)> {
    Some(match sym {
        "m" => (1.0, Dim::LENGTH),
        "s" => (1.0, Dim::TIME),
        "min" => (60.0, Dim::TIME),
        "h" => (3600.0, Dim::TIME),
        "g" => (1e-3, Dim(0, 0, 1, 0)),
        "Pa" => (1.0, Dim(-1, -2, 1, 0)),
        "N" => (1.0, Dim::FORCE),
        "J" => (1.0, Dim::ENERGY),
        "P" => (0.1, Dim::VISCOSITY),
        "K" => (1.0, Dim::TEMPERATURE),
        "1" => (1.0, Dim::NONE),
        _ => return None,
    })
}

fn atom(a: &str) -> Result<(f64, Dim), String> {
    let (name, exp) = match a.split_once('^') {
        Some((n, e)) => (
            n,
            e.parse::<i8>()
                .map_err(|_| format!("bad exponent in '{a}'"))?,
        ),
        None => (a, 1),
    };
    if let Some(b) = base(name) {
        return Ok((b.0.powi(exp as i32), b.1.scale(exp)));
    }
    let mut chars = name.chars();
    let p = chars.next().ok_or_else(|| "empty unit".to_string())?;
    let rest: String = chars.collect();
    let f = match p {
        'p' => 1e-12,
        'n' => 1e-9,
        'u' | 'µ' | 'μ' => 1e-6,
        'm' => 1e-3,
        'c' => 1e-2,
        'k' => 1e3,
        _ => return Err(format!("unknown unit '{name}'")),
    };
    let b = base(&rest).ok_or_else(|| format!("unknown unit '{name}'"))?;
    Ok(((f * b.0).powi(exp as i32), b.1.scale(exp)))
}

/// Parses a unit expression into (SI factor, dimension).
pub fn parse_unit(u: &str) -> Result<(f64, Dim), String> {
    let mut factor = 1.0;
    let mut dim = Dim::NONE;
    let mut sign = 1i8;
    let mut token = String::new();
    let flush =
        |tok: &mut String, factor: &mut f64, dim: &mut Dim, sign: i8| -> Result<(), String> {
            if tok.is_empty() {
                return Ok(());
            }
            let (f, d) = atom(tok)?;
            *factor *= if sign > 0 { f } else { 1.0 / f };
            *dim = dim.add(d, sign);
            tok.clear();
            Ok(())
        };
    for ch in u.trim().chars() {
        match ch {
            '*' | '·' | ' ' | '.' => flush(&mut token, &mut factor, &mut dim, sign)?,
            '/' => {
                flush(&mut token, &mut factor, &mut dim, sign)?;
                sign = -1;
            }
            c => token.push(c),
        }
    }
    flush(&mut token, &mut factor, &mut dim, sign)?;
    Ok((factor, dim))
}

/// Parses `"<number> <unit>"` and checks the dimension; returns the SI value.
pub fn parse_quantity(text: &str, expected: Dim) -> Result<f64, String> {
    let t = text.trim();
    let split = t
        .char_indices()
        .find(|&(i, c)| {
            !(c.is_ascii_digit()
                || c == '.'
                || c == '-'
                || c == '+'
                || ((c == 'e' || c == 'E')
                    && i > 0
                    && t[i + 1..]
                        .starts_with(|d: char| d.is_ascii_digit() || d == '-' || d == '+')))
        })
        .map(|(i, _)| i)
        .unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let value: f64 = num
        .trim()
        .parse()
        .map_err(|_| format!("'{text}' does not start with a number"))?;
    if !value.is_finite() {
        return Err(format!("'{text}' is not finite"));
    }
    let unit = unit.trim();
    if unit.is_empty() {
        if expected == Dim::NONE {
            return Ok(value);
        }
        return Err(format!(
            "'{text}' has no unit; expected a {}, e.g. '{} {}'",
            dim_name(expected),
            num.trim(),
            expected.example()
        ));
    }
    let (f, d) = parse_unit(unit).map_err(|e| format!("'{text}': {e}"))?;
    if d != expected {
        return Err(format!(
            "'{text}' is not a {} (expected a unit like {})",
            dim_name(expected),
            expected.example()
        ));
    }
    Ok(value * f)
}

/// Name of a dimension for messages.
pub fn dim_name(d: Dim) -> &'static str {
    match d {
        Dim::NONE => "pure number",
        Dim::LENGTH => "length",
        Dim::TIME => "time",
        Dim::VELOCITY => "velocity",
        Dim::DENSITY => "density",
        Dim::VISCOSITY => "dynamic viscosity",
        Dim::PRESSURE_GRADIENT => "pressure gradient (force per volume)",
        Dim::RATE => "rate",
        Dim::TEMPERATURE => "temperature",
        Dim::FORCE => "force",
        Dim::ENERGY => "energy",
        Dim::TENSION => "tension",
        Dim::SURFACE_VISCOSITY => "surface viscosity",
        _ => "quantity",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_common_units() {
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs();
        assert!(close(parse_quantity("20 um", Dim::LENGTH).unwrap(), 20e-6));
        assert!(close(parse_quantity("20 µm", Dim::LENGTH).unwrap(), 20e-6));
        assert!(close(
            parse_quantity("1.2e-3 Pa*s", Dim::VISCOSITY).unwrap(),
            1.2e-3
        ));
        assert!(close(
            parse_quantity("1.2 mPa·s", Dim::VISCOSITY).unwrap(),
            1.2e-3
        ));
        assert!(close(
            parse_quantity("35 cP", Dim::VISCOSITY).unwrap(),
            0.035
        ));
        assert!(close(
            parse_quantity("1000 kg/m^3", Dim::DENSITY).unwrap(),
            1000.0
        ));
        assert!(close(
            parse_quantity("1 g/cm^3", Dim::DENSITY).unwrap(),
            1000.0
        ));
        assert!(close(
            parse_quantity("0.5 mm/s", Dim::VELOCITY).unwrap(),
            5e-4
        ));
        assert!(close(parse_quantity("25 1/s", Dim::RATE).unwrap(), 25.0));
        assert!(close(parse_quantity("25 s^-1", Dim::RATE).unwrap(), 25.0));
        assert!(close(
            parse_quantity("-3e4 Pa/m", Dim::PRESSURE_GRADIENT).unwrap(),
            -3e4
        ));
        assert!(close(parse_quantity("3", Dim::NONE).unwrap(), 3.0));
    }

    #[test]
    fn rejects_wrong_dimension_and_garbage() {
        assert!(parse_quantity("20 um", Dim::VISCOSITY)
            .unwrap_err()
            .contains("dynamic viscosity"));
        assert!(parse_quantity("20", Dim::LENGTH)
            .unwrap_err()
            .contains("no unit"));
        assert!(parse_quantity("abc um", Dim::LENGTH).is_err());
        assert!(parse_quantity("1 furlong", Dim::LENGTH).is_err());
        assert!(parse_quantity("1 m^x", Dim::LENGTH).is_err());
    }
}
