//! `evwm.frame.bin/1`: the optional binary encoding of `evwm.frame/1` messages on an MCAP log's
//! `/evwm/frame` channel (`runtime/logs/schema/evwm.frame.bin.md` is its specification, embedded
//! in every such log as the channel's schema). The same content as the JSON record — time, frame
//! number, every pose, joints, contacts, facts, action, labels — in a little-endian layout whose
//! numbers are stored as their IEEE-754 bits (a round trip is exact, bit for bit) and whose poses
//! and joints are fixed-size arrays after a *layout* block of their names: a reader resolves the
//! layout once (a frame whose layout bytes equal the previous frame's reuses the resolution, see
//! [`super::project::decode_state_bin`]) and then reads each kept value at its offset, skipping
//! the rest without looking at it.
//!
//! Every message is self-contained (a chunk, or one message, decodes alone: the indexed and
//! parallel readers need no state across messages); zstd compresses the repeated layout block to
//! almost nothing. [`decode`] is the full decoder (a [`Frame`]); it validates everything (bounds,
//! counts against the bytes left, UTF-8, names strictly ascending as a JSON object's keys decode
//! into a map, the flags and reserved bytes, no trailing bytes) and never panics; the projection
//! decoder accepts only what it accepts, and errors are always the full decoder's.

use evwm_stdlib::state::{Frame, Label, Pose};
use std::fmt;

/// The channel's message encoding (and the schema's name and encoding).
pub const ENCODING: &str = "evwm.frame.bin/1";
/// Every message starts with these four bytes, then the version byte.
pub const MAGIC: [u8; 4] = *b"EVWF";
pub const VERSION: u8 = 1;

const HAS_FRAME: u8 = 1;
const HAS_CONTACTS: u8 = 2;
const HAS_FACTS: u8 = 4;
const HAS_ACTION: u8 = 8;
const HAS_LABELS: u8 = 16;
const FLAGS: u8 = 31;

/// Pose kinds (a bit set): the pose carries a quaternion, a rotation matrix.
const QUAT: u8 = 1;
const ROT: u8 = 2;

/// Label tags.
const L_NULL: u8 = 0;
const L_FALSE: u8 = 1;
const L_TRUE: u8 = 2;
const L_NUMBER: u8 = 3;

/// A message that is not a valid `evwm.frame.bin/1` record: what is wrong, at which byte of the
/// message.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BinError {
    pub at: usize,
    pub message: String,
}

impl fmt::Display for BinError {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(
            f,
            "bad {ENCODING} record at byte {} of the message: {}",
            self.at, self.message
        )
    }
}

impl std::error::Error for BinError {}

/// Whether `data` starts as an `evwm.frame.bin/1` message (for diagnostics on a JSON channel).
pub fn looks_binary(data: &[u8]) -> bool {
    data.starts_with(&MAGIC)
}

fn len32(n: usize, what: &str) -> Result<u32, String> {
    u32::try_from(n).map_err(|_| format!("{what}: {n} is more than {} items", u32::MAX))
}

fn put_u32(out: &mut Vec<u8>, v: u32) {
    out.extend_from_slice(&v.to_le_bytes());
}

fn put_f64(out: &mut Vec<u8>, v: f64) {
    out.extend_from_slice(&v.to_le_bytes());
}

fn put_str(out: &mut Vec<u8>, s: &str) -> Result<(), String> {
    put_u32(out, len32(s.len(), "a name")?);
    out.extend_from_slice(s.as_bytes());
    Ok(())
}

