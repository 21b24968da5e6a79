//! Universal File Format dataset 58 ("function at nodal DOF"), ASCII and binary (58b):
//! the file in which modal and test software (Simcenter Test.Lab, ME'scope, pyuff, ...)
//! exchange FRFs, coherences, spectra and time responses.
//!
//! The layout follows the dataset's definition (University of Cincinnati SDRL): a
//! dataset is framed by lines holding `-1` in columns 5-6, starts with its number, then
//! five ID lines, record 6 (function type; response and reference entity, node and
//! direction), record 7 (data form: ordinate type, count, spacing, abscissa minimum and
//! increment), records 8-11 (abscissa, ordinate numerator, denominator and z-axis data
//! characteristics) and the values. Records 6-11 are fixed-column FORTRAN records and
//! are written and read by their columns; the values are written `4E20.12` (double
//! precision) and read by their columns, or as whitespace-separated numbers where those
//! do not fit.
//!
//! The abscissa minimum and increment are `E13.5` by the format: six significant
//! digits. A time increment `1/fs` read back gives `fs` to about 5e-6 relative; an
//! FRF's line spacing `fs/block` is exact when it has six digits or fewer (0.5 Hz).
//!
//! Binary dataset 58b (the number line `58b` with its byte ordering, floating-point
//! format and byte count; the same ASCII records; the values as IEEE 754 numbers) is
//! read in either byte order and precision, and written little-endian in double
//! precision ([`encode_binary`]); its closing `-1` is found by the byte count, whether
//! it follows the data at once (the definition) or on a line of its own.

use num_complex::Complex64;
use std::borrow::Cow;
use std::fmt::Write as _;
use thiserror::Error;

/// Why a UFF text could not be read or written.
#[derive(Debug, Error, PartialEq)]
pub enum UffError {
    /// A malformed dataset (`dataset`: its position in the file, from 1).
    #[error("dataset {dataset} (line {line}): {message}")]
    Invalid {
        dataset: usize,
        line: usize,
        message: String,
    },
    /// A value that the format cannot hold.
    #[error("{0}")]
    Unwritable(String),
    /// Datasets that do not make one time record ([`time_record`]): no time response,
    /// or time responses of different spacings, starts or lengths, complex, or not told
    /// apart by name.
    #[error("{0}")]
    NotARecord(String),
}

/// Response or reference point of a function (record 6).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Dof {
    /// Entity name (10 characters at most; `NONE` if unused).
    pub entity: String,
    /// Node number.
    pub node: i64,
    /// Direction: 0 scalar, +-1..3 translations X..Z, +-4..6 rotations.
    pub direction: i64,
}

/// Data characteristics of an axis (records 8-11; the unit exponents are written 0, as
/// the format asks for every specific data type but "general").
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Axis {
    /// Specific data type (0 unknown, 8 displacement, 12 acceleration, 17 time, 18
    /// frequency, ...).
    pub data_type: i64,
    /// Axis label (20 characters at most; `NONE` if unused).
    pub label: String,
    /// Axis units label (20 characters at most; `NONE` if unused).
    pub units: String,
}

impl Axis {
    /// An axis of `data_type` with its label and units.
    pub fn new(data_type: i64, label: &str, units: &str) -> Self {
        Self {
            data_type,
            label: label.into(),
            units: units.into(),
        }
    }

    /// An unused axis (type 0, `NONE`).
    pub fn none() -> Self {
        Self::new(0, "NONE", "NONE")
    }
}

/// The abscissa of a function.
#[derive(Debug, Clone, PartialEq)]
pub enum Abscissa {
    /// Evenly spaced: `min + k increment`.
    Even { min: f64, increment: f64 },
    /// One value per ordinate.
    Uneven(Vec<f64>),
}

/// The ordinate values of a function.
#[derive(Debug, Clone, PartialEq)]
pub enum Ordinate {
    Real(Vec<f64>),
    Complex(Vec<Complex64>),
}

impl Ordinate {
    /// Number of values.
    pub fn len(&self) -> usize {
        match self {
            Ordinate::Real(v) => v.len(),
            Ordinate::Complex(v) => v.len(),
        }
    }

    /// True when there are no values.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Function type of record 6: time response.
pub const TIME_RESPONSE: i64 = 1;
/// Function type of record 6: frequency response function.
pub const FRF: i64 = 4;
/// Function type of record 6: (ordinary) coherence.
pub const COHERENCE: i64 = 6;

/// One dataset 58.
#[derive(Debug, Clone, PartialEq)]
pub struct Function58 {
    /// ID lines 1-5 (80 characters at most; `NONE` if unused). Line 1 is the
    /// function's description.
    pub id: [String; 5],
    /// Function type (record 6 field 1): [`TIME_RESPONSE`], [`FRF`], [`COHERENCE`], ...
    pub function_type: i64,
    /// Response point.
    pub response: Dof,
    /// Reference (excitation) point.
    pub reference: Dof,
    /// The abscissa.
    pub abscissa: Abscissa,
    /// Abscissa, ordinate numerator, ordinate denominator and z-axis characteristics.
    pub axes: [Axis; 4],
    /// The values (written in double precision).
    pub data: Ordinate,
}

/// Fortran `Ew.d` of `x`: mantissa with `d` decimals, a signed exponent of at least two
/// digits, right-aligned in `w` columns, always with a blank in front: where a negative
/// value with a three-digit exponent would fill all `w` columns, one decimal fewer, so
/// that readers that split on blanks read it too.
fn fortran_e(x: f64, w: usize, d: usize) -> String {
    let text = |d: usize| {
        let s = format!("{x:.d$e}");
        let (m, e) = s.split_once('e').expect("`e` formatting has an exponent");
        let e: i32 = e.parse().expect("an integer exponent");
        let sign = if e < 0 { '-' } else { '+' };
        format!("{m}E{sign}{:02}", e.abs())
    };
    let mut t = text(d);
    if t.len() >= w && d > 0 {
        t = text(d - 1);
    }
    format!("{t:>w$}")
}

/// `s` checked to fit `width` columns of a fixed record (`NONE` for an empty string).
fn field(s: &str, width: usize, what: &str) -> Result<String, UffError> {
    let s = if s.trim().is_empty() { "NONE" } else { s };
    if s.chars().count() > width || !s.is_ascii() || s.contains(['\n', '\r']) {
        return Err(UffError::Unwritable(format!(
            "{what} '{s}': at most {width} ASCII characters on one line"
        )));
    }
    Ok(s.to_string())
}

fn finite(v: f64, what: &str) -> Result<f64, UffError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(UffError::Unwritable(format!("{what} is {v}")))
    }
}

/// The ASCII text of `functions`, each as one dataset 58 in double precision.
pub fn encode(functions: &[Function58]) -> Result<String, UffError> {
    let mut o = String::new();
    for f in functions {
        let (records, values, widths) = records_and_values(f, None)?;
        o.push_str(&records);
        for chunk in values.chunks(widths.len()) {
            for (&v, &w) in chunk.iter().zip(widths) {
                o.push_str(&fortran_e(v, w, if w == 13 { 5 } else { 12 }));
            }
            o.push('\n');
        }
        let _ = writeln!(o, "{:>6}", -1);
    }
    Ok(o)
}

