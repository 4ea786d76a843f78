//! A hand-written, validating JSON cursor for the projection decoder ([`super::project`]).
//!
//! It reads exactly the JSON grammar (RFC 8259) and rejects everything `serde_json` rejects for
//! the same typed position, so a record it accepts decodes as `serde_json` would decode it;
//! where it is in doubt it rejects, and the caller falls back to `serde_json` (which then gives
//! the error or the value). Numbers are converted with `serde_json`'s own algorithm (the crate's
//! default, without `float_roundtrip`: the decimal significand as a `u64`, then one
//! multiplication or division by an exactly represented power of ten), so every `f64` is
//! bit-identical to the full decoder's — `str::parse::<f64>` rounds correctly and would differ
//! from it in the last bit for some 17-digit inputs. Values the caller does not need are
//! skipped by grammar alone (numbers are not converted unless a range check needs it).
//!
//! The cursor is split by concern: this module holds the [`Cursor`] and the structural grammar
//! (objects, arrays, literals, skipping whole values); `error` the error and its byte
//! position; `strings` strings and escapes; `number` number grammar and conversion; `swar`
//! the eight-bytes-at-a-time byte tests both of those use.

mod error;
mod number;
mod strings;
mod swar;
#[cfg(test)]
mod tests;

pub use error::{Scan, ScanError};
pub use number::Num;

use std::borrow::Cow;

/// Containers nested deeper than this are rejected (the caller's fallback decides).
pub const MAX_DEPTH: usize = 100;

pub struct Cursor<'a> {
    pub b: &'a [u8],
    pub i: usize,
    pow10: &'static [f64; 309],
    scratch: String,
}

impl<'a> Cursor<'a> {
    pub fn new(b: &'a [u8]) -> Self {
        Cursor {
            b,
            i: 0,
            pow10: &number::POW10,
            scratch: String::new(),
        }
    }

    #[inline]
    pub fn err<T>(&self, msg: &'static str) -> Scan<T> {
        Err(ScanError { pos: self.i, msg })
    }

    #[inline(always)]
    pub fn ws(&mut self) {
        while let Some(&c) = self.b.get(self.i) {
            if c == b' ' || c == b'\n' || c == b'\t' || c == b'\r' {
                self.i += 1;
            } else {
                break;
            }
        }
    }

    #[inline]
    pub fn peek(&self) -> Option<u8> {
        self.b.get(self.i).copied()
    }

    /// Skip whitespace, then the byte `c`.
    #[inline]
    pub fn eat(&mut self, c: u8, msg: &'static str) -> Scan<()> {
        // The writer's records have no whitespace: the byte itself first.
        if self.peek() == Some(c) {
            self.i += 1;
            return Ok(());
        }
        self.ws();
        if self.peek() == Some(c) {
            self.i += 1;
            Ok(())
        } else {
            self.err(msg)
        }
    }

    /// Whitespace, then `,` (true: another element follows) or `close` (false).
    #[inline]
    pub fn more(&mut self, close: u8) -> Scan<bool> {
        if self.peek() == Some(b',') {
            self.i += 1;
            return Ok(true);
        }
        self.ws();
        match self.peek() {
            Some(b',') => {
                self.i += 1;
                Ok(true)
            }
            Some(c) if c == close => {
                self.i += 1;
                Ok(false)
            }
            None => self.err("unexpected end of record"),
            _ => self.err(if close == b'}' {
                "expected `,` or `}`"
            } else {
                "expected `,` or `]`"
            }),
        }
    }

    /// An object `{"key": value, ...}`: `member(self, key)` reads each value, the cursor just
    /// past the key's `:`; then `,` or `}` as [`Cursor::more`] checks them.
    #[inline]
    pub fn members(
        &mut self,
        mut member: impl FnMut(&mut Self, Cow<'a, [u8]>) -> Scan<()>,
    ) -> Scan<()> {
        self.eat(b'{', "expected an object")?;
        if self.empty(b'}') {
            return Ok(());
        }
        loop {
            let key = self.key()?;
            self.eat(b':', "expected `:`")?;
            member(self, key)?;
            if !self.more(b'}')? {
                return Ok(());
            }
        }
    }

    /// After `{` or `[`: whitespace, then true if the container is empty (and consumed).
    #[inline]
    pub fn empty(&mut self, close: u8) -> bool {
        self.ws();
        if self.peek() == Some(close) {
            self.i += 1;
            true
        } else {
            false
        }
    }

    /// Only whitespace remains.
    pub fn end(&mut self) -> Scan<()> {
        self.ws();
        if self.i == self.b.len() {
            Ok(())
        } else {
            self.err("trailing characters")
        }
    }

    /// `null` (consumed) or not (nothing consumed).
    #[inline]
    pub fn null(&mut self) -> Scan<bool> {
        self.ws();
        if self.peek() == Some(b'n') {
            self.literal(b"null")?;
            Ok(true)
        } else {
            Ok(false)
        }
    }

    fn literal(&mut self, lit: &[u8]) -> Scan<()> {
        if self.b[self.i..].starts_with(lit) {
            self.i += lit.len();
            Ok(())
        } else {
            self.err("invalid literal")
        }
    }

    /// `true` or `false`.
    pub fn bool(&mut self) -> Scan<bool> {
        self.ws();
        match self.peek() {
            Some(b't') => self.literal(b"true").map(|_| true),
            Some(b'f') => self.literal(b"false").map(|_| false),
            _ => self.err("expected a boolean"),
        }
    }

    // ---- whole values ----

    /// Skip any JSON value by grammar (an unknown field: `serde` ignores it without
    /// converting its numbers). Nesting deeper than [`MAX_DEPTH`] is rejected.
    pub fn skip_value(&mut self) -> Scan<()> {
        // Open containers, innermost last: true for objects.
        let mut stack: Vec<bool> = Vec::new();
        loop {
            // A value.
            self.ws();
            match self.peek() {
                Some(b'{') => {
                    self.i += 1;
                    if !self.empty(b'}') {
                        if stack.len() >= MAX_DEPTH {
                            return self.err("nested too deeply");
                        }
                        stack.push(true);
                        self.skip_str()?;
                        self.eat(b':', "expected `:`")?;
                        continue;
                    }
                }
                Some(b'[') => {
                    self.i += 1;
                    if !self.empty(b']') {
                        if stack.len() >= MAX_DEPTH {
                            return self.err("nested too deeply");
                        }
                        stack.push(false);
                        continue;
                    }
                }
                Some(b'"') => self.skip_str()?,
                Some(b't') => self.literal(b"true")?,
                Some(b'f') => self.literal(b"false")?,
                Some(b'n') => self.literal(b"null")?,
                Some(b'-' | b'0'..=b'9') => {
                    self.number_shape()?;
                }
                None => return self.err("unexpected end of record"),
                _ => return self.err("expected a value"),
            }
            // After a value: close containers or move to the next element.
            loop {
                let Some(&obj) = stack.last() else {
                    return Ok(());
                };
                if self.more(if obj { b'}' } else { b']' })? {
                    if obj {
                        self.skip_str()?;
                        self.eat(b':', "expected `:`")?;
                    }
                    break;
                }
                stack.pop();
            }
        }
    }
}
