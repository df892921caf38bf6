//! A parser for DUSt3R's dataset-mixture strings that never evaluates anything.
//!
//! DUSt3R passes strings such as
//! `50_000 @ Co3d(split='train', aug_crop=16, resolution=[(512, 384), (512, 336)]) + 10_000 @ ...`
//! to Python's `eval`. This module accepts exactly the subset those strings use and rejects
//! everything else with the position and the expected token:
//!
//! ```text
//! expr   := term ('+' term)*
//! term   := INT (('*') INT)* ('@' | '*') atom      -- `2 * 3 @ x` is `6 @ x` as in Python
//!         | atom
//! atom   := NAME '(' [args] ')' | '(' expr ')'     -- NAME must be a known dataset class
//! args   := arg (',' arg)* [',']                   -- positional args before keyword args
//! arg    := NAME '=' value | value
//! value  := INT | FLOAT | ['-'] number | STRING | True | False | None | NAME
//!         | '[' [value (',' value)* [',']] ']' | '(' [value (',' value)* [',']] ')'
//! ```
//!
//! Python precedence is kept: `@` and `*` bind tighter than `+` and associate left, so
//! `N @ k * ds` is `(N @ k) * ds`, an error in Python and here. A bare NAME value (for example
//! `transform=ColorJitter`) is kept as a symbol, never looked up. Strings allow the escapes
//! `\\`, `\'` and `\"` only. Known keyword arguments: `split` (string or None) and `resolution`
//! (a (512, h) tuple or a list of them; 224 and other sizes are rejected because geloc
//! delivers only the five buckets); all others are kept verbatim in the source's params.

use std::collections::BTreeMap;

use geloc_core::Bucket;

use crate::plan::mixture::{canonical_dataset, MixNode, Mixture, SourceRef, DATASETS};
use crate::PairsError;

/// Longest accepted mixture string, bytes.
pub const MAX_LEN: usize = 64 * 1024;
/// Deepest accepted nesting of brackets.
pub const MAX_DEPTH: usize = 32;

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Int(u64),
    Float(f64),
    Str(String),
    Name(String),
    Punct(char),
    End,
}

impl Tok {
    fn describe(&self) -> String {
        match self {
            Tok::Int(v) => format!("integer {v}"),
            Tok::Float(v) => format!("number {v}"),
            Tok::Str(s) => format!("string {s:?}"),
            Tok::Name(n) => format!("name `{n}`"),
            Tok::Punct(c) => format!("`{c}`"),
            Tok::End => "end of input".to_string(),
        }
    }
}

struct Lexer<'a> {
    src: &'a str,
    toks: Vec<(Tok, usize)>,
}

