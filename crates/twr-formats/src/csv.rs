//! CSV time histories.
//!
//! Layout: a header row of channel names, each optionally `name [unit]`; one row per
//! sample. A first column named `time` (any case, unit `s` if given) gives the sample
//! rate, and its steps must be uniform; without it the caller supplies the rate.
//! Written files always carry a `time [s]` column and full-precision values (Rust's
//! shortest round-trip formatting), so a write-read round trip is exact.

use std::io::Write;
use std::path::{Path, PathBuf};

use thiserror::Error;
use twr_core::{SignalError, Signals};

use crate::atomic::{write_atomic, AtomicError};

/// Why a CSV file could not be read or written. Every variant names the file; cell
/// errors name the line (1-based, the header is line 1) and column (1-based).
#[derive(Debug, Error)]
pub enum CsvError {
    // The message says the cause too (so that `to_string` is whole); a chain printer
    // skips a source whose text the message already ends with.
    #[error("{path}: cannot open: {cause}")]
    Open {
        path: PathBuf,
        #[source]
        cause: std::io::Error,
    },
    /// The CSV reader refused the text (or reading it failed: `cause` then wraps the
    /// I/O error).
    #[error("{path}: line {line}: {cause}")]
    Syntax {
        path: PathBuf,
        line: u64,
        #[source]
        cause: ::csv::Error,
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
    #[error("{path}: line {line}: the time column is printed to {res} s around {time} s, too coarse for the step of {dt} s (a missing sample could not be told from rounding); write the time with more digits, or leave the time column out and give the sample rate (--fs)")]
    TimeTooCoarse {
        path: PathBuf,
        line: u64,
        time: f64,
        res: f64,
        dt: f64,
    },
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
    /// The columns do not make a sound record (a channel name the record refuses).
    #[error("{path}: {cause}")]
    Signals {
        path: PathBuf,
        #[source]
        cause: SignalError,
    },
    #[error("{path}: cannot write: {cause}")]
    Write {
        path: PathBuf,
        #[source]
        cause: std::io::Error,
    },
}

/// A time step may deviate from the uniform grid by this fraction of a step, on top of
/// the rounding of its printed stamps ([`printed_resolution`]): far too little to hide
/// a missing sample.
const TIME_JITTER: f64 = 0.01;

/// The coarsest printed time resolution accepted, as a fraction of the step: stamps
/// any coarser could not tell a missing sample from rounding (unless the step is a
/// whole number of the resolution: `0, 0.01, 0.02` at 100 Hz are exact).
const MAX_TIME_RESOLUTION: f64 = 0.25;

/// Whether stamps printed to `res` s are too coarse for a step of `dt` s.
fn too_coarse_for(res: f64, dt: f64) -> bool {
    let m = dt / res;
    res > MAX_TIME_RESOLUTION * dt && (m - m.round()).abs() > 1e-6
}

/// The resolution of a number as printed: one unit of its last digit (`1.00195` ->
/// 1e-5 s, `2.5e-3` -> 1e-4). A stamp printed with six significant digits (`%g`,
/// MATLAB's `csvwrite` gives five) is off the grid by up to half of it, so a step between
/// two such stamps by up to one: the step check allows that, or such a file at 1024 Hz
/// would be refused a second in (steps 0.00098 and 0.00097 for 0.0009765625).
fn printed_resolution(cell: &str) -> f64 {
    let (mantissa, exp) = match cell.find(['e', 'E']) {
        Some(i) => (&cell[..i], cell[i + 1..].parse::<i32>().unwrap_or(0)),
        None => (cell, 0),
    };
    let decimals = mantissa
        .split_once('.')
        .map_or(0, |(_, f)| f.bytes().filter(u8::is_ascii_digit).count());
    10f64.powi(exp - decimals as i32)
}

/// Rows over which the time column is judged too coarse: one cell alone overstates its
/// resolution (`%g` drops trailing zeros: `1.5` may stand for `1.50000`, `0` for
/// `0.00000`), the finest of the rows around it does not. (A step's tolerance uses the
/// cells' own resolutions: overstated, it is only more lenient.)
const RESOLUTION_ROWS: usize = 16;

/// The sample rate of the time stamps `t`, given `fitted` (Hz, the grid through the first
/// and last stamp): the nearest whole number of Hz when its grid explains the stamps as
/// well as the fitted one (the fitted rate is then only the stamps' rounding: a 1024 Hz
/// column printed with 6 decimals fits 1024.000056 Hz, which another file's exact
/// 1024 Hz would not match), else `fitted`.
fn snapped_rate(t: &[f64], fitted: f64) -> f64 {
    let whole = fitted.round();
    if whole < 1.0 || whole == fitted {
        return fitted;
    }
    let off_grid = |fs: f64| {
        t.iter()
            .enumerate()
            .map(|(i, ti)| (ti - t[0] - i as f64 / fs).abs())
            .fold(0.0, f64::max)
    };
    let span = (t[t.len() - 1] - t[0]).abs();
    if off_grid(whole) <= 1.5 * off_grid(fitted) + 1e-12 * span {
        whole
    } else {
        fitted
    }
}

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
    open_csv(path, fs)?.read_all()
}

