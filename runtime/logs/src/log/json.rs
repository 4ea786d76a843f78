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

use std::borrow::Cow;
use std::sync::LazyLock;

/// Where and why the scanner stopped.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ScanError {
    /// Byte offset into the record.
    pub pos: usize,
    pub msg: &'static str,
}

impl std::fmt::Display for ScanError {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "{} at byte {}", self.msg, self.pos)
    }
}

pub type Scan<T> = Result<T, ScanError>;

/// Containers nested deeper than this are rejected (the caller's fallback decides).
pub const MAX_DEPTH: usize = 100;

/// `1e0 ..= 1e308`, each the correctly rounded double (as `serde_json`'s literal table).
static POW10: LazyLock<[f64; 309]> = LazyLock::new(|| {
    let mut t = [0.0; 309];
    for (k, x) in t.iter_mut().enumerate() {
        *x = format!("1e{k}").parse().unwrap_or(f64::INFINITY);
    }
    t
});

const POW10_U64: [u64; 9] = [
    1,
    10,
    100,
    1_000,
    10_000,
    100_000,
    1_000_000,
    10_000_000,
    100_000_000,
];

/// A JSON number as `serde_json`'s parser classifies it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Num {
    U64(u64),
    I64(i64),
    F64(f64),
}

impl Num {
    /// What a `f64` field receives (`serde`'s primitive visitor casts integers).
    pub fn as_f64(self) -> f64 {
        match self {
            Num::U64(v) => v as f64,
            Num::I64(v) => v as f64,
            Num::F64(v) => v,
        }
    }
}

#[inline]
fn overflows_u64(sig: u64, digit: u64) -> bool {
    sig >= u64::MAX / 10 && (sig > u64::MAX / 10 || digit > u64::MAX % 10)
}

#[inline]
fn overflows_i32(exp: i32, digit: i32) -> bool {
    exp >= i32::MAX / 10 && (exp > i32::MAX / 10 || digit > i32::MAX % 10)
}

/// Eight ASCII digits (little-endian load) to their value.
#[inline]
fn parse_8digits(mut v: u64) -> u64 {
    const MASK: u64 = 0x0000_00FF_0000_00FF;
    const MUL1: u64 = 0x000F_4240_0000_0064; // 100 + (1_000_000 << 32)
    const MUL2: u64 = 0x0000_2710_0000_0001; // 1 + (10_000 << 32)
    v -= 0x3030_3030_3030_3030;
    v = (v * 10) + (v >> 8);
    ((v & MASK).wrapping_mul(MUL1) + ((v >> 16) & MASK).wrapping_mul(MUL2)) >> 32
}

/// `sig * 10^len(digits) + digits`, for an all-digit slice; the caller guarantees no overflow.
#[inline]
fn accumulate(mut sig: u64, mut d: &[u8]) -> u64 {
    while d.len() >= 8 {
        let mut w = [0u8; 8];
        w.copy_from_slice(&d[..8]);
        sig = sig * 100_000_000 + parse_8digits(u64::from_le_bytes(w));
        d = &d[8..];
    }
    for &c in d {
        sig = sig * 10 + (c - b'0') as u64;
    }
    sig
}

/// Little-endian load of 8 bytes at `i` (zero bytes past the end).
#[inline]
fn load8(b: &[u8], i: usize) -> u64 {
    let mut w = [0u8; 8];
    if i + 8 <= b.len() {
        w.copy_from_slice(&b[i..i + 8]);
    } else if i < b.len() {
        w[..b.len() - i].copy_from_slice(&b[i..]);
    }
    u64::from_le_bytes(w)
}

/// How many of the 8 bytes of `v` (lowest first) are ASCII digits before the first that is not.
#[inline]
fn leading_digits(v: u64) -> usize {
    let t = v ^ 0x3030_3030_3030_3030;
    let non_digit =
        (((t & 0x7F7F_7F7F_7F7F_7F7F) + 0x7676_7676_7676_7676) | t) & 0x8080_8080_8080_8080;
    (non_digit.trailing_zeros() / 8) as usize
}