/// The bytes of `functions` in `encoding` ([`encode`] or [`encode_binary`]).
pub fn encode_as(functions: &[Function58], encoding: Encoding) -> Result<Vec<u8>, UffError> {
    match encoding {
        Encoding::Ascii => encode(functions).map(String::into_bytes),
        Encoding::Binary => encode_binary(functions),
    }
}

/// The bytes of `functions`, each as one binary dataset 58b: the ASCII records, then
/// the values as little-endian IEEE 754 doubles, the closing `-1` right after them (as
/// the definition asks: no line feed among or after the data).
pub fn encode_binary(functions: &[Function58]) -> Result<Vec<u8>, UffError> {
    let mut o = Vec::new();
    for f in functions {
        let per = numbers_per_value(
            matches!(f.data, Ordinate::Complex(_)),
            matches!(f.abscissa, Abscissa::Even { .. }),
        );
        // The byte count goes into the number line, before the values are made.
        let (records, values, _) = records_and_values(f, Some(f.data.len() * per * 8))?;
        o.extend_from_slice(records.as_bytes());
        for v in values {
            o.extend_from_slice(&v.to_le_bytes());
        }
        o.extend_from_slice(format!("{:>6}\n", -1).as_bytes());
    }
    Ok(o)
}

/// The opening `-1`, the number line (58, or 58b announcing `binary_bytes`), ID lines
/// 1-5 and records 6-11 of `f` as text; its values in file order, checked finite; and
/// the field widths of a line of them.
fn records_and_values(
    f: &Function58,
    binary_bytes: Option<usize>,
) -> Result<(String, Vec<f64>, &'static [usize]), UffError> {
    let mut o = String::new();
    let n = f.data.len();
    if let Abscissa::Uneven(x) = &f.abscissa {
        if x.len() != n {
            return Err(UffError::Unwritable(format!(
                "{} abscissa values for {n} ordinates",
                x.len()
            )));
        }
    }
    match binary_bytes {
        // Format (I6,1A1,I6,I6,I12,I12,I6,I6,I12,I12): little-endian, IEEE 754, 11
        // ASCII lines, the bytes, four unused fields.
        Some(bytes) => {
            let _ = writeln!(
                o,
                "{:>6}\n{:>6}b{:>6}{:>6}{:>12}{:>12}{:>6}{:>6}{:>12}{:>12}",
                -1, 58, 1, 2, 11, bytes, 0, 0, 0, 0
            );
        }
        None => {
            let _ = writeln!(o, "{:>6}\n{:>6}", -1, 58);
        }
    }
    for (k, line) in f.id.iter().enumerate() {
        let _ = writeln!(o, "{:<80}", field(line, 80, &format!("ID line {}", k + 1))?);
    }
    let dof = |d: &Dof, what: &str| -> Result<String, UffError> {
        Ok(format!(
            " {:>10}{:>10}{:>4}",
            field(&d.entity, 10, what)?,
            d.node,
            d.direction
        ))
    };
    let _ = writeln!(
        o,
        "{:>5}{:>10}{:>5}{:>10}{}{}",
        f.function_type,
        0,
        0,
        0,
        dof(&f.response, "response entity name")?,
        dof(&f.reference, "reference entity name")?
    );
    let (even, min, inc) = match &f.abscissa {
        Abscissa::Even { min, increment } => (
            1,
            finite(*min, "abscissa minimum")?,
            finite(*increment, "abscissa increment")?,
        ),
        Abscissa::Uneven(_) => (0, 0.0, 0.0),
    };
    let kind = match f.data {
        Ordinate::Real(_) => 4,
        Ordinate::Complex(_) => 6,
    };
    let _ = writeln!(
        o,
        "{:>10}{:>10}{:>10}{}{}{}",
        kind,
        n,
        even,
        fortran_e(min, 13, 5),
        fortran_e(inc, 13, 5),
        fortran_e(0.0, 13, 5)
    );
    for (a, what) in f
        .axes
        .iter()
        .zip(["abscissa", "ordinate", "denominator", "z-axis"])
    {
        let _ = writeln!(
            o,
            "{:>10}{:>5}{:>5}{:>5} {:<20} {:<20}",
            a.data_type,
            0,
            0,
            0,
            field(&a.label, 20, &format!("{what} label"))?,
            field(&a.units, 20, &format!("{what} units label"))?
        );
    }
    // The values in file order: per point the abscissa (uneven), then the ordinate's
    // real and imaginary parts (Addendum B, cases 5-8).
    let mut values: Vec<f64> = Vec::new();
    for k in 0..n {
        if let Abscissa::Uneven(x) = &f.abscissa {
            values.push(finite(x[k], "an abscissa value")?);
        }
        match &f.data {
            Ordinate::Real(v) => values.push(finite(v[k], "an ordinate value")?),
            Ordinate::Complex(v) => {
                values.push(finite(v[k].re, "an ordinate value")?);
                values.push(finite(v[k].im, "an ordinate value")?);
            }
        }
    }
    Ok((o, values, layout(kind, even == 1)))
}

/// The field widths of a line of values (Addendum B) of ordinate data type `kind` (2, 5
/// single: `6E13.5`; 4, 6 double) and spacing: double even `4E20.12`, uneven real
/// `2(E13.5,E20.12)`, uneven complex `E13.5,2E20.12`.
fn layout(kind: i64, even: bool) -> &'static [usize] {
    match (kind, even) {
        (2 | 5, _) => &[13, 13, 13, 13, 13, 13],
        (4 | 6, true) => &[20, 20, 20, 20],
        (4, false) => &[13, 20, 13, 20],
        _ => &[13, 20, 20],
    }
}

/// A FORTRAN real (`E` or `D` exponent), trimmed.
fn fortran_number(t: &str) -> Option<f64> {
    t.trim().replace(['D', 'd'], "E").parse::<f64>().ok()
}

/// The numbers of a line of values: by the format's columns `widths` (so that values
/// that touch, a negative one filling its field, are read), or, for a file written
/// with other widths, split on blanks.
fn line_values(line: &str, widths: &[usize]) -> Option<Vec<f64>> {
    let num = fortran_number;
    let chars: Vec<char> = line.trim_end().chars().collect();
    let mut by_cols = Vec::new();
    let mut at = 0;
    for &w in widths {
        if at >= chars.len() {
            break;
        }
        let end = (at + w).min(chars.len());
        let field: String = chars[at..end].iter().collect();
        at = end;
        if field.trim().is_empty() {
            continue;
        }
        by_cols.push(num(&field));
    }
    if at >= chars.len() && by_cols.iter().all(Option::is_some) {
        return Some(by_cols.into_iter().flatten().collect());
    }
    line.split_whitespace().map(num).collect()
}

/// The columns `[from, from + width)` of `line` (shorter lines are padded), trimmed.
fn cols(line: &str, from: usize, width: usize) -> String {
    // Columns are characters (a non-ASCII name takes one column, as in the writer's
    // count), not bytes.
    let field: String = line.chars().skip(from).take(width).collect();
    field.trim().to_string()
}

