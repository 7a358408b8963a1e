//! Path files: a list of move targets, read whole before anything moves
//! (`paulctl path`, a lab's own tool, the shipped `deploy/paths/` checked
//! against their shapes). CSV (`x,y,z` or `x,y,z,yaw,pitch,roll` per
//! record, mm and degrees; `#` starts a comment; a first record of names is
//! a header; read by the `csv` crate, so quoting and `\r\n` are CSV's) or JSON
//! (a list of `{"position_mm":[..],"euler_zyx_deg"?:[..]}` or of `[x,y,z]`).

use std::path::Path;

use crate::msg::MoveTarget;

/// Why a path file was not read: the line and what is wrong with it.
#[derive(Debug, thiserror::Error)]
pub enum TargetsError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}, line {line}: {detail}")]
    Line {
        path: String,
        line: usize,
        detail: String,
    },
    #[error("{path}: no targets in the file")]
    Empty { path: String },
}

/// Reads a path file (JSON when it starts with `[`, CSV otherwise).
pub fn read(path: &Path) -> Result<Vec<MoveTarget>, TargetsError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| TargetsError::Io {
        path: shown.clone(),
        source,
    })?;
    let targets = parse(&text).map_err(|(line, detail)| TargetsError::Line {
        path: shown.clone(),
        line,
        detail,
    })?;
    if targets.is_empty() {
        return Err(TargetsError::Empty { path: shown });
    }
    Ok(targets)
}

/// Parses a path file's text; an error is `(line, detail)`, lines from 1.
pub fn parse(text: &str) -> Result<Vec<MoveTarget>, (usize, String)> {
    if text.trim_start().starts_with('[') {
        parse_json(text)
    } else {
        parse_csv(text)
    }
}

#[derive(serde::Deserialize)]
#[serde(untagged)]
enum JsonTarget {
    Full(MoveTarget),
    Point([f64; 3]),
}

fn parse_json(text: &str) -> Result<Vec<MoveTarget>, (usize, String)> {
    let list: Vec<serde_json::Value> = serde_json::from_str(text)
        .map_err(|e| (e.line(), format!("{e}: expected a JSON list of targets")))?;
    list.into_iter()
        .enumerate()
        .map(|(i, v)| {
            let shown = v.to_string();
            match serde_json::from_value::<JsonTarget>(v) {
                Ok(JsonTarget::Full(t)) => Ok(t),
                Ok(JsonTarget::Point(p)) => Ok(MoveTarget {
                    position_mm: p,
                    euler_zyx_deg: None,
                }),
                Err(_) => Err((
                    line_of_entry(text, i),
                    format!(
                        "entry {} `{shown}`: expected [x,y,z] or \
                         {{\"position_mm\":[x,y,z],\"euler_zyx_deg\":[z,y,x]}}",
                        i + 1
                    ),
                )),
            }
        })
        .collect()
}

/// The line where entry `i` of the top-level JSON list starts (1-based).
fn line_of_entry(text: &str, i: usize) -> usize {
    let (mut depth, mut entry, mut line, mut in_string, mut escaped) =
        (0i32, 0usize, 1usize, false, false);
    for c in text.chars() {
        if c == '\n' {
            line += 1;
        }
        if in_string {
            match (escaped, c) {
                (true, _) => escaped = false,
                (false, '\\') => escaped = true,
                (false, '"') => in_string = false,
                _ => {}
            }
            continue;
        }
        match c {
            '[' | '{' => {
                depth += 1;
                if depth == 2 && entry == i {
                    return line;
                }
            }
            ']' | '}' => depth -= 1,
            ',' if depth == 1 => entry += 1,
            '"' => in_string = true,
            // A bare value (a number, `null`) as the entry.
            c if depth == 1 && !c.is_whitespace() && entry == i => return line,
            _ => {}
        }
    }
    line
}

