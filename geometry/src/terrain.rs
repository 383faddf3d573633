//! Terrain from an ESRI ASCII grid (`.asc`), the format tsunami modellers exchange DEMs in.
//!
//! # Format
//!
//! A header of `key value` lines, keys case-insensitive, in any order, each at most once:
//!
//! ```text
//! ncols         5
//! nrows         4
//! xllcorner     100.0      (or xllcenter)
//! yllcorner     -50.0      (or yllcenter)
//! cellsize      2.5
//! nodata_value  -9999      (optional, default -9999)
//! ```
//!
//! then `nrows` rows of `ncols` numbers separated by whitespace, the first row the northmost
//! (largest y), each row west to east. Values may be wrapped over several lines as long as the
//! total count is `nrows · ncols`. Line endings may be LF or CRLF.
//!
//! The values are heights [m] at cell centres. With `xllcorner` the centre of column `c`
//! (0-based, from the west) is at `xllcorner + (c + 0.5)·cellsize`; with `xllcenter` it is at
//! `xllcenter + c·cellsize`; the same holds for y with rows counted from the south. The grid's
//! extent is the union of its cells: from the outermost centres half a cell further out.
//!
//! # Interpolation
//!
//! [`Terrain::height`] interpolates bilinearly between the four centres around the point. In
//! the outer half-cell ring, between the outermost centres and the grid's edge, it uses the
//! edge cell's four centres with the same bilinear formula, the local coordinate running
//! outside `[0, 1]` (linear extrapolation), so a plane `z = a + b·x + c·y` is reproduced
//! exactly, to rounding, everywhere in the extent. Outside the extent there is no height.
//!
//! A centre whose value equals `nodata_value` has no height. A point has no height when any
//! centre with a non-zero weight in its formula is NODATA; a point exactly on a valid centre,
//! or on the line between two valid centres, does not depend on the others.
//! [`Terrain::first_gap`] finds, for a plan rectangle, the first place where that happens, so
//! a scene can refuse a domain over missing data before it makes any particle.

use crate::{Bounds, Interval, Solid};
use std::fmt;
use std::path::{Path, PathBuf};
use thiserror::Error;

const NODATA_DEFAULT: f64 = -9999.0;

/// The header keys, for the "unknown key" message.
const KEYS: &str = "ncols, nrows, xllcorner or xllcenter, yllcorner or yllcenter, cellsize, nodata_value";

/// What is wrong with an ESRI ASCII grid. Lines are 1-based lines of the file; rows and
/// columns are 1-based as in the file (row 1 the northmost).
#[derive(Debug, Error)]
pub enum TerrainError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("line {line}: header line `{text}` is not `key value`")]
    Malformed { line: usize, text: String },
    #[error("line {line}: unknown header key `{key}` (expected {KEYS})")]
    UnknownKey { line: usize, key: String },
    #[error("line {line}: duplicate header key `{key}` (`{first_key}` on line {first_line})")]
    DuplicateKey { line: usize, key: String, first_key: String, first_line: usize },
    #[error("line {line}: the header has no {key} before the data")]
    MissingKey { line: usize, key: &'static str },
    #[error("line {line}: `{key}` value `{value}` is not a number")]
    NotNumber { line: usize, key: String, value: String },
    #[error("line {line}: `{key}` value `{value}` is not finite")]
    NotFinite { line: usize, key: String, value: String },
    #[error("line {line}: `{key}` value `{value}` is not a whole number")]
    NotCount { line: usize, key: String, value: String },
    #[error("line {line}: `{key}` is {value}; bilinear interpolation needs at least 2")]
    TooFewCells { line: usize, key: String, value: String },
    #[error("line {line}: a grid of {ncols} × {nrows} values is too large")]
    TooLarge { line: usize, ncols: usize, nrows: usize },
    #[error("line {line}: `cellsize` is {value}; it must be positive")]
    CellSize { line: usize, value: f64 },
    #[error("line {line}: row {row}, column {col}: `{value}` is not a number")]
    BadValue { line: usize, row: usize, col: usize, value: String },
    #[error("line {line}: row {row}, column {col}: `{value}` is not finite (missing heights take nodata_value)")]
    NonFiniteValue { line: usize, row: usize, col: usize, value: String },
    #[error("line {line}: row {row} has {count} values, ncols is {ncols}")]
    RowLength { line: usize, row: usize, count: usize, ncols: usize },
    #[error("line {line}: data row {} is beyond nrows = {nrows}", nrows + 1)]
    TooManyRows { line: usize, nrows: usize },
    #[error("line {line}: the data ends after {rows} rows, nrows is {nrows}")]
    TooFewRows { line: usize, rows: usize, nrows: usize },
    #[error("line {line}: the data ends after {count} values, nrows × ncols is {expected}")]
    TooFewValues { line: usize, count: usize, expected: usize },
    #[error("line {line}: more values than nrows × ncols = {expected}")]
    TooManyValues { line: usize, expected: usize },
    #[error("line {line}: every value is NODATA ({nodata})")]
    AllNodata { line: usize, nodata: f64 },
}