fn error_at(src: &str, offset: usize, expected: &str, found: String) -> PairsError {
    let before = &src[..offset.min(src.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    PairsError::Grammar { offset, line, column, expected: expected.to_string(), found }
}

impl<'a> Lexer<'a> {
    fn run(src: &'a str) -> Result<Vec<(Tok, usize)>, PairsError> {
        if src.len() > MAX_LEN {
            return Err(error_at(src, MAX_LEN, "at most 65536 bytes", "a longer string".into()));
        }
        let mut lx = Lexer { src, toks: Vec::new() };
        let b = src.as_bytes();
        let mut i = 0;
        while i < b.len() {
            let c = b[i];
            if c.is_ascii_whitespace() {
                i += 1;
            } else if c.is_ascii_digit()
                || (c == b'.' && b.get(i + 1).is_some_and(u8::is_ascii_digit))
            {
                i = lx.number(i)?;
            } else if c.is_ascii_alphabetic() || c == b'_' {
                let start = i;
                while i < b.len() && (b[i].is_ascii_alphanumeric() || b[i] == b'_') {
                    i += 1;
                }
                lx.toks.push((Tok::Name(src[start..i].to_string()), start));
            } else if c == b'\'' || c == b'"' {
                i = lx.string(i)?;
            } else if b"@*+()[],=-".contains(&c) {
                lx.toks.push((Tok::Punct(char::from(c)), i));
                i += 1;
            } else {
                let ch = src[i..].chars().next().unwrap_or('?');
                return Err(error_at(
                    src,
                    i,
                    "a number, name, string or one of @ * + ( ) [ ] , = -",
                    format!("`{ch}`"),
                ));
            }
        }
        lx.toks.push((Tok::End, src.len()));
        Ok(lx.toks)
    }

    fn number(&mut self, start: usize) -> Result<usize, PairsError> {
        let b = self.src.as_bytes();
        let mut i = start;
        while i < b.len() && (b[i].is_ascii_alphanumeric() || b[i] == b'_' || b[i] == b'.') {
            // Exponent sign: 1e-3.
            i += 1;
            if i < b.len() && (b[i] == b'-' || b[i] == b'+') && matches!(b[i - 1], b'e' | b'E') {
                i += 1;
            }
        }
        let text = &self.src[start..i];
        let bad =
            || error_at(self.src, start, "a Python integer or float literal", format!("{text:?}"));
        // Python: underscores only between digits.
        if text.contains("__") || text.ends_with('_') || text.contains("_.") || text.contains("._")
        {
            return Err(bad());
        }
        let clean = text.replace('_', "");
        let tok = if clean.bytes().all(|c| c.is_ascii_digit()) {
            if clean.len() > 1 && clean.starts_with('0') {
                return Err(bad());
            }
            Tok::Int(clean.parse().map_err(|_| bad())?)
        } else {
            let v: f64 = clean.parse().map_err(|_| bad())?;
            if !v.is_finite()
                || clean.chars().any(|c| c.is_ascii_alphabetic() && c != 'e' && c != 'E')
            {
                return Err(bad());
            }
            Tok::Float(v)
        };
        self.toks.push((tok, start));
        Ok(i)
    }

    fn string(&mut self, start: usize) -> Result<usize, PairsError> {
        let quote = self.src.as_bytes()[start];
        let mut out = String::new();
        let mut chars = self.src[start + 1..].char_indices();
        while let Some((j, ch)) = chars.next() {
            let at = start + 1 + j;
            match ch {
                '\\' => match chars.next() {
                    Some((_, e @ ('\\' | '\'' | '"'))) => out.push(e),
                    _ => {
                        return Err(error_at(
                            self.src,
                            at,
                            "one of the escapes \\\\ \\' \\\"",
                            "another escape".into(),
                        ))
                    }
                },
                '\n' => return Err(error_at(self.src, at, "closing quote", "end of line".into())),
                c if c as u32 == u32::from(quote) => {
                    self.toks.push((Tok::Str(out), start));
                    return Ok(at + 1);
                }
                c => out.push(c),
            }
        }
        Err(error_at(self.src, self.src.len(), "closing quote", "end of input".into()))
    }
}

/// A literal value of a loader argument.
#[derive(Debug, Clone, PartialEq)]
enum Value {
    Int(i128),
    Float(f64),
    Str(String),
    Bool(bool),
    None,
    Symbol(String),
    List(Vec<Value>),
    Tuple(Vec<Value>),
}

impl Value {
    fn canonical(&self) -> String {
        let join = |v: &[Value]| v.iter().map(Value::canonical).collect::<Vec<_>>().join(", ");
        match self {
            Value::Int(v) => v.to_string(),
            Value::Float(v) => format!("{v:?}"),
            Value::Str(s) => format!("'{}'", s.replace('\\', "\\\\").replace('\'', "\\'")),
            Value::Bool(b) => if *b { "True" } else { "False" }.to_string(),
            Value::None => "None".to_string(),
            Value::Symbol(s) => s.clone(),
            Value::List(v) => format!("[{}]", join(v)),
            Value::Tuple(v) if v.len() == 1 => format!("({},)", join(v)),
            Value::Tuple(v) => format!("({})", join(v)),
        }
    }
}

struct Parser<'a> {
    src: &'a str,
    toks: Vec<(Tok, usize)>,
    pos: usize,
    depth: usize,
    resolutions: Vec<(usize, Vec<Bucket>)>,
}

impl Parser<'_> {
    fn peek(&self) -> &Tok {
        self.toks.get(self.pos).map_or(&Tok::End, |t| &t.0)
    }
    fn peek2(&self) -> &Tok {
        self.toks.get(self.pos + 1).map_or(&Tok::End, |t| &t.0)
    }
    fn offset(&self) -> usize {
        self.toks.get(self.pos).map_or(self.src.len(), |t| t.1)
    }
    fn err(&self, expected: &str) -> PairsError {
        error_at(self.src, self.offset(), expected, self.peek().describe())
    }
    fn bump(&mut self) -> Tok {
        let t = self.peek().clone();
        self.pos += 1;
        t
    }
    fn expect(&mut self, c: char) -> Result<(), PairsError> {
        if *self.peek() == Tok::Punct(c) {
            self.pos += 1;
            Ok(())
        } else {
            Err(self.err(&format!("`{c}`")))
        }
    }
    fn enter(&mut self) -> Result<(), PairsError> {
        self.depth += 1;
        if self.depth > MAX_DEPTH {
            return Err(self.err("at most 32 nested brackets"));
        }
        Ok(())
    }

    fn expr(&mut self) -> Result<MixNode, PairsError> {
        let mut items = vec![self.term()?];
        while *self.peek() == Tok::Punct('+') {
            self.pos += 1;
            items.push(self.term()?);
        }
        Ok(if items.len() == 1 { items.remove(0) } else { MixNode::Cat(items) })
    }

    fn term(&mut self) -> Result<MixNode, PairsError> {
        let Tok::Int(first) = *self.peek() else {
            return self.atom();
        };
        self.pos += 1;
        let mut factor = first;
        loop {
            match (self.peek().clone(), self.peek2().clone()) {
                (Tok::Punct('*'), Tok::Int(k)) => {
                    self.pos += 2;
                    factor =
                        factor.checked_mul(k).ok_or_else(|| self.err("a product below 2^64"))?;
                }
                (Tok::Punct('@'), Tok::Int(_)) => {
                    self.pos += 1;
                    return Err(self.err("a dataset after `@` (int @ int is not defined)"));
                }
                (Tok::Punct(op @ ('@' | '*')), _) => {
                    self.pos += 1;
                    let inner = Box::new(self.atom()?);
                    return Ok(if op == '@' {
                        MixNode::Resized { n: factor, inner }
                    } else {
                        MixNode::Repeat { k: factor, inner }
                    });
                }
                _ => return Err(self.err("`@` or `*` after an integer")),
            }
        }
    }

    fn atom(&mut self) -> Result<MixNode, PairsError> {
        match self.peek().clone() {
            Tok::Punct('(') => {
                self.enter()?;
                self.pos += 1;
                let e = self.expr()?;
                self.expect(')')?;
                self.depth -= 1;
                Ok(e)
            }
            Tok::Name(name) => {
                let at = self.offset();
                let Some(dataset) = canonical_dataset(&name).filter(|_| !name.starts_with('_'))
                else {
                    let names: Vec<&str> = DATASETS.iter().map(|(_, a)| a[0]).collect();
                    return Err(self.err(&format!("a dataset class ({})", names.join(", "))));
                };
                self.pos += 1;
                self.expect('(')?;
                self.call(dataset, at)
            }
            _ => Err(self.err("a dataset call or `(`")),
        }
    }

    fn call(&mut self, dataset: &str, at: usize) -> Result<MixNode, PairsError> {
        let mut params = BTreeMap::new();
        let mut split = "all".to_string();
        let mut npos = 0usize;
        while *self.peek() != Tok::Punct(')') {
            if let (Tok::Name(key), Tok::Punct('=')) = (self.peek().clone(), self.peek2().clone()) {
                self.pos += 2;
                let vat = self.offset();
                let v = self.value()?;
                if params.contains_key(&key) || (key == "split" && split != "all") {
                    return Err(error_at(
                        self.src,
                        vat,
                        "each keyword once",
                        format!("`{key}` again"),
                    ));
                }
                match key.as_str() {
                    "split" => match v {
                        Value::Str(s) => split = s,
                        Value::None => {}
                        _ => {
                            return Err(error_at(
                                self.src,
                                vat,
                                "a string or None for split",
                                v.canonical(),
                            ))
                        }
                    },
                    "resolution" => {
                        let b = resolution_buckets(&v).ok_or_else(|| {
                            error_at(
                                self.src,
                                vat,
                                "(512, h) or a list of (512, h) with h in 384, 336, 288, 256, 160",
                                v.canonical(),
                            )
                        })?;
                        self.resolutions.push((vat, b));
                        params.insert(key, v.canonical());
                    }
                    _ => {
                        params.insert(key, v.canonical());
                    }
                }
            } else {
                if !params.is_empty() {
                    return Err(self.err("a keyword argument (positional arguments come first)"));
                }
                let v = self.value()?;
                params.insert(format!("_{npos}"), v.canonical());
                npos += 1;
            }
            if *self.peek() == Tok::Punct(',') {
                self.pos += 1;
            } else if *self.peek() != Tok::Punct(')') {
                return Err(self.err("`,` or `)`"));
            }
        }
        self.pos += 1;
        let _ = at;
        Ok(MixNode::Source(SourceRef { dataset: dataset.to_string(), split, params }))
    }

    fn value(&mut self) -> Result<Value, PairsError> {
        match self.bump() {
            Tok::Int(v) => Ok(Value::Int(i128::from(v))),
            Tok::Float(v) => Ok(Value::Float(v)),
            Tok::Str(s) => Ok(Value::Str(s)),
            Tok::Punct('-') => match self.bump() {
                Tok::Int(v) => Ok(Value::Int(-i128::from(v))),
                Tok::Float(v) => Ok(Value::Float(-v)),
                _ => {
                    self.pos -= 1;
                    Err(self.err("a number after `-`"))
                }
            },
            Tok::Name(n) => Ok(match n.as_str() {
                "True" => Value::Bool(true),
                "False" => Value::Bool(false),
                "None" => Value::None,
                _ if n.starts_with('_') => {
                    self.pos -= 1;
                    return Err(self.err("a literal or a plain symbol (no leading underscore)"));
                }
                _ if *self.peek() == Tok::Punct('(') => {
                    return Err(self.err("`,` or `)` (calls are not values)"));
                }
                _ => Value::Symbol(n),
            }),
            Tok::Punct(open @ ('[' | '(')) => {
                self.enter()?;
                let close = if open == '[' { ']' } else { ')' };
                let mut items = Vec::new();
                while *self.peek() != Tok::Punct(close) {
                    items.push(self.value()?);
                    if *self.peek() == Tok::Punct(',') {
                        self.pos += 1;
                    } else if *self.peek() != Tok::Punct(close) {
                        return Err(self.err(&format!("`,` or `{close}`")));
                    }
                }
                self.pos += 1;
                self.depth -= 1;
                Ok(if open == '[' { Value::List(items) } else { Value::Tuple(items) })
            }
            _ => {
                self.pos -= 1;
                Err(self.err("a literal value"))
            }
        }
    }
}

