//! Numbers: their grammar, skipping them, and converting them exactly as `serde_json` does
//! (its default, without `float_roundtrip`).

use super::swar::{accumulate, digits_value, leading_digits, load8, load8_in};
use super::{Cursor, Scan, ScanError};
use std::sync::LazyLock;

/// `1e0 ..= 1e308`, each the correctly rounded double (as `serde_json`'s literal table).
pub(super) static POW10: LazyLock<[f64; 309]> = LazyLock::new(|| {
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

/// `10^0 ..= 10^7`, each exactly representable.
const SMALL_POW10: [f64; 8] = [1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7];

/// `serde_json`'s `f64_from_parts(!neg, sig, -nf)` for the fast path's shape (at most 7
/// integer and 7 fraction digits, no exponent), without its branches: `sig < 10^14 < 2^53`
/// converts exactly and `10^nf` is exact, so serde's one division `sig / 10^nf` is this one
/// (a zero fraction gives the integer exactly); the quotient is not negative, so setting the
/// sign bit is serde's negation (`-0.0` included). `tests.rs` checks it against serde on every
/// shape it takes.
#[inline]
pub(super) fn decimal_fast(neg: bool, sig: u64, nf: usize) -> f64 {
    debug_assert!(sig < 1 << 53 && nf < 8);
    let q = (sig as i64 as f64) / SMALL_POW10[nf & 7];
    f64::from_bits(q.to_bits() | (u64::from(neg) << 63))
}

/// A bit per byte of `b` (bit `k` for `b[k]`) that is set when the byte is not an ASCII digit:
/// SSE2 on x86-64 (five instructions for the sixteen bytes), [`non_digits16_scalar`]
/// elsewhere.
#[inline(always)]
pub(super) fn non_digits16(b: &[u8; 16]) -> u32 {
    #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
    {
        !sse2::digits(safe_arch::load_unaligned_m128i(b)) & 0xFFFF
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "sse2")))]
    {
        non_digits16_scalar(b)
    }
}

/// The SSE2 byte tests of [`non_digits16`] and [`masks`].
#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
mod sse2 {
    use safe_arch::{
        cmp_eq_mask_i8_m128i, m128i, max_u8_m128i, move_mask_i8_m128i, set_splat_i8_m128i,
        sub_i8_m128i,
    };

    /// A bit per byte of `v` that is an ASCII digit: a byte that `- '0'` takes to 0..=9,
    /// max(t, 9) == 9.
    #[inline(always)]
    pub(super) fn digits(v: m128i) -> u32 {
        let t = sub_i8_m128i(v, set_splat_i8_m128i(b'0' as i8));
        let nine = set_splat_i8_m128i(9);
        move_mask_i8_m128i(cmp_eq_mask_i8_m128i(max_u8_m128i(t, nine), nine)) as u32 & 0xFFFF
    }

    /// A bit per byte of `v` that is `c`.
    #[inline(always)]
    pub(super) fn bytes(v: m128i, c: u8) -> u32 {
        move_mask_i8_m128i(cmp_eq_mask_i8_m128i(v, set_splat_i8_m128i(c as i8))) as u32 & 0xFFFF
    }
}

/// [`non_digits16`] byte by byte (the other targets' path, and the reference it is tested
/// against).
#[cfg_attr(all(target_arch = "x86_64", target_feature = "sse2"), allow(dead_code))]
pub(super) fn non_digits16_scalar(b: &[u8; 16]) -> u32 {
    let mut m = 0u32;
    for (k, &c) in b.iter().enumerate() {
        m |= u32::from(!c.is_ascii_digit()) << k;
    }
    m
}

/// Masks of the bytes of a 64-byte window (bit `k` for byte `k`): digits, `.`, `,`, `]`,
/// `-`, `0`.
#[derive(Default)]
struct Masks {
    digit: u64,
    point: u64,
    comma: u64,
    close: u64,
    minus: u64,
    zero: u64,
}

