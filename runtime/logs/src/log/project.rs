//! Projection decoding of `evwm.frame/1`: decode only what a compiled spec can read.
//!
//! A [`Projection`] is the layout the checker's interpreter builds for a log (the spec's graph
//! and the log's scene) and the poses, joints and contacts that the spec's atoms can read (see
//! [`Projection::new`]); [`decode_state`] reads a frame record with the validating scanner of
//! [`super::json`], converts the values it needs, skips the rest by grammar, and writes them
//! straight into a [`WorldState`] of that layout, as `Layout::state` would from the fully
//! decoded frame — no strings or maps are built. At every slot an atom reads the state is the
//! one `Layout::state` gives, so verdicts and margins are bit-identical (numbers are converted
//! with `serde_json`'s own algorithm).
//!
//! The scanner accepts only what `serde_json` accepts for [`Frame`]; a record it rejects is
//! decoded again by `serde_json` ([`decode_state_or_full`]), which gives either the value (for
//! the rare shapes the scanner leaves to it: a pose written as an array, nesting deeper than
//! 100, ...) or the error that the full decoder reports. So errors and partial results are those
//! of the full decoder, always.

use super::binary::{self, BinError};
use super::json::{Cursor, Scan};
use evwm_compiler::graph::Graph;
use evwm_stdlib::state::{Frame, Label, Pose, Record, Scene};
use evwm_stdlib::world::{ContactSet, FactSet, Layout, Slot, WorldState};
use std::collections::BTreeMap;

/// A small map from names to slots (open addressing).
#[derive(Clone, Debug, Default)]
struct NameSet {
    slots: Vec<u32>,
    names: Vec<(Box<str>, u32)>,
    /// Per name (sorted, as `names`): the name between quotes, when those bytes are exactly its
    /// JSON string (no quote, backslash or control character in it); else `None`.
    quoted: Vec<Option<Box<[u8]>>>,
}

/// A quick hash of a name: its length and its first and last eight bytes (names differ there;
/// equal hashes are told apart by comparing).
#[inline]
fn hash(b: &[u8]) -> u64 {
    let word = |s: &[u8]| {
        let mut w = [0u8; 8];
        w[..s.len()].copy_from_slice(s);
        u64::from_le_bytes(w)
    };
    let n = b.len();
    let (head, tail) = if n >= 8 {
        (word(&b[..8]), word(&b[n - 8..]))
    } else {
        (word(b), 0)
    };
    let h = (head ^ (n as u64).rotate_left(32)).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ tail.wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    h ^ (h >> 29)
}

impl NameSet {
    fn new<'a>(names: impl IntoIterator<Item = (&'a str, u32)>) -> Self {
        let mut names: Vec<(Box<str>, u32)> =
            names.into_iter().map(|(n, v)| (n.into(), v)).collect();
        names.sort();
        names.dedup_by(|a, b| a.0 == b.0);
        let cap = (names.len() * 2).next_power_of_two().max(8);
        let mut slots = vec![0u32; cap];
        for (k, (n, _)) in names.iter().enumerate() {
            let mut i = hash(n.as_bytes()) as usize & (cap - 1);
            while slots[i] != 0 {
                i = (i + 1) & (cap - 1);
            }
            slots[i] = k as u32 + 1;
        }
        let quoted = names
            .iter()
            .map(|(n, _)| {
                let plain = n.bytes().all(|c| c != b'"' && c != b'\\' && c >= 0x20);
                plain.then(|| {
                    [&b"\""[..], n.as_bytes(), b"\""]
                        .concat()
                        .into_boxed_slice()
                })
            })
            .collect();
        NameSet {
            slots,
            names,
            quoted,
        }
    }

    #[inline]
    fn get(&self, s: &[u8]) -> Option<u32> {
        self.index(s).map(|k| self.names[k].1)
    }

    /// The position of `s` in the sorted names.
    #[inline]
    fn index(&self, s: &[u8]) -> Option<usize> {
        let cap = self.slots.len();
        if cap == 0 {
            return None;
        }
        let mut i = hash(s) as usize & (cap - 1);
        loop {
            match self.slots[i] {
                0 => return None,
                k => {
                    let k = k as usize - 1;
                    if self.names[k].0.as_bytes() == s {
                        return Some(k);
                    }
                }
            }
            i = (i + 1) & (cap - 1);
        }
    }

    /// A member name at the cursor, looked up: first compared on its bytes with the name after
    /// the last one found (`next`; the writer writes names sorted, as `names` is) and the two
    /// after that, else scanned by [`Cursor::key`] and hashed. `next` moves past the name
    /// found.
    #[inline]
    fn key_in_order(&self, c: &mut Cursor, next: &mut usize) -> Scan<Option<u32>> {
        c.ws();
        // The next name, or one of the two after it (a name of the layout the frame does not
        // write, such as a fixture without a pose, is passed over).
        for k in *next..(*next + 3).min(self.quoted.len()) {
            if let Some(q) = &self.quoted[k] {
                if c.b[c.i..].starts_with(q) {
                    c.i += q.len();
                    *next = k + 1;
                    return Ok(Some(self.names[k].1));
                }
            }
        }
        let k = self.index(&c.key()?);
        if let Some(k) = k {
            *next = k + 1;
        }
        Ok(k.map(|k| self.names[k].1))
    }
}