fn resolution_buckets(v: &Value) -> Option<Vec<Bucket>> {
    let one = |v: &Value| match v {
        Value::Tuple(t) | Value::List(t) => match t.as_slice() {
            [Value::Int(w), Value::Int(h)] => {
                let b = Bucket::from_size(usize::try_from(*w).ok()?, usize::try_from(*h).ok()?)?;
                Some(if b.is_portrait() { b.transposed() } else { b })
            }
            _ => None,
        },
        _ => None,
    };
    match v {
        Value::List(items) if !items.is_empty() => items.iter().map(one).collect(),
        Value::Tuple(_) => one(v).map(|b| vec![b]),
        _ => None,
    }
}

/// Parse a DUSt3R mixture string into a [`Mixture`] (seed 0, name empty).
///
/// Buckets: the `resolution` lists of the calls, which must all be equal (DUSt3R's
/// `CatDataset` requires it); the five 512 buckets when no call gives one.
pub fn parse_dust3r(src: &str) -> Result<Mixture, PairsError> {
    let toks = Lexer::run(src)?;
    let mut p = Parser { src, toks, pos: 0, depth: 0, resolutions: Vec::new() };
    let root = p.expr()?;
    if *p.peek() != Tok::End {
        return Err(p.err("`+` or end of input"));
    }
    let buckets = match p.resolutions.first() {
        None => Bucket::LANDSCAPE.to_vec(),
        Some((_, first)) => {
            if let Some((at, _)) = p.resolutions.iter().find(|(_, r)| r != first) {
                return Err(error_at(
                    src,
                    *at,
                    "the same resolution list in every dataset (as DUSt3R requires)",
                    "a different list".into(),
                ));
            }
            first.clone()
        }
    };
    Ok(Mixture { name: String::new(), seed: 0, buckets, root })
}