/// Append `f` encoded as `evwm.frame.bin/1` to `out`. Fails only on counts or names longer than
/// `u32::MAX`.
pub fn encode(f: &Frame, out: &mut Vec<u8>) -> Result<(), String> {
    let mut flags = 0;
    if f.frame.is_some() {
        flags |= HAS_FRAME;
    }
    if f.contacts.is_some() {
        flags |= HAS_CONTACTS;
    }
    if f.facts.is_some() {
        flags |= HAS_FACTS;
    }
    if f.action.is_some() {
        flags |= HAS_ACTION;
    }
    if !f.labels.is_empty() {
        flags |= HAS_LABELS;
    }
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&[VERSION, flags, 0, 0]);
    put_f64(out, f.t);
    if let Some(n) = f.frame {
        out.extend_from_slice(&n.to_le_bytes());
    }
    put_u32(out, len32(f.poses.len(), "poses")?);
    put_u32(out, len32(f.joints.len(), "joints")?);
    // The layout block, its length first.
    let len_at = out.len();
    put_u32(out, 0);
    for (name, p) in &f.poses {
        let kind =
            if p.quat_wxyz.is_some() { QUAT } else { 0 } | if p.rot.is_some() { ROT } else { 0 };
        out.push(kind);
        put_str(out, name)?;
    }
    for name in f.joints.keys() {
        put_str(out, name)?;
    }
    let layout_len = len32(out.len() - len_at - 4, "the layout")?;
    out[len_at..len_at + 4].copy_from_slice(&layout_len.to_le_bytes());
    // The values.
    for p in f.poses.values() {
        p.pos.iter().for_each(|&x| put_f64(out, x));
        p.quat_wxyz.iter().flatten().for_each(|&x| put_f64(out, x));
        p.rot.iter().flatten().for_each(|&x| put_f64(out, x));
    }
    f.joints.values().for_each(|&q| put_f64(out, q));
    if let Some(cs) = &f.contacts {
        put_u32(out, len32(cs.len(), "contacts")?);
        for [a, b] in cs {
            put_str(out, a)?;
            put_str(out, b)?;
        }
    }
    if let Some(facts) = &f.facts {
        put_u32(out, len32(facts.len(), "facts")?);
        for fact in facts {
            put_u32(out, len32(fact.len(), "a fact")?);
            for s in fact {
                put_str(out, s)?;
            }
        }
    }
    if let Some(a) = &f.action {
        put_u32(out, len32(a.len(), "the action")?);
        a.iter().for_each(|&x| put_f64(out, x));
    }
    if !f.labels.is_empty() {
        put_u32(out, len32(f.labels.len(), "labels")?);
        for (k, v) in &f.labels {
            put_str(out, k)?;
            match *v {
                Label::Null => out.push(L_NULL),
                Label::Bool(false) => out.push(L_FALSE),
                Label::Bool(true) => out.push(L_TRUE),
                Label::Number(x) => {
                    out.push(L_NUMBER);
                    put_f64(out, x);
                }
            }
        }
    }
    Ok(())
}

/// `f` encoded as `evwm.frame.bin/1`.
pub fn to_vec(f: &Frame) -> Result<Vec<u8>, String> {
    let mut out = Vec::with_capacity(256);
    encode(f, &mut out)?;
    Ok(out)
}

/// A bounds-checked little-endian reader over one message.
pub(crate) struct Rd<'a> {
    pub b: &'a [u8],
    pub i: usize,
}

impl<'a> Rd<'a> {
    fn err<T>(&self, at: usize, message: impl Into<String>) -> Result<T, BinError> {
        Err(BinError {
            at,
            message: message.into(),
        })
    }

    #[inline]
    pub fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], BinError> {
        let left = self.b.len() - self.i;
        if n > left {
            return self.err(
                self.i,
                format!("truncated: {what} needs {n} bytes, {left} left"),
            );
        }
        let s = &self.b[self.i..self.i + n];
        self.i += n;
        Ok(s)
    }

    #[inline]
    fn arr<const N: usize>(&mut self, what: &str) -> Result<[u8; N], BinError> {
        let s = self.take(N, what)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Ok(a)
    }

    #[inline]
    pub fn u8(&mut self, what: &str) -> Result<u8, BinError> {
        Ok(self.arr::<1>(what)?[0])
    }

    #[inline]
    pub fn u32(&mut self, what: &str) -> Result<u32, BinError> {
        Ok(u32::from_le_bytes(self.arr(what)?))
    }

    #[inline]
    pub fn f64(&mut self, what: &str) -> Result<f64, BinError> {
        Ok(f64::from_le_bytes(self.arr(what)?))
    }

    /// A count of items of at least `min` bytes each, checked against the bytes left (so a
    /// corrupt count cannot ask for a large allocation).
    #[inline]
    pub fn count(&mut self, min: usize, what: &str) -> Result<usize, BinError> {
        let at = self.i;
        let n = self.u32(what)? as usize;
        let left = self.b.len() - self.i;
        if n.saturating_mul(min) > left {
            return self.err(
                at,
                format!("truncated: {what}: {n} items do not fit in the {left} bytes left"),
            );
        }
        Ok(n)
    }

    /// A length-prefixed UTF-8 string.
    #[inline]
    pub fn str(&mut self, what: &str) -> Result<&'a str, BinError> {
        let n = self.u32(what)? as usize;
        let at = self.i;
        let s = self.take(n, what)?;
        match std::str::from_utf8(s) {
            Ok(s) => Ok(s),
            Err(_) => self.err(at, format!("{what} is not UTF-8")),
        }
    }

    pub fn end(&self) -> Result<(), BinError> {
        if self.i != self.b.len() {
            return self.err(
                self.i,
                format!(
                    "{} bytes after the end of the record",
                    self.b.len() - self.i
                ),
            );
        }
        Ok(())
    }
}

