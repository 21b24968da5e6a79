//! Header text: the Windows-1252 code page of RPC III header strings, and the number
//! syntax of header values.

/// Characters of Windows-1252 bytes 0x80..=0x9F; `None` where the code page leaves the
/// byte undefined (decoded to the same-numbered C1 control so decoding is total and
/// encoding is its inverse).
const CP1252_HIGH: [Option<char>; 32] = [
    Some('\u{20AC}'),
    None,
    Some('\u{201A}'),
    Some('\u{0192}'),
    Some('\u{201E}'),
    Some('\u{2026}'),
    Some('\u{2020}'),
    Some('\u{2021}'),
    Some('\u{02C6}'),
    Some('\u{2030}'),
    Some('\u{0160}'),
    Some('\u{2039}'),
    Some('\u{0152}'),
    None,
    Some('\u{017D}'),
    None,
    None,
    Some('\u{2018}'),
    Some('\u{2019}'),
    Some('\u{201C}'),
    Some('\u{201D}'),
    Some('\u{2022}'),
    Some('\u{2013}'),
    Some('\u{2014}'),
    Some('\u{02DC}'),
    Some('\u{2122}'),
    Some('\u{0161}'),
    Some('\u{203A}'),
    Some('\u{0153}'),
    None,
    Some('\u{017E}'),
    Some('\u{0178}'),
];

/// Decodes Windows-1252 bytes (every byte maps to one character).
pub(crate) fn decode_cp1252(bytes: &[u8]) -> String {
    bytes
        .iter()
        .map(|&b| match b {
            0x80..=0x9F => CP1252_HIGH[usize::from(b - 0x80)].unwrap_or(char::from(b)),
            _ => char::from(b),
        })
        .collect()
}

/// Encodes a string as Windows-1252, or names the first character it cannot hold.
pub(crate) fn encode_cp1252(s: &str) -> Result<Vec<u8>, char> {
    s.chars()
        .map(|c| {
            let code = u32::from(c);
            match code {
                0x00..=0x7F | 0xA0..=0xFF => Ok(code as u8),
                0x80..=0x9F => {
                    let b = code as u8;
                    if CP1252_HIGH[usize::from(b - 0x80)].is_none() {
                        Ok(b)
                    } else {
                        Err(c)
                    }
                }
                _ => CP1252_HIGH
                    .iter()
                    .position(|&h| h == Some(c))
                    .map(|i| 0x80 + i as u8)
                    .ok_or(c),
            }
        })
        .collect()
}

/// Parses a header integer (optional sign, decimal digits, surrounding blanks allowed).
pub(crate) fn parse_int(v: &str) -> Option<i64> {
    v.trim().parse::<i64>().ok()
}

/// Parses a header real number; accepts Fortran's `D` exponent; refuses non-finite values.
pub(crate) fn parse_real(v: &str) -> Option<f64> {
    let t = v.trim();
    let lower = t.to_ascii_lowercase();
    if lower.contains("inf") || lower.contains("nan") {
        return None;
    }
    let x = t
        .parse::<f64>()
        .ok()
        .or_else(|| t.replace(['D', 'd'], "E").parse::<f64>().ok())?;
    x.is_finite().then_some(x)
}

/// Formats a real number in the `E` notation of RPC III headers (`7.384259E-03`) with as
/// many digits as it takes to read back the identical `f64`.
pub(crate) fn format_real(x: f64) -> String {
    let s = format!("{x:E}");
    let (mantissa, exponent) = s.split_once('E').unwrap_or((&s, "0"));
    let exponent: i32 = exponent.parse().unwrap_or(0);
    let mantissa = if mantissa.contains('.') {
        mantissa.to_string()
    } else {
        format!("{mantissa}.0")
    };
    let sign = if exponent < 0 { '-' } else { '+' };
    format!("{mantissa}E{sign}{:02}", exponent.unsigned_abs())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cp1252_round_trips_every_byte() {
        let all: Vec<u8> = (0..=255u8).collect();
        let s = decode_cp1252(&all);
        assert_eq!(s.chars().count(), 256);
        assert_eq!(encode_cp1252(&s).unwrap(), all);
        assert_eq!(decode_cp1252(&[0xB0, b'C']), "\u{B0}C");
        assert_eq!(decode_cp1252(&[0xB5, b'm']), "\u{B5}m");
        assert_eq!(encode_cp1252("\u{20AC}").unwrap(), vec![0x80]);
        assert_eq!(encode_cp1252("a\u{3A9}"), Err('\u{3A9}'));
        assert_eq!(encode_cp1252("\u{80}"), Err('\u{80}'));
    }

    #[test]
    fn reals_format_and_parse_back_exactly() {
        for x in [
            0.004,
            1.0 / 3000.0,
            7.384259e-3,
            1.0,
            -2.5e-300,
            123456.789,
            5e-324,
            f64::MAX,
        ] {
            let s = format_real(x);
            assert_eq!(parse_real(&s), Some(x), "{s}");
            assert!(s.contains("E+") || s.contains("E-"), "{s}");
        }
        assert_eq!(format_real(0.004), "4.0E-03");
        assert_eq!(format_real(1.5), "1.5E+00");
        assert_eq!(parse_real("4.000000E-03"), Some(0.004));
        assert_eq!(parse_real(" 1.5D+02 "), Some(150.0));
        assert_eq!(parse_real("nan"), None);
        assert_eq!(parse_real("inf"), None);
        assert_eq!(parse_real("1e999"), None);
        assert_eq!(parse_real("abc"), None);
        assert_eq!(parse_int(" 18 "), Some(18));
        assert_eq!(parse_int("1.0"), None);
        assert_eq!(parse_int(""), None);
    }
}