/// The value of the first `n` (1..=8) digit bytes of `v` (lowest first).
#[inline]
fn digits_value(v: u64, n: usize) -> u64 {
    if n >= 8 {
        return parse_8digits(v);
    }
    // Move the digits to the high end and fill the low bytes with '0'.
    let shift = 8 * (8 - n) as u32;
    parse_8digits((v << shift) | (0x3030_3030_3030_3030u64 >> (64 - shift)))
}

/// A mask with the high bit set in (at least) the first byte of `x` that is `"`, `\\`, a control
/// character or not ASCII; zero when there is none.
#[inline]
fn special_bytes(x: u64) -> u64 {
    const ONES: u64 = 0x0101_0101_0101_0101;
    const HIGH: u64 = 0x8080_8080_8080_8080;
    let zero = |v: u64| v.wrapping_sub(ONES) & !v & HIGH;
    zero(x ^ (ONES * b'"' as u64))
        | zero(x ^ (ONES * b'\\' as u64))
        | (x.wrapping_sub(ONES * 0x20) & !x & HIGH)
        | (x & HIGH)
}

/// A number's grammar: negative, the integer digits' span, the fraction digits' span (if a
/// point), whether it has an exponent.
type Shape = (bool, (usize, usize), Option<(usize, usize)>, bool);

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
            pow10: &POW10,
            scratch: String::new(),
        }
    }

    #[inline]
    pub fn err<T>(&self, msg: &'static str) -> Scan<T> {
        Err(ScanError { pos: self.i, msg })
    }

    #[inline]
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

    // ---- strings ----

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

    // ---- numbers ----

    #[inline]
    fn digit_run(&mut self) -> usize {
        let start = self.i;
        while let Some(c) = self.b.get(self.i) {
            if c.is_ascii_digit() {
                self.i += 1;
            } else {
                break;
            }
        }
        self.i - start
    }

    /// Scan a number's grammar from the cursor: `(negative, int digits, frac digits (None:
    /// no point), has exponent)`, leaving the cursor after it.
    #[inline]
    fn number_shape(&mut self) -> Scan<Shape> {
        self.ws();
        let neg = self.peek() == Some(b'-');
        if neg {
            self.i += 1;
        }
        let i0 = self.i;
        match self.peek() {
            Some(b'0') => {
                self.i += 1;
                if self.peek().is_some_and(|c| c.is_ascii_digit()) {
                    return self.err("invalid number (leading zero)");
                }
            }
            Some(b'1'..=b'9') => {
                self.digit_run();
            }
            _ => return self.err("expected a number"),
        }
        let int = (i0, self.i);
        let mut frac = None;
        if self.peek() == Some(b'.') {
            self.i += 1;
            let f0 = self.i;
            if self.digit_run() == 0 {
                return self.err("invalid number (no digit after the point)");
            }
            frac = Some((f0, self.i));
        }
        let mut exp = false;
        if matches!(self.peek(), Some(b'e' | b'E')) {
            self.i += 1;
            if matches!(self.peek(), Some(b'+' | b'-')) {
                self.i += 1;
            }
            if self.digit_run() == 0 {
                return self.err("invalid number (no digit in the exponent)");
            }
            exp = true;
        }
        Ok((neg, int, frac, exp))
    }

    /// A digit run at the cursor, at most 8 long (SWAR): its length and value.
    #[inline]
    fn run8(&self, at: usize) -> (usize, u64) {
        let v = load8(self.b, at);
        let n = leading_digits(v);
        if n == 0 {
            return (0, 0);
        }
        (n, digits_value(v, n))
    }

    /// At `at` (an `e` or `E`): an exponent of 1 to 4 digits, its length (with the `e` and the
    /// sign) and signed value; `None` for anything else (the slow path decides).
    #[inline]
    fn small_exponent(&self, at: usize) -> Option<(usize, i32)> {
        let (neg, d0) = match self.b.get(at + 1) {
            Some(b'-') => (true, at + 2),
            Some(b'+') => (false, at + 2),
            _ => (false, at + 1),
        };
        let (n, v) = self.run8(d0);
        if n == 0 || n > 4 {
            return None;
        }
        let v = v as i32;
        Some((d0 + n - at, if neg { -v } else { v }))
    }

    /// A number, converted exactly as `serde_json` converts it.
    #[inline]
    pub fn number(&mut self) -> Scan<Num> {
        self.ws();
        let start = self.i;
        // Fast path: at most 8 integer and 8 fraction digits, no exponent (almost every
        // number a writer emits); anything else is parsed digit by digit as serde does.
        let neg = self.peek() == Some(b'-');
        let i0 = start + usize::from(neg);
        let (ni, int) = self.run8(i0);
        let leading_zero = ni > 1 && self.b[i0] == b'0';
        if ni == 0 || ni == 8 || leading_zero {
            return self.number_slow(start);
        }
        let mut i = i0 + ni;
        match self.b.get(i) {
            Some(b'.') => {
                let (nf, frac) = self.run8(i + 1);
                if nf == 0 || nf == 8 {
                    return self.number_slow(start);
                }
                i += 1 + nf;
                let sig = int * POW10_U64[nf] + frac;
                if matches!(self.b.get(i), Some(b'e' | b'E')) {
                    let Some((len, e)) = self.small_exponent(i) else {
                        return self.number_slow(start);
                    };
                    self.i = i + len;
                    // serde's exponent: the fraction's, then the written one.
                    return self.f64_from_parts(!neg, sig, e - nf as i32).map(Num::F64);
                }
                self.i = i;
                if frac == 0 {
                    // serde's (int * 10^nf) / 10^nf: an exact quotient, so `int` itself.
                    let f = int as f64;
                    return Ok(Num::F64(if neg { -f } else { f }));
                }
                self.f64_from_parts(!neg, sig, -(nf as i32)).map(Num::F64)
            }
            Some(b'e' | b'E') => {
                let Some((len, e)) = self.small_exponent(i) else {
                    return self.number_slow(start);
                };
                self.i = i + len;
                self.f64_from_parts(!neg, int, e).map(Num::F64)
            }
            _ => {
                self.i = i;
                Ok(if !neg {
                    Num::U64(int)
                } else if int == 0 {
                    Num::F64(-0.0)
                } else {
                    Num::I64(-(int as i64))
                })
            }
        }
    }

    #[cold]
    fn number_slow(&mut self, start: usize) -> Scan<Num> {
        self.i = start;
        let (neg, int, frac, exp) = self.number_shape()?;
        let ni = int.1 - int.0;
        let nf = frac.map_or(0, |f| f.1 - f.0);
        if exp || ni + nf > 19 {
            self.i = start;
            return self.number_exact();
        }
        let sig = accumulate(0, &self.b[int.0..int.1]);
        match frac {
            None => Ok(if !neg {
                Num::U64(sig)
            } else {
                let v = (sig as i64).wrapping_neg();
                if v >= 0 {
                    Num::F64(-(sig as f64))
                } else {
                    Num::I64(v)
                }
            }),
            Some((f0, f1)) => {
                let sig = accumulate(sig, &self.b[f0..f1]);
                self.f64_from_parts(!neg, sig, -(nf as i32)).map(Num::F64)
            }
        }
    }

    /// A number in a `f64` position.
    #[inline]
    pub fn f64(&mut self) -> Scan<f64> {
        self.number().map(Num::as_f64)
    }

    /// Skip a number in a `f64` position: the grammar, and the range (only an exponent or more
    /// than 19 integer digits can overflow, and only then is the value computed).
    #[inline]
    pub fn skip_f64(&mut self) -> Scan<()> {
        self.ws();
        let start = self.i;
        {
            let neg = self.peek() == Some(b'-');
            let i0 = start + usize::from(neg);
            let ni = leading_digits(load8(self.b, i0));
            if ni > 0 && ni < 8 && !(ni > 1 && self.b[i0] == b'0') {
                let mut i = i0 + ni;
                let mut ok = true;
                if self.b.get(i) == Some(&b'.') {
                    let nf = leading_digits(load8(self.b, i + 1));
                    ok = nf > 0 && nf < 8;
                    i += 1 + nf;
                }
                if ok && matches!(self.b.get(i), Some(b'e' | b'E')) {
                    // At most 7 integer digits: only an exponent above 300 can overflow.
                    match self.small_exponent(i) {
                        Some((len, e)) if e <= 300 => i += len,
                        _ => ok = false,
                    }
                }
                if ok {
                    self.i = i;
                    return Ok(());
                }
            }
        }
        let (_, int, _, exp) = self.number_shape()?;
        if exp || int.1 - int.0 > 19 {
            self.i = start;
            self.number_exact()?;
        }
        Ok(())
    }

    /// A number in a `u64` position (`frame`): a non-negative integer that fits.
    pub fn u64(&mut self) -> Scan<u64> {
        self.ws();
        let start = self.i;
        match self.number()? {
            Num::U64(v) => Ok(v),
            _ => Err(ScanError {
                pos: start,
                msg: "expected a non-negative integer",
            }),
        }
    }

    /// `serde_json`'s `parse_integer` and what follows, digit by digit.
    fn number_exact(&mut self) -> Scan<Num> {
        self.ws();
        let positive = if self.peek() == Some(b'-') {
            self.i += 1;
            false
        } else {
            true
        };
        match self.peek() {
            Some(b'0') => {
                self.i += 1;
                if self.peek().is_some_and(|c| c.is_ascii_digit()) {
                    return self.err("invalid number (leading zero)");
                }
                self.parse_number(positive, 0)
            }
            Some(c @ b'1'..=b'9') => {
                self.i += 1;
                let mut sig = (c - b'0') as u64;
                loop {
                    match self.peek() {
                        Some(c @ b'0'..=b'9') => {
                            let d = (c - b'0') as u64;
                            if overflows_u64(sig, d) {
                                return self.parse_long_integer(positive, sig).map(Num::F64);
                            }
                            self.i += 1;
                            sig = sig * 10 + d;
                        }
                        _ => return self.parse_number(positive, sig),
                    }
                }
            }
            _ => self.err("expected a number"),
        }
    }

    fn parse_number(&mut self, positive: bool, sig: u64) -> Scan<Num> {
        Ok(match self.peek() {
            Some(b'.') => Num::F64(self.parse_decimal(positive, sig, 0)?),
            Some(b'e' | b'E') => Num::F64(self.parse_exponent(positive, sig, 0)?),
            _ => {
                if positive {
                    Num::U64(sig)
                } else {
                    let neg = (sig as i64).wrapping_neg();
                    if neg >= 0 {
                        Num::F64(-(sig as f64))
                    } else {
                        Num::I64(neg)
                    }
                }
            }
        })
    }

    fn parse_decimal(&mut self, positive: bool, mut sig: u64, exp_before: i32) -> Scan<f64> {
        self.i += 1;
        let mut exp_after = 0i32;
        while let Some(c @ b'0'..=b'9') = self.peek() {
            let d = (c - b'0') as u64;
            if overflows_u64(sig, d) {
                return self.parse_decimal_overflow(positive, sig, exp_before + exp_after);
            }
            self.i += 1;
            sig = sig * 10 + d;
            exp_after -= 1;
        }
        if exp_after == 0 {
            return self.err("invalid number (no digit after the point)");
        }
        let exponent = exp_before + exp_after;
        match self.peek() {
            Some(b'e' | b'E') => self.parse_exponent(positive, sig, exponent),
            _ => self.f64_from_parts(positive, sig, exponent),
        }
    }

    fn parse_exponent(&mut self, positive: bool, sig: u64, starting_exp: i32) -> Scan<f64> {
        self.i += 1;
        let positive_exp = match self.peek() {
            Some(b'+') => {
                self.i += 1;
                true
            }
            Some(b'-') => {
                self.i += 1;
                false
            }
            _ => true,
        };
        let mut exp = match self.peek() {
            Some(c @ b'0'..=b'9') => {
                self.i += 1;
                (c - b'0') as i32
            }
            _ => return self.err("invalid number (no digit in the exponent)"),
        };
        while let Some(c @ b'0'..=b'9') = self.peek() {
            self.i += 1;
            let d = (c - b'0') as i32;
            if overflows_i32(exp, d) {
                return self.parse_exponent_overflow(positive, sig == 0, positive_exp);
            }
            exp = exp * 10 + d;
        }
        let final_exp = if positive_exp {
            starting_exp.saturating_add(exp)
        } else {
            starting_exp.saturating_sub(exp)
        };
        self.f64_from_parts(positive, sig, final_exp)
    }

    fn parse_exponent_overflow(
        &mut self,
        positive: bool,
        zero_sig: bool,
        positive_exp: bool,
    ) -> Scan<f64> {
        if !zero_sig && positive_exp {
            return self.err("number out of range");
        }
        self.digit_run();
        Ok(if positive { 0.0 } else { -0.0 })
    }

    fn parse_decimal_overflow(&mut self, positive: bool, sig: u64, exponent: i32) -> Scan<f64> {
        self.digit_run();
        match self.peek() {
            Some(b'e' | b'E') => self.parse_exponent(positive, sig, exponent),
            _ => self.f64_from_parts(positive, sig, exponent),
        }
    }

    fn parse_long_integer(&mut self, positive: bool, sig: u64) -> Scan<f64> {
        let mut exponent = 0i32;
        loop {
            match self.peek() {
                Some(b'0'..=b'9') => {
                    self.i += 1;
                    exponent = exponent.saturating_add(1);
                }
                Some(b'.') => return self.parse_decimal(positive, sig, exponent),
                Some(b'e' | b'E') => return self.parse_exponent(positive, sig, exponent),
                _ => return self.f64_from_parts(positive, sig, exponent),
            }
        }
    }

    /// `serde_json`'s `f64_from_parts` (without `float_roundtrip`).
    #[inline]
    fn f64_from_parts(&self, positive: bool, sig: u64, mut exponent: i32) -> Scan<f64> {
        let mut f = sig as f64;
        loop {
            match self.pow10.get(exponent.wrapping_abs() as usize) {
                Some(&pow) => {
                    if exponent >= 0 {
                        f *= pow;
                        if f.is_infinite() {
                            return self.err("number out of range");
                        }
                    } else {
                        f /= pow;
                    }
                    break;
                }
                None => {
                    if f == 0.0 {
                        break;
                    }
                    if exponent >= 0 {
                        return self.err("number out of range");
                    }
                    f /= 1e308;
                    exponent += 308;
                }
            }
        }
        Ok(if positive { f } else { -f })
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

#[cfg(test)]
mod tests {
    use super::*;

    fn serde_num(s: &str) -> Option<Num> {
        let v: serde_json::Value = serde_json::from_str(s).ok()?;
        let n = v.as_number()?;
        Some(if let Some(u) = n.as_u64() {
            Num::U64(u)
        } else if let Some(i) = n.as_i64() {
            Num::I64(i)
        } else {
            Num::F64(n.as_f64()?)
        })
    }

    fn ours(s: &str) -> Option<Num> {
        let mut c = Cursor::new(s.as_bytes());
        let n = c.number().ok()?;
        c.end().ok()?;
        Some(n)
    }

    fn same(a: Option<Num>, b: Option<Num>) -> bool {
        match (a, b) {
            (Some(Num::F64(x)), Some(Num::F64(y))) => x.to_bits() == y.to_bits(),
            (a, b) => a == b,
        }
    }

    #[test]
    fn eight_digits() {
        for s in ["00000000", "12345678", "99999999", "10000001", "00000009"] {
            let mut w = [0u8; 8];
            w.copy_from_slice(s.as_bytes());
            assert_eq!(
                parse_8digits(u64::from_le_bytes(w)),
                s.parse::<u64>().unwrap()
            );
        }
    }

    #[test]
    fn numbers_match_serde_json_bit_for_bit() {
        let fixed = [
            "0",
            "-0",
            "1",
            "-1",
            "0.0",
            "-0.0",
            "1e5",
            "1E+5",
            "1e-5",
            "-1.5e-300",
            "1e308",
            "1e309",
            "2e308",
            "1e-400",
            "0e999999999999",
            "1e999999999999",
            "-0e-5",
            "18446744073709551615",
            "18446744073709551616",
            "-9223372036854775808",
            "-9223372036854775809",
            "123456789012345678901234567890",
            "0.12345678901234567",
            "0.1234567890123456789012",
            "9007199254740993",
            "1.7976931348623157e308",
            "4.9e-324",
            "2.2250738585072014e-308",
            "00",
            "01",
            "1.",
            ".5",
            "-",
            "1e",
            "1e+",
            "+1",
            "1.5x",
            "-a",
            "0.000001234567890123456789",
            "12345678901234567890.5",
        ];
        for s in fixed {
            assert!(
                same(ours(s), serde_num(s)),
                "{s}: {:?} vs {:?}",
                ours(s),
                serde_num(s)
            );
        }
        // Random decimals of every length, signs and exponents.
        let mut x = 0x243f_6a88_85a3_08d3u64;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for _ in 0..200_000 {
            let r = next();
            let mut s = String::new();
            if r & 1 == 1 {
                s.push('-');
            }
            let int_len = 1 + (r >> 1) % 22;
            for k in 0..int_len {
                let d = (next() % 10) as u8;
                s.push((b'0' + if k == 0 && int_len > 1 { d.max(1) } else { d }) as char);
            }
            if r >> 8 & 1 == 1 {
                s.push('.');
                for _ in 0..1 + (r >> 9) % 24 {
                    s.push((b'0' + (next() % 10) as u8) as char);
                }
            }
            if r >> 16 & 3 == 0 {
                s.push('e');
                s.push_str(&format!("{}", (next() % 700) as i64 - 350));
            }
            assert!(
                same(ours(&s), serde_num(&s)),
                "{s}: {:?} vs {:?}",
                ours(&s),
                serde_num(&s)
            );
        }
        // Shortest round-trip forms of random doubles (what writers emit).
        for _ in 0..200_000 {
            let f = f64::from_bits(next());
            if !f.is_finite() {
                continue;
            }
            for s in [
                format!("{f}"),
                format!("{f:e}"),
                serde_json::to_string(&f).unwrap(),
            ] {
                assert!(same(ours(&s), serde_num(&s)), "{s}");
            }
        }
    }

    #[test]
    fn skipping_validates() {
        let ok = [
            r#"{"a":[1,2,{"b":null}],"c":"\u00e9\ud83d\ude00"}"#,
            "[]",
            "{}",
            " true ",
            "-0.5e-3",
            r#""\"\\\/\b\f\n\r\t""#,
        ];
        for s in ok {
            let mut c = Cursor::new(s.as_bytes());
            assert!(c.skip_value().and_then(|_| c.end()).is_ok(), "{s}");
        }
        let bad = [
            "{",
            "[1,]",
            "{\"a\" 1}",
            "{\"a\":1,}",
            "tru",
            "nul",
            "01",
            "1.",
            "\"abc",
            "\"\\x\"",
            "\"\\ud800\"",
            "\"\u{1}\"",
            "[1 2]",
            "{1:2}",
            "\"\\u12\"",
        ];
        for s in bad {
            let mut c = Cursor::new(s.as_bytes());
            assert!(c.skip_value().and_then(|_| c.end()).is_err(), "{s}");
        }
        let deep = "[".repeat(MAX_DEPTH + 5) + &"]".repeat(MAX_DEPTH + 5);
        assert!(Cursor::new(deep.as_bytes()).skip_value().is_err());
        let mut c = Cursor::new(b"\"\xff\"");
        assert!(c.skip_str().is_err());
    }

    #[test]
    fn strings_unescape() {
        let mut c = Cursor::new(br#""a\u00e9\ud83d\ude00\n" "plain""#);
        assert_eq!(c.str().unwrap(), "a\u{e9}\u{1F600}\n");
        assert_eq!(c.str().unwrap(), "plain");
    }
}
