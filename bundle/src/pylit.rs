//! A parser for the Python literals found in annotation files (FG-R2R's `new_instructions` is
//! `str(list_of_lists)`): lists, tuples, strings in either quote style with escapes, integers,
//! floats, `None`, `True`, `False`. Nothing is evaluated.

use std::fmt;

#[derive(Debug, Clone, PartialEq)]
pub enum PyValue {
    List(Vec<PyValue>),
    Str(String),
    Int(i64),
    Float(f64),
    Bool(bool),
    None,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PyLitError {
    pub offset: usize,
    pub message: String,
}

impl fmt::Display for PyLitError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "python literal: {} at byte {}", self.message, self.offset)
    }
}

impl std::error::Error for PyLitError {}

/// Parses one Python literal; trailing input other than whitespace is an error.
pub fn parse(src: &str) -> Result<PyValue, PyLitError> {
    let mut p = Parser { src: src.as_bytes(), pos: 0, text: src };
    let v = p.value(0)?;
    p.skip_ws();
    if p.pos != p.src.len() {
        return Err(p.err("trailing characters"));
    }
    Ok(v)
}

/// Parses a literal that must be a list nested `depth` deep ending in strings, e.g. depth 3 for
/// `[[['exit', 'the', 'bedroom'], ...], ...]`.
pub fn parse_nested_strings(src: &str) -> Result<Vec<Vec<Vec<String>>>, PyLitError> {
    let shape_err = || PyLitError { offset: 0, message: "expected a list of lists of lists of strings".into() };
    let PyValue::List(outer) = parse(src)? else { return Err(shape_err()) };
    outer
        .into_iter()
        .map(|mid| {
            let PyValue::List(mid) = mid else { return Err(shape_err()) };
            mid.into_iter()
                .map(|inner| {
                    let PyValue::List(inner) = inner else { return Err(shape_err()) };
                    inner
                        .into_iter()
                        .map(|s| match s {
                            PyValue::Str(s) => Ok(s),
                            _ => Err(shape_err()),
                        })
                        .collect()
                })
                .collect()
        })
        .collect()
}

const MAX_DEPTH: usize = 64;

struct Parser<'a> {
    src: &'a [u8],
    text: &'a str,
    pos: usize,
}

impl Parser<'_> {
    fn err(&self, message: &str) -> PyLitError {
        PyLitError { offset: self.pos, message: message.to_string() }
    }

    fn skip_ws(&mut self) {
        while self.pos < self.src.len() && self.src[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
    }

    fn peek(&self) -> Option<u8> {
        self.src.get(self.pos).copied()
    }

    fn value(&mut self, depth: usize) -> Result<PyValue, PyLitError> {
        if depth > MAX_DEPTH {
            return Err(self.err("nesting too deep"));
        }
        self.skip_ws();
        match self.peek() {
            Some(b'[') => self.sequence(b']', depth),
            Some(b'(') => self.sequence(b')', depth),
            Some(q @ (b'\'' | b'"')) => self.string(q).map(PyValue::Str),
            Some(c) if c == b'-' || c == b'+' || c.is_ascii_digit() || c == b'.' => self.number(),
            Some(c) if c.is_ascii_alphabetic() => self.keyword(),
            Some(_) => Err(self.err("unexpected character")),
            None => Err(self.err("unexpected end of input")),
        }
    }

    fn sequence(&mut self, close: u8, depth: usize) -> Result<PyValue, PyLitError> {
        self.pos += 1;
        let mut items = Vec::new();
        loop {
            self.skip_ws();
            if self.peek() == Some(close) {
                self.pos += 1;
                return Ok(PyValue::List(items));
            }
            items.push(self.value(depth + 1)?);
            self.skip_ws();
            match self.peek() {
                Some(b',') => self.pos += 1,
                Some(c) if c == close => {}
                Some(_) => return Err(self.err("expected ',' or a closing bracket")),
                None => return Err(self.err("unterminated list")),
            }
        }
    }

    fn string(&mut self, quote: u8) -> Result<String, PyLitError> {
        let start = self.pos;
        self.pos += 1;
        let mut out = String::new();
        loop {
            let Some(c) = self.peek() else {
                self.pos = start;
                return Err(self.err("unterminated string"));
            };
            if c == quote {
                self.pos += 1;
                return Ok(out);
            }
            if c == b'\\' {
                self.pos += 1;
                self.escape(&mut out)?;
                continue;
            }
            // Copy one UTF-8 character.
            let ch_len = utf8_len(c);
            let end = (self.pos + ch_len).min(self.src.len());
            match self.text.get(self.pos..end) {
                Some(s) => out.push_str(s),
                None => return Err(self.err("invalid UTF-8 in string")),
            }
            self.pos = end;
        }
    }

    fn escape(&mut self, out: &mut String) -> Result<(), PyLitError> {
        let Some(c) = self.peek() else { return Err(self.err("dangling backslash")) };
        self.pos += 1;
        match c {
            b'\\' => out.push('\\'),
            b'\'' => out.push('\''),
            b'"' => out.push('"'),
            b'n' => out.push('\n'),
            b't' => out.push('\t'),
            b'r' => out.push('\r'),
            b'0' => out.push('\0'),
            b'a' => out.push('\x07'),
            b'b' => out.push('\x08'),
            b'f' => out.push('\x0c'),
            b'v' => out.push('\x0b'),
            b'\n' => {}
            b'x' => out.push(self.hex_char(2)?),
            b'u' => out.push(self.hex_char(4)?),
            b'U' => out.push(self.hex_char(8)?),
            _ => {
                // Python keeps unknown escapes verbatim.
                out.push('\\');
                self.pos -= 1;
            }
        }
        Ok(())
    }

    fn hex_char(&mut self, digits: usize) -> Result<char, PyLitError> {
        let end = self.pos + digits;
        let hex = self.text.get(self.pos..end).ok_or_else(|| self.err("truncated escape"))?;
        let code = u32::from_str_radix(hex, 16).map_err(|_| self.err("bad hex escape"))?;
        self.pos = end;
        char::from_u32(code).ok_or_else(|| self.err("escape is not a character"))
    }

    fn number(&mut self) -> Result<PyValue, PyLitError> {
        let start = self.pos;
        while let Some(c) = self.peek() {
            if c.is_ascii_alphanumeric() || matches!(c, b'-' | b'+' | b'.' | b'_') {
                self.pos += 1;
            } else {
                break;
            }
        }
        let lit: String = self.text[start..self.pos].chars().filter(|&c| c != '_').collect();
        if let Ok(i) = lit.parse::<i64>() {
            return Ok(PyValue::Int(i));
        }
        lit.parse::<f64>().map(PyValue::Float).map_err(|_| PyLitError { offset: start, message: "bad number".into() })
    }

    fn keyword(&mut self) -> Result<PyValue, PyLitError> {
        let start = self.pos;
        while self.peek().is_some_and(|c| c.is_ascii_alphanumeric() || c == b'_') {
            self.pos += 1;
        }
        match &self.text[start..self.pos] {
            "None" => Ok(PyValue::None),
            "True" => Ok(PyValue::Bool(true)),
            "False" => Ok(PyValue::Bool(false)),
            _ => Err(PyLitError { offset: start, message: "unknown name".into() }),
        }
    }
}

