//! Body-rate histories from CSV: columns `t,roll,pitch,yaw` (any order, other
//! columns ignored), t in s, rates in rad/s on the dissertation's FRD body axes
//! (roll about x1 forward, pitch about x2 right, yaw about x3 down).
//!
//! Every row is validated: a missing column, a value that is not a finite
//! number, or a time that does not strictly increase is an error naming the
//! line and the column. Times are taken relative to the first row, so the run
//! starts at the file's first sample. Between rows W is linear in t and dW/dt
//! is the slope of the segment; beyond the ends W is held.

use crate::sim::RateSource;
use haltere_sensing::BodyRates;
use nalgebra::Vector3;
use std::io::Read;
use std::path::Path;

/// The required columns.
pub const COLUMNS: [&str; 4] = ["t", "roll", "pitch", "yaw"];

/// A malformed rates file; each variant names the problem.
#[derive(Debug, thiserror::Error)]
pub enum RatesCsvError {
    #[error("cannot read the rates file {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("rates CSV: missing column '{0}' (the header must name t,roll,pitch,yaw)")]
    MissingColumn(&'static str),
    #[error("rates CSV line {line}: {message}")]
    Csv { line: u64, message: String },
    #[error("rates CSV line {line}, column '{column}': '{value}' is not a number")]
    NotANumber {
        line: u64,
        column: &'static str,
        value: String,
    },
    #[error("rates CSV line {line}, column '{column}': {value} is not finite")]
    NotFinite {
        line: u64,
        column: &'static str,
        value: f64,
    },
    #[error("rates CSV line {line}: time goes backwards or repeats (t = {t} s after {previous} s); t must strictly increase")]
    TimeNotIncreasing { line: u64, t: f64, previous: f64 },
    #[error("rates CSV: needs at least two data rows, got {0}")]
    TooShort(usize),
}

/// A validated, interpolated body-rate table.
#[derive(Debug, Clone, PartialEq)]
pub struct RateTable {
    /// Times relative to the first row, s.
    t: Vec<f64>,
    /// FRD body rates, rad/s.
    w: Vec<[f64; 3]>,
    /// Time of the first row in the file, s.
    t0: f64,
}

impl RateTable {
    pub fn from_path(path: &Path) -> Result<Self, RatesCsvError> {
        let f = std::fs::File::open(path).map_err(|source| RatesCsvError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_reader(f)
    }

    pub fn from_reader(r: impl Read) -> Result<Self, RatesCsvError> {
        let mut rdr = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_reader(r);
        let headers = rdr
            .headers()
            .map_err(|e| RatesCsvError::Csv {
                line: 1,
                message: e.to_string(),
            })?
            .clone();
        let mut idx = [0usize; 4];
        for (k, name) in COLUMNS.iter().enumerate() {
            idx[k] = headers
                .iter()
                .position(|h| h.eq_ignore_ascii_case(name))
                .ok_or(RatesCsvError::MissingColumn(name))?;
        }
        let (mut t, mut w) = (Vec::new(), Vec::new());
        for rec in rdr.records() {
            let rec = rec.map_err(|e| RatesCsvError::Csv {
                line: e.position().map_or(0, |p| p.line()),
                message: e.to_string(),
            })?;
            let line = rec.position().map_or(0, |p| p.line());
            let mut v = [0.0; 4];
            for k in 0..4 {
                let s = rec.get(idx[k]).unwrap_or("");
                let x: f64 = s.parse().map_err(|_| RatesCsvError::NotANumber {
                    line,
                    column: COLUMNS[k],
                    value: s.to_string(),
                })?;
                if !x.is_finite() {
                    return Err(RatesCsvError::NotFinite {
                        line,
                        column: COLUMNS[k],
                        value: x,
                    });
                }
                v[k] = x;
            }
            if let Some(&prev) = t.last() {
                if v[0] <= prev {
                    return Err(RatesCsvError::TimeNotIncreasing {
                        line,
                        t: v[0],
                        previous: prev,
                    });
                }
            }
            t.push(v[0]);
            w.push([v[1], v[2], v[3]]);
        }
        if t.len() < 2 {
            return Err(RatesCsvError::TooShort(t.len()));
        }
        let t0 = t[0];
        Ok(Self {
            t: t.into_iter().map(|x| x - t0).collect(),
            w,
            t0,
        })
    }

    /// Span of the table, s.
    pub fn duration(&self) -> f64 {
        *self.t.last().unwrap_or(&0.0)
    }
    /// Time of the first row in the file, s.
    pub fn first_time(&self) -> f64 {
        self.t0
    }
    pub fn len(&self) -> usize {
        self.t.len()
    }
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
}

impl RateSource for RateTable {
    fn at(&self, t: f64) -> BodyRates {
        let n = self.t.len();
        let v = |w: [f64; 3]| Vector3::new(w[0], w[1], w[2]);
        if t <= self.t[0] {
            return BodyRates::constant(v(self.w[0]));
        }
        if t >= self.t[n - 1] {
            return BodyRates::constant(v(self.w[n - 1]));
        }
        let j = self.t.partition_point(|&x| x <= t).clamp(1, n - 1);
        let (ta, tb) = (self.t[j - 1], self.t[j]);
        let (a, b) = (v(self.w[j - 1]), v(self.w[j]));
        let slope = (b - a) / (tb - ta);
        BodyRates {
            w: a + slope * (t - ta),
            w_dot: slope,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<RateTable, RatesCsvError> {
        RateTable::from_reader(s.as_bytes())
    }

    #[test]
    fn reads_and_interpolates() {
        let tab = parse("t,roll,pitch,yaw\n0.1,0,0,0\n0.2,1,-2,4\n").unwrap();
        assert_eq!(tab.len(), 2);
        assert!((tab.duration() - 0.1).abs() < 1e-15);
        let b = tab.at(0.05);
        assert!((b.w - Vector3::new(0.5, -1.0, 2.0)).norm() < 1e-12);
        assert!((b.w_dot - Vector3::new(10.0, -20.0, 40.0)).norm() < 1e-9);
    }

    #[test]
    fn each_defect_is_named() {
        let e = parse("t,roll,yaw\n0,0,0\n1,0,0\n").unwrap_err();
        assert!(e.to_string().contains("missing column 'pitch'"), "{e}");
        let e = parse("t,roll,pitch,yaw\n0,0,0,0\n1,0,NaN,0\n").unwrap_err();
        assert!(
            e.to_string().contains("line 3") && e.to_string().contains("'pitch'"),
            "{e}"
        );
        assert!(e.to_string().contains("not finite"), "{e}");
        let e = parse("t,roll,pitch,yaw\n0,0,0,0\n0.2,0,0,0\n0.1,0,0,0\n").unwrap_err();
        assert!(e.to_string().contains("time goes backwards"), "{e}");
        assert!(e.to_string().contains("line 4"), "{e}");
        let e = parse("t,roll,pitch,yaw\n0,0,abc,0\n1,0,0,0\n").unwrap_err();
        assert!(e.to_string().contains("'abc' is not a number"), "{e}");
        let e = parse("t,roll,pitch,yaw\n0,0,0,0\n").unwrap_err();
        assert!(e.to_string().contains("at least two"), "{e}");
    }
}