/// Adds to `m` the masks of `w`'s sixteen-byte blocks `blocks` (of 0..4): SSE2 on x86-64,
/// byte by byte elsewhere.
#[inline(always)]
fn add_masks(m: &mut Masks, w: &[u8; 80], blocks: std::ops::Range<usize>) {
    for k in blocks {
        let mut a = [0u8; 16];
        a.copy_from_slice(&w[16 * k..16 * k + 16]);
        #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
        {
            let v = safe_arch::load_unaligned_m128i(&a);
            let at = |x: u32| u64::from(x) << (16 * k);
            m.digit |= at(sse2::digits(v));
            m.point |= at(sse2::bytes(v, b'.'));
            m.comma |= at(sse2::bytes(v, b','));
            m.close |= at(sse2::bytes(v, b']'));
            m.minus |= at(sse2::bytes(v, b'-'));
            m.zero |= at(sse2::bytes(v, b'0'));
        }
        #[cfg(not(all(target_arch = "x86_64", target_feature = "sse2")))]
        for (j, &c) in a.iter().enumerate() {
            let bit = 1u64 << (16 * k + j);
            m.digit |= if c.is_ascii_digit() { bit } else { 0 };
            m.point |= if c == b'.' { bit } else { 0 };
            m.comma |= if c == b',' { bit } else { 0 };
            m.close |= if c == b']' { bit } else { 0 };
            m.minus |= if c == b'-' { bit } else { 0 };
            m.zero |= if c == b'0' { bit } else { 0 };
        }
    }
}

/// Bit `k` of the result: the parity of bits `0..=k` of `x`.
#[inline(always)]
fn prefix_xor(mut x: u64) -> u64 {
    x ^= x << 1;
    x ^= x << 2;
    x ^= x << 4;
    x ^= x << 8;
    x ^= x << 16;
    x ^= x << 32;
    x
}

/// The body of a writer-form array of `N` numbers starting at `s` (just after its `[`), when
/// its `]` is among the 64 bytes from `s` (and 80 bytes are left): `Some(None)` when it is not
/// `N` numbers of the common shape separated by `,` (the caller then leaves it to the general
/// grammar), `Some(Some((end, values)))` with the position after `]` when it is; `None` when
/// the array is longer (or too near the end) for this path. The grammar is checked on the
/// masks of the whole window at once: only digits, `.`, `,` and `-` before the `]`; `N - 1`
/// commas; a `-` only where a number starts and a digit after it; a digit at the start of
/// every integer part, on both sides of every point and before every `,` and the `]`; points
/// and separators alternating (exactly one point in every number: the parity of the points and
/// separators seen is odd at each point and even at each separator); no run of eight digits;
/// no integer part that starts with `0` and goes on with a digit. Values are converted from
/// the positions the masks give, as [`Cursor::common_array`]'s loop converts them.
#[inline(always)]
fn array_by_masks<const N: usize, const CONVERT: bool>(
    b: &[u8],
    s: usize,
) -> Option<Option<(usize, [f64; N])>> {
    let w: &[u8; 80] = b.get(s..s + 80)?.try_into().ok()?;
    // The first 32 bytes, and the next 32 only when the `]` is not among them.
    let mut m = Masks::default();
    add_masks(&mut m, w, 0..2);
    if m.close == 0 {
        add_masks(&mut m, w, 2..4);
    }
    if m.close == 0 {
        return None;
    }
    let cp = m.close.trailing_zeros();
    let r = (1u64 << cp) - 1;
    let sep = (m.comma & r) | (1u64 << cp);
    let starts = (1 | (m.comma << 1)) & r;
    let minus = m.minus & r;
    let ints = (starts & !minus) | (minus << 1);
    let point = m.point & r;
    let parity = prefix_xor(point | sep);
    let runs = {
        let a = m.digit & (m.digit >> 1);
        let a = a & (a >> 2);
        a & (a >> 4)
    };
    let bad = ((m.digit | m.point | m.comma | m.minus) & r) ^ r
        | (minus & !starts)
        | (ints & !m.digit)
        | ((point << 1) & !m.digit)
        | ((point >> 1) & !m.digit)
        | ((sep >> 1) & !m.digit)
        | (point & !parity)
        | (sep & parity)
        | (runs & r)
        | (ints & m.zero & (m.digit >> 1));
    if bad != 0 || cp < 3 || (m.comma & r).count_ones() as usize != N - 1 {
        return Some(None);
    }
    let mut out = [0.0; N];
    if CONVERT {
        let at8 = |a: u32| {
            let a = (a & 63) as usize;
            let mut x = [0u8; 8];
            x.copy_from_slice(&w[a..a + 8]);
            u64::from_le_bytes(x)
        };
        let (mut ints, mut point, mut sep) = (ints, point, sep);
        for x in out.iter_mut() {
            let (i0, pp, e) = (
                ints.trailing_zeros(),
                point.trailing_zeros(),
                sep.trailing_zeros(),
            );
            ints &= ints.wrapping_sub(1);
            point &= point.wrapping_sub(1);
            sep &= sep.wrapping_sub(1);
            let neg = i0 > 0 && (minus >> (i0 - 1)) & 1 == 1;
            let ni = (pp - i0) as usize;
            let nf = (e - pp - 1) as usize;
            let int = if ni == 1 {
                u64::from(w[(i0 & 63) as usize] - b'0')
            } else {
                digits_value(at8(i0), ni)
            };
            let frac = digits_value(at8(pp + 1), nf);
            *x = decimal_fast(neg, int * POW10_U64[nf & 7] + frac, nf);
        }
    }
    Some(Some((s + cp as usize + 1, out)))
}