/// Set in a [`Projection`]'s entity value when the entity's orientation is read.
const ROT: u32 = 1 << 31;
/// Set in a [`Projection`]'s entity value when nothing of the entity is kept.
const SKIP: u32 = 1 << 30;

/// What a frame decoder must keep for one compiled spec and scene, and the layout it writes.
#[derive(Clone, Debug)]
pub struct Projection {
    layout: Layout,
    /// Entities whose pose and contacts are kept, by name, with their slots.
    entities: NameSet,
    /// Joints kept, with their slots.
    joints: NameSet,
    labels: bool,
    /// Unique per [`Projection::new`] (clones share it): keys the binary decoder's layout cache.
    id: u64,
}

/// The source of [`Projection`] ids.
static NEXT_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);

impl Projection {
    /// What the atoms of `graph` read when evaluated over the layout of `graph` and `scene`
    /// (the layout the interpreter builds for the same log); with `labels` (`--compare-labels`:
    /// a label may name any atom of the layout's entities), everything `Layout::state` reads,
    /// and the labels.
    ///
    /// The kernels (`evwm_stdlib::kernels`) read, for an atom over slots `args`: the position
    /// of each argument (`On`, `In`, `Up`, `At`) and the orientation of the second argument of
    /// `On` and `In` only (a site's frame, or an object's box under `strict`); contacts between
    /// an argument and another argument, an argument's parent or an argument's target (`On`,
    /// `In`, `InContact`); the positions of an argument's parts (`ShapeMatches`); the joints of
    /// an argument (`Open`, `Close`, `TurnOn`, `TurnOff`); and facts (symbolic domains). So the
    /// projection keeps the positions of every argument, its parent, target and parts, the
    /// orientation of every argument of a predicate other than the position-only ones (`up`,
    /// `at`, `incontact`, the joint predicates, `shape_matches`, the event predicates) except
    /// the first argument of `on` and `in`, contact pairs between any two kept entities, the
    /// joints of every argument, and all facts. `tests/log_fast_decode.rs` checks the result
    /// against the full decoder on every fixture frame and on random frames.
    pub fn new(graph: &Graph, scene: Option<&Scene>, labels: bool) -> Self {
        let layout = Layout::new(Some(graph), scene);
        let n = layout.len();
        // Per slot: kept, orientation read.
        let mut keep = vec![(false, false); n];
        let mut joints: Vec<u32> = Vec::new();
        if labels {
            keep = vec![(true, true); n];
            joints.extend(0..layout.joint_names().len() as u32);
        } else {
            for a in graph.atoms.values() {
                let position_only = matches!(
                    a.predicate.as_str(),
                    "up" | "at"
                        | "incontact"
                        | "open"
                        | "close"
                        | "turnon"
                        | "turnoff"
                        | "shape_matches"
                        | "moved"
                        | "lifted"
                        | "near"
                );
                let first_of_on_in = matches!(a.predicate.as_str(), "on" | "in");
                for (k, &e) in a.args.iter().enumerate() {
                    let s = layout.graph_slot(e) as usize;
                    if s >= n {
                        continue;
                    }
                    let info = layout.entity(s as Slot);
                    let rot = !(position_only || first_of_on_in && k == 0);
                    keep[s].0 = true;
                    keep[s].1 |= rot;
                    for &o in info
                        .parent
                        .iter()
                        .chain(&info.target)
                        .chain(layout.parts(s as Slot))
                    {
                        if let Some(x) = keep.get_mut(o as usize) {
                            x.0 = true;
                        }
                    }
                    joints.extend(info.joints.iter().flatten());
                }
            }
        }
        // Every entity of the layout, those not kept marked [`SKIP`]: the writer's poses are
        // all matched in order on their bytes, the skipped ones too.
        let entities = NameSet::new(keep.iter().enumerate().map(|(s, k)| {
            let v = s as u32 | if k.1 { ROT } else { 0 } | if k.0 { 0 } else { SKIP };
            (layout.entity(s as Slot).name.as_str(), v)
        }));
        // Every joint of the layout, those not kept marked [`SKIP`] (matched in order, as the
        // poses).
        let kept: std::collections::BTreeSet<u32> = joints.iter().copied().collect();
        let joints = NameSet::new(layout.joint_names().iter().enumerate().map(|(j, n)| {
            let j = j as u32;
            (n.as_str(), if kept.contains(&j) { j } else { j | SKIP })
        }));
        Projection {
            layout,
            entities,
            joints,
            labels,
            id: NEXT_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
        }
    }