/// A terrain surface from an ESRI ASCII grid; solid below the interpolated heights.
#[derive(Clone)]
pub struct Terrain {
    ncols: usize,
    nrows: usize,
    cellsize: f64,
    /// Centre of column 0 and of the southmost row.
    x0: f64,
    y0: f64,
    /// Plan extent: cell edges.
    west: f64,
    east: f64,
    south: f64,
    north: f64,
    /// Heights in file order (northmost row first), NaN for NODATA.
    values: Vec<f64>,
    /// File line on which each file row starts.
    row_lines: Vec<usize>,
    lowest: f64,
    highest: f64,
}

impl fmt::Debug for Terrain {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Terrain")
            .field("ncols", &self.ncols)
            .field("nrows", &self.nrows)
            .field("cellsize", &self.cellsize)
            .field("x", &[self.west, self.east])
            .field("y", &[self.south, self.north])
            .field("z", &[self.lowest, self.highest])
            .finish_non_exhaustive()
    }
}

/// Where a plan rectangle is not covered by the terrain (see [`Terrain::first_gap`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gap {
    pub x: f64,
    pub y: f64,
    pub what: GapKind,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GapKind {
    /// (x, y) is a corner of the rectangle outside the grid's extent `min`..`max`.
    Outside { min: [f64; 2], max: [f64; 2] },
    /// (x, y) is the centre of a NODATA value in file row `row` (1-based from the top),
    /// column `col` (1-based from the west), a row that starts on file line `line`.
    Nodata { row: usize, col: usize, line: usize },
}

impl fmt::Display for Gap {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (x, y) = (self.x, self.y);
        match self.what {
            GapKind::Outside { min, max } => write!(
                f,
                "({x}, {y}) is outside the terrain grid, which covers x in [{}, {}], y in [{}, {}]",
                min[0], max[0], min[1], max[1]
            ),
            GapKind::Nodata { row, col, line } => {
                write!(f, "NODATA at ({x}, {y}): row {row}, column {col} of the grid (line {line})")
            }
        }
    }
}

/// A header value and the line it came from.
#[derive(Clone, Copy)]
struct Entry {
    line: usize,
    value: f64,
}

