//! The `report.md` builder.

use std::fmt;

/// A markdown document built block by block; `to_string()` gives the text.
///
/// ```
/// use paul_lab::report::Markdown;
/// let mut md = Markdown::new();
/// md.heading(1, "Errors")
///     .paragraph("Position error of the forward model.")
///     .table(&["model", "mean (mm)"], &[vec!["gp".into(), "3.2".into()]])
///     .image("error histogram", "errors.png");
/// assert!(md.to_string().starts_with("# Errors\n"));
/// ```
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Markdown {
    blocks: Vec<String>,
}

impl Markdown {
    pub fn new() -> Self {
        Self::default()
    }

    /// `#`..`######` heading; `level` is clamped to 1..=6.
    pub fn heading(&mut self, level: u8, text: &str) -> &mut Self {
        let hashes = "#".repeat(level.clamp(1, 6) as usize);
        self.push(format!("{hashes} {}", one_line(text)))
    }

    pub fn paragraph(&mut self, text: &str) -> &mut Self {
        self.push(text.trim_end().to_string())
    }

    /// A GitHub pipe table. Rows shorter than the header get empty cells;
    /// `|` in cells is escaped and line breaks become spaces.
    pub fn table(&mut self, header: &[&str], rows: &[Vec<String>]) -> &mut Self {
        let width = header
            .len()
            .max(rows.iter().map(Vec::len).max().unwrap_or(0));
        if width == 0 {
            return self;
        }
        let line = |cells: Vec<&str>| {
            let cells: Vec<String> = (0..width)
                .map(|i| cell(cells.get(i).copied().unwrap_or("")))
                .collect();
            format!("| {} |", cells.join(" | "))
        };
        let mut lines = vec![line(header.to_vec()), format!("|{}", "---|".repeat(width))];
        lines.extend(
            rows.iter()
                .map(|r| line(r.iter().map(String::as_str).collect())),
        );
        self.push(lines.join("\n"))
    }

    /// A relative link to an image in the report folder.
    pub fn image(&mut self, alt: &str, file_name: &str) -> &mut Self {
        let alt = one_line(alt).replace(['[', ']'], "");
        let target = if file_name.contains([' ', '(', ')']) {
            format!("<{file_name}>")
        } else {
            file_name.to_string()
        };
        self.push(format!("![{alt}]({target})"))
    }

    fn push(&mut self, block: String) -> &mut Self {
        self.blocks.push(block);
        self
    }
}

impl fmt::Display for Markdown {
    /// Blocks separated by blank lines, ending with a line break.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, block) in self.blocks.iter().enumerate() {
            if i > 0 {
                f.write_str("\n")?;
            }
            writeln!(f, "{block}")?;
        }
        Ok(())
    }
}

fn one_line(text: &str) -> String {
    text.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn cell(text: &str) -> String {
    one_line(text).replace('|', "\\|")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::Report;

    #[test]
    fn document_text() {
        let mut md = Markdown::new();
        md.heading(0, "Report")
            .heading(2, "Forward\nmodel")
            .paragraph("Mean error 3.2 mm.")
            .table(
                &["model", "mean (mm)", "note"],
                &[
                    vec!["gp".into(), "3.2".into(), "a|b".into()],
                    vec!["paper".into()],
                ],
            )
            .image("error [histogram]", "errors.png")
            .image("with space", "my plot.png");
        let want = "# Report\n\n## Forward model\n\nMean error 3.2 mm.\n\n\
                    | model | mean (mm) | note |\n|---|---|---|\n\
                    | gp | 3.2 | a\\|b |\n| paper |  |  |\n\n\
                    ![error histogram](errors.png)\n\n![with space](<my plot.png>)\n";
        assert_eq!(md.to_string(), want);
        assert_eq!(Markdown::new().to_string(), "");
        assert_eq!(Markdown::new().table(&[], &[]).to_string(), "");
    }

    #[test]
    fn written_as_report_md() {
        let dir = tempfile::tempdir().unwrap();
        let report = Report::create(dir.path()).unwrap();
        let mut md = Markdown::new();
        md.heading(1, "Payload").image("box plot", "payload.png");
        let path = report.markdown(&md).unwrap();
        assert_eq!(path, dir.path().join("report.md"));
        assert_eq!(std::fs::read_to_string(path).unwrap(), md.to_string());
    }
}