    /// The layout the decoded states are in.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// The slot of a kept entity, with [`ROT`] set when its orientation is read.
    #[inline]
    fn entity(&self, name: &[u8]) -> Option<u32> {
        self.entities.get(name).filter(|v| v & SKIP == 0)
    }
    #[inline]
    fn joint(&self, name: &[u8]) -> Option<u32> {
        self.joints.get(name).filter(|v| v & SKIP == 0)
    }
}

/// A frame decoded into a [`WorldState`] of a [`Projection`]'s layout.
#[derive(Clone, Debug)]
pub struct StateFrame {
    /// The `frame` field.
    pub frame: Option<u64>,
    pub t: f64,
    pub state: WorldState,
    /// The labels (only when the projection keeps them).
    pub labels: BTreeMap<String, Label>,
}

const F_TYPE: u16 = 1;
const F_T: u16 = 2;
const F_FRAME: u16 = 4;
const F_POSES: u16 = 8;
const F_JOINTS: u16 = 16;
const F_CONTACTS: u16 = 32;
const F_FACTS: u16 = 64;
const F_ACTION: u16 = 128;
const F_LABELS: u16 = 256;

/// Decode a frame record into a state of `proj`'s layout, keeping what `proj` names. Fails
/// (never panics) on anything the full decoder might reject; see [`decode_state_or_full`].
pub fn decode_state(data: &[u8], proj: &Projection) -> Scan<StateFrame> {
    let mut cursor = Cursor::new(data);
    let c = &mut cursor;
    let mut f = StateFrame {
        frame: None,
        t: 0.0,
        state: WorldState::new(&proj.layout),
        labels: BTreeMap::new(),
    };
    let mut seen = 0u16;
    c.eat(b'{', "expected an object")?;
    let empty = c.empty(b'}');
    while !empty {
        let bit = field_key(c)?;
        c.eat(b':', "expected `:`")?;
        if bit != 0 {
            if seen & bit != 0 {
                return c.err("duplicate field");
            }
            seen |= bit;
        }
        match bit {
            F_TYPE => {
                if &*c.key()? != b"frame" {
                    return c.err("not a frame record");
                }
            }
            F_T => f.t = c.f64()?,
            F_FRAME => {
                f.frame = if c.null()? { None } else { Some(c.u64()?) };
            }
            F_POSES => poses(c, proj, &mut f.state)?,
            F_JOINTS => joints(c, proj, &mut f.state)?,
            F_CONTACTS => {
                f.state.contacts = if c.null()? {
                    None
                } else {
                    Some(contacts(c, proj)?)
                }
            }
            F_FACTS => {
                f.state.facts = if c.null()? {
                    None
                } else {
                    Some(facts(c, &proj.layout)?)
                }
            }
            F_ACTION => {
                if !c.null()? {
                    c.eat(b'[', "expected an array")?;
                    if !c.empty(b']') {
                        loop {
                            c.skip_f64()?;
                            if !c.more(b']')? {
                                break;
                            }
                        }
                    }
                }
            }
            F_LABELS => labels(c, proj.labels, &mut f.labels)?,
            _ => c.skip_value()?,
        }
        if !c.more(b'}')? {
            break;
        }
    }
    c.end()?;
    if seen & F_TYPE == 0 || seen & F_T == 0 {
        return c.err("missing field");
    }
    f.state.t = f.t;
    Ok(f)
}