/// The fixed part of a message: its time, frame number and flags, the pose and joint counts and
/// the layout block; the reader stands at the values.
pub(crate) struct Header<'a> {
    pub t: f64,
    pub frame: Option<u64>,
    pub flags: u8,
    pub poses: usize,
    pub joints: usize,
    /// Where the layout block starts in the message.
    pub layout_at: usize,
    pub layout: &'a [u8],
}

pub(crate) fn header(b: &[u8]) -> Result<(Header<'_>, Rd<'_>), BinError> {
    let mut r = Rd { b, i: 0 };
    let magic: [u8; 4] = r.arr("the magic")?;
    if magic != MAGIC {
        let hint = if b.first() == Some(&b'{') {
            " (it starts with `{`: a JSON record on a binary channel?)"
        } else {
            ""
        };
        return r.err(
            0,
            format!("not an {ENCODING} message: no `EVWF` magic{hint}"),
        );
    }
    let v = r.u8("the version")?;
    if v != VERSION {
        return r.err(4, format!("version {v}; evwm reads version {VERSION}"));
    }
    let flags = r.u8("the flags")?;
    if flags & !FLAGS != 0 {
        return r.err(5, format!("unknown flags {flags:#04x}"));
    }
    if r.arr::<2>("the reserved bytes")? != [0, 0] {
        return r.err(6, "reserved bytes are not zero");
    }
    let t = r.f64("`t`")?;
    let frame = if flags & HAS_FRAME != 0 {
        Some(u64::from_le_bytes(r.arr("`frame`")?))
    } else {
        None
    };
    let poses = r.u32("the pose count")? as usize;
    let joints = r.u32("the joint count")? as usize;
    let n = r.u32("the layout length")? as usize;
    let layout_at = r.i;
    let layout = r.take(n, "the layout")?;
    Ok((
        Header {
            t,
            frame,
            flags,
            poses,
            joints,
            layout_at,
            layout,
        },
        r,
    ))
}

/// Numbers of a pose of `kind`.
#[inline]
pub(crate) fn pose_len(kind: u8) -> usize {
    3 + if kind & QUAT != 0 { 4 } else { 0 } + if kind & ROT != 0 { 9 } else { 0 }
}

/// Walk the layout block: `pose(name, kind, value index)` for each pose and `joint(name, value
/// index)` for each joint, in order; the number of values. Validates the kinds, UTF-8, names
/// strictly ascending within poses and within joints, and that the block is used exactly.
pub(crate) fn layout<'a>(
    h: &Header<'a>,
    mut pose: impl FnMut(&'a str, u8, usize),
    mut joint: impl FnMut(&'a str, usize),
) -> Result<usize, BinError> {
    let mut r = Rd { b: h.layout, i: 0 };
    let shift = |mut e: BinError| {
        e.at += h.layout_at;
        e
    };
    let mut v = 0usize;
    let mut prev: Option<&str> = None;
    for _ in 0..h.poses {
        let at = r.i;
        let kind = r.u8("a pose's kind").map_err(shift)?;
        if kind & !(QUAT | ROT) != 0 {
            return Err(shift(BinError {
                at,
                message: format!("unknown pose kind {kind}"),
            }));
        }
        let name = r.str("a pose's name").map_err(shift)?;
        if prev.is_some_and(|p| p >= name) {
            return Err(shift(BinError {
                at,
                message: format!(
                    "pose `{name}` is not after `{}` (names ascend)",
                    prev.unwrap_or("")
                ),
            }));
        }
        prev = Some(name);
        pose(name, kind, v);
        v += pose_len(kind);
    }
    let mut prev: Option<&str> = None;
    for _ in 0..h.joints {
        let at = r.i;
        let name = r.str("a joint's name").map_err(shift)?;
        if prev.is_some_and(|p| p >= name) {
            return Err(shift(BinError {
                at,
                message: format!(
                    "joint `{name}` is not after `{}` (names ascend)",
                    prev.unwrap_or("")
                ),
            }));
        }
        prev = Some(name);
        joint(name, v);
        v += 1;
    }
    r.end().map_err(shift)?;
    Ok(v)
}

/// The values block of `n` numbers.
#[inline]
pub(crate) fn values<'a>(r: &mut Rd<'a>, n: usize) -> Result<&'a [u8], BinError> {
    let bytes = n.checked_mul(8).unwrap_or(usize::MAX);
    r.take(bytes, "the pose and joint values")
}

/// Value `k` of a values block (the caller checked the block's length).
#[inline(always)]
pub(crate) fn value(vals: &[u8], k: usize) -> f64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&vals[k * 8..k * 8 + 8]);
    f64::from_le_bytes(a)
}