/// The header as read so far; a slot per key, the pairs of alternatives sharing one.
#[derive(Default)]
struct Header {
    ncols: Option<(Entry, usize)>,
    nrows: Option<(Entry, usize)>,
    /// The x and y origins and whether they are centres (`xllcenter`).
    x: Option<(Entry, bool)>,
    y: Option<(Entry, bool)>,
    cellsize: Option<Entry>,
    nodata: Option<Entry>,
    /// Key name and line of each slot, for duplicate messages.
    seen: Vec<(&'static str, String, usize)>,
}

impl Header {
    /// Reads one header line whose first token is `key`.
    fn read(&mut self, line: usize, text: &str, key: &str) -> Result<(), TerrainError> {
        let lower = key.to_ascii_lowercase();
        let slot = match lower.as_str() {
            "ncols" => "ncols",
            "nrows" => "nrows",
            "xllcorner" | "xllcenter" => "x",
            "yllcorner" | "yllcenter" => "y",
            "cellsize" => "cellsize",
            "nodata_value" => "nodata",
            _ => return Err(TerrainError::UnknownKey { line, key: key.to_string() }),
        };
        let mut tokens = text.split_whitespace();
        let (Some(_), Some(raw), None) = (tokens.next(), tokens.next(), tokens.next()) else {
            return Err(TerrainError::Malformed { line, text: text.trim().to_string() });
        };
        if let Some((_, first_key, first_line)) = self.seen.iter().find(|s| s.0 == slot) {
            return Err(TerrainError::DuplicateKey {
                line,
                key: key.to_string(),
                first_key: first_key.clone(),
                first_line: *first_line,
            });
        }
        self.seen.push((slot, key.to_string(), line));
        let value = raw.parse::<f64>().map_err(|_| TerrainError::NotNumber {
            line,
            key: key.to_string(),
            value: raw.to_string(),
        })?;
        if !value.is_finite() {
            return Err(TerrainError::NotFinite { line, key: key.to_string(), value: raw.to_string() });
        }
        let entry = Entry { line, value };
        let count = || -> Result<usize, TerrainError> {
            if value.fract() != 0.0 {
                return Err(TerrainError::NotCount { line, key: key.to_string(), value: raw.to_string() });
            }
            if value < 2.0 {
                return Err(TerrainError::TooFewCells { line, key: key.to_string(), value: raw.to_string() });
            }
            // Saturates for absurd sizes, which then fail the size check.
            Ok(value as usize)
        };
        match slot {
            "ncols" => self.ncols = Some((entry, count()?)),
            "nrows" => self.nrows = Some((entry, count()?)),
            "x" => self.x = Some((entry, lower.ends_with("center"))),
            "y" => self.y = Some((entry, lower.ends_with("center"))),
            "cellsize" => {
                if value <= 0.0 {
                    return Err(TerrainError::CellSize { line, value });
                }
                self.cellsize = Some(entry);
            }
            _ => self.nodata = Some(entry),
        }
        Ok(())
    }
}

/// Whether a line's first token starts a header line rather than the data.
fn is_key(token: &str) -> bool {
    token.starts_with(|c: char| c.is_ascii_alphabetic()) && token.parse::<f64>().is_err()
}

/// The cell (pair of centres) used along one axis at local coordinate `u` (in cells from the
/// first centre), and the coordinate within it: outside `[0, 1]` in the outer half-cells.
fn locate(u: f64, n: usize) -> (usize, f64) {
    let i = u.floor().clamp(0.0, (n - 2) as f64) as usize;
    (i, u - i as f64)
}

/// Whether centre `k` (of `n` along an axis) has a non-zero weight in [`Terrain::height`] for
/// some local coordinate in `[a, b]`. Exact when `a == b`; otherwise it may say yes for a
/// centre that only a coordinate between two neighbouring floats would use.
fn centre_used(k: usize, n: usize, a: f64, b: f64) -> bool {
    // Cell i serves u in [i, i + 1), the first cell also everything below, the last
    // everything above. In cell i, centre i has weight 1 - t, zero only at u = i + 1, and
    // centre i + 1 has weight t, zero only at u = i.
    let cells = [k.checked_sub(1), Some(k)];
    cells.into_iter().flatten().filter(|&i| i + 2 <= n).any(|i| {
        let lo = if i == 0 { f64::NEG_INFINITY } else { i as f64 };
        let hi = if i == n - 2 { f64::INFINITY } else { (i + 1) as f64 };
        let p = a.max(lo);
        let (q, open) = if b >= hi { (hi, true) } else { (b, false) };
        let nonempty = if open { p < q } else { p <= q };
        let zero_at = if i == k { (k + 1) as f64 } else { i as f64 };
        nonempty && (open || p < q || p != zero_at)
    })
}

impl Terrain {
    /// Reads a grid from the text of an `.asc` file.
    pub fn parse(text: &str) -> Result<Terrain, TerrainError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut header = Header::default();
        let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l)).peekable();
        let mut last_line = 1;
        while let Some(&(line, l)) = lines.peek() {
            last_line = line;
            match l.split_whitespace().next() {
                None => {}
                Some(first) if is_key(first) => header.read(line, l, first)?,
                Some(_) => break,
            }
            lines.next();
        }
        // The data: non-blank lines with their token counts.
        let data: Vec<(usize, &str, usize)> =
            lines.map(|(line, l)| (line, l, l.split_whitespace().count())).filter(|d| d.2 > 0).collect();
        let data_start = data.first().map_or(last_line, |d| d.0);
        let missing = |key| TerrainError::MissingKey { line: data_start, key };
        let (ncols_entry, ncols) = header.ncols.ok_or_else(|| missing("ncols"))?;
        let (_, nrows) = header.nrows.ok_or_else(|| missing("nrows"))?;
        let (x, x_centre) = header.x.ok_or_else(|| missing("xllcorner or xllcenter"))?;
        let (y, y_centre) = header.y.ok_or_else(|| missing("yllcorner or yllcenter"))?;
        let cellsize = header.cellsize.ok_or_else(|| missing("cellsize"))?.value;
        let nodata = header.nodata.map_or(NODATA_DEFAULT, |e| e.value);
        let expected = ncols
            .checked_mul(nrows)
            .filter(|&n| n <= isize::MAX as usize / size_of::<f64>())
            .ok_or(TerrainError::TooLarge { line: ncols_entry.line, ncols, nrows })?;

        check_layout(&data, ncols, nrows, expected, data_start)?;

        let mut values = Vec::with_capacity(expected);
        let mut row_lines = Vec::with_capacity(nrows);
        for &(line, l, _) in &data {
            for token in l.split_whitespace() {
                let (row, col) = (values.len() / ncols + 1, values.len() % ncols + 1);
                if col == 1 {
                    row_lines.push(line);
                }
                let value = token.parse::<f64>().map_err(|_| TerrainError::BadValue {
                    line,
                    row,
                    col,
                    value: token.to_string(),
                })?;
                if !value.is_finite() {
                    return Err(TerrainError::NonFiniteValue { line, row, col, value: token.to_string() });
                }
                values.push(if value == nodata { f64::NAN } else { value });
            }
        }
        let valid = values.iter().filter(|v| !v.is_nan());
        let (lowest, highest) = valid.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)));
        if lowest > highest {
            return Err(TerrainError::AllNodata { line: data_start, nodata });
        }

        let half = 0.5 * cellsize;
        let (x0, west) = if x_centre { (x.value, x.value - half) } else { (x.value + half, x.value) };
        let (y0, south) = if y_centre { (y.value, y.value - half) } else { (y.value + half, y.value) };
        Ok(Terrain {
            ncols,
            nrows,
            cellsize,
            x0,
            y0,
            west,
            east: west + ncols as f64 * cellsize,
            south,
            north: south + nrows as f64 * cellsize,
            values,
            row_lines,
            lowest,
            highest,
        })
    }

    /// Reads a grid from an `.asc` file. I/O errors name the path; format errors name the line.
    pub fn load(path: &Path) -> Result<Terrain, TerrainError> {
        let text =
            std::fs::read_to_string(path).map_err(|source| TerrainError::Io { path: path.to_path_buf(), source })?;
        Terrain::parse(&text)
    }

    /// The same terrain moved by `offset` (x, y in plan, z in height) [m].
    pub fn with_offset(mut self, offset: [f64; 3]) -> Terrain {
        let [dx, dy, dz] = offset;
        self.x0 += dx;
        self.west += dx;
        self.east += dx;
        self.y0 += dy;
        self.south += dy;
        self.north += dy;
        for v in &mut self.values {
            *v += dz;
        }
        self.lowest += dz;
        self.highest += dz;
        self
    }

    /// The terrain's height at (x, y) (see the module doc): `None` outside the grid's extent
    /// or where a NODATA value would take part.
    pub fn height(&self, x: f64, y: f64) -> Option<f64> {
        if !self.contains(x, y) {
            return None;
        }
        let (i, t) = locate((x - self.x0) / self.cellsize, self.ncols);
        let (j, s) = locate((y - self.y0) / self.cellsize, self.nrows);
        let mut h = 0.0;
        for (b, wy) in [1.0 - s, s].into_iter().enumerate() {
            for (a, wx) in [1.0 - t, t].into_iter().enumerate() {
                let w = wx * wy;
                if w != 0.0 {
                    let z = self.node(i + a, j + b);
                    if z.is_nan() {
                        return None;
                    }
                    h += w * z;
                }
            }
        }
        Some(h)
    }

    /// The plan box of the grid, cell edges: `([x_min, y_min], [x_max, y_max])` [m].
    pub fn extent(&self) -> ([f64; 2], [f64; 2]) {
        ([self.west, self.south], [self.east, self.north])
    }

    /// The grid spacing [m].
    pub fn cellsize(&self) -> f64 {
        self.cellsize
    }

    /// Columns (west to east) and rows (south to north) of values.
    pub fn ncols(&self) -> usize {
        self.ncols
    }

    pub fn nrows(&self) -> usize {
        self.nrows
    }

    /// The lowest valid value [m].
    pub fn lowest(&self) -> f64 {
        self.lowest
    }

    /// The highest valid value [m].
    pub fn highest(&self) -> f64 {
        self.highest
    }

    /// The first place where the plan rectangle `lo`..`hi` is not covered: a corner outside
    /// the grid's extent, else the first NODATA value (in file order) that [`Terrain::height`]
    /// would use at some point of the rectangle. `None` when every point has a height.
    /// Conservative only by rounding: a centre that only points between neighbouring floats
    /// would use may be reported.
    pub fn first_gap(&self, lo: [f64; 2], hi: [f64; 2]) -> Option<Gap> {
        let (min, max) = self.extent();
        for [x, y] in [lo, [hi[0], lo[1]], hi, [lo[0], hi[1]]] {
            if !self.contains(x, y) {
                return Some(Gap { x, y, what: GapKind::Outside { min, max } });
            }
        }
        let local =
            |a: f64, b: f64, origin: f64| ((a.min(b) - origin) / self.cellsize, (a.max(b) - origin) / self.cellsize);
        let (ua, ub) = local(lo[0], hi[0], self.x0);
        let (va, vb) = local(lo[1], hi[1], self.y0);
        // The centres that can take part: a cell beyond each side, then the exact test.
        let span = |a: f64, b: f64, n: usize| {
            let first = (a.floor() - 1.0).clamp(0.0, (n - 1) as f64) as usize;
            let last = (b.floor() + 2.0).clamp(0.0, (n - 1) as f64) as usize;
            first..=last
        };
        let cols: Vec<usize> = span(ua, ub, self.ncols).filter(|&k| centre_used(k, self.ncols, ua, ub)).collect();
        // Rows from the north, as in the file.
        for j in span(va, vb, self.nrows).rev().filter(|&j| centre_used(j, self.nrows, va, vb)) {
            for &k in &cols {
                if self.node(k, j).is_nan() {
                    let row = self.nrows - j;
                    return Some(Gap {
                        x: self.x0 + k as f64 * self.cellsize,
                        y: self.y0 + j as f64 * self.cellsize,
                        what: GapKind::Nodata { row, col: k + 1, line: self.row_lines[row - 1] },
                    });
                }
            }
        }
        None
    }

    fn contains(&self, x: f64, y: f64) -> bool {
        (self.west..=self.east).contains(&x) && (self.south..=self.north).contains(&y)
    }

    /// The value at column `c` (from the west) and row `j` (from the south), NaN for NODATA.
    fn node(&self, c: usize, j: usize) -> f64 {
        self.values[(self.nrows - 1 - j) * self.ncols + c]
    }
}