/// A frame record's member name as its `F_` bit (0: another name): the writer's names matched
/// on their bytes, quotes included, as [`pose_key`] does; any other spelling through
/// [`Cursor::key`].
#[inline(always)]
fn field_key(c: &mut Cursor) -> Scan<u16> {
    const NAMES: [(&[u8], u16); 9] = [
        (b"\"poses\"", F_POSES),
        (b"\"joints\"", F_JOINTS),
        (b"\"contacts\"", F_CONTACTS),
        (b"\"action\"", F_ACTION),
        (b"\"type\"", F_TYPE),
        (b"\"t\"", F_T),
        (b"\"frame\"", F_FRAME),
        (b"\"facts\"", F_FACTS),
        (b"\"labels\"", F_LABELS),
    ];
    c.ws();
    let r = &c.b[c.i..];
    for (lit, bit) in NAMES {
        if r.starts_with(lit) {
            c.i += lit.len();
            return Ok(bit);
        }
    }
    let key = c.key()?;
    Ok(NAMES
        .iter()
        .find(|(lit, _)| lit[1..lit.len() - 1] == *key)
        .map_or(0, |&(_, bit)| bit))
}

/// An object whose member names `names` looks up in the writer's order
/// ([`NameSet::key_in_order`]): `member(c, value)` reads each value, with the name's value in
/// `names` (`None`: a name it lacks, or one marked [`SKIP`]), the cursor just past the `:`.
#[inline]
fn members_in_order(
    c: &mut Cursor,
    names: &NameSet,
    mut member: impl FnMut(&mut Cursor, Option<u32>) -> Scan<()>,
) -> Scan<()> {
    c.eat(b'{', "expected an object")?;
    if c.empty(b'}') {
        return Ok(());
    }
    let mut next = 0;
    loop {
        let v = names.key_in_order(c, &mut next)?;
        c.eat(b':', "expected `:`")?;
        member(c, v.filter(|v| v & SKIP == 0))?;
        if !c.more(b'}')? {
            return Ok(());
        }
    }
}

fn poses(c: &mut Cursor, proj: &Projection, st: &mut WorldState) -> Scan<()> {
    members_in_order(c, &proj.entities, |c, v| {
        match v {
            Some(v) => {
                let (s, rot) = (v & !ROT, v & ROT != 0);
                let p = pose(c, true, rot)?;
                // As `Layout::state`: a later entry for the same name replaces an earlier one.
                // An orientation no atom reads is left unknown.
                st.set_pose(s, p.position(), if rot { p.rotation() } else { None });
            }
            None => {
                pose(c, false, false)?;
            }
        }
        Ok(())
    })
}

/// An array of exactly `N` numbers (converted when `keep`).
#[inline]
fn floats<const N: usize>(c: &mut Cursor, keep: bool) -> Scan<[f64; N]> {
    let mut v = [0.0; N];
    c.eat(b'[', "expected an array")?;
    for (k, x) in v.iter_mut().enumerate() {
        if k > 0 {
            c.eat(b',', "expected an array of the right length")?;
        }
        if keep {
            *x = c.f64()?;
        } else {
            c.skip_f64()?;
        }
    }
    c.eat(b']', "expected an array of the right length")?;
    Ok(v)
}

/// A pose; its position converted when `keep`, its orientation when `keep_rot`. The writer's
/// form is read by [`pose_written`]; anything else by the grammar below.
fn pose(c: &mut Cursor, keep: bool, keep_rot: bool) -> Scan<Pose> {
    if let Some(p) = pose_written(c, keep, keep_rot) {
        return Ok(p);
    }
    let mut p = Pose::default();
    let mut seen = 0u8;
    c.eat(b'{', "expected an object")?;
    if c.empty(b'}') {
        return c.err("missing field");
    }
    loop {
        let bit = pose_key(c)?;
        c.eat(b':', "expected `:`")?;
        if bit & seen != 0 {
            return c.err("duplicate field");
        }
        seen |= bit;
        match bit {
            1 => p.pos = floats::<3>(c, keep)?,
            2 => {
                p.quat_wxyz = if c.null()? {
                    None
                } else {
                    Some(floats::<4>(c, keep_rot)?)
                }
            }
            4 => {
                p.rot = if c.null()? {
                    None
                } else {
                    Some(floats::<9>(c, keep_rot)?)
                }
            }
            _ => c.skip_value()?,
        }
        if !c.more(b'}')? {
            break;
        }
    }
    if seen & 1 == 0 {
        return c.err("missing field");
    }
    Ok(p)
}