/// How a dataset's values are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// Dataset 58: the values as text in the format's FORTRAN fields.
    Ascii,
    /// Dataset 58b: the same ASCII records, then the values as IEEE 754 numbers
    /// (single or double precision by the ordinate data type, in the byte order the
    /// number line names). twr writes little-endian doubles.
    Binary,
}

/// The lines of a universal file's bytes, numbered from 1; a binary dataset's values
/// are taken by their byte count (and the line feeds among them counted, so that line
/// numbers after them are an editor's).
struct Lines<'a> {
    bytes: &'a [u8],
    pos: usize,
    line: usize,
}

impl<'a> Lines<'a> {
    /// The next line without its `\n` or `\r\n`, and its number.
    fn next(&mut self) -> Option<(&'a [u8], usize)> {
        let rest = self.bytes.get(self.pos..).filter(|r| !r.is_empty())?;
        let (line, used) = match rest.iter().position(|&b| b == b'\n') {
            Some(k) => (&rest[..k], k + 1),
            None => (rest, rest.len()),
        };
        self.pos += used;
        self.line += 1;
        Some((line.strip_suffix(b"\r").unwrap_or(line), self.line))
    }

    /// The next `n` bytes, or how many are left.
    fn take(&mut self, n: usize) -> Result<&'a [u8], usize> {
        let left = self.bytes.len() - self.pos;
        if n > left {
            return Err(left);
        }
        let data = &self.bytes[self.pos..self.pos + n];
        self.pos += n;
        self.line += data.iter().filter(|&&b| b == b'\n').count();
        Ok(data)
    }
}

/// A text line: UTF-8, or Latin-1 (older Windows tools write labels so) rather than
/// refusing the file; a NUL byte means binary data where text belongs.
fn text_line(line: &[u8], number: usize, dataset: usize) -> Result<Cow<'_, str>, UffError> {
    if let Some(k) = line.iter().position(|&b| b == 0) {
        return Err(UffError::Invalid {
            dataset,
            line: number,
            message: format!(
                "a NUL byte at column {}: binary data where a text line belongs (a binary dataset's number line ends in 'b', as in 58b)",
                k + 1
            ),
        });
    }
    Ok(match std::str::from_utf8(line) {
        Ok(s) => Cow::Borrowed(s),
        Err(_) => Cow::Owned(line.iter().map(|&b| char::from(b)).collect()),
    })
}

/// The number line of a binary dataset (`    58b     1     2          11        4096
/// ...`, format I6,1A1,I6,I6,I12,I12,...): byte ordering, floating-point format, the
/// number of ASCII lines and of binary bytes that follow.
fn binary_fields(line: &str) -> Option<[i64; 4]> {
    let mut t = line
        .split_whitespace()
        .skip(1)
        .map(|s| s.parse::<i64>().ok());
    let mut next = || t.next().flatten();
    Some([next()?, next()?, next()?, next()?])
}

/// Reads every dataset 58 of an ASCII UFF text, in order (see [`parse_bytes`]).
pub fn parse(text: &str) -> Result<Vec<Function58>, UffError> {
    Ok(parse_bytes(text.as_bytes())?
        .into_iter()
        .map(|(f, _)| f)
        .collect())
}

/// Reads every dataset 58, ASCII or binary (58b), of a universal file's bytes, in
/// order, with the encoding each was stored in; other datasets (nodes, units, ...) are
/// skipped, binary ones by their byte count. A malformed record, a count of values
/// that does not match record 7 or binary data of another length than announced is
/// refused naming the dataset and line.
pub fn parse_bytes(bytes: &[u8]) -> Result<Vec<(Function58, Encoding)>, UffError> {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    let mut lines = Lines {
        bytes,
        pos: 0,
        line: 0,
    };
    let mut out = Vec::new();
    let mut dataset = 0;
    // A `-1` read where a number line belonged: it opens the next dataset.
    let mut opened = false;
    loop {
        if !opened {
            let Some((l, n)) = lines.next() else { break };
            let l = text_line(l, n, dataset + 1)?;
            let t = l.trim();
            if t.is_empty() {
                continue;
            }
            if t != "-1" {
                let shown: String = t.chars().take(40).collect();
                return Err(UffError::Invalid {
                    dataset: dataset + 1,
                    line: n,
                    message: format!(
                        "'{shown}' outside any dataset: a universal file holds datasets, each between two lines of -1"
                    ),
                });
            }
        }
        opened = false;
        let unclosed = |line: usize, dataset: usize| UffError::Invalid {
            dataset,
            line,
            message: "no closing -1 line".into(),
        };
        let Some((l, first)) = lines.next() else {
            return Err(unclosed(lines.line + 1, dataset + 1));
        };
        let number_line = text_line(l, first, dataset + 1)?;
        if number_line.trim() == "-1" {
            // A -1 line too many: the second one opens the next dataset.
            opened = true;
            continue;
        }
        dataset += 1;
        let number = number_line
            .split_whitespace()
            .next()
            .unwrap_or("")
            .to_string();
        let binary = number
            .strip_suffix(['b', 'B'])
            .filter(|n| !n.is_empty() && n.bytes().all(|c| c.is_ascii_digit()));
        if let Some(base) = binary {
            let f = binary_dataset(&mut lines, number_line, base == "58", dataset, first)?;
            out.extend(f.map(|f| (f, Encoding::Binary)));
            continue;
        }
        let is_58 = number == "58";
        let mut block = vec![number_line];
        loop {
            let Some((l, n)) = lines.next() else {
                return Err(unclosed(first, dataset));
            };
            let l = text_line(l, n, dataset)?;
            if l.trim() == "-1" {
                break;
            }
            if is_58 {
                block.push(l);
            }
        }
        if is_58 {
            let block: Vec<&str> = block.iter().map(|l| l.as_ref()).collect();
            out.push((parse_58(&block, None, dataset, first)?, Encoding::Ascii));
        }
    }
    Ok(out)
}