/// Checks that the data holds `expected` values; when not, says where it goes wrong: the
/// first row of the wrong length when the data is laid out one row per line, else the count.
fn check_layout(
    data: &[(usize, &str, usize)],
    ncols: usize,
    nrows: usize,
    expected: usize,
    data_start: usize,
) -> Result<(), TerrainError> {
    let total: usize = data.iter().map(|d| d.2).sum();
    if total == expected {
        return Ok(());
    }
    let full_rows = data.iter().filter(|d| d.2 == ncols).count();
    let last_line = data.last().map_or(data_start, |d| d.0);
    if 2 * full_rows >= data.len() {
        for (r, &(line, _, count)) in data.iter().enumerate() {
            if r >= nrows {
                return Err(TerrainError::TooManyRows { line, nrows });
            }
            if count != ncols {
                return Err(TerrainError::RowLength { line, row: r + 1, count, ncols });
            }
        }
        return Err(TerrainError::TooFewRows { line: last_line, rows: data.len(), nrows });
    }
    if total < expected {
        return Err(TerrainError::TooFewValues { line: last_line, count: total, expected });
    }
    let mut seen = 0;
    for &(line, _, count) in data {
        seen += count;
        if seen > expected {
            return Err(TerrainError::TooManyValues { line, expected });
        }
    }
    Err(TerrainError::TooManyValues { line: last_line, expected })
}

