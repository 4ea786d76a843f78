//! Strings: plain spans found eight bytes at a time, escapes decoded, UTF-8 validated.

use super::swar::{load8, special_bytes};
use super::{Cursor, Scan, ScanError};
use std::borrow::Cow;

impl<'a> Cursor<'a> {
    /// The raw span of a string without escapes (validated UTF-8), or `None` if it has
    /// escapes (the cursor is then back at the opening quote). Fails on control characters
    /// and an unterminated string.
    /// The bytes of a string without escapes (valid UTF-8: checked when a byte is not ASCII),
    /// or `None` if it has escapes (the cursor is then still at the opening quote). Fails on
    /// control characters and an unterminated string.
    #[inline]
    fn plain_bytes(&mut self) -> Scan<Option<&'a [u8]>> {
        self.ws();
        if self.peek() != Some(b'"') {
            return self.err("expected a string");
        }
        let start = self.i + 1;
        let mut j = start;
        let b = self.b;
        let mut ascii = true;
        loop {
            // Eight bytes at a time to the next quote, backslash, control or non-ASCII byte.
            while j + 8 <= b.len() {
                let m = special_bytes(load8(b, j));
                if m != 0 {
                    j += (m.trailing_zeros() / 8) as usize;
                    break;
                }
                j += 8;
            }
            let Some(&c) = b.get(j) else {
                self.i = j;
                return self.err("unterminated string");
            };
            match c {
                b'"' => {
                    let s = &b[start..j];
                    if !ascii {
                        std::str::from_utf8(s).map_err(|e| ScanError {
                            pos: start + e.valid_up_to(),
                            msg: "invalid UTF-8 in a string",
                        })?;
                    }
                    self.i = j + 1;
                    return Ok(Some(s));
                }
                b'\\' => return Ok(None),
                c if c < 0x20 => {
                    self.i = j;
                    return self.err("control character in a string");
                }
                _ => {
                    ascii = false;
                    j += 1;
                }
            }
        }
    }

    /// A string's bytes, unescaped (valid UTF-8), for comparing with names.
    #[inline]
    pub fn key(&mut self) -> Scan<Cow<'a, [u8]>> {
        if let Some(s) = self.plain_bytes()? {
            return Ok(Cow::Borrowed(s));
        }
        let mut out = std::mem::take(&mut self.scratch);
        out.clear();
        let r = self.escaped_str(&mut out);
        let s = Cow::Owned(out.as_bytes().to_vec());
        self.scratch = out;
        r.map(|_| s)
    }

    /// A string, unescaped.
    pub fn str(&mut self) -> Scan<Cow<'a, str>> {
        if let Some(s) = self.plain_bytes()? {
            // Checked above unless ASCII; either way valid.
            return std::str::from_utf8(s)
                .map(Cow::Borrowed)
                .or_else(|_| self.err("invalid UTF-8 in a string"));
        }
        let mut out = std::mem::take(&mut self.scratch);
        out.clear();
        let r = self.escaped_str(&mut out);
        let s = Cow::Owned(out.clone());
        self.scratch = out;
        r.map(|_| s)
    }

    /// The string at the cursor (an opening quote), escapes decoded into `out`. Lone
    /// surrogates are rejected.
    fn escaped_str(&mut self, out: &mut String) -> Scan<()> {
        self.i += 1;
        let b = self.b;
        loop {
            let start = self.i;
            while self.i < b.len() && b[self.i] != b'"' && b[self.i] != b'\\' && b[self.i] >= 0x20 {
                self.i += 1;
            }
            let seg = std::str::from_utf8(&b[start..self.i]).map_err(|e| ScanError {
                pos: start + e.valid_up_to(),
                msg: "invalid UTF-8 in a string",
            })?;
            out.push_str(seg);
            match b.get(self.i) {
                None => return self.err("unterminated string"),
                Some(b'"') => {
                    self.i += 1;
                    return Ok(());
                }
                Some(b'\\') => {
                    self.i += 1;
                    let Some(&e) = b.get(self.i) else {
                        return self.err("unterminated string");
                    };
                    self.i += 1;
                    let c = match e {
                        b'"' => '"',
                        b'\\' => '\\',
                        b'/' => '/',
                        b'b' => '\u{8}',
                        b'f' => '\u{c}',
                        b'n' => '\n',
                        b'r' => '\r',
                        b't' => '\t',
                        b'u' => {
                            let hi = self.hex4()?;
                            let cp = if (0xD800..0xDC00).contains(&hi) {
                                if !(b.get(self.i) == Some(&b'\\')
                                    && b.get(self.i + 1) == Some(&b'u'))
                                {
                                    return self.err("lone surrogate in a string");
                                }
                                self.i += 2;
                                let lo = self.hex4()?;
                                if !(0xDC00..0xE000).contains(&lo) {
                                    return self.err("lone surrogate in a string");
                                }
                                0x10000 + ((hi - 0xD800) << 10) + (lo - 0xDC00)
                            } else if (0xDC00..0xE000).contains(&hi) {
                                return self.err("lone surrogate in a string");
                            } else {
                                hi
                            };
                            match char::from_u32(cp) {
                                Some(c) => c,
                                None => return self.err("invalid escape"),
                            }
                        }
                        _ => {
                            self.i -= 1;
                            return self.err("invalid escape");
                        }
                    };
                    out.push(c);
                }
                Some(_) => return self.err("control character in a string"),
            }
        }
    }

    fn hex4(&mut self) -> Scan<u32> {
        let mut v = 0u32;
        for _ in 0..4 {
            let d = match self.b.get(self.i) {
                Some(c @ b'0'..=b'9') => c - b'0',
                Some(c @ b'a'..=b'f') => c - b'a' + 10,
                Some(c @ b'A'..=b'F') => c - b'A' + 10,
                _ => return self.err("invalid \\u escape"),
            };
            v = v * 16 + d as u32;
            self.i += 1;
        }
        Ok(v)
    }

    /// Skip a string (validated as [`Cursor::str`] would).
    pub fn skip_str(&mut self) -> Scan<()> {
        if self.plain_bytes()?.is_some() {
            return Ok(());
        }
        let mut out = std::mem::take(&mut self.scratch);
        out.clear();
        let r = self.escaped_str(&mut out);
        self.scratch = out;
        r
    }
}
