//! Interned names: every distinct name of a file is stored once, and the stages refer to it by
//! a [`Sym`] (an index), so reading, comparing and looking up a name never allocates.
//!
//! BDDL is case-insensitive. A [`Names`] table maps each *spelling* met in the text to the
//! symbol of its lower-cased form, so `Bowl_1` and `bowl_1` are one symbol and the lower-casing
//! is done once per distinct spelling, not once per occurrence.

use hashbrown::HashTable;
use std::fmt;

/// A name in one [`Names`] table. Symbols from one table mean nothing in another.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Sym(u32);

impl Sym {
    /// Position of the symbol in its table (symbols are numbered from 0 as they are met).
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

impl fmt::Debug for Sym {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "sym{}", self.0)
    }
}

/// One spelling: a range of `Names::buf` and the symbol it reads as.
#[derive(Clone, Copy)]
struct Spelling {
    start: u32,
    end: u32,
    sym: Sym,
}

/// The names of one file, lower-cased; see the module doc.
#[derive(Clone, Default)]
pub struct Names {
    /// Every stored text, back to back: the lower-cased form of each symbol, and each spelling
    /// that differs from it.
    buf: String,
    /// `syms[s]`: the range of `buf` holding symbol `s`'s text.
    syms: Vec<(u32, u32)>,
    /// Every spelling met (lower-cased forms included), by the hash of its text.
    table: HashTable<Spelling>,
}

/// A name's hash: eight bytes at a time with FxHash's multiplier (a short tail read as one
/// overlapping word, not byte by byte), then folded so that both the low bits (the bucket) and
/// the top seven (the tag) of `HashTable` depend on the input. Names are short, so this is a
/// few multiplies where a general hasher is a call per byte slice. Texts of up to 3 bytes hash
/// their first, middle and last byte, which is all of them.
#[inline(always)]
fn hash(text: &str) -> u64 {
    const K: u64 = 0xf135_7aea_2e62_a9c5;
    let b = text.as_bytes();
    let n = b.len();
    let mut h = n as u64;
    if n >= 8 {
        let mut i = 0;
        while i + 8 < n {
            h = (h ^ load8(b, i)).wrapping_mul(K).rotate_left(26);
            i += 8;
        }
        // The last eight bytes, overlapping the word before when `n` is not a multiple of 8
        // (the length, mixed in first, tells such texts apart).
        h = (h ^ load8(b, n - 8)).wrapping_mul(K).rotate_left(26);
    } else if n >= 4 {
        let lo = load4(b, 0) as u64;
        let hi = load4(b, n - 4) as u64;
        h = (h ^ (lo | hi << 32)).wrapping_mul(K).rotate_left(26);
    } else if n > 0 {
        let w = b[0] as u64 | (b[n / 2] as u64) << 8 | (b[n - 1] as u64) << 16;
        h = (h ^ w).wrapping_mul(K).rotate_left(26);
    }
    let h = h.wrapping_mul(K);
    h ^ (h >> 29)
}

/// Eight bytes of `s` from `i`, as one unaligned load.
#[inline(always)]
fn load8(s: &[u8], i: usize) -> u64 {
    let w: [u8; 8] = s[i..i + 8].try_into().unwrap_or([0; 8]);
    u64::from_le_bytes(w)
}

/// Four bytes of `s` from `i`, as one unaligned load.
#[inline(always)]
fn load4(s: &[u8], i: usize) -> u32 {
    let w: [u8; 4] = s[i..i + 4].try_into().unwrap_or([0; 4]);
    u32::from_le_bytes(w)
}

/// `a == b` for two slices of the same length, eight bytes at a time (the last word overlaps):
/// names are short, and this avoids a call to `memcmp` per comparison.
#[inline(always)]
fn same_bytes(a: &[u8], b: &[u8]) -> bool {
    let n = a.len();
    if n != b.len() {
        return false;
    }
    let word = load8;
    if n < 8 {
        return a.iter().zip(b).all(|(x, y)| x == y);
    }
    let mut i = 0;
    while i + 8 <= n {
        if word(a, i) != word(b, i) {
            return false;
        }
        i += 8;
    }
    i == n || word(a, n - 8) == word(b, n - 8)
}

impl Names {
    pub fn new() -> Names {
        Names::default()
    }

    /// A table sized for about `n` distinct names.
    pub fn with_capacity(n: usize) -> Names {
        Names {
            buf: String::with_capacity(n * 12),
            syms: Vec::with_capacity(n),
            table: HashTable::with_capacity(n),
        }
    }

    fn find(&self, text: &str, h: u64) -> Option<Sym> {
        let buf = self.buf.as_bytes();
        let text = text.as_bytes();
        self.table
            .find(h, |s| {
                (s.end - s.start) as usize == text.len()
                    && buf
                        .get(s.start as usize..s.end as usize)
                        .is_some_and(|b| same_bytes(b, text))
            })
            .map(|s| s.sym)
    }

    /// The symbol of `text` if this exact spelling (not another case of it) has been met or
    /// is a symbol's lower-cased text; adds nothing. The hit path of [`Names::intern`].
    #[inline]
    pub fn find_spelling(&self, text: &str) -> Option<Sym> {
        self.find(text, hash(text))
    }

    fn add_spelling(&mut self, text: &str, h: u64, sym: Sym) -> (u32, u32) {
        let start = self.buf.len() as u32;
        self.buf.push_str(text);
        let end = self.buf.len() as u32;
        let buf = &self.buf;
        self.table
            .insert_unique(h, Spelling { start, end, sym }, |s| {
                hash(&buf[s.start as usize..s.end as usize])
            });
        (start, end)
    }