/// What the sections after the values hold, handed over as they are read.
pub(crate) trait Tail<'a> {
    fn contacts(&mut self);
    fn contact(&mut self, a: &'a str, b: &'a str);
    fn facts(&mut self);
    fn fact(&mut self, words: &[&'a str]);
    fn action(&mut self, values: &'a [u8]);
    fn label(&mut self, key: &'a str, v: Label);
}

/// Read the sections after the values (contacts, facts, action, labels, as the flags say) and
/// check that nothing follows.
pub(crate) fn tail<'a>(r: &mut Rd<'a>, flags: u8, out: &mut impl Tail<'a>) -> Result<(), BinError> {
    if flags & HAS_CONTACTS != 0 {
        let n = r.count(8, "the contacts")?;
        out.contacts();
        for _ in 0..n {
            let a = r.str("a contact's name")?;
            let b = r.str("a contact's name")?;
            out.contact(a, b);
        }
    }
    if flags & HAS_FACTS != 0 {
        let n = r.count(4, "the facts")?;
        out.facts();
        let mut words = Vec::new();
        for _ in 0..n {
            let k = r.count(4, "a fact")?;
            words.clear();
            for _ in 0..k {
                words.push(r.str("a fact's word")?);
            }
            out.fact(&words);
        }
    }
    if flags & HAS_ACTION != 0 {
        let n = r.count(8, "the action")?;
        let v = r.take(n * 8, "the action")?;
        out.action(v);
    }
    if flags & HAS_LABELS != 0 {
        let n = r.count(5, "the labels")?;
        let mut prev: Option<&str> = None;
        for _ in 0..n {
            let at = r.i;
            let key = r.str("a label's key")?;
            if prev.is_some_and(|p| p >= key) {
                return r.err(
                    at,
                    format!(
                        "label `{key}` is not after `{}` (keys ascend)",
                        prev.unwrap_or("")
                    ),
                );
            }
            prev = Some(key);
            let tag_at = r.i;
            let v = match r.u8("a label's tag")? {
                L_NULL => Label::Null,
                L_FALSE => Label::Bool(false),
                L_TRUE => Label::Bool(true),
                L_NUMBER => Label::Number(r.f64("a label's number")?),
                t => return r.err(tag_at, format!("unknown label tag {t}")),
            };
            out.label(key, v);
        }
    }
    r.end()
}

struct FullTail<'f>(&'f mut Frame);

impl<'a> Tail<'a> for FullTail<'_> {
    fn contacts(&mut self) {
        self.0.contacts = Some(Vec::new());
    }
    fn contact(&mut self, a: &'a str, b: &'a str) {
        if let Some(c) = &mut self.0.contacts {
            c.push([a.to_string(), b.to_string()]);
        }
    }
    fn facts(&mut self) {
        self.0.facts = Some(Vec::new());
    }
    fn fact(&mut self, words: &[&'a str]) {
        if let Some(f) = &mut self.0.facts {
            f.push(words.iter().map(|w| w.to_string()).collect());
        }
    }
    fn action(&mut self, values: &'a [u8]) {
        self.0.action = Some((0..values.len() / 8).map(|k| value(values, k)).collect());
    }
    fn label(&mut self, key: &'a str, v: Label) {
        self.0.labels.insert(key.to_string(), v);
    }
}

/// Decode an `evwm.frame.bin/1` message whole (the reference; every error).
pub fn decode(b: &[u8]) -> Result<Frame, BinError> {
    let (h, mut r) = header(b)?;
    let mut poses: Vec<(&str, u8, usize)> = Vec::with_capacity(h.poses.min(1024));
    let mut joints: Vec<(&str, usize)> = Vec::with_capacity(h.joints.min(1024));
    let n = layout(
        &h,
        |s, k, v| poses.push((s, k, v)),
        |s, v| joints.push((s, v)),
    )?;
    let vals = values(&mut r, n)?;
    let mut f = Frame::new(h.t);
    f.frame = h.frame;
    let arr = |v: usize| -> [f64; 3] { [value(vals, v), value(vals, v + 1), value(vals, v + 2)] };
    for (name, kind, v) in poses {
        let mut p = Pose::at(arr(v));
        let mut at = v + 3;
        if kind & QUAT != 0 {
            p.quat_wxyz = Some(std::array::from_fn(|k| value(vals, at + k)));
            at += 4;
        }
        if kind & ROT != 0 {
            p.rot = Some(std::array::from_fn(|k| value(vals, at + k)));
        }
        f.poses.insert(name.to_string(), p);
    }
    for (name, v) in joints {
        f.joints.insert(name.to_string(), value(vals, v));
    }
    tail(&mut r, h.flags, &mut FullTail(&mut f))?;
    Ok(f)
}