impl Solid for Terrain {
    /// Everything below the surface: `(-inf, height)` where there is a height.
    fn column(&self, x: f64, y: f64, out: &mut Vec<Interval>) {
        if let Some(h) = self.height(x, y) {
            out.push(Interval { lo: f64::NEG_INFINITY, hi: h });
        }
    }

    /// The grid's plan extent, z from the lowest to the highest value. The solid goes on
    /// downward without end, but the boundary generator only takes a few particle layers
    /// under the surface, never below the lowest point by more than it asks for.
    fn bounds(&self) -> Bounds {
        Bounds { min: [self.west, self.south, self.lowest], max: [self.east, self.north, self.highest] }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An `.asc` text: `header` lines, then `rows` (north first), one per line.
    fn grid(header: &str, rows: &[Vec<f64>]) -> String {
        let mut s = header.to_string();
        for r in rows {
            let line: Vec<String> = r.iter().map(|v| v.to_string()).collect();
            s.push_str(&line.join(" "));
            s.push('\n');
        }
        s
    }

    fn plane(x: f64, y: f64) -> f64 {
        3.0 + 0.2 * x - 0.7 * y
    }

    /// 5 × 4 grid of `plane` with cellsize 2.5, lower-left corner (100, -50); `nodata` at the
    /// given (file row, file col), 1-based.
    fn plane_rows(nodata: Option<(usize, usize)>) -> Vec<Vec<f64>> {
        (0..4)
            .map(|r| {
                (0..5)
                    .map(|c| {
                        if nodata == Some((r + 1, c + 1)) {
                            return -9999.0;
                        }
                        let x = 100.0 + (c as f64 + 0.5) * 2.5;
                        let y = -50.0 + ((3 - r) as f64 + 0.5) * 2.5;
                        plane(x, y)
                    })
                    .collect()
            })
            .collect()
    }

    const CORNER: &str = "ncols 5\nnrows 4\nxllcorner 100\nyllcorner -50\ncellsize 2.5\n";
    const CENTER: &str = "ncols 5\nnrows 4\nxllcenter 101.25\nyllcenter -48.75\ncellsize 2.5\n";

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9 * (1.0 + b.abs())
    }

    /// Points over the extent [100, 112.5] × [-50, -40]: edges, the outer ring, centres.
    fn sample_points() -> Vec<[f64; 2]> {
        let xs = [100.0, 100.3, 101.25, 102.0, 103.75, 106.25, 107.0, 110.0, 111.25, 112.0, 112.5];
        let ys = [-50.0, -49.9, -48.75, -47.0, -46.25, -43.75, -42.0, -41.25, -40.6, -40.0];
        xs.iter().flat_map(|&x| ys.iter().map(move |&y| [x, y])).collect()
    }

    #[test]
    fn plane_exact_with_corner_and_center_headers() {
        for header in [CORNER, CENTER] {
            let t = Terrain::parse(&grid(header, &plane_rows(None))).unwrap();
            assert_eq!(t.extent(), ([100.0, -50.0], [112.5, -40.0]));
            for [x, y] in sample_points() {
                let h = t.height(x, y).unwrap_or_else(|| panic!("no height at ({x}, {y})"));
                assert!(close(h, plane(x, y)), "({x}, {y}): {h} vs {}", plane(x, y));
            }
            // Exactly at every centre.
            for c in 0..5 {
                for j in 0..4 {
                    let (x, y) = (101.25 + c as f64 * 2.5, -48.75 + j as f64 * 2.5);
                    assert!(close(t.height(x, y).unwrap(), plane(x, y)), "centre ({x}, {y})");
                }
            }
        }
    }

    #[test]
    fn two_by_two_is_bilinear_and_north_first() {
        let t = Terrain::parse("ncols 2\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2\n3 5\n").unwrap();
        // North row (y = 1.5): 1, 2; south row (y = 0.5): 3, 5.
        assert_eq!(t.height(0.5, 1.5), Some(1.0));
        assert_eq!(t.height(1.5, 1.5), Some(2.0));
        assert_eq!(t.height(0.5, 0.5), Some(3.0));
        assert_eq!(t.height(1.5, 0.5), Some(5.0));
        // f(u, s) = 3 + 2u - 2s - us, u and s measured from the south-west centre.
        assert!(close(t.height(1.0, 1.0).unwrap(), 2.75));
        assert!(close(t.height(0.0, 0.0).unwrap(), 2.75));
        assert!(close(t.height(2.0, 2.0).unwrap(), 0.75));
        assert!(close(t.height(2.0, 0.0).unwrap(), 3.0 + 3.0 + 1.0 + 0.75));
        assert_eq!((t.lowest(), t.highest(), t.cellsize()), (1.0, 5.0, 1.0));
        assert_eq!((t.ncols(), t.nrows()), (2, 2));
    }

    #[test]
    fn none_outside_the_extent() {
        let t = Terrain::parse(&grid(CORNER, &plane_rows(None))).unwrap();
        for [x, y] in [[99.999, -45.0], [112.501, -45.0], [105.0, -50.001], [105.0, -39.999], [f64::NAN, -45.0]] {
            assert_eq!(t.height(x, y), None, "({x}, {y})");
        }
        assert!(t.height(112.5, -40.0).is_some());
    }