    /// The symbol of `text` as BDDL reads it (ASCII lower-cased), added if new.
    pub fn intern(&mut self, text: &str) -> Sym {
        let h = hash(text);
        if let Some(s) = self.find(text, h) {
            return s;
        }
        if text.bytes().any(|b| b.is_ascii_uppercase()) {
            // A new spelling: fold it once, and remember the spelling as an alias.
            let lower = text.to_ascii_lowercase();
            let sym = self.intern(&lower);
            self.add_spelling(text, h, sym);
            return sym;
        }
        let sym = Sym(self.syms.len() as u32);
        let range = self.add_spelling(text, h, sym);
        self.syms.push(range);
        sym
    }

    /// The symbol of `text` (any case) if the table has it; adds nothing.
    pub fn lookup(&self, text: &str) -> Option<Sym> {
        if let Some(s) = self.find(text, hash(text)) {
            return Some(s);
        }
        if text.bytes().any(|b| b.is_ascii_uppercase()) {
            let lower = text.to_ascii_lowercase();
            return self.find(&lower, hash(&lower));
        }
        None
    }

    /// The lower-cased text of `sym`.
    pub fn get(&self, sym: Sym) -> &str {
        let (a, b) = self.syms[sym.index()];
        &self.buf[a as usize..b as usize]
    }

    /// Number of distinct symbols.
    pub fn len(&self) -> usize {
        self.syms.len()
    }

    pub fn is_empty(&self) -> bool {
        self.syms.is_empty()
    }

    /// Every symbol with its text, in the order they were added.
    pub fn iter(&self) -> impl Iterator<Item = (Sym, &str)> {
        (0..self.syms.len()).map(|i| (Sym(i as u32), self.get(Sym(i as u32))))
    }
}

impl std::ops::Index<Sym> for Names {
    type Output = str;
    fn index(&self, sym: Sym) -> &str {
        self.get(sym)
    }
}

impl fmt::Debug for Names {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.debug_list().entries(self.iter().map(|(_, t)| t)).finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spellings_share_the_lower_cased_symbol() {
        let mut n = Names::new();
        let a = n.intern("bowl_1");
        let b = n.intern("Bowl_1");
        let c = n.intern("BOWL_1");
        let d = n.intern("?x");
        assert_eq!(a, b);
        assert_eq!(a, c);
        assert_ne!(a, d);
        assert_eq!(n.len(), 2);
        assert_eq!(&n[a], "bowl_1");
        assert_eq!(&n[d], "?x");
        assert_eq!(n.lookup("BoWl_1"), Some(a));
        assert_eq!(n.lookup("plate"), None);
        // Upper-case first: the lower-cased form is the symbol's text.
        let e = n.intern("Plate");
        assert_eq!(&n[e], "plate");
        assert_eq!(n.intern("plate"), e);
    }

    #[test]
    fn same_bytes_is_slice_equality() {
        let texts = [
            "",
            "a",
            "ab",
            "abcdefg",
            "abcdefgh",
            "abcdefgi",
            "abcdefghi",
            "bbcdefghi",
            "abcdefghijklmnop",
            "abcdefghijklmnoq",
            "xbcdefghijklmnop",
            "abcdefghijklmnopq",
        ];
        for a in texts {
            for b in texts {
                assert_eq!(
                    same_bytes(a.as_bytes(), b.as_bytes()),
                    a == b,
                    "{a:?} {b:?}"
                );
            }
        }
    }

    #[test]
    fn find_spelling_is_exact() {
        let mut n = Names::new();
        let a = n.intern("Bowl_1");
        assert_eq!(n.find_spelling("Bowl_1"), Some(a));
        assert_eq!(n.find_spelling("bowl_1"), Some(a));
        assert_eq!(n.find_spelling("BOWL_1"), None);
        assert_eq!(n.lookup("BOWL_1"), Some(a));
    }

    /// Against the reference (a map from the lower-cased text to the first symbol given it) on
    /// random texts of every length up to 20 over a small mixed-case alphabet, so that
    /// spellings, cases, hash collisions of the short forms and table growth all occur.
    #[test]
    fn random_texts_match_a_lower_cased_map() {
        let alphabet = b"aAbB_.?1";
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let mut n = Names::new();
        let mut reference: std::collections::HashMap<String, Sym> = Default::default();
        for _ in 0..20_000 {
            let len = (next() % 21) as usize;
            let text: String = (0..len)
                .map(|_| alphabet[(next() % alphabet.len() as u64) as usize] as char)
                .collect();
            let lower = text.to_ascii_lowercase();
            let sym = n.intern(&text);
            let want = *reference.entry(lower.clone()).or_insert(sym);
            assert_eq!(sym, want, "{text:?}");
            assert_eq!(&n[sym], lower);
            assert_eq!(n.lookup(&text), Some(sym));
            assert_eq!(n.find_spelling(&lower), Some(sym));
        }
        assert_eq!(n.len(), reference.len());
    }

    #[test]
    fn many_names_survive_growth() {
        let mut n = Names::with_capacity(2);
        let syms: Vec<Sym> = (0..5000).map(|i| n.intern(&format!("N{i}"))).collect();
        for (i, &s) in syms.iter().enumerate() {
            assert_eq!(n.get(s), format!("n{i}"));
            assert_eq!(n.intern(&format!("n{i}")), s);
            assert_eq!(n.lookup(&format!("N{i}")), Some(s));
        }
        assert_eq!(n.len(), 5000);
    }
}
