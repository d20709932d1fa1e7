//! Locating fields in the scenario text: turning a field path (`controller.kd[1]`) into a
//! line and column, and a deserializer error into one located [`ScenarioError`].

use super::ScenarioError;
use std::ops::Range;

/// Spanned view of the document, for turning a field path into a line and column.
pub struct Locator<'a> {
    /// the file's name, for messages
    pub file: String,
    /// the file's text
    pub text: &'a str,
}

/// The line and column (both from 1; the column in characters) of byte `offset` of `text`.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

enum Seg<'p> {
    Key(&'p str),
    Index(usize),
}

fn parse_path(path: &str) -> Vec<Seg<'_>> {
    let mut out = Vec::new();
    for part in path.split('.') {
        let (key, rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if !key.is_empty() {
            out.push(Seg::Key(key));
        }
        for idx in rest.split('[').filter(|s| !s.is_empty()) {
            if let Ok(i) = idx.trim_end_matches(']').parse() {
                out.push(Seg::Index(i));
            }
        }
    }
    out
}

impl<'a> Locator<'a> {
    /// Span of the deepest existing node along `path` (the table if the key is missing).
    fn span(&self, path: &str) -> Range<usize> {
        use toml::de::{DeTable, DeValue};
        let Ok(doc) = DeTable::parse(self.text) else { return 0..0 };
        let mut span = 0..0;
        let mut table: Option<&DeTable<'_>> = Some(doc.get_ref());
        let mut value: Option<&DeValue<'_>> = None;
        for seg in parse_path(path) {
            match seg {
                Seg::Key(k) => {
                    let Some(t) = table else { break };
                    let Some((key, v)) = t.iter().find(|(key, _)| key.get_ref() == k) else {
                        break;
                    };
                    span = key.span();
                    if !matches!(v.get_ref(), DeValue::Table(_)) {
                        span = v.span();
                    }
                    value = Some(v.get_ref());
                }
                Seg::Index(i) => {
                    let Some(DeValue::Array(a)) = value else { break };
                    let Some(v) = a.get(i) else { break };
                    span = v.span();
                    value = Some(v.get_ref());
                }
            }
            table = match value {
                Some(DeValue::Table(t)) => Some(t),
                _ => None,
            };
        }
        span
    }

    /// For a syntax error from an unclosed array or inline table: the path of that value, the
    /// offset of its opening bracket and the parser's message (the first error the parser
    /// reports is usually a consequence, far from the bracket).
    fn unclosed(&self) -> Option<(String, usize, String)> {
        use toml::de::{DeTable, DeValue};
        fn walk(v: &DeValue<'_>, path: &str, end: usize, text: &str, best: &mut Option<(String, usize)>) {
            let children: Vec<(String, &toml::Spanned<DeValue<'_>>)> = match v {
                DeValue::Table(t) => t
                    .iter()
                    .map(|(k, val)| {
                        (
                            if path.is_empty() {
                                k.get_ref().to_string()
                            } else {
                                format!("{path}.{}", k.get_ref())
                            },
                            val,
                        )
                    })
                    .collect(),
                DeValue::Array(a) => a.iter().enumerate().map(|(i, val)| (format!("{path}[{i}]"), val)).collect(),
                _ => return,
            };
            for (p, val) in children {
                let s = val.span();
                let open = match val.get_ref() {
                    DeValue::Array(_) => Some('['),
                    DeValue::Table(_) => Some('{'),
                    _ => None,
                };
                let opens = open.is_some_and(|c| text.get(s.start..).is_some_and(|t| t.starts_with(c)));
                if opens && s.end == end && best.as_ref().is_none_or(|b| s.start < b.1) {
                    *best = Some((p.clone(), s.start));
                }
                walk(val.get_ref(), &p, end, text, best);
            }
        }
        let (doc, errors) = DeTable::parse_recoverable(self.text);
        let e = errors.iter().find(|e| e.message().starts_with("unclosed"))?;
        let end = e.span()?.end;
        let mut best = None;
        walk(&DeValue::Table(doc.into_inner()), "", end, self.text, &mut best);
        best.map(|(p, start)| (p, start, e.message().trim().replace('\n', " ")))
    }

    /// Span of the last key of `path` if the whole path exists, and the array length of its
    /// value (0 if not an array).
    fn key_span(&self, path: &str) -> Option<(Range<usize>, usize)> {
        use toml::de::{DeTable, DeValue};
        let (doc, _) = DeTable::parse_recoverable(self.text);
        let mut key_span = None;
        let root = DeValue::Table(doc.into_inner());
        let mut value = &root;
        for seg in parse_path(path) {
            match (seg, value) {
                (Seg::Key(k), DeValue::Table(t)) => {
                    let (key, v) = t.iter().find(|(key, _)| key.get_ref() == k)?;
                    key_span = Some(key.span());
                    value = v.get_ref();
                }
                (Seg::Index(i), DeValue::Array(a)) => {
                    key_span = None;
                    value = a.get(i)?.get_ref();
                }
                _ => return None,
            }
        }
        let len = if let DeValue::Array(a) = value { a.len() } else { 0 };
        key_span.map(|s| (s, len))
    }