    #[test]
    fn nodata_hides_heights_near_it_and_first_gap_finds_it() {
        let header = format!("{CORNER}NODATA_value -9999\n");
        // File row 2 (line 8), column 3: centre (106.25, -43.75).
        let t = Terrain::parse(&grid(&header, &plane_rows(Some((2, 3))))).unwrap();
        assert_eq!(t.height(106.25, -43.75), None);
        assert_eq!(t.height(106.25 - 2.4, -43.75 + 2.4), None);
        assert_eq!(t.height(106.25 + 2.4, -43.75 - 2.4), None);
        // On the neighbouring centre lines the NODATA value has weight zero.
        assert!(close(t.height(103.75, -43.0).unwrap(), plane(103.75, -43.0)));
        assert!(close(t.height(107.0, -46.25).unwrap(), plane(107.0, -46.25)));
        assert_eq!(t.height(103.76, -43.0), None);
        assert!(t.height(103.0, -43.0).is_some());
        // NODATA is left out of the range.
        assert!(t.lowest() > -100.0);

        let expected = Gap { x: 106.25, y: -43.75, what: GapKind::Nodata { row: 2, col: 3, line: 8 } };
        assert_eq!(t.first_gap([100.0, -50.0], [112.5, -40.0]), Some(expected));
        assert_eq!(t.first_gap([105.0, -44.0], [105.5, -43.0]), Some(expected));
        let message = expected.to_string();
        assert!(
            message.contains("(106.25, -43.75)") && message.contains("row 2, column 3") && message.contains("line 8")
        );
        // Away from it, and touching only the neighbouring centre line: clean.
        assert_eq!(t.first_gap([100.0, -50.0], [103.75, -40.0]), None);
        assert_eq!(t.first_gap([100.0, -50.0], [112.5, -46.25]), None);
        assert_eq!(t.first_gap([103.75, -43.0], [103.75, -42.0]), None);
        assert_eq!(t.first_gap([103.76, -43.0], [103.76, -42.0]), Some(expected));
    }