/// A binary dataset whose number line (`number_line`, at line `first`) has been read:
/// its ASCII lines, its binary bytes and the closing `-1`; a 58b is read (`is_58`),
/// any other is skipped.
fn binary_dataset(
    lines: &mut Lines<'_>,
    number_line: Cow<'_, str>,
    is_58: bool,
    dataset: usize,
    first: usize,
) -> Result<Option<Function58>, UffError> {
    let bad = |line: usize, message: String| UffError::Invalid {
        dataset,
        line,
        message,
    };
    let Some([order, format, n_ascii, n_bytes]) = binary_fields(&number_line) else {
        let shown: String = number_line.trim().chars().take(60).collect();
        return Err(bad(
            first,
            format!("binary number line '{shown}': byte ordering, floating-point format, ASCII lines and bytes are not four integers"),
        ));
    };
    let (Ok(n_ascii), Ok(n_bytes)) = (usize::try_from(n_ascii), usize::try_from(n_bytes)) else {
        return Err(bad(
            first,
            format!("binary number line: {n_ascii} ASCII lines and {n_bytes} bytes"),
        ));
    };
    if is_58 && n_ascii != 11 {
        return Err(bad(
            first,
            format!("binary number line: {n_ascii} ASCII lines, a dataset 58b has 11"),
        ));
    }
    // The number formats are judged first: a DEC or IBM file is named as such, whatever
    // its byte count.
    let little_endian = match order {
        1 => true,
        2 => false,
        o if is_58 => {
            return Err(bad(
                first,
                format!("byte ordering {o}: 1 (little-endian) or 2 (big-endian)"),
            ))
        }
        _ => true,
    };
    if is_58 && format != 2 {
        return Err(bad(
            first,
            format!("floating-point format {format}: twr reads 2 (IEEE 754); 1 (DEC VMS) and 3 (IBM 370) are not read"),
        ));
    }
    let mut block = vec![number_line];
    for _ in 0..n_ascii {
        let Some((l, n)) = lines.next() else {
            return Err(bad(
                lines.line,
                format!("the file ends within the {n_ascii} ASCII lines the number line announces"),
            ));
        };
        block.push(text_line(l, n, dataset)?);
    }
    // pyuff (2.5) announces 8 bytes per point also for complex and uneven doubles (16
    // and 16 or 24): where the announced count is not followed by the closing -1 and
    // record 7's count is, the values are record 7's.
    let implied = is_58.then(|| record7_bytes(&block)).flatten();
    let n_bytes = match implied {
        Some(b) if b != n_bytes && !closing_at(lines, n_bytes) && closing_at(lines, b) => b,
        _ => n_bytes,
    };
    let data_line = lines.line + 1;
    let data = lines.take(n_bytes).map_err(|left| {
        bad(
            data_line,
            format!("the number line announces {n_bytes} bytes of binary data, the file ends after {left}"),
        )
    })?;
    // The closing -1 follows the data at once (the definition), or on a line of its own
    // after a line feed (as some commercial writers do).
    loop {
        let Some((l, n)) = lines.next() else {
            return Err(bad(
                lines.line,
                format!("no closing -1 line after the {n_bytes} bytes of binary data"),
            ));
        };
        // Not text_line: more binary data here is the count's fault, not a NUL's.
        let l = String::from_utf8_lossy(l);
        match l.trim() {
            "" => continue,
            "-1" => break,
            other => {
                let shown: String = other.chars().take(24).collect();
                return Err(bad(
                    n,
                    format!("{shown:?} where the closing -1 belongs after the {n_bytes} bytes of binary data: is the byte count of the number line right?"),
                ));
            }
        }
    }
    if !is_58 {
        return Ok(None);
    }
    let block: Vec<&str> = block.iter().map(|l| l.as_ref()).collect();
    let binary = Binary {
        data,
        little_endian,
        line: data_line,
    };
    parse_58(&block, Some(binary), dataset, first).map(Some)
}

/// Whether the closing `-1` line follows `n` bytes on from the reading position (after
/// blank lines), as the closing loop of [`binary_dataset`] reads it.
fn closing_at(lines: &Lines<'_>, n: usize) -> bool {
    let Some(rest) = lines
        .pos
        .checked_add(n)
        .and_then(|at| lines.bytes.get(at..))
    else {
        return false;
    };
    // As the closing loop reads: blank lines, then a line that is -1.
    rest.split(|&b| b == b'\n')
        .map(<[u8]>::trim_ascii)
        .find(|l| !l.is_empty())
        == Some(b"-1".as_slice())
}

/// The numbers stored per value: the abscissa where it is uneven, then one (real) or
/// two (complex) ordinate parts.
fn numbers_per_value(complex: bool, even: bool) -> usize {
    usize::from(!even) + if complex { 2 } else { 1 }
}

/// The bytes of one binary number of ordinate data type `kind`: 4 (2, 5: single
/// precision) or 8 (4, 6: double); `None` for another type.
fn bytes_per_number(kind: i64) -> Option<usize> {
    match kind {
        2 | 5 => Some(4),
        4 | 6 => Some(8),
        _ => None,
    }
}

/// The bytes of a dataset 58b's values by record 7 (`block[7]`).
fn record7_bytes(block: &[Cow<'_, str>]) -> Option<usize> {
    let r7 = block.get(7)?;
    let int = |from: usize| cols(r7, from, 10).parse::<i64>().ok();
    let (kind, n, even) = (int(0)?, int(10)?, int(20)?);
    let per = numbers_per_value(matches!(kind, 5 | 6), even == 1);
    usize::try_from(n)
        .ok()?
        .checked_mul(per * bytes_per_number(kind)?)
}

/// The binary values of a dataset 58b.
struct Binary<'a> {
    data: &'a [u8],
    little_endian: bool,
    /// The line the data start on.
    line: usize,
}

impl Binary<'_> {
    /// `count` numbers of ordinate data type `kind` (2, 5: 4 bytes; 4, 6: 8 bytes), each
    /// finite; an error names dataset `dataset` and the line the data start on.
    fn values(&self, kind: i64, count: usize, dataset: usize) -> Result<Vec<f64>, UffError> {
        let bad = |message: String| UffError::Invalid {
            dataset,
            line: self.line,
            message,
        };
        let size = bytes_per_number(kind).expect("record 7's type was checked");
        if self.data.len() != count * size {
            return Err(bad(format!(
                "{} bytes of binary data, record 7 announces {count} numbers of {size} bytes ({} bytes)",
                self.data.len(),
                count * size
            )));
        }
        let le = self.little_endian;
        let v: Vec<f64> = self
            .data
            .chunks_exact(size)
            .map(|c| match (size, le) {
                (4, true) => f64::from(f32::from_le_bytes(c.try_into().expect("4 bytes"))),
                (4, false) => f64::from(f32::from_be_bytes(c.try_into().expect("4 bytes"))),
                (_, true) => f64::from_le_bytes(c.try_into().expect("8 bytes")),
                (_, false) => f64::from_be_bytes(c.try_into().expect("8 bytes")),
            })
            .collect();
        if let Some(k) = v.iter().position(|x| !x.is_finite()) {
            return Err(bad(format!(
                "binary value {} (number {}) is not a finite number",
                v[k],
                k + 1
            )));
        }
        Ok(v)
    }
}

/// The lines of one dataset 58 (its number line, ID lines 1-5, records 6-11, then any
/// lines of values), read field by field by their columns; errors name the dataset
/// and the line of the record.
struct Records58<'b, 'l> {
    block: &'b [&'l str],
    dataset: usize,
    first_line: usize,
}

/// Record 7, the data form: ordinate type and count, abscissa spacing, minimum and
/// increment.
struct DataForm {
    /// Ordinate data type (2, 4 real; 5, 6 complex).
    kind: i64,
    /// Number of values.
    n: usize,
    complex: bool,
    /// Evenly spaced abscissa, from `min` in steps of `increment`.
    even: bool,
    min: f64,
    increment: f64,
}

impl DataForm {
    /// The numbers stored per value.
    fn per_value(&self) -> usize {
        numbers_per_value(self.complex, self.even)
    }

