//! A tiny parser for the Python literals found in `.npy` headers: dicts, tuples, lists,
//! strings, ints, `True`/`False`/`None`. Nesting depth and input length are bounded.

use crate::error::ErrorKind;

/// A Python literal.
#[derive(Debug, Clone, PartialEq)]
pub enum Literal {
    /// `'...'` or `"..."`.
    Str(String),
    /// An integer.
    Int(i64),
    /// `True` / `False`.
    Bool(bool),
    /// `None`.
    None,
    /// `( ... )`.
    Tuple(Vec<Literal>),
    /// `[ ... ]`.
    List(Vec<Literal>),
    /// `{ 'key': value, ... }` (string keys only), in file order.
    Dict(Vec<(String, Literal)>),
}

const MAX_DEPTH: usize = 16;

struct P<'a> {
    s: &'a [u8],
    i: usize,
}

fn err(i: usize, what: &str) -> ErrorKind {
    ErrorKind::Invalid(format!("npy header: {what} at byte {i}"))
}

impl P<'_> {
    fn ws(&mut self) {
        while self.s.get(self.i).is_some_and(|c| c.is_ascii_whitespace()) {
            self.i += 1;
        }
    }

    fn peek(&mut self) -> Option<u8> {
        self.ws();
        self.s.get(self.i).copied()
    }

    fn eat(&mut self, c: u8) -> bool {
        if self.peek() == Some(c) {
            self.i += 1;
            true
        } else {
            false
        }
    }

    fn seq(&mut self, close: u8, depth: usize) -> Result<Vec<Literal>, ErrorKind> {
        let mut out = Vec::new();
        loop {
            if self.eat(close) {
                return Ok(out);
            }
            out.push(self.value(depth + 1)?);
            if !self.eat(b',') {
                return if self.eat(close) {
                    Ok(out)
                } else {
                    Err(err(self.i, "expected ',' or closing bracket"))
                };
            }
        }
    }

    fn value(&mut self, depth: usize) -> Result<Literal, ErrorKind> {
        if depth > MAX_DEPTH {
            return Err(err(self.i, "nesting too deep"));
        }
        match self.peek() {
            Some(q @ (b'\'' | b'"')) => {
                self.i += 1;
                let start = self.i;
                while self.s.get(self.i).is_some_and(|&c| c != q) {
                    if self.s[self.i] == b'\\' {
                        return Err(err(self.i, "escape sequences are not supported"));
                    }
                    self.i += 1;
                }
                if self.i >= self.s.len() {
                    return Err(err(start, "unterminated string"));
                }
                let v = String::from_utf8_lossy(&self.s[start..self.i]).into_owned();
                self.i += 1;
                Ok(Literal::Str(v))
            }
            Some(b'(') => {
                self.i += 1;
                Ok(Literal::Tuple(self.seq(b')', depth)?))
            }
            Some(b'[') => {
                self.i += 1;
                Ok(Literal::List(self.seq(b']', depth)?))
            }
            Some(b'{') => {
                self.i += 1;
                let mut out = Vec::new();
                loop {
                    if self.eat(b'}') {
                        return Ok(Literal::Dict(out));
                    }
                    let Literal::Str(k) = self.value(depth + 1)? else {
                        return Err(err(self.i, "dict key is not a string"));
                    };
                    if !self.eat(b':') {
                        return Err(err(self.i, "expected ':'"));
                    }
                    let v = self.value(depth + 1)?;
                    out.push((k, v));
                    if !self.eat(b',') {
                        return if self.eat(b'}') {
                            Ok(Literal::Dict(out))
                        } else {
                            Err(err(self.i, "expected ',' or '}'"))
                        };
                    }
                }
            }
            Some(c) if c == b'-' || c.is_ascii_digit() => {
                let start = self.i;
                self.i += 1;
                while self.s.get(self.i).is_some_and(|c| c.is_ascii_digit()) {
                    self.i += 1;
                }
                // Python 2 era headers may write longs as `3L`.
                let text = std::str::from_utf8(&self.s[start..self.i]).unwrap_or("");
                let v = text.parse().map_err(|_| err(start, "bad integer"))?;
                if self.s.get(self.i) == Some(&b'L') {
                    self.i += 1;
                }
                Ok(Literal::Int(v))
            }
            Some(_) => {
                for (word, lit) in [
                    ("True", Literal::Bool(true)),
                    ("False", Literal::Bool(false)),
                    ("None", Literal::None),
                ] {
                    if self.s[self.i..].starts_with(word.as_bytes()) {
                        self.i += word.len();
                        return Ok(lit);
                    }
                }
                Err(err(self.i, "unexpected token"))
            }
            None => Err(err(self.i, "unexpected end")),
        }
    }
}

/// Parses one literal; trailing whitespace is allowed, anything else is an error.
pub fn parse_literal(s: &str) -> Result<Literal, ErrorKind> {
    let mut p = P { s: s.as_bytes(), i: 0 };
    let v = p.value(0)?;
    if p.peek().is_some() {
        return Err(err(p.i, "trailing characters"));
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_headers() {
        let v = parse_literal(
            "{'descr': [('a', '<i4'), ('b', '|S1')], 'fortran_order': False, 'shape': (3,), }  \n",
        )
        .unwrap();
        let Literal::Dict(d) = v else { panic!() };
        assert_eq!(d[2], ("shape".into(), Literal::Tuple(vec![Literal::Int(3)])));
        assert_eq!(parse_literal("()").unwrap(), Literal::Tuple(vec![]));
        assert_eq!(
            parse_literal("(2L, -1)").unwrap(),
            Literal::Tuple(vec![Literal::Int(2), Literal::Int(-1)])
        );
    }

    #[test]
    fn rejects_garbage() {
        for s in [
            "{'a' 1}",
            "{'a': }",
            "'abc",
            "((((((((((((((((((((1))))))))))))))))))))",
            "(1, 2",
            "1 2",
            "{1: 2}",
            "99999999999999999999",
            "",
        ] {
            assert!(parse_literal(s).is_err(), "{s}");
        }
    }
}