/// Opens a CSV file for streaming ([`CsvReader`]).
pub fn open_csv(
    path: &Path,
    fs: Option<f64>,
) -> Result<CsvReader<std::io::BufReader<std::fs::File>>, CsvError> {
    let file = std::fs::File::open(path).map_err(|cause| CsvError::Open {
        path: path.to_path_buf(),
        cause,
    })?;
    CsvReader::new(std::io::BufReader::with_capacity(1 << 20, file), path, fs)
}

/// Reads CSV from any reader; `path` is only used in error messages.
pub fn read_csv_from(
    reader: impl std::io::Read,
    path: &Path,
    fs: Option<f64>,
) -> Result<Signals, CsvError> {
    CsvReader::new(reader, path, fs)?.read_all()
}

/// Rows read ahead, before any is handed out, to find the sample rate of a `time`
/// column: the rate is `(rows - 1) / (t_last - t_first)` over them and each step is
/// checked against their median step (so a file of up to this many rows is judged on
/// all of it, and a longer one on its first rows).
pub const RATE_ROWS: usize = 8192;

/// A streaming CSV reader: the header row, the units and the sample rate are known when
/// it is made ([`CsvReader::new`]); the samples then come in blocks of any length
/// ([`CsvReader::read_block`]), so a file of any length is read in the memory of a block
/// (and the [`RATE_ROWS`] read ahead). Every row is checked as it is read (cell count,
/// finite numbers, the uniform time step); errors name the line and column.
pub struct CsvReader<R: std::io::Read> {
    path: PathBuf,
    rdr: ::csv::Reader<R>,
    record: ::csv::StringRecord,
    /// Header names, the time column included (for error messages).
    all_names: Vec<String>,
    names: Vec<String>,
    units: Vec<String>,
    has_time: bool,
    fs: f64,
    /// The mean time step of the first rows (their median if they hold a jump), s,
    /// against which every step is checked.
    dt: f64,
    /// Time of the last row read, s.
    last_t: f64,
    /// Printed resolutions of the last [`RESOLUTION_ROWS`] time stamps, s
    /// ([`printed_resolution`]).
    recent_res: std::collections::VecDeque<f64>,
    /// Resolution of the time stamp of the row just parsed, s.
    row_res: f64,
    /// Rows read ahead and not yet handed out (values without the time).
    ahead: std::collections::VecDeque<Vec<f64>>,
    /// The row just parsed, time first when there is one.
    row: Vec<f64>,
    done: bool,
}

