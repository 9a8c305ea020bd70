//! Line and token readers shared by the text formats, with line numbers for
//! error messages.

use super::IoError;
use std::io::BufRead;

/// Reads lines one at a time, without their line terminator (`\n` or `\r\n`).
pub(crate) struct LineReader<R> {
    reader: R,
    buf: String,
    line: usize,
}

impl<R: BufRead> LineReader<R> {
    pub fn new(reader: R) -> Self {
        LineReader {
            reader,
            buf: String::new(),
            line: 0,
        }
    }

    /// The next line with its number (1-based), or `None` at the end of the input.
    pub fn next_line(&mut self) -> Result<Option<(usize, &str)>, IoError> {
        self.buf.clear();
        let read = self.reader.read_line(&mut self.buf).map_err(|e| {
            if e.kind() == std::io::ErrorKind::InvalidData {
                IoError::malformed("text", format!("line {}", self.line + 1), "not valid UTF-8 text")
            } else {
                IoError::stream(e)
            }
        })?;
        if read == 0 {
            return Ok(None);
        }
        self.line += 1;
        Ok(Some((self.line, self.buf.trim_end_matches(['\n', '\r']))))
    }

    /// The number of the line last returned (1-based).
    pub fn line(&self) -> usize {
        self.line
    }

    pub fn into_inner(self) -> R {
        self.reader
    }
}

/// Splits text into whitespace-separated tokens across lines. With `vrml`
/// set, commas count as whitespace, `#` starts a comment and brackets and
/// braces are tokens of their own.
pub(crate) struct Tokens<R> {
    lines: LineReader<R>,
    pending: Vec<String>,
    vrml: bool,
}

impl<R: BufRead> Tokens<R> {
    pub fn new(lines: LineReader<R>, vrml: bool) -> Self {
        Tokens {
            lines,
            pending: Vec::new(),
            vrml,
        }
    }

    pub fn line(&self) -> usize {
        self.lines.line()
    }

    /// The next token, or `None` at the end of the input.
    pub fn next(&mut self) -> Result<Option<String>, IoError> {
        while self.pending.is_empty() {
            let vrml = self.vrml;
            let Some((_, line)) = self.lines.next_line()? else {
                return Ok(None);
            };
            let line = if vrml {
                line.split('#').next().unwrap_or("")
            } else {
                line
            };
            let mut tokens: Vec<String> = Vec::new();
            if vrml {
                let mut current = String::new();
                for ch in line.chars() {
                    match ch {
                        '[' | ']' | '{' | '}' => {
                            if !current.is_empty() {
                                tokens.push(std::mem::take(&mut current));
                            }
                            tokens.push(ch.to_string());
                        }
                        c if c.is_whitespace() || c == ',' => {
                            if !current.is_empty() {
                                tokens.push(std::mem::take(&mut current));
                            }
                        }
                        c => current.push(c),
                    }
                }
                if !current.is_empty() {
                    tokens.push(current);
                }
            } else {
                tokens.extend(line.split_whitespace().map(str::to_owned));
            }
            tokens.reverse();
            self.pending = tokens;
        }
        Ok(self.pending.pop())
    }

    /// The next token; the end of the input is an error naming `context`.
    pub fn expect(&mut self, format: &'static str, context: &str) -> Result<String, IoError> {
        self.next()?.ok_or_else(|| IoError::truncated(format, context))
    }
}

/// Parses a number token, naming the format and line on failure. NaN and
/// infinities are accepted (readers keep them for repair to remove).
pub(crate) fn parse_f64(token: &str, format: &'static str, line: usize) -> Result<f64, IoError> {
    token
        .parse::<f64>()
        .map_err(|_| IoError::malformed(format, format!("line {line}"), format!("'{token}' is not a number")))
}

/// Parses a vertex index token (an integer that may be negative for
/// formats with relative indices).
pub(crate) fn parse_i64(token: &str, format: &'static str, line: usize) -> Result<i64, IoError> {
    token
        .parse::<i64>()
        .map_err(|_| IoError::malformed(format, format!("line {line}"), format!("'{token}' is not an integer")))
}

/// Converts a non-negative index that must fit u32.
pub(crate) fn to_index(value: i64, format: &'static str, line: usize) -> Result<u32, IoError> {
    u32::try_from(value).map_err(|_| {
        IoError::malformed(
            format,
            format!("line {line}"),
            format!("vertex index {value} is out of range"),
        )
    })
}
