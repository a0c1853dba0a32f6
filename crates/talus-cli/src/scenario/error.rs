//! Located errors: a problem in a scenario file with its file, line, column and field.
//!
//! Serde with `deny_unknown_fields` catches misspelt keys, wrong types and missing fields
//! (toml's errors carry the byte span); every later check names a dotted field path, which
//! `toml_edit`'s spans turn into a line and column.

use std::fmt;

use talus::TalusError;

/// An error in a scenario file, located at a line where possible.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioError {
    /// The file.
    pub file: String,
    /// 1-based line and column, when known.
    pub location: Option<(usize, usize)>,
    /// Dotted path of the field, e.g. `material[0].poisson`, when known.
    pub field: Option<String>,
    /// What is wrong.
    pub message: String,
    /// The source line, for display.
    pub source_line: Option<String>,
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some((l, c)) = self.location {
            write!(f, ":{l}:{c}")?;
        }
        write!(f, ": ")?;
        if let Some(field) = &self.field {
            write!(f, "field `{field}`: ")?;
        }
        write!(f, "{}", self.message)?;
        if let (Some(src), Some((l, c))) = (&self.source_line, self.location) {
            write!(f, "\n  {l:>4} | {src}\n       | {}^", " ".repeat(c.saturating_sub(1)))?;
        }
        Ok(())
    }
}

impl std::error::Error for ScenarioError {}

/// 1-based line and column of byte offset `at` in `text`.
pub(super) fn line_col(text: &str, at: usize) -> (usize, usize) {
    let at = at.min(text.len());
    let before = &text[..at];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map_or(at, |nl| at - nl - 1) + 1;
    (line, col)
}

/// Byte offset of the key `name` written as `name =` in the table that starts at `span` of
/// `text` (up to the next table header).
pub(super) fn find_key(text: &str, span: std::ops::Range<usize>, name: &str) -> Option<usize> {
    let end = span.end.min(text.len());
    let stop = text[end..].find("\n[").map_or(text.len(), |i| end + i);
    let region = text.get(span.start..stop)?;
    let mut from = 0;
    while let Some(i) = region[from..].find(name) {
        let k = from + i;
        let before_ok = k == 0 || !region.as_bytes()[k - 1].is_ascii_alphanumeric() && region.as_bytes()[k - 1] != b'_';
        let after = region[k + name.len()..].trim_start();
        if before_ok && after.starts_with('=') {
            return Some(span.start + k);
        }
        from = k + name.len();
    }
    None
}

pub(super) fn source_line(text: &str, line: usize) -> Option<String> {
    text.lines().nth(line - 1).map(str::to_string)
}

/// Finds the span of a dotted path such as `insert[1].radius.min` in the document: the
/// deepest key that exists along the path.
fn find_span(text: &str, path: &str) -> Option<std::ops::Range<usize>> {
    use toml_edit::{Item, Value};
    let doc = toml_edit::Document::parse(text).ok()?;
    let mut table_like: Option<&dyn toml_edit::TableLike> = doc.as_item().as_table_like();
    let mut best = None;
    for part in path.split('.') {
        let (key, index) = match part.find('[') {
            Some(b) => (&part[..b], part[b + 1..part.len().saturating_sub(1)].parse::<usize>().ok()),
            None => (part, None),
        };
        let Some((k, item)) = table_like.and_then(|t| t.get_key_value(key)) else {
            return best;
        };
        best = k.span().or(best);
        table_like = match (index, item) {
            (Some(i), Item::ArrayOfTables(a)) => match a.get(i) {
                Some(t) => {
                    best = t.span().or(best);
                    Some(t as &dyn toml_edit::TableLike)
                }
                None => return best,
            },
            (Some(i), Item::Value(Value::Array(a))) => {
                a.get(i).and_then(|v| v.as_inline_table()).map(|t| t as &dyn toml_edit::TableLike)
            }
            (_, item) => item.as_table_like(),
        };
    }
    best
}

/// Context for turning problems into located errors.
pub struct Source<'a> {
    /// File name as shown to the user.
    pub file: &'a str,
    /// Its text.
    pub text: &'a str,
}

impl Source<'_> {
    /// An error at the field `path`.
    pub fn error(&self, path: &str, message: impl Into<String>) -> ScenarioError {
        let location = find_span(self.text, path).map(|s| line_col(self.text, s.start));
        ScenarioError {
            file: self.file.to_string(),
            location,
            field: Some(path.to_string()),
            message: message.into(),
            source_line: location.and_then(|(l, _)| source_line(self.text, l)),
        }
    }

    /// Turns an engine error about the object at `prefix` into a located error.
    pub fn engine(&self, prefix: &str, e: TalusError) -> ScenarioError {
        match e {
            TalusError::InvalidParameter { field, value, problem, .. } => {
                self.error(&format!("{prefix}.{field}"), format!("{value} is invalid: {problem}"))
            }
            other => self.error(prefix, other.to_string()),
        }
    }
}