    #[test]
    fn first_gap_agrees_with_height() {
        let header = format!("{CORNER}nodata_value -9999\n");
        for hole in [(1, 1), (4, 5), (2, 3), (3, 2)] {
            let t = Terrain::parse(&grid(&header, &plane_rows(Some(hole)))).unwrap();
            let marks = [100.0, 100.5, 101.25, 102.5, 103.75, 105.0, 106.25, 108.75, 110.0, 111.25, 112.5];
            let ymarks = [-50.0, -49.0, -48.75, -47.5, -46.25, -45.0, -43.75, -41.25, -40.5, -40.0];
            for (a, &xa) in marks.iter().enumerate() {
                for &xb in &marks[a..] {
                    for (b, &ya) in ymarks.iter().enumerate() {
                        for &yb in &ymarks[b..] {
                            let gap = t.first_gap([xa, ya], [xb, yb]);
                            let mut xs: Vec<f64> = marks.iter().copied().filter(|&x| x >= xa && x <= xb).collect();
                            let mut ys: Vec<f64> = ymarks.iter().copied().filter(|&y| y >= ya && y <= yb).collect();
                            xs.push(0.5 * (xa + xb));
                            ys.push(0.5 * (ya + yb));
                            let all = xs.iter().all(|&x| ys.iter().all(|&y| t.height(x, y).is_some()));
                            // The marks include every centre and the extent's edges, so a
                            // rectangle that reaches a NODATA value has a sample that uses it.
                            assert_eq!(gap.is_some(), !all, "{hole:?}: [{xa}, {ya}]..[{xb}, {yb}]: {gap:?}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn first_gap_in_the_outer_ring_and_outside() {
        let header = format!("{CORNER}nodata_value -9999\n");
        // File row 4 is the southmost: line 10; the south-west centre (101.25, -48.75).
        let t = Terrain::parse(&grid(&header, &plane_rows(Some((4, 1))))).unwrap();
        let gap = t.first_gap([100.0, -50.0], [100.2, -49.8]).unwrap();
        assert_eq!(gap, Gap { x: 101.25, y: -48.75, what: GapKind::Nodata { row: 4, col: 1, line: 10 } });
        assert_eq!(t.height(100.1, -49.9), None);
        // The ring at the far corner is clean.
        assert_eq!(t.first_gap([112.0, -40.5], [112.5, -40.0]), None);

        let gap = t.first_gap([110.0, -45.0], [113.0, -41.0]).unwrap();
        assert_eq!(gap.what, GapKind::Outside { min: [100.0, -50.0], max: [112.5, -40.0] });
        assert_eq!((gap.x, gap.y), (113.0, -45.0));
        assert!(gap.to_string().contains("(113, -45) is outside"), "{gap}");
        assert!(t.first_gap([f64::NAN, -45.0], [110.0, -41.0]).is_some());
    }

    #[test]
    fn crlf_and_key_case() {
        let text =
            "NCOLS 3\r\nNrows 2\r\nXLLCENTER 0\r\nyllCorner 10\r\nCELLSIZE 2\r\nnodata_VALUE -1\r\n1 2 3\r\n4 -1 6\r\n";
        let t = Terrain::parse(text).unwrap();
        assert_eq!(t.extent(), ([-1.0, 10.0], [5.0, 14.0]));
        assert_eq!(t.height(0.0, 13.0), Some(1.0));
        assert_eq!(t.height(4.0, 11.0), Some(6.0));
        assert_eq!(t.height(2.0, 11.0), None);
        assert_eq!((t.lowest(), t.highest()), (1.0, 6.0));
    }

    #[test]
    fn wrapped_values_and_row_lines() {
        let text = "ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\n\n1 2\n3 4\n5 6\n";
        let t = Terrain::parse(text).unwrap();
        let flat = Terrain::parse("ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2 3\n4 5 6\n").unwrap();
        for [x, y] in [[0.5, 1.5], [1.5, 1.5], [2.5, 0.5], [1.2, 0.7]] {
            assert_eq!(t.height(x, y), flat.height(x, y));
        }
        assert_eq!(t.height(2.5, 1.5), Some(3.0));
        // Row 2 starts with the value 4, on line 8.
        let holed =
            Terrain::parse("ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\n\n1 2\n3 -9999\n5 6\n").unwrap();
        let gap = holed.first_gap([0.0, 0.0], [1.0, 1.0]).unwrap();
        assert_eq!(gap.what, GapKind::Nodata { row: 2, col: 1, line: 8 });
    }

    #[test]
    fn offset_moves_plan_and_height() {
        let header = format!("{CORNER}nodata_value -9999\n");
        let t = Terrain::parse(&grid(&header, &plane_rows(Some((2, 3))))).unwrap();
        let moved = t.clone().with_offset([10.0, -20.0, 1.5]);
        assert_eq!(moved.extent(), ([110.0, -70.0], [122.5, -60.0]));
        for [x, y] in sample_points() {
            match (t.height(x, y), moved.height(x + 10.0, y - 20.0)) {
                (Some(a), Some(b)) => assert!(close(b, a + 1.5), "({x}, {y})"),
                (None, None) => {}
                other => panic!("({x}, {y}): {other:?}"),
            }
        }
        assert_eq!((moved.lowest(), moved.highest()), (t.lowest() + 1.5, t.highest() + 1.5));
        let gap = moved.first_gap([110.0, -70.0], [122.5, -60.0]).unwrap();
        assert_eq!(gap, Gap { x: 116.25, y: -63.75, what: GapKind::Nodata { row: 2, col: 3, line: 8 } });
    }

    #[test]
    fn column_and_bounds() {
        let header = format!("{CORNER}nodata_value -9999\n");
        let t = Terrain::parse(&grid(&header, &plane_rows(Some((2, 3))))).unwrap();
        let mut out = vec![Interval { lo: 0.0, hi: 1.0 }];
        t.column(102.0, -47.0, &mut out);
        assert_eq!(out.len(), 2);
        assert_eq!(out[0], Interval { lo: 0.0, hi: 1.0 });
        assert_eq!(out[1].lo, f64::NEG_INFINITY);
        assert!(close(out[1].hi, plane(102.0, -47.0)));
        t.column(99.0, -47.0, &mut out);
        t.column(106.25, -43.75, &mut out);
        assert_eq!(out.len(), 2);

        let b = t.bounds();
        assert_eq!((b.min[0], b.min[1], b.max[0], b.max[1]), (100.0, -50.0, 112.5, -40.0));
        assert_eq!((b.min[2], b.max[2]), (t.lowest(), t.highest()));
        assert!(close(t.lowest(), plane(101.25, -41.25)) && close(t.highest(), plane(111.25, -48.75)));
        assert!(format!("{t:?}").len() < 300);
    }

    #[test]
    fn load_reads_files_and_names_the_path_on_failure() {
        let path = std::env::temp_dir().join(format!("eisph-terrain-test-{}.asc", std::process::id()));
        std::fs::write(&path, grid(CORNER, &plane_rows(None))).unwrap();
        let t = Terrain::load(&path);
        std::fs::remove_file(&path).unwrap();
        assert!(close(t.unwrap().height(105.0, -45.0).unwrap(), plane(105.0, -45.0)));

        let missing = Path::new("/nonexistent/dem.asc");
        let err = Terrain::load(missing).unwrap_err();
        assert!(matches!(err, TerrainError::Io { .. }));
        assert!(err.to_string().starts_with("/nonexistent/dem.asc: "), "{err}");
    }

    /// Parses `text`, expecting an error whose message starts with `start`.
    fn fails(text: &str, start: &str) -> TerrainError {
        let err = Terrain::parse(text).err().unwrap_or_else(|| panic!("parsed: {text:?}"));
        assert!(err.to_string().starts_with(start), "`{err}` does not start with `{start}`");
        err
    }

    const ROWS: &str = "1 2 3\n4 5 6\n";

    #[test]
    fn header_errors_name_line_and_key() {
        let e =
            fails(&format!("ncols 3\nnrows 2\nxllcorner 0\ncellsize 1\n{ROWS}"), "line 5: the header has no yllcorner");
        assert!(matches!(e, TerrainError::MissingKey { line: 5, key: "yllcorner or yllcenter" }));
        fails(&format!("nrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\n{ROWS}"), "line 5: the header has no ncols");
        fails("ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\n", "line 4: the header has no cellsize");
        let e = fails(
            &format!("ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\nNCOLS 3\ncellsize 1\n{ROWS}"),
            "line 5: duplicate header key `NCOLS` (`ncols` on line 1)",
        );
        assert!(matches!(e, TerrainError::DuplicateKey { line: 5, first_line: 1, .. }));
        fails(
            &format!("ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\nxllcenter 0\ncellsize 1\n{ROWS}"),
            "line 5: duplicate header key `xllcenter` (`xllcorner` on line 3)",
        );
        let e = fails(
            &format!("ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ndx 1\ncellsize 1\n{ROWS}"),
            "line 5: unknown header key `dx`",
        );
        assert!(matches!(e, TerrainError::UnknownKey { line: 5, .. }));
        fails(
            &format!("ncols 3\nnrows 2\nxllcorner 0 1\nyllcorner 0\ncellsize 1\n{ROWS}"),
            "line 3: header line `xllcorner 0 1`",
        );
        fails(
            &format!("ncols 3\nnrows 2\nxllcorner\nyllcorner 0\ncellsize 1\n{ROWS}"),
            "line 3: header line `xllcorner`",
        );
        fails(
            &format!("ncols 3\nnrows 2\nxllcorner 0\nyllcorner abc\ncellsize 1\n{ROWS}"),
            "line 4: `yllcorner` value `abc` is not a number",
        );
        fails(
            &format!("ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize inf\n{ROWS}"),
            "line 5: `cellsize` value `inf` is not finite",
        );
        fails(
            &format!("ncols 3\nnrows 2\nxllcorner NaN\nyllcorner 0\ncellsize 1\n{ROWS}"),
            "line 3: `xllcorner` value `NaN` is not finite",
        );
        fails(
            &format!("ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\nnodata_value nan\n{ROWS}"),
            "line 6: `nodata_value` value `nan` is not finite",
        );
        fails(&format!("ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 0\n{ROWS}"), "line 5: `cellsize` is 0;");
        let e = fails(
            &format!("ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize -2\n{ROWS}"),
            "line 5: `cellsize` is -2;",
        );
        assert!(matches!(e, TerrainError::CellSize { line: 5, value: -2.0 }));
        fails(
            &format!("ncols 3.5\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\n{ROWS}"),
            "line 1: `ncols` value `3.5` is not a whole number",
        );
        let e = fails("ncols 3\nnrows 1\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2 3\n", "line 2: `nrows` is 1;");
        assert!(matches!(e, TerrainError::TooFewCells { line: 2, .. }));
        fails("ncols 1\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\n1\n2\n", "line 1: `ncols` is 1;");
        fails(
            "ncols 1e300\nnrows 1e300\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2\n",
            "line 1: a grid of 18446744073709551615 × 18446744073709551615 values is too large",
        );
    }

    #[test]
    fn data_errors_name_line_row_and_column() {
        const H: &str = "ncols 5\nnrows 3\nxllcorner 0\nyllcorner 0\ncellsize 1\n";
        let e = fails(&format!("{H}1 2 3 4 5\n1 2 3 4\n1 2 3 4 5\n"), "line 7: row 2 has 4 values, ncols is 5");
        assert!(matches!(e, TerrainError::RowLength { line: 7, row: 2, count: 4, ncols: 5 }));
        fails(&format!("{H}1 2 3 4 5\n1 2 3 4 5 6\n1 2 3 4 5\n"), "line 7: row 2 has 6 values, ncols is 5");
        fails(&format!("{H}1 2 3 4 5\n1 2 3 4 5\n"), "line 7: the data ends after 2 rows, nrows is 3");
        fails(&format!("{H}1 2 3 4 5\n1 2 3 4 5\n1 2 3 4 5\n\n1 2 3 4 5\n"), "line 10: data row 4 is beyond nrows = 3");
        fails(H, "line 5: the data ends after 0 rows, nrows is 3");
        fails(
            &format!("{H}1 2 3\n4 5 6\n7 8 9\n10 11 12\n13\n"),
            "line 10: the data ends after 13 values, nrows × ncols is 15",
        );
        fails(
            &format!("{H}1 2 3\n4 5 6\n7 8 9\n10 11 12\n13 14 15\n16\n"),
            "line 11: more values than nrows × ncols = 15",
        );
        let e = fails(&format!("{H}1 2 3 4 5\n1 2 x 4 5\n1 2 3 4 5\n"), "line 7: row 2, column 3: `x` is not a number");
        assert!(matches!(e, TerrainError::BadValue { line: 7, row: 2, col: 3, .. }));
        fails(
            &format!("{H}1 2 3\n4 5 6\n7 8 9\n10 11 1,2\n13 14 15\n"),
            "line 9: row 3, column 2: `1,2` is not a number",
        );
        let e =
            fails(&format!("{H}1 2 3 4 5\n1 2 3 4 5\n1 2 3 4 inf\n"), "line 8: row 3, column 5: `inf` is not finite");
        assert!(matches!(e, TerrainError::NonFiniteValue { line: 8, row: 3, col: 5, .. }));
        fails(&format!("{H}nan 2 3 4 5\n1 2 3 4 5\n1 2 3 4 5\n"), "line 6: row 1, column 1: `nan` is not finite");
        fails(
            "ncols 2\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\nnodata_value -1\n-1 -1\n-1 -1\n",
            "line 7: every value is NODATA (-1)",
        );
    }
}
