//! Byte tests on eight bytes at a time (a little-endian `u64` load; SWAR): digit runs and
//! their values, and the bytes a string scan stops at.

/// Eight ASCII digits (little-endian load) to their value.
#[inline]
pub(super) fn parse_8digits(mut v: u64) -> u64 {
    const MASK: u64 = 0x0000_00FF_0000_00FF;
    const MUL1: u64 = 0x000F_4240_0000_0064; // 100 + (1_000_000 << 32)
    const MUL2: u64 = 0x0000_2710_0000_0001; // 1 + (10_000 << 32)
    v -= 0x3030_3030_3030_3030;
    v = (v * 10) + (v >> 8);
    ((v & MASK).wrapping_mul(MUL1) + ((v >> 16) & MASK).wrapping_mul(MUL2)) >> 32
}

/// `sig * 10^len(digits) + digits`, for an all-digit slice; the caller guarantees no overflow.
#[inline]
pub(super) fn accumulate(mut sig: u64, mut d: &[u8]) -> u64 {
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
pub(super) fn load8(b: &[u8], i: usize) -> u64 {
    let mut w = [0u8; 8];
    if i + 8 <= b.len() {
        w.copy_from_slice(&b[i..i + 8]);
    } else if i < b.len() {
        w[..b.len() - i].copy_from_slice(&b[i..]);
    }
    u64::from_le_bytes(w)
}

/// Little-endian load of the 8 bytes at `i`, which the caller has checked are in bounds.
#[inline(always)]
pub(super) fn load8_in(b: &[u8], i: usize) -> u64 {
    let mut w = [0u8; 8];
    w.copy_from_slice(&b[i..i + 8]);
    u64::from_le_bytes(w)
}

/// How many of the 8 bytes of `v` (lowest first) are ASCII digits before the first that is not.
#[inline]
pub(super) fn leading_digits(v: u64) -> usize {
    let t = v ^ 0x3030_3030_3030_3030;
    let non_digit =
        (((t & 0x7F7F_7F7F_7F7F_7F7F) + 0x7676_7676_7676_7676) | t) & 0x8080_8080_8080_8080;
    (non_digit.trailing_zeros() / 8) as usize
}

/// The value of the first `n` (1..=8) digit bytes of `v` (lowest first).
#[inline]
pub(super) fn digits_value(v: u64, n: usize) -> u64 {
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
pub(super) fn special_bytes(x: u64) -> u64 {
    const ONES: u64 = 0x0101_0101_0101_0101;
    const HIGH: u64 = 0x8080_8080_8080_8080;
    let zero = |v: u64| v.wrapping_sub(ONES) & !v & HIGH;
    zero(x ^ (ONES * b'"' as u64))
        | zero(x ^ (ONES * b'\\' as u64))
        | (x.wrapping_sub(ONES * 0x20) & !x & HIGH)
        | (x & HIGH)
}