fn parse_csv(text: &str) -> Result<Vec<MoveTarget>, (usize, String)> {
    // A `#` comment may end any line; CSV itself knows only whole-line ones.
    let uncommented: String = text
        .lines()
        .map(|l| l.split('#').next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join("\n");
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(uncommented.as_bytes());
    let mut out = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| {
            let line = e.position().map_or(0, |p| p.line() as usize);
            (line, format!("not CSV: {e}"))
        })?;
        let line = record.position().map_or(0, |p| p.line() as usize);
        if record.iter().all(str::is_empty) {
            continue;
        }
        let shown = record.iter().collect::<Vec<_>>().join(",");
        let numbers = match record
            .iter()
            .map(str::parse::<f64>)
            .collect::<Result<Vec<_>, _>>()
        {
            Ok(n) => n,
            // A first record of names is a header.
            Err(_) if out.is_empty() && record.iter().all(|f| f.parse::<f64>().is_err()) => {
                continue
            }
            Err(_) => {
                return Err((
                    line,
                    format!("`{shown}`: expected numbers x,y,z[,yaw,pitch,roll] (mm, degrees)"),
                ))
            }
        };
        if let Some(bad) = numbers.iter().position(|v| !v.is_finite()) {
            return Err((line, format!("value {} is not a finite number", bad + 1)));
        }
        let target = match numbers.as_slice() {
            [x, y, z] => MoveTarget {
                position_mm: [*x, *y, *z],
                euler_zyx_deg: None,
            },
            [x, y, z, a, b, c] => MoveTarget {
                position_mm: [*x, *y, *z],
                euler_zyx_deg: Some([*a, *b, *c]),
            },
            other => {
                return Err((
                    line,
                    format!(
                        "{} values: expected 3 (x,y,z) or 6 (x,y,z,yaw,pitch,roll)",
                        other.len()
                    ),
                ))
            }
        };
        out.push(target);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_with_header_comments_and_orientations() {
        let t = parse("x,y,z\n# a comment\n10, 0, -370\n\n0,5,-372, 0,0,0 # level\n").unwrap();
        assert_eq!(t.len(), 2);
        assert_eq!(t[0].position_mm, [10.0, 0.0, -370.0]);
        assert_eq!(t[0].euler_zyx_deg, None);
        assert_eq!(t[1].euler_zyx_deg, Some([0.0, 0.0, 0.0]));
    }

    #[test]
    fn windows_line_ends_and_quoted_fields_are_csv() {
        let t = parse("x,y,z\r\n10,0,-370\r\n\"1\",2,-375\r\n").unwrap();
        assert_eq!(t.len(), 2);
        assert_eq!(t[1].position_mm, [1.0, 2.0, -375.0]);
    }

    #[test]
    fn a_malformed_line_is_named() {
        let (line, detail) = parse("10,0,-370\n10,0\n").unwrap_err();
        assert_eq!(line, 2);
        assert!(detail.contains("2 values"), "{detail}");
        let (line, detail) = parse("10,0,-370\n1,two,3\n").unwrap_err();
        assert_eq!(line, 2);
        assert!(detail.contains("1,two,3"), "{detail}");
        let (line, _) = parse("1,2,3\nx,y,z\n").unwrap_err();
        assert_eq!(line, 2, "names after the first target are not a header");
    }

    #[test]
    fn json_of_points_and_of_targets() {
        let t =
            parse(r#"[[1,2,-370], {"position_mm":[0,0,-380],"euler_zyx_deg":[0,0,0]}]"#).unwrap();
        assert_eq!(t.len(), 2);
        assert_eq!(t[1].euler_zyx_deg, Some([0.0; 3]));
        let (line, detail) = parse("[\n[1,2,-370],\n[1,2]\n]").unwrap_err();
        assert_eq!(line, 3);
        assert!(detail.starts_with("entry 2 `[1,2]`"), "{detail}");
    }

    #[test]
    fn an_empty_file_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("empty.csv");
        std::fs::write(&p, "# nothing\n").unwrap();
        assert!(matches!(read(&p), Err(TargetsError::Empty { .. })));
    }
}
