//! CSV files of a report: a header line, then one line per row (RFC 4180
//! quoting by the `csv` crate, `\n` line ends).

use std::path::PathBuf;

use super::{Report, ReportError};

impl Report {
    /// Writes a CSV of numbers. Each number is written with the shortest
    /// text that reads back as the same `f64`; NaN as `NaN`, infinities as
    /// `inf`/`-inf` (what pandas and numpy read).
    pub fn csv(
        &self,
        name: &str,
        header: &[&str],
        rows: &[Vec<f64>],
    ) -> Result<PathBuf, ReportError> {
        let rows: Vec<Vec<String>> = rows
            .iter()
            .map(|row| row.iter().map(|&v| format_number(v)).collect())
            .collect();
        self.csv_text(name, header, &rows)
    }

    /// Writes a CSV of text cells (quoted when they hold a comma, a quote or
    /// a line break). Every row must have as many cells as the header.
    pub fn csv_text(
        &self,
        name: &str,
        header: &[&str],
        rows: &[Vec<String>],
    ) -> Result<PathBuf, ReportError> {
        let text = csv_string(name, header, rows)?;
        self.write_file(name, &text)
    }
}

/// The CSV text of `header` and `rows` (the `csv` crate's RFC 4180
/// quoting); `name` is for the error message.
fn csv_string(name: &str, header: &[&str], rows: &[Vec<String>]) -> Result<Vec<u8>, ReportError> {
    let io = |e: csv::Error| ReportError::Io {
        path: name.into(),
        source: std::io::Error::other(e),
    };
    let mut out = csv::WriterBuilder::new()
        .terminator(csv::Terminator::Any(b'\n'))
        .from_writer(Vec::new());
    out.write_record(header).map_err(io)?;
    for (i, row) in rows.iter().enumerate() {
        if row.len() != header.len() {
            return Err(ReportError::RowWidth {
                file: name.to_string(),
                row: i + 1,
                got: row.len(),
                want: header.len(),
            });
        }
        out.write_record(row).map_err(io)?;
    }
    out.into_inner().map_err(|e| ReportError::Io {
        path: name.into(),
        source: std::io::Error::other(e.to_string()),
    })
}

/// The shortest round-trip text of `v` (Rust's `Display` for `f64`).
pub(crate) fn format_number(v: f64) -> String {
    if v.is_nan() {
        "NaN".to_string()
    } else {
        // Display gives "inf" / "-inf" for infinities.
        format!("{v}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let report = Report::create(&dir.path().join("a/b")).unwrap();
        let rows = vec![
            vec![0.1 + 0.2, -1.0e-12, 12345.678901234567],
            vec![f64::NAN, f64::INFINITY, 3.0],
        ];
        let path = report
            .csv("errors.csv", &["x (mm)", "y", "err, mm"], &rows)
            .unwrap();
        assert_eq!(path, dir.path().join("a/b/errors.csv"));
        let text = std::fs::read_to_string(&path).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("x (mm),y,\"err, mm\""));
        for row in &rows {
            let back: Vec<f64> = lines
                .next()
                .unwrap()
                .split(',')
                .map(|c| c.parse().unwrap())
                .collect();
            for (a, b) in row.iter().zip(&back) {
                assert!(a == b || (a.is_nan() && b.is_nan()), "{a} vs {b}");
            }
        }
        assert_eq!(lines.next(), None);
    }

    #[test]
    fn text_cells_are_quoted() {
        let dir = tempfile::tempdir().unwrap();
        let report = Report::create(dir.path()).unwrap();
        let rows = vec![vec!["plain".to_string(), "say \"hi\", twice".to_string()]];
        let path = report.csv_text("t.csv", &["name", "note"], &rows).unwrap();
        assert_eq!(
            std::fs::read_to_string(path).unwrap(),
            "name,note\nplain,\"say \"\"hi\"\", twice\"\n"
        );
    }

    #[test]
    fn bad_rows_and_names_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let report = Report::create(dir.path()).unwrap();
        let err = report.csv("e.csv", &["a", "b"], &[vec![1.0]]).unwrap_err();
        assert!(matches!(
            err,
            ReportError::RowWidth {
                row: 1,
                got: 1,
                want: 2,
                ..
            }
        ));
        for name in ["", "..", "../x.csv", "a/b.csv"] {
            let err = report.csv(name, &["a"], &[]).unwrap_err();
            assert!(matches!(err, ReportError::FileName(_)), "{name}");
        }
        // an empty table is a header only
        let path = report.csv("empty.csv", &["a", "b"], &[]).unwrap();
        assert_eq!(std::fs::read_to_string(path).unwrap(), "a,b\n");
    }
}