    /// An error at field `path` (dotted, e.g. `failure[0].start`), located at the deepest part
    /// of the path the text has.
    pub fn error(&self, path: &str, message: impl Into<String>) -> ScenarioError {
        let (line, column) = line_col(self.text, self.span(path).start);
        ScenarioError {
            file: self.file.clone(),
            line,
            column,
            field: path.to_string(),
            message: message.into(),
        }
    }

    /// The dotted path of the innermost key whose key or value contains `offset` (or whose
    /// table header does), "" if none.
    ///
    /// Standard tables (`[controller]`) and arrays of tables (`[[failure]]`) are spanned by
    /// their header only, so they are searched whatever their span; the text is parsed with
    /// recovery so that a syntax error still finds the key around it.
    fn path_at(&self, offset: usize) -> String {
        use toml::de::{DeTable, DeValue};
        fn contains(s: &Range<usize>, offset: usize) -> bool {
            s.start <= offset && offset < s.end.max(s.start + 1)
        }
        fn walk(v: &DeValue<'_>, offset: usize, path: &str) -> Option<String> {
            match v {
                DeValue::Table(t) => {
                    for (k, val) in t.iter() {
                        let p = if path.is_empty() {
                            k.get_ref().to_string()
                        } else {
                            format!("{path}.{}", k.get_ref())
                        };
                        if contains(&k.span(), offset) {
                            return Some(p);
                        }
                        let container = matches!(val.get_ref(), DeValue::Table(_) | DeValue::Array(_));
                        if container || contains(&val.span(), offset) {
                            if let Some(deeper) = walk(val.get_ref(), offset, &p) {
                                return Some(deeper);
                            }
                        }
                        if contains(&val.span(), offset) {
                            return Some(p);
                        }
                    }
                    None
                }
                DeValue::Array(a) => {
                    for (i, val) in a.iter().enumerate() {
                        let p = format!("{path}[{i}]");
                        if matches!(val.get_ref(), DeValue::Table(_)) || contains(&val.span(), offset) {
                            if let Some(deeper) = walk(val.get_ref(), offset, &p) {
                                return Some(deeper);
                            }
                        }
                        if contains(&val.span(), offset) {
                            return Some(p);
                        }
                    }
                    None
                }
                _ => None,
            }
        }
        let (doc, _) = DeTable::parse_recoverable(self.text);
        walk(&DeValue::Table(doc.get_ref().clone()), offset, "").unwrap_or_default()
    }
}

impl Locator<'_> {
    /// Turns a deserializer error into one located error: the field's path, its line and
    /// column, and a message that says what was expected.
    pub fn toml_error(&self, e: &toml::de::Error) -> ScenarioError {
        let text = self.text;
        let span = e.span().unwrap_or(0..0);
        let (mut line, mut column) = line_col(text, span.start);
        // an empty span is the document itself (e.g. a missing top-level table)
        let mut field = if span.is_empty() { String::new() } else { self.path_at(span.start) };
        let mut message = e.message().trim().replace('\n', " ");
        if message == "duplicate key" {
            if let Some(key) = text.get(span.clone()) {
                message = format!("duplicate key `{key}`; expected each key once per table");
            }
        }
        // a syntax error from an unclosed bracket: point at the bracket
        if toml::de::DeTable::parse(text).is_err() {
            if let Some((path, start, msg)) = self.unclosed() {
                (line, column) = line_col(text, start);
                field = path;
                message = msg;
            }
        }
        // serde's message for an untagged enum names the Rust type: say what is expected
        if let Some(ty) = message.strip_prefix("data did not match any variant of untagged enum ") {
            let expected = match ty {
                "ScalarOrList" => Some("expected a number, or a list of numbers (one per listed pattern)"),
                "BoxSpec" => Some("expected an interval [lower, upper], or a list of intervals (one per basis function)"),
                "RangeSpec" => Some("expected a number, or a range [low, high]"),
                _ => None,
            };
            if let Some(expected) = expected {
                message = expected.to_string();
            }
        }
        // a missing key is located at its table: name the key itself
        if let Some(key) = message.strip_prefix("missing field `").and_then(|m| m.split('`').next()) {
            field = if field.is_empty() {
                key.to_string()
            } else {
                format!("{field}.{key}")
            };
        }
        // an unknown key inside an internally tagged table (`[system]`, `signal = {..}`) is
        // reported at the table: point at the key itself
        if let Some(key) = message.strip_prefix("unknown field `").and_then(|m| m.split('`').next()) {
            let last = field.rsplit('.').next().unwrap_or_default();
            if last != key {
                let candidate = if field.is_empty() {
                    key.to_string()
                } else {
                    format!("{field}.{key}")
                };
                // in an array of such tables (`basis = [{..}]`) the error has the array's span:
                // take the element with that key if only one has it
                let len = self.key_span(&field).map_or(0, |(_, len)| len);
                let mut in_elements = (0..len)
                    .map(|i| format!("{field}[{i}].{key}"))
                    .filter_map(|c| self.key_span(&c).map(|(s, _)| (c, s)));
                let found = match (self.key_span(&candidate), in_elements.next(), in_elements.next()) {
                    (Some((s, _)), _, _) => Some((candidate, s)),
                    (None, Some(only), None) => Some(only),
                    _ => None,
                };
                if let Some((c, s)) = found {
                    (line, column) = line_col(text, s.start);
                    field = c;
                }
            }
        }
        ScenarioError {
            file: self.file.clone(),
            line,
            column,
            field,
            message,
        }
    }
}