    /// The abscissa and ordinate of `values`, the numbers in file order (per value the
    /// abscissa where it is uneven, then the real and imaginary parts).
    fn split(&self, values: &[f64]) -> (Abscissa, Ordinate) {
        let mut xs = Vec::new();
        let mut re = Vec::with_capacity(self.n);
        let mut cx = Vec::with_capacity(self.n);
        for c in values.chunks(self.per_value()) {
            let mut c = c.iter().copied();
            if !self.even {
                xs.push(c.next().expect("chunk of per"));
            }
            let a = c.next().expect("chunk of per");
            if self.complex {
                cx.push(Complex64::new(a, c.next().expect("chunk of per")));
            } else {
                re.push(a);
            }
        }
        let abscissa = if self.even {
            Abscissa::Even {
                min: self.min,
                increment: self.increment,
            }
        } else {
            Abscissa::Uneven(xs)
        };
        let data = if self.complex {
            Ordinate::Complex(cx)
        } else {
            Ordinate::Real(re)
        };
        (abscissa, data)
    }
}

impl Records58<'_, '_> {
    /// The error of record (line of the block) `rec`.
    fn bad(&self, rec: usize, message: String) -> UffError {
        UffError::Invalid {
            dataset: self.dataset,
            line: self.first_line + rec,
            message,
        }
    }

    /// An integer field (0 when blank).
    fn int(&self, rec: usize, from: usize, width: usize, what: &str) -> Result<i64, UffError> {
        let s = cols(self.block[rec], from, width);
        let s = s.as_str();
        if s.is_empty() {
            return Ok(0);
        }
        s.parse().map_err(|_| {
            self.bad(
                rec,
                format!("record {}: {what} '{s}' is not an integer", rec + 1),
            )
        })
    }

    /// A finite real field.
    fn real(&self, rec: usize, from: usize, width: usize, what: &str) -> Result<f64, UffError> {
        let s = cols(self.block[rec], from, width);
        fortran_number(&s).filter(|v| v.is_finite()).ok_or_else(|| {
            self.bad(
                rec,
                format!("record {}: {what} '{s}' is not a number", rec + 1),
            )
        })
    }

    /// A point of record 6 (format 2(I5,I10),2(1X,10A1,I10,I4)) from column `at`.
    fn dof(&self, at: usize, what: &str) -> Result<Dof, UffError> {
        let r6 = 6;
        Ok(Dof {
            entity: cols(self.block[r6], at, 11),
            node: self.int(r6, at + 11, 10, &format!("{what} node"))?,
            direction: self.int(r6, at + 21, 4, &format!("{what} direction"))?,
        })
    }

    /// Record 7 (format 3I10,3E13.5).
    fn data_form(&self) -> Result<DataForm, UffError> {
        let r7 = 7;
        let kind = self.int(r7, 0, 10, "ordinate data type")?;
        let n = self.int(r7, 10, 10, "number of values")?;
        let even = self.int(r7, 20, 10, "abscissa spacing")?;
        let n = usize::try_from(n).map_err(|_| self.bad(r7, format!("record 7: {n} values")))?;
        let complex = match kind {
            2 | 4 => false,
            5 | 6 => true,
            k => {
                return Err(self.bad(
                    r7,
                    format!("record 7: ordinate data type {k}; 2, 4 (real) or 5, 6 (complex)"),
                ))
            }
        };
        let even = match even {
            1 => true,
            0 => false,
            e => return Err(self.bad(r7, format!("record 7: abscissa spacing {e}; 0 or 1"))),
        };
        let (min, increment) = if even {
            (
                self.real(r7, 30, 13, "abscissa minimum")?,
                self.real(r7, 43, 13, "abscissa increment")?,
            )
        } else {
            (0.0, 0.0)
        };
        Ok(DataForm {
            kind,
            n,
            complex,
            even,
            min,
            increment,
        })
    }

    /// Records 8-11, an axis each (format I10,3I5,2(1X,20A1)).
    fn axis(&self, rec: usize) -> Result<Axis, UffError> {
        Ok(Axis {
            data_type: self.int(rec, 0, 10, "specific data type")?,
            label: cols(self.block[rec], 26, 20),
            units: cols(self.block[rec], 47, 20),
        })
    }

    /// The numbers the data form announces, checked not to overflow (a hand-edited
    /// count must not allocate what it says either).
    fn announced_numbers(&self, form: &DataForm) -> Result<usize, UffError> {
        let (n, per) = (form.n, form.per_value());
        n.checked_mul(per * 8).map(|_| n * per).ok_or_else(|| {
            self.bad(
                7,
                format!("record 7: {n} values, more than a file can hold"),
            )
        })
    }
}

/// A dataset 58: `block` holds its number line and records 1-11, then (ASCII) the
/// lines of values, or the values are `binary`.
fn parse_58(
    block: &[&str],
    binary: Option<Binary<'_>>,
    dataset: usize,
    first_line: usize,
) -> Result<Function58, UffError> {
    let r = Records58 {
        block,
        dataset,
        first_line,
    };
    if block.len() < 12 {
        return Err(r.bad(
            block.len(),
            format!("{} lines, a dataset 58 has at least 12", block.len()),
        ));
    }
    let id: [String; 5] = std::array::from_fn(|i| block[1 + i].trim_end().to_string());
    let function_type = r.int(6, 0, 5, "function type")?;
    let response = r.dof(30, "response")?;
    let reference = r.dof(55, "reference")?;
    let form = r.data_form()?;
    let axes = [r.axis(8)?, r.axis(9)?, r.axis(10)?, r.axis(11)?];
    let numbers = r.announced_numbers(&form)?;
    let values = match binary {
        Some(b) => b.values(form.kind, numbers, dataset)?,
        None => text_values(block, layout(form.kind, form.even), &|rec, m| r.bad(rec, m))?,
    };
    if values.len() != numbers {
        return Err(r.bad(
            12,
            format!(
                "{} numbers, record 7 announces {} values ({numbers} numbers)",
                values.len(),
                form.n,
            ),
        ));
    }
    let (abscissa, data) = form.split(&values);
    Ok(Function58 {
        id,
        function_type,
        response,
        reference,
        abscissa,
        axes,
        data,
    })
}

/// The numbers of the lines of values of an ASCII dataset 58 (`block[12..]`), each
/// line by the format's columns `widths`.
fn text_values(
    block: &[&str],
    widths: &[usize],
    bad: &dyn Fn(usize, String) -> UffError,
) -> Result<Vec<f64>, UffError> {
    let mut values = Vec::new();
    for (j, l) in block[12..].iter().enumerate() {
        let v = line_values(l, widths).ok_or_else(|| {
            let shown: String = l.trim().chars().take(60).collect();
            bad(12 + j, format!("'{shown}' is not a line of numbers"))
        })?;
        if let Some(x) = v.iter().find(|x| !x.is_finite()) {
            return Err(bad(12 + j, format!("value {x} is not a finite number")));
        }
        values.extend(v);
    }
    Ok(values)
}

/// ID lines 1 and 2 as given, 3-5 unused.
fn id_lines(first: String, second: String) -> [String; 5] {
    [first, second, "NONE".into(), "NONE".into(), "NONE".into()]
}