fn utf8_len(first: u8) -> usize {
    match first {
        0x00..=0x7f => 1,
        0xc0..=0xdf => 2,
        0xe0..=0xef => 3,
        _ => 4,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(x: &str) -> PyValue {
        PyValue::Str(x.to_string())
    }

    #[test]
    fn parses_fgr2r_shape_with_both_quote_styles() {
        let src = r#"[[['exit', 'the', 'bedroom'], ['the', "o'clock", 'spot']], [['wait']]]"#;
        let v = parse_nested_strings(src).unwrap();
        assert_eq!(v.len(), 2);
        assert_eq!(v[0][1], vec!["the", "o'clock", "spot"]);
        assert_eq!(v[1][0], vec!["wait"]);
    }

    #[test]
    fn escapes_are_decoded() {
        assert_eq!(parse(r"'it\'s'").unwrap(), s("it's"));
        assert_eq!(parse(r#""say \"hi\"""#).unwrap(), s("say \"hi\""));
        assert_eq!(parse(r"'a\\b'").unwrap(), s("a\\b"));
        assert_eq!(parse(r"'tab\there'").unwrap(), s("tab\there"));
        assert_eq!(parse(r"'caf\xe9'").unwrap(), s("café"));
        assert_eq!(parse(r"'\u00e9t\u00e9'").unwrap(), s("été"));
        assert_eq!(parse(r"'\d'").unwrap(), s("\\d"));
        assert_eq!(parse("'naïve'").unwrap(), s("naïve"));
    }

    #[test]
    fn scalars_tuples_and_trailing_commas() {
        assert_eq!(
            parse("(1, -2.5, None, True, False, [],)").unwrap(),
            PyValue::List(vec![
                PyValue::Int(1),
                PyValue::Float(-2.5),
                PyValue::None,
                PyValue::Bool(true),
                PyValue::Bool(false),
                PyValue::List(vec![])
            ])
        );
    }

    #[test]
    fn malformed_input_is_an_error_not_a_panic() {
        for bad in ["", "[", "['a'", "['a' 'b']", "'abc", "[1,,]", "[x]", "['a'] ]", "'\\x4'", "'\\", "[[[[", "\u{e9}"] {
            assert!(parse(bad).is_err(), "{bad:?} should fail");
        }
        assert!(parse_nested_strings("[['a']]").is_err());
        assert!(parse_nested_strings("[[[1]]]").is_err());
        let deep = "[".repeat(100) + &"]".repeat(100);
        assert!(parse(&deep).is_err());
    }
}