/// A number's grammar: negative, the integer digits' span, the fraction digits' span (if a
/// point), whether it has an exponent.
type Shape = (bool, (usize, usize), Option<(usize, usize)>, bool);

impl Cursor<'_> {
    #[inline]
    pub(super) fn digit_run(&mut self) -> usize {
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
    pub(super) fn number_shape(&mut self) -> Scan<Shape> {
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

    /// The writer's common shape at the cursor, `-?D{1,7}.D{1,7}` (no leading zero, no
    /// exponent after it), with at least 17 bytes left: the end of the number and its value
    /// as [`decimal_fast`] converts it (serde's conversion for this shape); `None` for anything
    /// else, nothing consumed. Small enough to inline at every `f64` position, so the common
    /// number costs no call; one load per digit run (the 17 bytes make both loads in bounds).
    #[inline(always)]
    fn common_decimal(&self) -> Option<(usize, f64)> {
        let b = self.b;
        let start = self.i;
        if start + 17 > b.len() {
            return None;
        }
        let neg = b[start] == b'-';
        let i0 = start + usize::from(neg);
        let v = load8_in(b, i0);
        let ni = leading_digits(v);
        // `ni` is at most 8; a run of 8 or a leading zero leave it to the general path.
        if ni == 0 || ni == 8 || b[i0 + ni] != b'.' || (ni > 1 && v as u8 == b'0') {
            return None;
        }
        let f0 = i0 + ni + 1;
        let w = load8_in(b, f0);
        let nf = leading_digits(w);
        if nf == 0 || nf == 8 {
            return None;
        }
        let end = f0 + nf;
        if b[end] | 0x20 == b'e' {
            return None;
        }
        // One integer digit (`0.`, `-0.`, `1.`: most of a pose's numbers) needs no SWAR.
        let int = if ni == 1 {
            u64::from(v as u8 - b'0')
        } else {
            digits_value(v, ni)
        };
        let sig = int * POW10_U64[nf] + digits_value(w, nf);
        Some((end, decimal_fast(neg, sig, nf)))
    }

    /// The common shape's grammar only (as [`Cursor::common_decimal`], without converting):
    /// the end of the number.
    #[inline(always)]
    fn common_decimal_end(&self) -> Option<usize> {
        let b = self.b;
        let start = self.i;
        if start + 17 > b.len() {
            return None;
        }
        let i0 = start + usize::from(b[start] == b'-');
        let v = load8_in(b, i0);
        let ni = leading_digits(v);
        if ni == 0 || ni == 8 || b[i0 + ni] != b'.' || (ni > 1 && v as u8 == b'0') {
            return None;
        }
        let f0 = i0 + ni + 1;
        let nf = leading_digits(load8_in(b, f0));
        let end = f0 + nf;
        if nf == 0 || nf == 8 || b[end] | 0x20 == b'e' {
            return None;
        }
        Some(end)
    }

    /// A whole array of exactly `N` numbers in the writer's form at the cursor: `[x,x,...,x]`
    /// with no whitespace and every number in the common shape (as
    /// [`Cursor::common_decimal`]: `-?D{1,7}.D{1,7}`, no leading zero, no exponent). Its values
    /// (converted as [`decimal_fast`] converts them when `CONVERT`, else zeros) with the cursor
    /// moved past `]`; `None` for anything else, nothing consumed (the general path then reads
    /// it and decides). One loop with the cursor in registers: each number is read from a
    /// 32-byte window at its start (it and the byte after it fit in 17), as two eight-byte
    /// loads and the byte after it, which must be the `,` or `]` that follows (so an exponent,
    /// an eighth digit or whitespace all leave it to the general path). Out of line, one copy
    /// per length and mode, so its constants stay in registers.
    #[inline(never)]
    pub fn common_array<const N: usize, const CONVERT: bool>(&mut self) -> Option<[f64; N]> {
        /// Eight bytes of the window from `a` (< 16: the mask is a no-op for every offset
        /// used, and lets the bound be proved).
        #[inline(always)]
        fn at8(win: &[u8; 32], a: usize) -> u64 {
            let a = a & 15;
            let mut w = [0u8; 8];
            w.copy_from_slice(&win[a..a + 8]);
            u64::from_le_bytes(w)
        }
        let b = self.b;
        let mut i = self.i;
        if b.get(i) != Some(&b'[') {
            return None;
        }
        i += 1;
        // Long arrays (a rotation matrix) that close within 64 bytes: the whole array at once,
        // from its byte masks (for three or four numbers the loop below is cheaper).
        if N >= 6 {
            if let Some(r) = array_by_masks::<N, CONVERT>(b, i) {
                let (end, out) = r?;
                self.i = end;
                return Some(out);
            }
        }
        let mut out = [0.0; N];
        for (k, x) in out.iter_mut().enumerate() {
            let win: &[u8; 32] = b.get(i..i + 32)?.try_into().ok()?;
            let neg = win[0] == b'-';
            let i0 = usize::from(neg);
            // Of the sixteen bytes after the sign, the first that is not a digit must be the
            // point (after 1 to 7 digits), the second the `,` or `]` (after 1 to 7 more).
            let mut w16 = [0u8; 16];
            w16.copy_from_slice(&win[(i0 & 1)..(i0 & 1) + 16]);
            let m = non_digits16(&w16);
            let ni = m.trailing_zeros() as usize;
            let end = (m & m.wrapping_sub(1)).trailing_zeros() as usize;
            let nf = end.wrapping_sub(ni + 1);
            let close = if k + 1 == N { b']' } else { b',' };
            if ni.wrapping_sub(1) >= 7
                || nf.wrapping_sub(1) >= 7
                || w16[ni & 15] != b'.'
                || w16[end & 15] != close
                || (ni > 1 && w16[0] == b'0')
            {
                return None;
            }
            if CONVERT {
                let int = if ni == 1 {
                    u64::from(w16[0] - b'0')
                } else {
                    digits_value(at8(win, i0), ni)
                };
                let frac = digits_value(at8(win, i0 + ni + 1), nf);
                *x = decimal_fast(neg, int * POW10_U64[nf & 7] + frac, nf);
            }
            i += i0 + end + 1;
        }
        self.i = i;
        Some(out)
    }

    /// [`Cursor::common_array`], converting when `convert`.
    #[inline(always)]
    pub fn common_array_if<const N: usize>(&mut self, convert: bool) -> Option<[f64; N]> {
        if convert {
            self.common_array::<N, true>()
        } else {
            self.common_array::<N, false>()
        }
    }

    /// A number, converted exactly as `serde_json` converts it.
    #[inline]
    pub fn number(&mut self) -> Scan<Num> {
        self.ws();
        if let Some((end, x)) = self.common_decimal() {
            self.i = end;
            return Ok(Num::F64(x));
        }
        self.number_general()
    }

    /// [`Cursor::number`] past the common shape (whitespace skipped).
    #[inline(never)]
    fn number_general(&mut self) -> Scan<Num> {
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
                Ok(Num::F64(decimal_fast(neg, sig, nf)))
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
    #[inline(always)]
    pub fn f64(&mut self) -> Scan<f64> {
        self.ws();
        if let Some((end, x)) = self.common_decimal() {
            self.i = end;
            return Ok(x);
        }
        self.number_general().map(Num::as_f64)
    }

    /// Skip a number in a `f64` position: the grammar, and the range (only an exponent or more
    /// than 19 integer digits can overflow, and only then is the value computed).
    #[inline(always)]
    pub fn skip_f64(&mut self) -> Scan<()> {
        self.ws();
        if let Some(end) = self.common_decimal_end() {
            self.i = end;
            return Ok(());
        }
        self.skip_f64_general()
    }

    /// [`Cursor::skip_f64`] past the common shape (whitespace skipped).
    #[inline(never)]
    fn skip_f64_general(&mut self) -> Scan<()> {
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
}