/// The first `width` characters of `s` (an entity name or label the format limits).
fn clipped(s: &str, width: usize) -> String {
    let s: String = s.chars().filter(char::is_ascii).take(width).collect();
    if s.trim().is_empty() {
        "NONE".into()
    } else {
        s
    }
}

/// An FRF matrix as datasets 58: per output and input, the FRF (type 4, complex) and
/// the ordinary coherence (type 6, real), output-major. Channels are scalar points:
/// response node = output index + 1, reference node = input index + 1, direction 0,
/// entity and axis labels the channel names (their ASCII characters, cut to 10 and 20;
/// ID line 1 holds up to 80: `H out/in`, `coherence out/in`); axis units the channels'
/// units.
/// `note` is ID line 2 (the estimator, the averages).
pub fn from_frf(
    frf: &twr_core::frf::Frf,
    input_units: &[String],
    output_units: &[String],
    note: &str,
) -> Result<Vec<Function58>, UffError> {
    let increment = match frf.freq.as_slice() {
        [a, b, ..] => b - a,
        _ => {
            return Err(UffError::Unwritable(format!(
                "{} frequency lines: at least 2 are needed",
                frf.freq.len()
            )))
        }
    };
    if let Some(k) = (1..frf.freq.len())
        .find(|&k| ((frf.freq[k] - frf.freq[k - 1]) - increment).abs() > 1e-9 * increment.abs())
    {
        return Err(UffError::Unwritable(format!(
            "the lines are not evenly spaced at line {k} ({} Hz)",
            frf.freq[k]
        )));
    }
    let abscissa = Abscissa::Even {
        min: frf.freq[0],
        increment,
    };
    let unit = |u: &[String], k: usize| u.get(k).map_or("NONE", |s| s.as_str()).to_string();
    let mut out = Vec::with_capacity(2 * frf.n_out() * frf.n_in());
    for (o, on) in frf.outputs.iter().enumerate() {
        for (i, inn) in frf.inputs.iter().enumerate() {
            let point = |name: &str, k: usize| Dof {
                entity: clipped(name, 10),
                node: k as i64 + 1,
                direction: 0,
            };
            let ids = |what: &str| {
                id_lines(
                    clipped(&format!("{what} {on}/{inn}"), 80),
                    clipped(note, 80),
                )
            };
            let freq_axis = Axis::new(18, "Frequency", "Hz");
            out.push(Function58 {
                id: ids("H"),
                function_type: FRF,
                response: point(on, o),
                reference: point(inn, i),
                abscissa: abscissa.clone(),
                axes: [
                    freq_axis.clone(),
                    Axis::new(0, &clipped(on, 20), &clipped(&unit(output_units, o), 20)),
                    Axis::new(0, &clipped(inn, 20), &clipped(&unit(input_units, i), 20)),
                    Axis::none(),
                ],
                data: Ordinate::Complex(frf.h_of(o, i)),
            });
            out.push(Function58 {
                id: ids("coherence"),
                function_type: COHERENCE,
                response: point(on, o),
                reference: point(inn, i),
                abscissa: abscissa.clone(),
                axes: [
                    freq_axis,
                    Axis::new(0, "coherence", "NONE"),
                    Axis::none(),
                    Axis::none(),
                ],
                data: Ordinate::Real(frf.ordinary_coherence[o][i].clone()),
            });
        }
    }
    Ok(out)
}

/// A record as datasets 58, one time response (type 1, real, double precision) per
/// channel: ID line 1 the channel's name (up to 80 ASCII characters), response entity
/// the name cut to 10, node = channel index + 1, direction 0 (scalar); abscissa time
/// from 0 s in steps of `1/fs` (written `E13.5`: six digits, see the module
/// documentation); ordinate units the channel's unit.
pub fn from_signals(s: &twr_core::Signals) -> Result<Vec<Function58>, UffError> {
    let names = s.names();
    if names.is_empty() {
        return Err(UffError::Unwritable("the record has no channels".into()));
    }
    for n in names {
        if n.chars().count() > 80
            || !n.is_ascii()
            || n.trim() != n
            || n.eq_ignore_ascii_case("NONE")
        {
            return Err(UffError::Unwritable(format!(
                "channel '{n}': a universal file names it in at most 80 ASCII characters, without blanks around it, and not NONE"
            )));
        }
    }
    // Units as written: micro as u (the unit table knows um), else ASCII within the
    // label's 20 columns, never cut (a cut unit would scale the values on reading).
    let mut units = Vec::with_capacity(names.len());
    for (n, u) in names.iter().zip(s.units()) {
        let u = u.replace(['\u{b5}', '\u{3bc}'], "u");
        if u.chars().count() > 20 || !u.is_ascii() {
            return Err(UffError::Unwritable(format!(
                "channel '{n}': unit '{u}' does not fit a universal file's 20 ASCII columns; convert with --si"
            )));
        }
        units.push(u);
    }
    Ok(names
        .iter()
        .enumerate()
        .map(|(c, n)| Function58 {
            id: id_lines(n.clone(), "twr time history".into()),
            function_type: TIME_RESPONSE,
            response: Dof {
                entity: clipped(n, 10),
                node: c as i64 + 1,
                direction: 0,
            },
            reference: Dof {
                entity: "NONE".into(),
                node: 0,
                direction: 0,
            },
            abscissa: Abscissa::Even {
                min: 0.0,
                increment: 1.0 / s.fs(),
            },
            axes: [
                Axis::new(17, "Time", "s"),
                Axis::new(0, &clipped(n, 20), &clipped(&units[c], 20)),
                Axis::none(),
                Axis::none(),
            ],
            data: Ordinate::Real(s.channel(c).to_vec()),
        })
        .collect())
}

/// The sample rate whose step the six-digit increment `inc` was written from: the
/// simplest rate (1 to 7 significant digits) whose `1 / fs` writes as the same `E13.5`,
/// else (or for an increment of more digits) `1 / inc`.
fn rate_of_step(inc: f64) -> f64 {
    let raw = 1.0 / inc;
    let text = fortran_e(inc, 13, 5);
    if text.trim().parse::<f64>().ok() != Some(inc) {
        return raw; // written with more digits than E13.5: exact as it is
    }
    (1..=7)
        .map(|d| {
            let scale = 10f64.powi(d - 1 - raw.log10().floor() as i32);
            (raw * scale).round() / scale
        })
        .find(|&f| f > 0.0 && fortran_e(1.0 / f, 13, 5) == text)
        .unwrap_or(raw)
}

/// A direction code of record 6 as a label (`+Z`, `-RX`; empty for a scalar).
fn direction_label(d: i64) -> String {
    let axis = ["X", "Y", "Z", "RX", "RY", "RZ"];
    match d.unsigned_abs() {
        k @ 1..=6 => format!("{}{}", if d < 0 { '-' } else { '+' }, axis[k as usize - 1]),
        _ => String::new(),
    }
}