impl<R: std::io::Read> CsvReader<R> {
    /// Reads the header row and, with a `time` column, the first [`RATE_ROWS`] rows to
    /// find the sample rate; `fs` (Hz) is needed without one and must agree (1 ppm) with
    /// it otherwise. `path` names the file in errors.
    pub fn new(reader: R, path: &Path, fs: Option<f64>) -> Result<Self, CsvError> {
        let p = || path.to_path_buf();
        let mut rdr = ::csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .trim(::csv::Trim::All)
            .comment(Some(b'#'))
            .from_reader(reader);
        let mut header = ::csv::StringRecord::new();
        if !rdr.read_record(&mut header).map_err(|e| syntax(path, e))? {
            return Err(CsvError::Empty { path: p() });
        }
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
        let all_names = names.clone();
        if has_time {
            names.remove(0);
            units.remove(0);
        }
        let mut r = CsvReader {
            path: p(),
            rdr,
            record: ::csv::StringRecord::new(),
            all_names,
            names,
            units,
            has_time,
            fs: f64::NAN,
            dt: f64::NAN,
            last_t: f64::NAN,
            recent_res: std::collections::VecDeque::new(),
            row_res: 0.0,
            ahead: std::collections::VecDeque::new(),
            row: Vec::new(),
            done: false,
        };
        r.fs = if has_time {
            let file_fs = r.rate_from_first_rows()?;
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
        // The checks a record must pass, made once for the stream.
        Signals::new(
            r.fs,
            r.names.clone(),
            r.units.clone(),
            vec![Vec::new(); r.names.len()],
        )
        .map_err(|cause| CsvError::Signals { path: p(), cause })?;
        Ok(r)
    }

    /// Channel names (the `time` column excluded), as written.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Channel units, as written (empty when none).
    pub fn units(&self) -> &[String] {
        &self.units
    }

    /// Sample rate, Hz.
    pub fn fs(&self) -> f64 {
        self.fs
    }

    /// Reads the next data row into `self.row` (time first when there is one) and
    /// returns its line, `None` at the end of the file.
    fn next_row(&mut self) -> Result<Option<u64>, CsvError> {
        loop {
            if !self
                .rdr
                .read_record(&mut self.record)
                .map_err(|e| syntax(&self.path, e))?
            {
                return Ok(None);
            }
            let rec = &self.record;
            let line = rec.position().map_or(0, |pos| pos.line());
            if rec.len() == 1 && rec.get(0) == Some("") {
                continue; // a blank line
            }
            let width = self.all_names.len();
            if rec.len() != width {
                return Err(CsvError::Ragged {
                    path: self.path.clone(),
                    line,
                    found: rec.len(),
                    expected: width,
                });
            }
            self.row.clear();
            if self.has_time {
                self.row_res = rec.get(0).map_or(0.0, printed_resolution);
            }
            for (c, cell) in rec.iter().enumerate() {
                let v: f64 = cell
                    .parse()
                    .ok()
                    .filter(|v: &f64| v.is_finite())
                    .ok_or_else(|| CsvError::NotANumber {
                        path: self.path.clone(),
                        line,
                        column: c + 1,
                        channel: self.all_names[c].clone(),
                        cell: cell.to_string(),
                    })?;
                self.row.push(v);
            }
            return Ok(Some(line));
        }
    }

    /// Sample rate of the time column from the first [`RATE_ROWS`] rows (kept in
    /// `ahead`). Each step is checked against their median step, so a gap or a repeated
    /// stamp is reported at the line where it happens.
    fn rate_from_first_rows(&mut self) -> Result<f64, CsvError> {
        let mut t = Vec::new();
        let mut res = Vec::new();
        let mut lines = Vec::new();
        while t.len() < RATE_ROWS {
            let Some(line) = self.next_row()? else { break };
            t.push(self.row[0]);
            res.push(self.row_res);
            lines.push(line);
            self.ahead.push_back(self.row[1..].to_vec());
        }
        if t.len() < 2 {
            return Err(CsvError::TooShortForRate {
                path: self.path.clone(),
            });
        }
        // The resolution around each row (see RESOLUTION_ROWS).
        let half = RESOLUTION_ROWS / 2;
        let finest: Vec<f64> = (0..res.len())
            .map(|i| {
                let w = &res[i.saturating_sub(half)..(i + half).min(res.len())];
                w.iter().copied().fold(f64::INFINITY, f64::min)
            })
            .collect();
        let span_dt = (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64;
        if span_dt > 0.0 {
            if let Some(i) = finest.iter().position(|&r| too_coarse_for(r, span_dt)) {
                return Err(self.too_coarse(lines[i], t[i], finest[i], span_dt));
            }
        }
        let steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
        let mut sorted = steps.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted[sorted.len() / 2];
        if median.is_nan() || median <= 0.0 {
            return Err(CsvError::TimeNotIncreasing {
                path: self.path.clone(),
                dt: median,
            });
        }
        // The mean step over the rows is exact to the rounding of two stamps over
        // thousands of steps; the median step is off by a stamp's rounding, which for
        // coarse stamps is several per cent. The mean is the reference when it agrees
        // with the median within that rounding; a gap among few rows (a step over their
        // number) or a time jump leaves the median, and the step checks below refuse the
        // gap at its line either way.
        let mut typical = finest.clone();
        typical.sort_by(f64::total_cmp);
        let typical_res = typical[typical.len() / 2];
        self.dt = if (span_dt - median).abs() <= TIME_JITTER * median + 2.0 * typical_res {
            span_dt
        } else {
            median
        };
        for (i, &step) in steps.iter().enumerate() {
            let r = res[i].max(res[i + 1]);
            self.check_step(t[i], step, t[i + 1], r, lines[i + 1])?;
        }
        self.last_t = t[t.len() - 1];
        let tail = res.len().saturating_sub(RESOLUTION_ROWS);
        self.recent_res = res[tail..].iter().copied().collect();
        let dt = (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64;
        Ok(snapped_rate(&t, 1.0 / dt))
    }

    /// The error of time stamps printed to `res` s around line `line` (time `time`),
    /// for a step of `dt` s.
    fn too_coarse(&self, line: u64, time: f64, res: f64, dt: f64) -> CsvError {
        CsvError::TimeTooCoarse {
            path: self.path.clone(),
            line,
            time,
            res,
            dt,
        }
    }

    /// Checks the step from a row at `prev` s to the next at `time` s (line `line`),
    /// the coarser of the two stamps printed to `res` s. The reference step (the mean or
    /// the median of the first rows) may itself be off by a stamp's rounding, hence
    /// twice the rounding; never more than half a step,
    /// so a missing or repeated sample always is refused (stamps printed coarser than
    /// [`MAX_TIME_RESOLUTION`] of a step are refused as such).
    fn check_step(
        &self,
        prev: f64,
        step: f64,
        time: f64,
        res: f64,
        line: u64,
    ) -> Result<(), CsvError> {
        let tol = (TIME_JITTER * self.dt + 2.0 * res).min(0.5 * self.dt);
        if (step - self.dt).abs() > tol {
            return Err(CsvError::NonUniformTime {
                path: self.path.clone(),
                line,
                time,
                dt: self.dt,
                expected: prev + self.dt,
            });
        }
        Ok(())
    }

    /// Reads up to `max` samples of every channel, appending them to `out` (one vector
    /// per channel); returns how many were read, 0 at the end of the file.
    pub fn read_block(&mut self, max: usize, out: &mut [Vec<f64>]) -> Result<usize, CsvError> {
        assert_eq!(out.len(), self.names.len(), "one vector per channel");
        let mut n = 0;
        while n < max {
            if let Some(row) = self.ahead.pop_front() {
                for (o, v) in out.iter_mut().zip(&row) {
                    o.push(*v);
                }
                n += 1;
                continue;
            }
            if self.done {
                break;
            }
            let Some(line) = self.next_row()? else {
                self.done = true;
                break;
            };
            if self.has_time {
                let t = self.row[0];
                // The last row's resolution, before this row's joins the window.
                let last_res = self.recent_res.back().copied().unwrap_or(0.0);
                if self.recent_res.len() == RESOLUTION_ROWS {
                    self.recent_res.pop_front();
                }
                self.recent_res.push_back(self.row_res);
                let finest = self
                    .recent_res
                    .iter()
                    .copied()
                    .fold(f64::INFINITY, f64::min);
                if too_coarse_for(finest, self.dt) {
                    return Err(self.too_coarse(line, t, finest, self.dt));
                }
                let r = last_res.max(self.row_res);
                self.check_step(self.last_t, t - self.last_t, t, r, line)?;
                self.last_t = t;
            }
            let skip = usize::from(self.has_time);
            for (o, v) in out.iter_mut().zip(&self.row[skip..]) {
                o.push(*v);
            }
            n += 1;
        }
        Ok(n)
    }

    /// Reads the rest of the file as one record (units as written).
    pub fn read_all(mut self) -> Result<Signals, CsvError> {
        let mut columns: Vec<Vec<f64>> = vec![Vec::new(); self.names.len()];
        if columns.is_empty() {
            // Only a time column: rows to check, no samples to keep (a block counts
            // its rows, so read a bounded number at a time).
            while self.read_block(4096, &mut columns)? > 0 {}
        } else {
            while self.read_block(usize::MAX, &mut columns)? > 0 {}
        }
        let (fs, names, units) = (self.fs, self.names, self.units);
        Signals::new(fs, names, units, columns).map_err(|cause| CsvError::Signals {
            path: self.path,
            cause,
        })
    }
}

fn syntax(path: &Path, cause: ::csv::Error) -> CsvError {
    let line = cause.position().map_or(0, |p| p.line());
    CsvError::Syntax {
        path: path.to_path_buf(),
        line,
        cause,
    }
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
pub fn write_csv(path: &Path, s: &Signals) -> Result<(), CsvError> {
    write_atomic(path, |w| write_csv_to(w, s)).map_err(|e| {
        let cause = match e {
            AtomicError::Fill(e) | AtomicError::Io(e) => e,
        };
        CsvError::Write {
            path: path.to_path_buf(),
            cause,
        }
    })
}

/// Writes `s` as CSV text to any writer.
pub fn write_csv_to(w: &mut dyn Write, s: &Signals) -> std::io::Result<()> {
    let mut cw = CsvWriter::new(w, s.names(), s.units(), s.fs())?;
    let chans: Vec<&[f64]> = s.data().iter().map(Vec::as_slice).collect();
    cw.write_block(&chans)
}

/// A streaming CSV writer: the header row first, then rows block by block, each with its
/// time `i / fs` s (as [`Signals::time`]) and full-precision values, so the text is
/// exactly what [`write_csv_to`] writes for the whole record.
pub struct CsvWriter<'a> {
    w: &'a mut dyn Write,
    fs: f64,
    n: usize,
    /// Index of the next row.
    row: usize,
    buf: String,
}

impl<'a> CsvWriter<'a> {
    /// Writes the header row (`time [s]`, then `name [unit]` per channel); `fs` in Hz.
    pub fn new(
        w: &'a mut dyn Write,
        names: &[String],
        units: &[String],
        fs: f64,
    ) -> std::io::Result<Self> {
        let mut line = String::from("time [s]");
        for (n, u) in names.iter().zip(units) {
            line.push(',');
            line.push_str(&quote(&header_cell(n, u)));
        }
        line.push('\n');
        w.write_all(line.as_bytes())?;
        Ok(CsvWriter {
            w,
            fs,
            n: names.len(),
            row: 0,
            buf: String::with_capacity(24 * (names.len() + 1)),
        })
    }

    /// Writes the rows of one block: the same samples of every channel (one slice per
    /// channel, equal lengths).
    pub fn write_block(&mut self, chans: &[&[f64]]) -> std::io::Result<()> {
        assert_eq!(chans.len(), self.n, "one slice per channel");
        let len = chans.first().map_or(0, |c| c.len());
        use std::fmt::Write as _;
        for i in 0..len {
            self.buf.clear();
            let _ = write!(self.buf, "{}", self.row as f64 / self.fs);
            for ch in chans {
                let _ = write!(self.buf, ",{}", ch[i]);
            }
            self.buf.push('\n');
            self.w.write_all(self.buf.as_bytes())?;
            self.row += 1;
        }
        Ok(())
    }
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

    /// Time stamps rounded to microseconds fit 1024.000056 Hz; the 1024 Hz grid explains
    /// them as well, so the rate is 1024 exactly. A rate that is not a whole number of Hz
    /// (stamps exact) stays as the stamps give it.
    #[test]
    fn a_rounded_time_column_gives_the_whole_rate_it_was_printed_from() {
        let csv = |fs: f64, digits: usize| {
            let mut s = String::from("time,a\n");
            for i in 0..9000 {
                s.push_str(&format!("{:.*},{}\n", digits, i as f64 / fs, i % 5));
            }
            s
        };
        let rounded = read(&csv(1024.0, 6), None).unwrap();
        assert_eq!(rounded.fs(), 1024.0);
        let exact = read(&csv(1024.0, 17), None).unwrap();
        assert_eq!(exact.fs(), 1024.0);
        let odd = read(&csv(1000.5, 17), None).unwrap();
        assert!((odd.fs() / 1000.5 - 1.0).abs() < 1e-12, "{}", odd.fs());
        // 1000.5 Hz printed with 6 decimals: 1000 and 1001 Hz grids miss the stamps
        // by whole samples, so nothing snaps.
        let odd_rounded = read(&csv(1000.5, 6), None).unwrap();
        assert!((odd_rounded.fs() / 1000.5 - 1.0).abs() < 1e-6);
    }

    /// `t` with `sig` significant digits and no trailing zeros, as C's `%g` prints
    /// (MATLAB's `csvwrite` prints five).
    fn printf_g(t: f64, sig: i32) -> String {
        if t == 0.0 {
            return "0".into();
        }
        let decimals = (sig - 1 - t.abs().log10().floor() as i32).max(0) as usize;
        let s = format!("{t:.decimals$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    }

    /// A time column printed with `%g` (six significant digits) at 1024 Hz is read over
    /// its whole length: its steps alternate 0.00097 and 0.00098 s from 1 s on and
    /// 0.0009 and 0.0010 s from 10 s on, and used to be refused a second in. A missing
    /// row is still refused at its line, and stamps as coarse as the step (five digits
    /// past 10 s, three from the start) are refused as such.
    #[test]
    fn a_time_column_printed_with_few_digits_is_read_and_checked() {
        assert_eq!(printf_g(0.0009765625, 6), "0.000976562");
        assert_eq!(printf_g(10.0029296875, 6), "10.0029");
        assert_eq!(printed_resolution("1.00195"), 1e-5);
        assert_eq!(printed_resolution("2.5e-3"), 1e-4);
        assert_eq!(printed_resolution("12"), 1.0);
        let csv = |sig: i32, skip: Option<usize>| {
            let mut s = String::from("time,a\n");
            for i in (0..1024 * 20).filter(|i| Some(*i) != skip) {
                s.push_str(&format!("{},{}\n", printf_g(i as f64 / 1024.0, sig), i % 7));
            }
            s
        };
        let g = read(&csv(6, None), None).unwrap();
        assert_eq!((g.fs(), g.len()), (1024.0, 20480));
        assert_eq!(g.channel(0)[20479], (20479 % 7) as f64);
        let e = read(&csv(6, Some(15000)), None).unwrap_err().to_string();
        assert!(
            e.contains("line 15002:") && e.contains("breaks the uniform step"),
            "{e}"
        );
        let e = read(&csv(5, None), None).unwrap_err().to_string();
        assert!(
            e.contains("printed to 0.001 s around 10.0") && e.contains("--fs"),
            "{e}"
        );
        let e = read(&csv(3, None), None).unwrap_err().to_string();
        assert!(e.contains("too coarse for the step"), "{e}");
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
