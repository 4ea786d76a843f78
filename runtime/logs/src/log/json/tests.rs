//! The scanner against `serde_json`: numbers bit for bit, skipping, strings.

use super::number::decimal_fast;
use super::swar::parse_8digits;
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
    let alone = c.number().ok().filter(|_| c.end().is_ok());
    // Followed by more of a record: the common-shape path (taken only with 17 bytes from the
    // number's start) and the general one must agree, and `f64` and `skip_f64` with `number`.
    let long = format!("{s},00000000000000000000");
    let mut c = Cursor::new(long.as_bytes());
    let n = c.number().ok().filter(|_| c.i == s.len());
    assert!(same(n, alone), "{s}: {n:?} followed, {alone:?} alone");
    let mut c = Cursor::new(long.as_bytes());
    let x = c.f64().ok().filter(|_| c.i == s.len());
    assert_eq!(x.map(f64::to_bits), n.map(|n| n.as_f64().to_bits()), "{s}");
    let mut c = Cursor::new(long.as_bytes());
    let skipped = c.skip_f64().is_ok() && c.i == s.len();
    assert_eq!(skipped, n.is_some(), "{s}");
    alone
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

/// The fast path's shape (at most 7 integer and 7 fraction digits, no exponent: what writers
/// emit), every digit count with either sign, zero and non-zero fractions, trailing zeros:
/// `decimal_fast` and the cursor's whole number path against serde, bit for bit.
#[test]
fn fast_decimals_match_serde_json_bit_for_bit() {
    let mut x = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    for ni in 1..=7usize {
        for nf in 1..=7usize {
            for k in 0..4000 {
                let r = next();
                let digits = |n: usize, r: u64, lead: bool| -> String {
                    let mut s = String::new();
                    let mut v = r;
                    for j in 0..n {
                        let d = (v % 10) as u8;
                        v = (v / 10) ^ v.rotate_left(17);
                        let d = if lead && j == 0 && n > 1 { d.max(1) } else { d };
                        s.push((b'0' + d) as char);
                    }
                    s
                };
                let int = digits(ni, r, true);
                // Every tenth: a zero fraction (`1.0`, `-0.000`), else random digits.
                let frac = if k % 10 == 0 {
                    "0".repeat(nf)
                } else {
                    digits(nf, next(), false)
                };
                let s = format!("{}{int}.{frac}", if r >> 63 == 1 { "-" } else { "" });
                assert!(same(ours(&s), serde_num(&s)), "{s}");
                let sig: u64 = format!("{int}{frac}").parse().unwrap();
                let want = serde_num(&s).map(|n| n.as_f64()).unwrap();
                assert_eq!(
                    decimal_fast(s.starts_with('-'), sig, nf).to_bits(),
                    want.to_bits(),
                    "{s}"
                );
            }
        }
    }
    for s in [
        "0.0",
        "-0.0",
        "-0.0000000",
        "9999999.9999999",
        "-1.0",
        "0.5",
        "-0.1",
    ] {
        assert!(same(ours(s), serde_num(s)), "{s}");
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

/// The sixteen-byte digit classifier (SSE2 on x86-64) against the byte-by-byte one, on every
/// byte value at every position and on random windows.
#[test]
fn non_digit_masks_agree() {
    use super::number::{non_digits16, non_digits16_scalar};
    for v in 0..=255u8 {
        for k in 0..16 {
            let mut w = *b"0123456789012345";
            w[k] = v;
            assert_eq!(non_digits16(&w), non_digits16_scalar(&w), "{w:?}");
        }
    }
    let mut x = 0x1234_5678_9abc_def1u64;
    for _ in 0..100_000 {
        let mut w = [0u8; 16];
        for b in w.iter_mut() {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            *b = if x % 3 == 0 {
                (x >> 8) as u8
            } else {
                b'0' + (x >> 8) as u8 % 12
            };
        }
        assert_eq!(non_digits16(&w), non_digits16_scalar(&w), "{w:?}");
    }
}

/// `common_array` (the writer's whole arrays, no whitespace) against serde on arrays of the
/// writer's numbers and near misses (an eighth digit, a leading zero, an exponent, a missing
/// digit, whitespace, a wrong length, a wrong closing byte): when it reads an array it reads
/// serde's values bit for bit and stops where the array ends; whatever serde rejects as
/// `[f64; N]` it leaves alone (`None`, nothing consumed).
#[test]
fn common_arrays_match_serde_json() {
    let mut x = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    fn check<const N: usize>(text: &str) -> bool {
        // Followed by more of a record, as in a frame (the loop needs 32 bytes left at each
        // number, the byte-mask path 80 after the `[`).
        let long = format!("{text},\"next\":{}", "0".repeat(96));
        let serde: Option<Vec<f64>> = serde_json::from_str::<Vec<f64>>(text)
            .ok()
            .filter(|v| v.len() == N);
        for convert in [true, false] {
            let mut c = Cursor::new(long.as_bytes());
            let got = c.common_array_if::<N>(convert);
            match got {
                Some(v) => {
                    let want = serde.clone().unwrap_or_else(|| panic!("accepted {text}"));
                    assert_eq!(c.i, text.len(), "{text}");
                    if convert {
                        let bits = |a: &[f64]| a.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                        assert_eq!(bits(&v), bits(&want), "{text}");
                    }
                }
                None => assert_eq!(c.i, 0, "{text}"),
            }
        }
        let mut c = Cursor::new(long.as_bytes());
        c.common_array_if::<N>(true).is_some()
    }
    // Hand-made near misses of nine numbers (the byte-mask path), and arrays too long for it.
    let ok9 = "1.0,0.0,0.0,0.0,1.0,0.0,0.0,0.0,1.0";
    for bad in [
        "1.0,0.0,0.0,0.0,1.0,0.0,0.0,0.0,1.0,",
        "1.0,0.0,0.0,0.0,1.0,0.0,0.0,0.0",
        "1.0,0.0,0.0,0.0,1.2.0,0.0,0.0,0.0,1.0",
        "1.0,0.0,0.0,0.0,10,0.0,0.0,0.0,1.0",
        "1.0,0.0,0.0,0.0,-,0.0,0.0,0.0,1.0",
        "1.0,0.0,0.0,0.0,1-0.0,0.0,0.0,0.0,1.0",
        "1.0,0.0,0.0,0.0,--1.0,0.0,0.0,0.0,1.0",
        "1.0,0.0,0.0,0.0,00.5,0.0,0.0,0.0,1.0",
        "1.0,0.0,0.0,0.0,.5,0.0,0.0,0.0,1.0",
        "1.0,0.0,0.0,0.0,5.,0.0,0.0,0.0,1.0",
        "1.0,0.0,0.0,0.0,12345678.0,0.0,0.0,0.0,1.0",
        "1.0,0.0,0.0,0.0,1.12345678,0.0,0.0,0.0,1.0",
        "1.0,0.0,0.0,0.0,1.0e1,0.0,0.0,0.0,1.0",
        "1.0,0.0,0.0,0.0,1.0 ,0.0,0.0,0.0,1.0",
        "1.0,0.0,0.0,0.0,1.0,,0.0,0.0,1.0",
        ",1.0,0.0,0.0,0.0,1.0,0.0,0.0,0.0,1.0",
        "1.0,0.0,0.0,0.0,1.0,0.0,0.0,0.0,1.0-",
        // Valid JSON, but not the common shape (the general path reads these).
        "1.0,0.0,0.0,0.0,1.0,0.0,0.0,0.0,1",
        "1,0.0,0.0,0.0,1.0,0.0,0.0,0.0,1.0",
    ] {
        assert!(!check::<9>(&format!("[{bad}]")), "{bad}");
    }
    assert!(check::<9>(&format!("[{ok9}]")));
    assert!(check::<9>(
        "[-0.0,-1.0,0.0,-0.461749,-0.887011,0.0,-0.887011,0.461749,1234567.7654321]"
    ));
    assert!(check::<9>("[-1234567.7654321,-1234567.7654321,-1234567.7654321,-1234567.7654321,-1234567.7654321,-1234567.7654321,-1234567.7654321,-1234567.7654321,-1234567.7654321]"));
    let mut taken = 0;
    let n = 60_000;
    for k in 0..n {
        let len = [3, 4, 9][k % 3] + usize::from(next() % 20 == 0) - usize::from(next() % 20 == 0);
        let nums: Vec<String> = (0..len)
            .map(|_| {
                let r = next();
                let ni = 1 + (r % 8) as usize;
                let nf = 1 + ((r >> 8) % 8) as usize;
                let mut s: String = if r >> 60 == 0 { "-".into() } else { "".into() };
                for j in 0..ni {
                    let d = ((r >> (16 + 3 * j)) % 10) as u8;
                    let d = if j == 0 && ni > 1 && (r >> 40) % 16 != 0 {
                        d.max(1)
                    } else {
                        d
                    };
                    s.push((b'0' + d) as char);
                }
                match (r >> 44) % 32 {
                    0 => return s,                   // no point
                    1 => return format!("{s}."),     // no fraction digit
                    2 => return format!("{s}.5e-3"), // an exponent
                    3 => return format!(" {s}.0"),   // whitespace
                    4 => return format!("{s}.0 "),
                    5 => return "-".into(),
                    _ => {}
                }
                s.push('.');
                for j in 0..nf {
                    s.push((b'0' + ((r >> (2 + 5 * j)) % 10) as u8) as char);
                }
                s
            })
            .collect();
        let close = if next() % 50 == 0 { "}" } else { "]" };
        let text = format!("[{}{close}", nums.join(","));
        let read = match len {
            3 => check::<3>(&text),
            4 => check::<4>(&text),
            9 => check::<9>(&text),
            _ => check::<3>(&text) || check::<4>(&text) || check::<9>(&text),
        };
        taken += usize::from(read);
    }
    // Most arrays of the writer's numbers are read by the fast path itself.
    assert!(taken * 10 > n, "{taken} of {n}");
}