/// A pose exactly as the writer writes it: `{"pos":[x,y,z]}`, then optionally
/// `,"quat_wxyz":[4 numbers]` and optionally `,"rot":[9 numbers]`, then `}`, with no
/// whitespace and every array as [`Cursor::common_array`] reads it. The same [`Pose`] as the
/// grammar of [`pose`] gives for that text (values converted as there: the position when
/// `keep`, the orientation when `keep_rot`, else zeros); `None` for anything else, the cursor
/// where it was (the grammar then reads it: whitespace, other orders, `null`, other numbers,
/// other members, errors).
#[inline(always)]
fn pose_written(c: &mut Cursor, keep: bool, keep_rot: bool) -> Option<Pose> {
    let start = c.i;
    let p = pose_written_at(c, keep, keep_rot);
    if p.is_none() {
        c.i = start;
    }
    p
}

#[inline(always)]
fn pose_written_at(c: &mut Cursor, keep: bool, keep_rot: bool) -> Option<Pose> {
    const POS: &[u8] = b"{\"pos\":";
    const QUAT: &[u8] = b",\"quat_wxyz\":";
    const ROT: &[u8] = b",\"rot\":";
    if !c.b[c.i..].starts_with(POS) {
        return None;
    }
    c.i += POS.len();
    let mut p = Pose {
        pos: c.common_array_if::<3>(keep)?,
        ..Pose::default()
    };
    if c.b[c.i..].starts_with(QUAT) {
        c.i += QUAT.len();
        p.quat_wxyz = Some(c.common_array_if::<4>(keep_rot)?);
    }
    if c.b[c.i..].starts_with(ROT) {
        c.i += ROT.len();
        p.rot = Some(c.common_array_if::<9>(keep_rot)?);
    }
    if c.b.get(c.i) != Some(&b'}') {
        return None;
    }
    c.i += 1;
    Some(p)
}

/// A pose's member name as its bit (0: another name). The writer's three names are matched
/// on their bytes, quotes included (a string that starts with `"pos"` is exactly `pos`: a
/// backslash would have to come before the closing quote), without scanning the string or
/// building a key; any other spelling (an escape, another field) goes through [`Cursor::key`].
#[inline(always)]
fn pose_key(c: &mut Cursor) -> Scan<u8> {
    c.ws();
    let r = &c.b[c.i..];
    for (lit, bit) in [
        (&b"\"pos\""[..], 1),
        (&b"\"quat_wxyz\""[..], 2),
        (&b"\"rot\""[..], 4),
    ] {
        if r.starts_with(lit) {
            c.i += lit.len();
            return Ok(bit);
        }
    }
    Ok(match &*c.key()? {
        b"pos" => 1,
        b"quat_wxyz" => 2,
        b"rot" => 4,
        _ => 0,
    })
}

fn joints(c: &mut Cursor, proj: &Projection, st: &mut WorldState) -> Scan<()> {
    members_in_order(c, &proj.joints, |c, j| {
        match j {
            Some(j) => st.joints[j as usize] = Some(c.f64()?),
            None => c.skip_f64()?,
        }
        Ok(())
    })
}

/// As `Layout::state`: pairs naming an entity the projection does not keep are dropped.
fn contacts(c: &mut Cursor, proj: &Projection) -> Scan<ContactSet> {
    let mut out = ContactSet::new(proj.layout.len());
    c.eat(b'[', "expected an array")?;
    if c.empty(b']') {
        return Ok(out);
    }
    loop {
        c.eat(b'[', "expected an array")?;
        let a = c.key()?;
        let a = proj.entity(&a);
        c.eat(b',', "expected a pair")?;
        let b = c.key()?;
        if let (Some(a), Some(b)) = (a, proj.entity(&b)) {
            out.insert(a & !ROT, b & !ROT);
        }
        c.eat(b']', "expected a pair")?;
        if !c.more(b']')? {
            return Ok(out);
        }
    }
}

