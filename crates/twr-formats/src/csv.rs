//! CSV time histories.
//!
//! Layout: a header row of channel names, each optionally `name [unit]`; one row per
//! sample. A first column named `time` (any case, unit `s` if given) gives the sample
//! rate, and its steps must be uniform; without it the caller supplies the rate.
//! Written files always carry a `time [s]` column and full-precision values (Rust's
//! shortest round-trip formatting), so a write-read round trip is exact.

use crate::atomic::{write_atomic, AtomicError};
use std::io::Write;
use std::path::{Path, PathBuf};
use thiserror::Error;
use twr_core::Signals;

/// Why a CSV file could not be read or written. Every variant names the file; cell
/// errors name the line (1-based, the header is line 1) and column (1-based).
#[derive(Debug, Error)]
pub enum CsvError {
    #[error("{path}: cannot open: {source}")]
    Open {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: line {line}: {message}")]
    Syntax {
        path: PathBuf,
        line: u64,
        message: String,
    },
    #[error("{path}: the file is empty (no header row)")]
    Empty { path: PathBuf },
    #[error("{path}: line 1, column {column}: channel name '{name}' appears more than once")]
    DuplicateName {
        path: PathBuf,
        column: usize,
        name: String,
    },
    #[error("{path}: line 1, column {column}: empty channel name")]
    EmptyName { path: PathBuf, column: usize },
    #[error("{path}: line 1, column {column}: malformed header cell '{cell}' (expected 'name' or 'name [unit]')")]
    BadHeader {
        path: PathBuf,
        column: usize,
        cell: String,
    },
    #[error("{path}: line {line}: {found} cells, but the header has {expected}")]
    Ragged {
        path: PathBuf,
        line: u64,
        found: usize,
        expected: usize,
    },
    #[error("{path}: line {line}, column {column} ('{channel}'): '{cell}' is not a finite number")]
    NotANumber {
        path: PathBuf,
        line: u64,
        column: usize,
        channel: String,
        cell: String,
    },
    #[error("{path}: line {line}: time {time} s breaks the uniform step of {dt} s (expected {expected} s)")]
    NonUniformTime {
        path: PathBuf,
        line: u64,
        time: f64,
        dt: f64,
        expected: f64,
    },
    #[error("{path}: the time column must increase; its step is {dt} s")]
    TimeNotIncreasing { path: PathBuf, dt: f64 },
    #[error("{path}: the time column says {file_fs} Hz but --fs says {given} Hz")]
    RateDisagrees {
        path: PathBuf,
        file_fs: f64,
        given: f64,
    },
    #[error("{path}: no 'time' column and no sample rate given (use --fs)")]
    NoRate { path: PathBuf },
    #[error("{path}: a time column needs at least two rows to give a sample rate")]
    TooShortForRate { path: PathBuf },
    #[error("{path}: the time column is in '{unit}', expected s")]
    TimeUnit { path: PathBuf, unit: String },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error("{path}: cannot write: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// A time step may deviate from the uniform grid by this fraction of a step: enough
/// for time stamps printed with few digits, far too little to hide a missing sample.
const TIME_JITTER: f64 = 0.01;

/// Splits `name [unit]` into its parts.
fn parse_header_cell(cell: &str) -> Option<(String, String)> {
    let cell = cell.trim();
    match cell.find('[') {
        None => {
            if cell.contains(']') {
                None
            } else {
                Some((cell.to_string(), String::new()))
            }
        }
        Some(open) => {
            let rest = &cell[open + 1..];
            let close = rest.find(']')?;
            if !rest[close + 1..].trim().is_empty() {
                return None;
            }
            Some((
                cell[..open].trim().to_string(),
                rest[..close].trim().to_string(),
            ))
        }
    }
}

/// Reads a CSV time history. `fs` (Hz) is required if the file has no `time` column,
/// and must agree with it (to 1 ppm) if it has one.
pub fn read_csv(path: &Path, fs: Option<f64>) -> Result<Signals, CsvError> {
    let file = std::fs::File::open(path).map_err(|source| CsvError::Open {
        path: path.to_path_buf(),
        source,
    })?;
    read_csv_from(file, path, fs)
}

/// Reads CSV from any reader; `path` is only used in error messages.
pub fn read_csv_from(
    reader: impl std::io::Read,
    path: &Path,
    fs: Option<f64>,
) -> Result<Signals, CsvError> {
    let p = || path.to_path_buf();
    let mut rdr = ::csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(::csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(reader);
    let mut records = rdr.records();
    let header = match records.next() {
        None => return Err(CsvError::Empty { path: p() }),
        Some(r) => r.map_err(|e| syntax(path, &e))?,
    };
    let mut names = Vec::with_capacity(header.len());
    let mut units = Vec::with_capacity(header.len());
    for (c, cell) in header.iter().enumerate() {
        let (name, unit) = parse_header_cell(cell).ok_or_else(|| CsvError::BadHeader {
            path: p(),
            column: c + 1,
            cell: cell.to_string(),
        })?;
        if name.is_empty() {
            return Err(CsvError::EmptyName {
                path: p(),
                column: c + 1,
            });
        }
        if names.contains(&name) {
            return Err(CsvError::DuplicateName {
                path: p(),
                column: c + 1,
                name,
            });
        }
        names.push(name);
        units.push(unit);
    }
    let has_time = names[0].eq_ignore_ascii_case("time");
    if has_time && !(units[0].is_empty() || units[0] == "s") {
        return Err(CsvError::TimeUnit {
            path: p(),
            unit: units[0].clone(),
        });
    }
    let width = names.len();
    let mut columns: Vec<Vec<f64>> = vec![Vec::new(); width];
    let mut lines: Vec<u64> = Vec::new();
    for rec in records {
        let rec = rec.map_err(|e| syntax(path, &e))?;
        let line = rec.position().map_or(0, |pos| pos.line());
        if rec.len() == 1 && rec.get(0) == Some("") {
            continue; // a blank line
        }
        if rec.len() != width {
            return Err(CsvError::Ragged {
                path: p(),
                line,
                found: rec.len(),
                expected: width,
            });
        }
        for (c, cell) in rec.iter().enumerate() {
            let v: f64 = cell
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite())
                .ok_or_else(|| CsvError::NotANumber {
                    path: p(),
                    line,
                    column: c + 1,
                    channel: names[c].clone(),
                    cell: cell.to_string(),
                })?;
            columns[c].push(v);
        }
        lines.push(line);
    }
    let rate = if has_time {
        let t = columns.remove(0);
        names.remove(0);
        units.remove(0);
        let file_fs = rate_from_time(path, &t, &lines)?;
        if let Some(given) = fs {
            if ((file_fs - given) / given).abs() > 1e-6 {
                return Err(CsvError::RateDisagrees {
                    path: p(),
                    file_fs,
                    given,
                });
            }
        }
        file_fs
    } else {
        fs.ok_or(CsvError::NoRate { path: p() })?
    };
    Signals::new(rate, names, units, columns).map_err(|e| CsvError::Invalid {
        path: p(),
        message: e.to_string(),
    })
}

fn syntax(path: &Path, e: &::csv::Error) -> CsvError {
    let line = e.position().map_or(0, |p| p.line());
    CsvError::Syntax {
        path: path.to_path_buf(),
        line,
        message: e.to_string(),
    }
}

/// Sample rate of a time column. Each step is checked against the median step, so
/// a gap or a repeated stamp is reported at the line where it happens.
fn rate_from_time(path: &Path, t: &[f64], lines: &[u64]) -> Result<f64, CsvError> {
    if t.len() < 2 {
        return Err(CsvError::TooShortForRate {
            path: path.to_path_buf(),
        });
    }
    let steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let mut sorted = steps.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    if median.is_nan() || median <= 0.0 {
        return Err(CsvError::TimeNotIncreasing {
            path: path.to_path_buf(),
            dt: median,
        });
    }
    for (i, step) in steps.iter().enumerate() {
        if (step - median).abs() > TIME_JITTER * median {
            return Err(CsvError::NonUniformTime {
                path: path.to_path_buf(),
                line: lines[i + 1],
                time: t[i + 1],
                dt: median,
                expected: t[i] + median,
            });
        }
    }
    let dt = (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64;
    Ok(1.0 / dt)
}

fn header_cell(name: &str, unit: &str) -> String {
    if unit.is_empty() {
        name.to_string()
    } else {
        format!("{name} [{unit}]")
    }
}

/// Writes `s` as CSV with a leading `time [s]` column, atomically (a temporary file in
/// the same folder, renamed into place).
pub fn write_csv(path: &Path, s: &Signals) -> Result<(), crate::FormatError> {
    write_atomic(path, |w| write_csv_to(w, s)).map_err(|e| {
        let source = match e {
            AtomicError::Fill(e) | AtomicError::Io(e) => e,
        };
        crate::FormatError::Csv(CsvError::Write {
            path: path.to_path_buf(),
            source,
        })
    })
}

/// Writes `s` as CSV text to any writer.
pub fn write_csv_to(w: &mut dyn Write, s: &Signals) -> std::io::Result<()> {
    let mut line = String::from("time [s]");
    for (n, u) in s.names().iter().zip(s.units()) {
        line.push(',');
        line.push_str(&quote(&header_cell(n, u)));
    }
    line.push('\n');
    w.write_all(line.as_bytes())?;
    let mut buf = String::with_capacity(24 * (s.n_channels() + 1));
    for i in 0..s.len() {
        buf.clear();
        use std::fmt::Write as _;
        let _ = write!(buf, "{}", s.time(i));
        for c in 0..s.n_channels() {
            let _ = write!(buf, ",{}", s.channel(c)[i]);
        }
        buf.push('\n');
        w.write_all(buf.as_bytes())?;
    }
    Ok(())
}

fn quote(cell: &str) -> String {
    if cell.contains([',', '"', '\n']) {
        format!("\"{}\"", cell.replace('"', "\"\""))
    } else {
        cell.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(text: &str, fs: Option<f64>) -> Result<Signals, CsvError> {
        read_csv_from(text.as_bytes(), Path::new("t.csv"), fs)
    }

    #[test]
    fn time_column_gives_the_rate_and_units_are_parsed() {
        let s = read("time [s], z [mm], p\n0,1,2\n0.01,3,4\n0.02,5,6\n", None).unwrap();
        assert!((s.fs() - 100.0).abs() < 1e-9);
        assert_eq!(s.names(), &["z", "p"]);
        assert_eq!(s.units(), &["mm", ""]);
        assert_eq!(s.channel(1), &[2.0, 4.0, 6.0]);
    }

    #[test]
    fn without_time_the_rate_comes_from_the_caller() {
        let s = read("a,b\n1,2\n3,4\n", Some(1024.0)).unwrap();
        assert_eq!(s.fs(), 1024.0);
        let e = read("a,b\n1,2\n", None).unwrap_err();
        assert_eq!(
            e.to_string(),
            "t.csv: no 'time' column and no sample rate given (use --fs)"
        );
    }

    #[test]
    fn errors_name_file_line_and_column() {
        let e = read("time,a,b\n0,1,2\n0.1,3\n", None).unwrap_err();
        assert_eq!(
            e.to_string(),
            "t.csv: line 3: 2 cells, but the header has 3"
        );
        let e = read("time,a,b\n0,1,2\n0.1,3,x\n", None).unwrap_err();
        assert_eq!(
            e.to_string(),
            "t.csv: line 3, column 3 ('b'): 'x' is not a finite number"
        );
        let e = read("time,a,b\n0,1,nan\n", None).unwrap_err();
        assert!(e.to_string().contains("line 2, column 3"));
        let e = read("time,a,a\n0,1,2\n", None).unwrap_err();
        assert_eq!(
            e.to_string(),
            "t.csv: line 1, column 3: channel name 'a' appears more than once"
        );
        let e = read("time,a\n0,1\n0.125,1\n0.375,1\n0.5,1\n", None).unwrap_err();
        assert_eq!(
            e.to_string(),
            "t.csv: line 4: time 0.375 s breaks the uniform step of 0.125 s (expected 0.25 s)"
        );
        let e = read("time,a\n0,1\n0.1,1\n", Some(20.0)).unwrap_err();
        assert!(matches!(e, CsvError::RateDisagrees { .. }));
        let e = read("time [ms],a\n0,1\n1,1\n", None).unwrap_err();
        assert!(matches!(e, CsvError::TimeUnit { .. }));
        let e = read("a [m,b\n1,2\n", Some(1.0)).unwrap_err();
        assert!(matches!(e, CsvError::BadHeader { column: 1, .. }));
        assert!(matches!(read("", Some(1.0)), Err(CsvError::Empty { .. })));
    }

    #[test]
    fn round_trip_is_exact_and_atomic() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.csv");
        let data = vec![
            vec![0.1, -1e-300, 123456.789, 1.0 / 3.0],
            vec![f64::MIN_POSITIVE, 2.0, -0.0, 7.0],
        ];
        let s = Signals::new(
            1024.0,
            vec!["a,1".into(), "b".into()],
            vec!["m".into(), "".into()],
            data,
        )
        .unwrap();
        write_csv(&path, &s).unwrap();
        let back = read_csv(&path, None).unwrap();
        assert_eq!(back.names(), s.names());
        assert_eq!(back.units(), s.units());
        assert_eq!(back.data(), s.data());
        assert!((back.fs() - 1024.0).abs() < 1e-6);
        // Only the file itself: the temporary was renamed.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
