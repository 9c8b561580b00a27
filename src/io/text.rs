//! Small parsing helpers shared by the text-header formats: numbers, printf-style file patterns,
//! ASCII sample blocks.

use super::{header, Problem};
use std::str::FromStr;

/// Parses exactly `n` whitespace-separated numbers for the field `what`.
pub fn numbers<T: FromStr>(s: &str, n: usize, what: &str) -> Result<Vec<T>, Problem> {
    let v: Vec<T> = s
        .split_whitespace()
        .map(|t| t.parse().map_err(|_| header(format!("{what}: '{t}' is not a number"))))
        .collect::<Result<_, _>>()?;
    if v.len() != n {
        return Err(header(format!("{what}: expected {n} values, got {} ('{}')", v.len(), s.trim())));
    }
    Ok(v)
}

/// Parses one number for the field `what`.
pub fn number<T: FromStr>(s: &str, what: &str) -> Result<T, Problem> {
    s.trim().parse().map_err(|_| header(format!("{what}: '{}' is not a valid number", s.trim())))
}

/// Sizes as `usize`, rejecting negatives and non-integers with the field name.
pub fn sizes(s: &str, n: usize, what: &str) -> Result<Vec<usize>, Problem> {
    numbers::<i64>(s, n, what)?
        .into_iter()
        .map(|v| usize::try_from(v).map_err(|_| header(format!("{what}: {v} is not a valid size"))))
        .collect()
}

/// Spacing values: non-zero and finite. A negative one means the axis runs the other way in space;
/// [`crate::volume::Volume::new`] flips the samples along it so every renderer sees the volume as the
/// file places it.
pub fn spacing(values: &[f64], what: &str) -> Result<[f32; 3], Problem> {
    let mut out = [1.0f32; 3];
    for (o, &v) in out.iter_mut().zip(values) {
        if !v.is_finite() || v == 0.0 {
            return Err(header(format!("{what}: spacing {v} must be non-zero and finite")));
        }
        *o = v as f32;
    }
    Ok(out)
}

/// Expands a printf-style pattern with one integer conversion (`%d`, `%3d`, `%03d`, `%i`).
pub fn expand_pattern(pattern: &str, i: i64) -> Result<String, Problem> {
    let bad = || header(format!("file pattern '{pattern}' needs exactly one %d-style conversion"));
    let start = pattern.find('%').ok_or_else(bad)?;
    let rest = &pattern[start + 1..];
    let conv = rest.find(['d', 'i']).ok_or_else(bad)?;
    let flags = &rest[..conv];
    if !flags.chars().all(|c| c.is_ascii_digit()) || rest[conv + 1..].contains('%') {
        return Err(bad());
    }
    let width: usize = if flags.is_empty() { 0 } else { flags.parse().map_err(|_| bad())? };
    let num = if flags.starts_with('0') { format!("{i:0width$}") } else { format!("{i:width$}") };
    Ok(format!("{}{}{}", &pattern[..start], num, &rest[conv + 1..]))
}

/// Parses exactly `n` ASCII samples (further tokens are allowed only if `allow_trailing`).
pub fn ascii_samples(text: &str, n: usize, allow_trailing: bool) -> Result<Vec<f32>, Problem> {
    let mut out = Vec::with_capacity(n.min(1 << 24));
    let mut tokens = text.split_ascii_whitespace();
    for t in tokens.by_ref().take(n) {
        let v: f64 = t.parse().map_err(|_| header(format!("sample {}: '{t}' is not a number", out.len())))?;
        out.push(v as f32);
    }
    if out.len() < n {
        return Err(Problem::Truncated { need: n as u64, have: out.len() as u64 });
    }
    if !allow_trailing && tokens.next().is_some() {
        return Err(header(format!("more than the {n} samples the header describes")));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expands_printf_patterns() {
        assert_eq!(expand_pattern("CThead.%d", 7).unwrap(), "CThead.7");
        assert_eq!(expand_pattern("s%03d.raw", 7).unwrap(), "s007.raw");
        assert_eq!(expand_pattern("s%3d", 7).unwrap(), "s  7");
        assert!(expand_pattern("nothing", 1).is_err());
        assert!(expand_pattern("%s", 1).is_err());
        assert!(expand_pattern("%d%d", 1).is_err());
    }

    #[test]
    fn numbers_name_the_field() {
        assert_eq!(numbers::<f64>(" 1 2.5 3", 3, "x").unwrap(), vec![1.0, 2.5, 3.0]);
        let e = numbers::<f64>("1 two 3", 3, "sizes").unwrap_err().to_string();
        assert!(e.contains("sizes") && e.contains("two"), "{e}");
        assert!(sizes("4 -1 4", 3, "sizes").is_err());
        assert!(spacing(&[1.0, 0.0, 1.0], "spacings").is_err());
    }

    #[test]
    fn ascii_blocks_are_exact() {
        assert_eq!(ascii_samples("1 2\n3 4", 4, false).unwrap(), vec![1.0, 2.0, 3.0, 4.0]);
        assert!(matches!(ascii_samples("1 2", 4, false), Err(Problem::Truncated { .. })));
        assert!(ascii_samples("1 2 3 4 5", 4, false).is_err());
        assert!(ascii_samples("1 x 3 4", 4, false).is_err());
    }
}