/// Add the fact `words` (predicate, then arguments) to `set` if the layout knows its predicate
/// and every argument; otherwise no atom can read it.
fn insert_fact(set: &mut FactSet, layout: &Layout, words: &[impl AsRef<str>]) {
    if let Some((p, args)) = words.split_first() {
        if let Some(p) = layout.predicate_slot(p.as_ref()) {
            let args: Option<Vec<Slot>> = args
                .iter()
                .map(|a| layout.slot(a.as_ref().trim_start_matches('?')))
                .collect();
            if let Some(args) = args {
                set.insert(p, &args);
            }
        }
    }
}

/// As `Layout::state`: every fact whose predicate and arguments the layout knows.
fn facts(c: &mut Cursor, layout: &Layout) -> Scan<FactSet> {
    let mut set = FactSet::default();
    c.eat(b'[', "expected an array")?;
    if c.empty(b']') {
        return Ok(set);
    }
    loop {
        let mut fact: Vec<String> = Vec::new();
        c.eat(b'[', "expected an array")?;
        if !c.empty(b']') {
            loop {
                fact.push(c.str()?.into_owned());
                if !c.more(b']')? {
                    break;
                }
            }
        }
        insert_fact(&mut set, layout, &fact);
        if !c.more(b']')? {
            return Ok(set);
        }
    }
}

fn labels(c: &mut Cursor, keep: bool, out: &mut BTreeMap<String, Label>) -> Scan<()> {
    c.eat(b'{', "expected an object")?;
    if c.empty(b'}') {
        return Ok(());
    }
    loop {
        let key = c.str()?;
        c.eat(b':', "expected `:`")?;
        c.ws();
        let v = match c.peek() {
            Some(b't' | b'f') => Label::Bool(c.bool()?),
            Some(b'n') => {
                c.null()?;
                Label::Null
            }
            _ if keep => Label::Number(c.number()?.as_f64()),
            _ => {
                // Any number is a valid label: grammar only.
                c.skip_f64()?;
                Label::Null
            }
        };
        if keep {
            out.insert(key.into_owned(), v);
        }
        if !c.more(b'}')? {
            return Ok(());
        }
    }
}

/// A record as the checker consumes it: a record, or a frame already decoded into a state of a
/// [`Projection`]'s layout.
#[derive(Clone, Debug)]
pub enum Decoded {
    Record(Record),
    State(StateFrame),
}

impl Decoded {
    pub fn is_frame(&self) -> bool {
        matches!(self, Decoded::State(_) | Decoded::Record(Record::Frame(_)))
    }
}

/// [`decode_state`], or the full `serde_json` decode when the scanner declines (for the rare
/// shapes it leaves to it): the value the full decoder gives, or its error.
pub fn decode_state_or_full(data: &[u8], proj: &Projection) -> Result<Decoded, serde_json::Error> {
    match decode_state(data, proj) {
        Ok(f) => Ok(Decoded::State(f)),
        Err(_) => serde_json::from_slice::<Frame>(data).map(|f| Decoded::Record(Record::Frame(f))),
    }
}

/// A binary frame's layout block resolved against one [`Projection`]: the kept poses (value
/// index, slot with [`ROT`], kind) and joints (value index, joint slot), and the values' count.
#[derive(Default)]
struct BinPlan {
    proj: u64,
    counts: (usize, usize),
    layout: Vec<u8>,
    poses: Vec<(u32, u32, u8)>,
    joints: Vec<(u32, u32)>,
    values: usize,
    valid: bool,
}

thread_local! {
    /// The last layout resolved on this thread (the writer repeats one layout every frame).
    static BIN_PLAN: std::cell::RefCell<BinPlan> = std::cell::RefCell::new(BinPlan::default());
}

