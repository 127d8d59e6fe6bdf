//! Errors that point into a model file: file, line, column, what is wrong and what would be right.

use std::fmt;
use std::ops::Range;

/// A model file's text with its path, for locating byte offsets.
#[derive(Clone, Debug)]
pub struct Source {
    /// Path as the user would type it (e.g. `model/telescopic_biped.toml`).
    pub path: String,
    /// Full text.
    pub text: String,
}

impl Source {
    /// A source from a path and its text.
    pub fn new(path: impl Into<String>, text: impl Into<String>) -> Source {
        Source {
            path: path.into(),
            text: text.into(),
        }
    }

    /// 1-based line and column (in characters) of a byte offset.
    pub fn line_col(&self, offset: usize) -> (usize, usize) {
        let offset = self.boundary(offset);
        let before = &self.text[..offset];
        let line = before.matches('\n').count() + 1;
        let line_start = before.rfind('\n').map(|i| i + 1).unwrap_or(0);
        let col = self.text[line_start..offset].chars().count() + 1;
        (line, col)
    }

    /// The largest character boundary at or before `offset` (within the text), so
    /// that a span computed in bytes never slices inside a character.
    fn boundary(&self, offset: usize) -> usize {
        let mut offset = offset.min(self.text.len());
        while !self.text.is_char_boundary(offset) {
            offset -= 1;
        }
        offset
    }

    /// An error at a byte range of this file.
    pub fn error(&self, span: Range<usize>, message: impl Into<String>) -> Diagnostic {
        let (line, column) = self.line_col(span.start);
        let line_text = self.text.lines().nth(line - 1).unwrap_or("").to_string();
        let (start, end) = (self.boundary(span.start), self.boundary(span.end));
        let width = self.text[start..end.max(start)]
            .lines()
            .next()
            .map(|l| l.chars().count())
            .unwrap_or(1)
            .max(1);
        Diagnostic {
            file: self.path.clone(),
            line,
            column,
            message: message.into(),
            help: None,
            line_text,
            width,
        }
    }
}

/// A located error in a model file.
#[derive(Clone, Debug, PartialEq)]
pub struct Diagnostic {
    /// The model file's path.
    pub file: String,
    /// 1-based line.
    pub line: usize,
    /// 1-based column.
    pub column: usize,
    /// What is wrong.
    pub message: String,
    /// What would be right, where we can say.
    pub help: Option<String>,
    line_text: String,
    width: usize,
}

impl Diagnostic {
    /// Adds a suggestion of what would be right.
    pub fn help(mut self, help: impl Into<String>) -> Diagnostic {
        self.help = Some(help.into());
        self
    }
}

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "error: {}", self.message)?;
        writeln!(f, "  --> {}:{}:{}", self.file, self.line, self.column)?;
        let num = self.line.to_string();
        let pad = " ".repeat(num.len());
        writeln!(f, "{pad} |")?;
        writeln!(f, "{num} | {}", self.line_text)?;
        let lead: String = self
            .line_text
            .chars()
            .take(self.column - 1)
            .map(|c| if c == '\t' { '\t' } else { ' ' })
            .collect();
        writeln!(f, "{pad} | {lead}{}", "^".repeat(self.width.min(80)))?;
        if let Some(h) = &self.help {
            writeln!(f, "{pad} = help: {h}")?;
        }
        Ok(())
    }
}

impl std::error::Error for Diagnostic {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn locates_lines_and_columns() {
        let s = Source::new("m.toml", "a = 1\nbb = \"x\"\n");
        assert_eq!(s.line_col(0), (1, 1));
        assert_eq!(s.line_col(6), (2, 1));
        assert_eq!(s.line_col(11), (2, 6));
        let d = s.error(11..14, "bad").help("good");
        let text = d.to_string();
        assert!(text.contains("m.toml:2:6"), "{text}");
        assert!(text.contains("^^^"), "{text}");
        assert!(text.contains("help: good"), "{text}");
    }
}