/// A record read from a universal file: its rate (Hz), channel names and units (as
/// written) and samples.
#[derive(Debug, Clone, PartialEq)]
pub struct TimeRecord {
    pub fs: f64,
    pub names: Vec<String>,
    pub units: Vec<String>,
    pub data: Vec<Vec<f64>>,
    /// Whether a time response of it was binary (58b); set by the file's reader.
    pub binary: bool,
}

/// The time responses (type 1) of `functions` as one record, a channel each: they must
/// be real, evenly spaced, of one increment, start and length. Channels are named by
/// ID line 1 when those are distinct and given, else by the response entity names,
/// else by node and direction (`2+Z`). The rate is the simplest one (fewest
/// significant digits, up to 7) whose step `1 / fs` writes as the same six-digit
/// `E13.5` as the file's increment (1/1024 s gives 1024 Hz, 2.44141E-03 s 409.6 Hz),
/// else `1 / increment`.
pub fn time_record(functions: Vec<Function58>) -> Result<TimeRecord, UffError> {
    let t = time_responses(functions)?;
    let (_, inc0) = check_one_grid(&t)?;
    let names = channel_names(&t)?;
    let units = t
        .iter()
        .map(|(_, f)| {
            let u = f.axes[1].units.trim();
            if given(u) {
                u.to_string()
            } else {
                String::new()
            }
        })
        .collect();
    let fs = rate_of_step(inc0);
    let data = t
        .into_iter()
        .map(|(_, f)| match f.data {
            Ordinate::Real(v) => v,
            Ordinate::Complex(_) => unreachable!("refused by check_one_grid"),
        })
        .collect();
    Ok(TimeRecord {
        fs,
        names,
        units,
        data,
        binary: false,
    })
}

/// Whether a label of the file says something (neither blank nor `NONE`).
fn given(v: &str) -> bool {
    !v.trim().is_empty() && !v.trim().eq_ignore_ascii_case("NONE")
}

/// The time responses (type 1) of `functions`, each with its position among them;
/// an error when there is none.
fn time_responses(functions: Vec<Function58>) -> Result<Vec<(usize, Function58)>, UffError> {
    let count = functions.len();
    let types: Vec<String> = functions
        .iter()
        .map(|f| f.function_type.to_string())
        .collect();
    // Taken by value: the samples move into the record rather than being copied.
    let t: Vec<(usize, Function58)> = functions
        .into_iter()
        .enumerate()
        .filter(|(_, f)| f.function_type == TIME_RESPONSE)
        .collect();
    if t.is_empty() {
        return Err(UffError::NotARecord(format!(
            "no time response (function type 1) among its {count} datasets 58 (types {})",
            if types.is_empty() {
                "none".into()
            } else {
                types.join(", ")
            }
        )));
    }
    Ok(t)
}

/// The start and increment (s) that the time responses `t` (at least one) share:
/// each real, evenly spaced, of the first one's start, increment and length.
fn check_one_grid(t: &[(usize, Function58)]) -> Result<(f64, f64), UffError> {
    let not = UffError::NotARecord;
    let first = &t[0].1;
    let even = |f: &Function58| match f.abscissa {
        Abscissa::Even { min, increment } => Some((min, increment)),
        Abscissa::Uneven(_) => None,
    };
    let Some((min0, inc0)) = even(first) else {
        return Err(not(
            "a time response with uneven abscissa: twr reads evenly sampled records".into(),
        ));
    };
    if inc0.is_nan() || inc0 <= 0.0 {
        return Err(not(format!("time increment {inc0:e} s: must be positive")));
    }
    let n0 = first.data.len();
    for (k, f) in t {
        let which = format!("dataset 58 number {} (ID '{}')", k + 1, f.id[0].trim());
        let Some((min, inc)) = even(f) else {
            return Err(not(format!("{which}: uneven abscissa")));
        };
        if ((inc - inc0) / inc0).abs() > 1e-9 || (min - min0).abs() > 1e-9 * inc0.max(min0.abs()) {
            return Err(not(format!(
                "{which}: starts at {min:e} s in steps of {inc:e} s, the first time response at {min0:e} s in steps of {inc0:e} s"
            )));
        }
        if f.data.len() != n0 {
            return Err(not(format!(
                "{which}: {} samples, the first time response {n0}",
                f.data.len()
            )));
        }
        if let Ordinate::Complex(_) = f.data {
            return Err(not(format!("{which}: complex samples")));
        }
    }
    Ok((min0, inc0))
}