/// [`decode_state`] for an `evwm.frame.bin/1` message: the layout block is resolved against
/// `proj` once (kept on this thread while the next frame's layout bytes are the same), then each
/// kept pose and joint is read at its offset and nothing else of the values is looked at; the
/// contacts, facts and labels are read as [`decode_state`] reads them. Accepts exactly what
/// [`super::binary::decode`] accepts (the same checks, in the same order), and at every slot gives
/// the state `Layout::state` gives from its [`Frame`] (`tests/log_fast_decode.rs`).
pub fn decode_state_bin(data: &[u8], proj: &Projection) -> Result<StateFrame, BinError> {
    let (h, mut r) = binary::header(data)?;
    let mut f = StateFrame {
        frame: h.frame,
        t: h.t,
        state: WorldState::new(&proj.layout),
        labels: BTreeMap::new(),
    };
    BIN_PLAN.with(|plan| {
        let mut plan = plan.borrow_mut();
        // The layout block with the counts that say how to read it (the same bytes read with
        // other counts are another layout, or an error).
        let same = plan.valid
            && plan.proj == proj.id
            && plan.counts == (h.poses, h.joints)
            && plan.layout == h.layout;
        if !same {
            plan.valid = false;
            let (mut poses, mut joints) = (
                std::mem::take(&mut plan.poses),
                std::mem::take(&mut plan.joints),
            );
            poses.clear();
            joints.clear();
            let n = binary::layout(
                &h,
                |name, kind, v| {
                    if let Some(s) = proj.entity(name.as_bytes()) {
                        poses.push((v as u32, s, kind));
                    }
                },
                |name, v| {
                    if let Some(j) = proj.joint(name.as_bytes()) {
                        joints.push((v as u32, j));
                    }
                },
            );
            plan.poses = poses;
            plan.joints = joints;
            plan.values = n?;
            plan.proj = proj.id;
            plan.counts = (h.poses, h.joints);
            plan.layout.clear();
            plan.layout.extend_from_slice(h.layout);
            plan.valid = true;
        }
        let vals = binary::values(&mut r, plan.values)?;
        let st = &mut f.state;
        for &(v, s, kind) in &plan.poses {
            let v = v as usize;
            let pos = [
                binary::value(vals, v),
                binary::value(vals, v + 1),
                binary::value(vals, v + 2),
            ];
            let (slot, rot) = (s & !ROT, s & ROT != 0);
            let rotation = if rot {
                let mut p = Pose::at(pos);
                let mut at = v + 3;
                if kind & 1 != 0 {
                    p.quat_wxyz = Some(std::array::from_fn(|k| binary::value(vals, at + k)));
                    at += 4;
                }
                if kind & 2 != 0 {
                    p.rot = Some(std::array::from_fn(|k| binary::value(vals, at + k)));
                }
                p.rotation()
            } else {
                None
            };
            st.set_pose(slot, pos.into(), rotation);
        }
        for &(v, j) in &plan.joints {
            st.joints[j as usize] = Some(binary::value(vals, v as usize));
        }
        Ok::<(), BinError>(())
    })?;
    binary::tail(&mut r, h.flags, &mut ProjTail { proj, f: &mut f })?;
    f.state.t = f.t;
    Ok(f)
}

/// What [`decode_state_bin`] keeps of the sections after the values.
struct ProjTail<'p, 'f> {
    proj: &'p Projection,
    f: &'f mut StateFrame,
}

impl<'a> binary::Tail<'a> for ProjTail<'_, '_> {
    fn contacts(&mut self) {
        self.f.state.contacts = Some(ContactSet::new(self.proj.layout.len()));
    }
    fn contact(&mut self, a: &'a str, b: &'a str) {
        if let (Some(c), Some(a), Some(b)) = (
            self.f.state.contacts.as_mut(),
            self.proj.entity(a.as_bytes()),
            self.proj.entity(b.as_bytes()),
        ) {
            c.insert(a & !ROT, b & !ROT);
        }
    }
    fn facts(&mut self) {
        self.f.state.facts = Some(FactSet::default());
    }
    fn fact(&mut self, words: &[&'a str]) {
        let layout = &self.proj.layout;
        let Some(set) = self.f.state.facts.as_mut() else {
            return;
        };
        insert_fact(set, layout, words);
    }
    fn action(&mut self, _: &'a [u8]) {}
    fn label(&mut self, key: &'a str, v: Label) {
        if self.proj.labels {
            self.f.labels.insert(key.to_string(), v);
        }
    }
}

/// [`decode_state_bin`], or the full binary decode when it declines: the value, or the full
/// decoder's error.
pub fn decode_state_bin_or_full(data: &[u8], proj: &Projection) -> Result<Decoded, BinError> {
    match decode_state_bin(data, proj) {
        Ok(f) => Ok(Decoded::State(f)),
        Err(_) => binary::decode(data).map(|f| Decoded::Record(Record::Frame(f))),
    }
}
