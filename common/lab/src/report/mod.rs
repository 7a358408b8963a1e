//! Experiment reports: a folder of PNG plots in the style of the paper's
//! figures, the raw numbers as CSV, and `report.md` with our figures beside
//! the paper's.
//!
//! A [`Report`] is a folder. Its methods write one file each and return the
//! file's path:
//! - CSV: [`Report::csv`] (numbers) and [`Report::csv_text`] (any text);
//! - `report.md`: [`Report::markdown`] from a [`Markdown`] builder;
//! - PNG figures (white background, axis labels with units, grid, legend,
//!   title): [`Report::histogram`], [`Report::box_plot`], [`Report::lines`],
//!   [`Report::sweep`], [`Report::scatter_views`], [`Report::targets_reached`].
//!
//! Plots skip non-finite values; a plot without any data says "no data".
//! The text is drawn with DejaVu Sans, read at run time from
//! [`FONT_PATH`] (Debian package `fonts-dejavu-core`).

mod csv;
mod markdown;
mod plot;
pub mod stats;
mod style;
#[cfg(test)]
mod tests;
mod views;

use std::path::{Path, PathBuf};

pub use markdown::Markdown;

/// The font of every plot's text.
pub const FONT_PATH: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

/// What can go wrong while writing a report.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("plot {}: {message}", path.display())]
    Plot { path: PathBuf, message: String },
    #[error("{}: cannot encode JSON: {message}", path.display())]
    Json { path: PathBuf, message: String },
    #[error(
        "cannot read the plot font {path}: {message} \
         (install the Debian package fonts-dejavu-core)"
    )]
    Font { path: String, message: String },
    #[error("invalid report file name {0:?}: want a plain file name such as \"errors.csv\"")]
    FileName(String),
    #[error("{file}: row {row} has {got} columns, the header has {want}")]
    RowWidth {
        file: String,
        row: usize,
        got: usize,
        want: usize,
    },
}

impl ReportError {
    fn io(path: &Path, source: std::io::Error) -> Self {
        ReportError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// One labelled line of points `(x, y)`, for [`Report::lines`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

impl Series {
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Series {
            label: label.into(),
            points,
        }
    }
}

/// A report folder.
#[derive(Debug, Clone)]
pub struct Report {
    dir: PathBuf,
}

impl Report {
    /// Creates the folder (and its parents) if missing.
    pub fn create(dir: &Path) -> Result<Report, ReportError> {
        std::fs::create_dir_all(dir).map_err(|e| ReportError::io(dir, e))?;
        Ok(Report {
            dir: dir.to_path_buf(),
        })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Writes `report.md`.
    pub fn markdown(&self, md: &Markdown) -> Result<PathBuf, ReportError> {
        self.write_file("report.md", md.to_string().as_bytes())
    }

    /// Writes `value` as pretty JSON (the raw results, for a program to read).
    pub fn json(&self, name: &str, value: &impl serde::Serialize) -> Result<PathBuf, ReportError> {
        let text = serde_json::to_string_pretty(value).map_err(|e| ReportError::Json {
            path: self.dir.join(name),
            message: e.to_string(),
        })?;
        self.write_file(name, text.as_bytes())
    }

    /// The path of `name` in the folder; `name` must be a plain file name.
    fn path_of(&self, name: &str) -> Result<PathBuf, ReportError> {
        let plain = !name.is_empty()
            && name != "."
            && name != ".."
            && !name.contains(['/', '\\'])
            && Path::new(name).file_name().is_some();
        if !plain {
            return Err(ReportError::FileName(name.to_string()));
        }
        Ok(self.dir.join(name))
    }

    fn write_file(&self, name: &str, bytes: &[u8]) -> Result<PathBuf, ReportError> {
        let path = self.path_of(name)?;
        std::fs::write(&path, bytes).map_err(|e| ReportError::io(&path, e))?;
        Ok(path)
    }
}