/// The channel names of the time responses `t`: their ID lines 1 when those are
/// distinct and given, else their response entity names, else node and direction.
fn channel_names(t: &[(usize, Function58)]) -> Result<Vec<String>, UffError> {
    let distinct = |names: &[String]| {
        let mut s = names.to_vec();
        s.sort();
        s.dedup();
        s.len() == names.len() && names.iter().all(|n| given(n))
    };
    let ids: Vec<String> = t.iter().map(|(_, f)| f.id[0].trim().to_string()).collect();
    let entities: Vec<String> = t
        .iter()
        .map(|(_, f)| f.response.entity.trim().to_string())
        .collect();
    let points: Vec<String> = t
        .iter()
        .map(|(_, f)| {
            format!(
                "{}{}",
                f.response.node,
                direction_label(f.response.direction)
            )
        })
        .collect();
    [ids, entities, points.clone()]
        .into_iter()
        .find(|n| distinct(n))
        .ok_or_else(|| {
            let dup = points
                .iter()
                .find(|p| points.iter().filter(|q| q == p).count() > 1)
                .cloned()
                .unwrap_or_default();
            UffError::NotARecord(format!("two time responses share the response point {dup} and name nothing else that tells them apart"))
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frf() -> Function58 {
        Function58 {
            id: [
                "H Z/a1".into(),
                "twr".into(),
                String::new(),
                String::new(),
                String::new(),
            ],
            function_type: FRF,
            response: Dof {
                entity: "Z".into(),
                node: 1,
                direction: 0,
            },
            reference: Dof {
                entity: "a1".into(),
                node: 1,
                direction: 0,
            },
            abscissa: Abscissa::Even {
                min: 0.0,
                increment: 0.5,
            },
            axes: [
                Axis::new(18, "Frequency", "Hz"),
                Axis::new(0, "Z", "m"),
                Axis::new(0, "a1", "m"),
                Axis::none(),
            ],
            data: Ordinate::Complex(
                (0..7)
                    .map(|k| Complex64::new(1.0 / (1.0 + k as f64), -1e-7 * k as f64))
                    .collect(),
            ),
        }
    }

    #[test]
    fn fortran_e_has_a_signed_two_digit_exponent() {
        assert_eq!(fortran_e(0.5, 13, 5), "  5.00000E-01");
        assert_eq!(fortran_e(-1234.5, 20, 12), " -1.234500000000E+03");
        assert_eq!(fortran_e(0.0, 13, 5), "  0.00000E+00");
        assert_eq!(fortran_e(1e-300, 13, 5), " 1.00000E-300");
    }

    #[test]
    fn a_dataset_round_trips_with_its_records_in_their_columns() {
        let f = frf();
        let text = encode(std::slice::from_ref(&f)).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!((lines[0], lines[1]), ("    -1", "    58"));
        assert_eq!(lines[2].len(), 80);
        assert_eq!(lines[4].trim(), "NONE");
        assert_eq!(
            lines[7],
            "    4         0    0         0          Z         1   0         a1         1   0"
        );
        assert_eq!(
            lines[8],
            "         6         7         1  0.00000E+00  5.00000E-01  0.00000E+00"
        );
        assert_eq!(&lines[9][..35], "        18    0    0    0 Frequency");
        assert_eq!(lines.last(), Some(&"    -1"));
        let back = parse(&text).unwrap();
        let mut want = f;
        want.id[2] = "NONE".into();
        want.id[3] = "NONE".into();
        want.id[4] = "NONE".into();
        // 13 significant digits: 1/3 comes back within 5e-13.
        let (Ordinate::Complex(a), Ordinate::Complex(b)) = (&back[0].data, &want.data) else {
            panic!("complex")
        };
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).norm() < 5e-13 * y.norm().max(1e-6), "{x} {y}");
        }
        let mut b0 = back[0].clone();
        b0.data = want.data.clone();
        assert_eq!(b0, want);
    }

    #[test]
    fn uneven_real_data_and_other_datasets_are_read() {
        let mut f = frf();
        f.function_type = TIME_RESPONSE;
        f.abscissa = Abscissa::Uneven(vec![0.0, 0.1, 0.3]);
        f.data = Ordinate::Real(vec![1.0, -2.0, 3.5]);
        let text = format!(
            "    -1\n   164\n         1SI\n    -1\n{}",
            encode(&[f.clone()]).unwrap()
        );
        let back = parse(&text).unwrap();
        assert_eq!(back.len(), 1);
        assert_eq!(back[0].abscissa, f.abscissa);
        assert_eq!(back[0].data, f.data);
    }

    #[test]
    fn values_that_touch_uneven_layouts_and_other_writers_columns_are_read() {
        // A negative value with a three-digit exponent keeps a blank in front.
        assert_eq!(fortran_e(-1e-100, 20, 12), " -1.00000000000E-100");
        assert_eq!(fortran_e(-1e-100, 13, 5), " -1.0000E-100");
        let mut f = frf();
        f.data = Ordinate::Real(vec![1.0, -1e-100, -2.5e200, 3.0, -4.0]);
        let text = encode(std::slice::from_ref(&f)).unwrap();
        assert_eq!(parse(&text).unwrap()[0].data, f.data);
        // Uneven: 2(E13.5,E20.12) and E13.5,2E20.12.
        f.abscissa = Abscissa::Uneven(vec![0.0, 0.25, 1.0, 2.0, 4.5]);
        let text = encode(std::slice::from_ref(&f)).unwrap();
        let first = text.lines().nth(13).unwrap();
        assert_eq!(
            first,
            "  0.00000E+00  1.000000000000E+00  2.50000E-01 -1.00000000000E-100"
        );
        let back = parse(&text).unwrap();
        assert_eq!((&back[0].abscissa, &back[0].data), (&f.abscissa, &f.data));
        f.data = Ordinate::Complex((0..5).map(|k| Complex64::new(k as f64, -1.0)).collect());
        let text = encode(std::slice::from_ref(&f)).unwrap();
        assert_eq!(
            text.lines().nth(14).unwrap(),
            "  2.50000E-01  1.000000000000E+00 -1.000000000000E+00"
        );
        assert_eq!(parse(&text).unwrap()[0].data, f.data);
        // Values that touch in their columns (a fixed-column writer), read by columns.
        let touching = text.replace(
            "  2.50000E-01  1.000000000000E+00 -1.000000000000E+00",
            "  2.50000E-01 1.0000000000000E+00-1.0000000000000E+00",
        );
        assert_eq!(parse(&touching).unwrap()[0].data, f.data);
        // A non-ASCII entity name of another writer takes one column.
        let text = encode(&[frf()]).unwrap().replacen(
            "          Z         1   0",
            "     Kraftä        12   3",
            1,
        );
        let r = &parse(&text).unwrap()[0].response;
        assert_eq!((r.entity.as_str(), r.node, r.direction), ("Kraftä", 12, 3));
    }

    #[test]
    fn the_rate_is_the_simplest_whose_step_writes_as_the_files() {
        for fs in [1024.0, 409.6, 819.2, 2560.0, 48000.0, 10000.05, 1000.0] {
            let written: f64 = fortran_e(1.0 / fs, 13, 5).trim().parse().unwrap();
            assert_eq!(rate_of_step(written), fs, "{fs} Hz written as {written:e}");
        }
        // 51200.25 Hz and 51200.1 Hz write the same step: the format cannot tell them
        // apart, and the simpler is read.
        let written: f64 = fortran_e(1.0 / 51200.25, 13, 5).trim().parse().unwrap();
        assert_eq!(rate_of_step(written), 51200.1);
        // A step of more digits than E13.5 is kept as it is.
        assert_eq!(rate_of_step(1.0 / 1234.56789), 1234.56789);
    }

    #[test]
    fn a_byte_order_mark_and_a_stray_minus_one_line_lose_no_dataset() {
        let one = encode(&[frf()]).unwrap();
        let text = format!("\u{feff}{one}    -1\n{one}\n{one}");
        assert_eq!(parse(&text).unwrap().len(), 3);
        let e = parse(&format!("{one}garbage\n{one}"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("dataset 2 (line 19): 'garbage' outside any dataset"),
            "{e}"
        );
        let nan = one.replacen("1.000000000000E+00", "               NaN", 1);
        let e = parse(&nan).unwrap_err().to_string();
        assert!(e.contains("value NaN is not a finite number"), "{e}");
    }

    #[test]
    fn malformed_datasets_are_refused_naming_dataset_and_line() {
        let text = encode(&[frf()]).unwrap();
        let cut: String = text.lines().take(14).map(|l| format!("{l}\n")).collect();
        let e = parse(&format!("{cut}    -1\n")).unwrap_err().to_string();
        assert!(
            e.contains("dataset 1 (line 14): 4 numbers, record 7 announces 7 values (14 numbers)"),
            "{e}"
        );
        let e = parse(&cut).unwrap_err().to_string();
        assert!(e.contains("no closing -1 line"), "{e}");
        let e = parse("    -1\n    58b     1     2\n    -1\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("dataset 1 (line 2): binary number line '58b     1     2': byte ordering, floating-point format, ASCII lines and bytes are not four integers"),
            "{e}"
        );
        let bad = text.replacen("         6         7", "         9         7", 1);
        let e = parse(&bad).unwrap_err().to_string();
        assert!(e.contains("record 7: ordinate data type 9"), "{e}");
        let mut f = frf();
        f.response.entity = "a_long_channel".into();
        let e = encode(&[f]).unwrap_err().to_string();
        assert!(
            e.contains("response entity name 'a_long_channel': at most 10"),
            "{e}"
        );
        let mut f = frf();
        f.data = Ordinate::Real(vec![f64::NAN]);
        assert!(encode(&[f]).unwrap_err().to_string().contains("NaN"));
    }
}
