//! The part of OpenCV's YAML (`cv::FileStorage`) the calibration file uses:
//! reading any text OpenCV or a person writes (through `serde_yaml`, after
//! OpenCV's `%YAML:1.0` first line, which plain YAML does not know), and
//! writing the layout `FileStorage` itself writes (`!!opencv-matrix` maps
//! with `rows`, `cols`, `dt` and `data`).

use serde_yaml::Value;

/// A parsed file.
pub struct Document(Value);

/// One node of a parsed file.
#[derive(Debug, Clone, Copy)]
pub struct Node<'a>(&'a Value);

/// An `!!opencv-matrix`, row-major.
pub struct Matrix {
    pub rows: usize,
    pub cols: usize,
    pub data: Vec<f64>,
}

impl Document {
    /// A file's text; the error is the parser's own words.
    pub fn parse(text: &str) -> Result<Document, String> {
        let body = match text.strip_prefix("%YAML:") {
            Some(rest) => rest.split_once('\n').map_or("", |(_, body)| body),
            None => text,
        };
        let value: Value = serde_yaml::from_str(body).map_err(|e| e.to_string())?;
        match untagged(&value) {
            Value::Mapping(_) => Ok(Document(value)),
            _ => Err("expected a map of fields (`rig`, `cameras`) at the top".into()),
        }
    }

    pub fn root(&self) -> Node<'_> {
        Node(&self.0)
    }
}

impl<'a> Node<'a> {
    /// The field `key` of a map.
    pub fn get(self, key: &str) -> Option<Node<'a>> {
        match untagged(self.0) {
            Value::Mapping(m) => m.get(key).filter(|v| !v.is_null()).map(Node),
            _ => None,
        }
    }

    pub fn as_seq(self) -> Option<Vec<Node<'a>>> {
        match untagged(self.0) {
            Value::Sequence(s) => Some(s.iter().map(Node).collect()),
            _ => None,
        }
    }

    pub fn as_str(self) -> Option<&'a str> {
        untagged(self.0).as_str()
    }

    pub fn as_f64(self) -> Option<f64> {
        untagged(self.0).as_f64()
    }

    /// The node as an `!!opencv-matrix` (the tag itself is not required).
    pub fn as_matrix(self) -> Result<Matrix, String> {
        let dim = |key: &str| {
            self.get(key)
                .and_then(|n| untagged(n.0).as_u64())
                .map(|d| d as usize)
                .ok_or_else(|| format!("`{key}` is missing or not a whole number"))
        };
        let (rows, cols) = (dim("rows")?, dim("cols")?);
        let data = self
            .get("data")
            .and_then(Node::as_seq)
            .ok_or("`data` is missing or not a list")?
            .iter()
            .map(|n| n.as_f64())
            .collect::<Option<Vec<f64>>>()
            .ok_or("`data` holds something other than numbers")?;
        if data.len() != rows * cols {
            return Err(format!(
                "{rows}x{cols} needs {} entries in `data`, found {}",
                rows * cols,
                data.len()
            ));
        }
        Ok(Matrix { rows, cols, data })
    }
}

/// The value under any tag (`!!opencv-matrix`).
fn untagged(v: &Value) -> &Value {
    match v {
        Value::Tagged(t) => untagged(&t.value),
        other => other,
    }
}

/// Writes OpenCV's layout, field by field.
pub struct Emitter {
    out: String,
    indent: usize,
    seq_start: Option<(usize, String)>,
    items: usize,
}

impl Emitter {
    pub fn new() -> Self {
        Emitter {
            out: "%YAML:1.0\n---\n".to_string(),
            indent: 0,
            seq_start: None,
            items: 0,
        }
    }

    fn line(&mut self, text: &str) {
        self.out.push_str(&" ".repeat(self.indent));
        self.out.push_str(text);
        self.out.push('\n');
    }

    pub fn string(&mut self, key: &str, value: &str) {
        // A JSON string is a YAML double-quoted scalar, escapes and all.
        let quoted = serde_json::to_string(value).unwrap_or_else(|_| "\"\"".into());
        self.line(&format!("{key}: {quoted}"));
    }

    pub fn int(&mut self, key: &str, value: u32) {
        self.line(&format!("{key}: {value}"));
    }

    pub fn real(&mut self, key: &str, value: f64) {
        self.line(&format!("{key}: {}", real(value)));
    }

    pub fn matrix<'a>(
        &mut self,
        key: &str,
        rows: usize,
        cols: usize,
        data: impl IntoIterator<Item = &'a f64>,
    ) {
        let data: Vec<String> = data.into_iter().map(|v| real(*v)).collect();
        self.line(&format!("{key}: !!opencv-matrix"));
        self.indent += 3;
        self.line(&format!("rows: {rows}"));
        self.line(&format!("cols: {cols}"));
        self.line("dt: d");
        self.line(&format!("data: [ {} ]", data.join(", ")));
        self.indent -= 3;
    }

    /// A sequence of maps under `key`: [`Self::start_item`] … [`Self::end_item`]
    /// for each, then [`Self::finish`].
    pub fn start_seq(&mut self, key: &str) {
        self.seq_start = Some((self.out.len(), key.to_string()));
        self.line(&format!("{key}:"));
        self.indent += 3;
    }

    pub fn start_item(&mut self) {
        self.line("-");
        self.indent += 3;
        self.items += 1;
    }

    pub fn end_item(&mut self) {
        self.indent -= 3;
    }

    pub fn finish(mut self) -> String {
        if let (Some((at, key)), 0) = (self.seq_start.take(), self.items) {
            self.out.truncate(at);
            self.out.push_str(&format!("{key}: []\n"));
        }
        self.out
    }
}

/// A number as YAML and OpenCV both read it back exactly: Rust's shortest
/// round-trip form, with a `.` before any exponent (`1.0e-5`, not `1e-5`).
fn real(v: f64) -> String {
    let s = format!("{v:?}");
    match s.split_once('e') {
        Some((m, e)) if !m.contains('.') => format!("{m}.0e{e}"),
        _ => s,
    }
}
