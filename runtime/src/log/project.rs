//! Projection decoding of `evwm.frame/1`: decode only what a compiled spec can read.
//!
//! A [`Projection`] names the poses, joints and contacts that the spec's atoms can read (see
//! [`Projection::new`]); [`decode_frame`] reads a frame record with the validating scanner of
//! [`super::json`], converts the values it needs and skips the rest by grammar. The result is a
//! [`Frame`] holding only those entries: `Layout::state` of it equals `Layout::state` of the
//! fully decoded frame at every slot an atom reads, so verdicts and margins are bit-identical
//! (numbers are converted with `serde_json`'s own algorithm).
//!
//! The scanner accepts only what `serde_json` accepts for [`Frame`]; a record it rejects is
//! decoded again by `serde_json` ([`decode_frame_or_full`]), which gives either the value (for
//! the rare shapes the scanner leaves to it: a pose written as an array, nesting deeper than
//! 100, ...) or the error that the full decoder reports. So errors and partial results are those
//! of the full decoder, always.

use super::json::{Cursor, Scan};
use evwm_compiler::graph::Graph;
use evwm_stdlib::state::{Frame, Label, Pose, Scene};
use evwm_stdlib::world::Layout;
use std::collections::BTreeMap;

/// A small set of names (open addressing, FNV-1a).
#[derive(Clone, Debug, Default)]
struct NameSet {
    slots: Vec<u32>,
    names: Vec<Box<str>>,
}

fn fnv(b: &[u8]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for &c in b {
        h ^= c as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

impl NameSet {
    fn new<'a>(names: impl IntoIterator<Item = &'a str>) -> Self {
        let mut names: Vec<Box<str>> = names.into_iter().map(Into::into).collect();
        names.sort();
        names.dedup();
        let cap = (names.len() * 2).next_power_of_two().max(8);
        let mut slots = vec![0u32; cap];
        for (k, n) in names.iter().enumerate() {
            let mut i = fnv(n.as_bytes()) as usize & (cap - 1);
            while slots[i] != 0 {
                i = (i + 1) & (cap - 1);
            }
            slots[i] = k as u32 + 1;
        }
        NameSet { slots, names }
    }

    #[inline]
    fn contains(&self, s: &str) -> bool {
        let cap = self.slots.len();
        if cap == 0 {
            return false;
        }
        let mut i = fnv(s.as_bytes()) as usize & (cap - 1);
        loop {
            match self.slots[i] {
                0 => return false,
                k => {
                    if &*self.names[k as usize - 1] == s {
                        return true;
                    }
                }
            }
            i = (i + 1) & (cap - 1);
        }
    }
}

/// What a frame decoder must keep for one compiled spec and scene.
#[derive(Clone, Debug)]
pub struct Projection {
    /// Keep everything `Layout::state` and label comparison read (poses, joints, contacts,
    /// facts, labels); drop only `action`.
    all: bool,
    /// Entities whose pose and contacts are kept.
    entities: NameSet,
    joints: NameSet,
    labels: bool,
}

impl Projection {
    /// Everything the checker can read (what `--compare-labels` needs: a label may name any
    /// atom of the scene's entities).
    pub fn everything() -> Self {
        Projection {
            all: true,
            entities: NameSet::default(),
            joints: NameSet::default(),
            labels: true,
        }
    }

    /// What the atoms of `graph` read when evaluated over the layout of `graph` and `scene`
    /// (the layout the interpreter builds for the same log); with `labels`, everything.
    ///
    /// The kernels (`evwm_stdlib::kernels`) read, for an atom over slots `args`: the pose of
    /// each argument (`On`, `In`, `Up`, `At`); contacts between an argument and another
    /// argument, an argument's parent or an argument's target (`On`, `In`, `InContact`); the
    /// positions of an argument's parts (`ShapeMatches`); the joints of an argument
    /// (`Open`, `Close`, `TurnOn`, `TurnOff`); and facts (symbolic domains). So the projection
    /// keeps the poses of every argument, its parent, target and parts, contact pairs between
    /// any two of those, the joints of every argument, and all facts. `tests/log_fast_decode.rs`
    /// checks the result against the full decoder on every fixture frame and on random frames.
    pub fn new(graph: &Graph, scene: Option<&Scene>, labels: bool) -> Self {
        if labels {
            return Projection::everything();
        }
        let layout = Layout::new(Some(graph), scene);
        let mut ents: Vec<u32> = Vec::new();
        let mut joints: Vec<&str> = Vec::new();
        for a in graph.atoms.values() {
            for &e in &a.args {
                let s = layout.graph_slot(e);
                if s as usize >= layout.len() {
                    continue;
                }
                let info = layout.entity(s);
                ents.push(s);
                ents.extend(info.parent);
                ents.extend(info.target);
                ents.extend_from_slice(layout.parts(s));
                for &j in info.joints.iter().flatten() {
                    if let Some(n) = layout.joint_names().get(j as usize) {
                        joints.push(n);
                    }
                }
            }
        }
        let names = ents
            .iter()
            .filter(|&&s| (s as usize) < layout.len())
            .map(|&s| layout.entity(s).name.as_str());
        Projection {
            all: false,
            entities: NameSet::new(names),
            joints: NameSet::new(joints),
            labels: false,
        }
    }

    #[inline]
    fn entity(&self, name: &str) -> bool {
        self.all || self.entities.contains(name)
    }
    #[inline]
    fn joint(&self, name: &str) -> bool {
        self.all || self.joints.contains(name)
    }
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

/// Decode a frame record keeping what `proj` names. Fails (never panics) on anything the full
/// decoder might reject; see [`decode_frame_or_full`].
pub fn decode_frame(data: &[u8], proj: &Projection) -> Scan<Frame> {
    let mut c = Cursor::new(data);
    let mut f = Frame::default();
    let mut seen = 0u16;
    c.eat(b'{', "expected an object")?;
    if !c.empty(b'}') {
        loop {
            let key = c.str()?;
            c.eat(b':', "expected `:`")?;
            let bit = match &*key {
                "type" => F_TYPE,
                "t" => F_T,
                "frame" => F_FRAME,
                "poses" => F_POSES,
                "joints" => F_JOINTS,
                "contacts" => F_CONTACTS,
                "facts" => F_FACTS,
                "action" => F_ACTION,
                "labels" => F_LABELS,
                _ => 0,
            };
            if bit != 0 {
                if seen & bit != 0 {
                    return c.err("duplicate field");
                }
                seen |= bit;
            }
            match bit {
                F_TYPE => {
                    if c.str()? != "frame" {
                        return c.err("not a frame record");
                    }
                }
                F_T => f.t = c.f64()?,
                F_FRAME => {
                    f.frame = if c.null()? { None } else { Some(c.u64()?) };
                }
                F_POSES => poses(&mut c, proj, &mut f.poses)?,
                F_JOINTS => joints(&mut c, proj, &mut f.joints)?,
                F_CONTACTS => {
                    f.contacts = if c.null()? {
                        None
                    } else {
                        Some(contacts(&mut c, proj)?)
                    }
                }
                F_FACTS => {
                    f.facts = if c.null()? {
                        None
                    } else {
                        Some(facts(&mut c)?)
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
                F_LABELS => labels(&mut c, proj.labels, &mut f.labels)?,
                _ => c.skip_value()?,
            }
            if !c.more(b'}')? {
                break;
            }
        }
    }
    c.end()?;
    if seen & F_TYPE == 0 || seen & F_T == 0 {
        return c.err("missing field");
    }
    Ok(f)
}

fn poses(c: &mut Cursor, proj: &Projection, out: &mut BTreeMap<String, Pose>) -> Scan<()> {
    c.eat(b'{', "expected an object")?;
    if c.empty(b'}') {
        return Ok(());
    }
    loop {
        let name = c.str()?;
        c.eat(b':', "expected `:`")?;
        if proj.entity(&name) {
            let name = name.into_owned();
            let p = pose(c, true)?;
            out.insert(name, p);
        } else {
            pose(c, false)?;
        }
        if !c.more(b'}')? {
            return Ok(());
        }
    }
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

fn pose(c: &mut Cursor, keep: bool) -> Scan<Pose> {
    let mut p = Pose::default();
    let mut seen = 0u8;
    c.eat(b'{', "expected an object")?;
    if !c.empty(b'}') {
        loop {
            let key = c.str()?;
            c.eat(b':', "expected `:`")?;
            let bit = match &*key {
                "pos" => 1,
                "quat_wxyz" => 2,
                "rot" => 4,
                _ => 0,
            };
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
                        Some(floats::<4>(c, keep)?)
                    }
                }
                4 => {
                    p.rot = if c.null()? {
                        None
                    } else {
                        Some(floats::<9>(c, keep)?)
                    }
                }
                _ => c.skip_value()?,
            }
            if !c.more(b'}')? {
                break;
            }
        }
    }
    if seen & 1 == 0 {
        return c.err("missing field");
    }
    Ok(p)
}

fn joints(c: &mut Cursor, proj: &Projection, out: &mut BTreeMap<String, f64>) -> Scan<()> {
    c.eat(b'{', "expected an object")?;
    if c.empty(b'}') {
        return Ok(());
    }
    loop {
        let name = c.str()?;
        c.eat(b':', "expected `:`")?;
        if proj.joint(&name) {
            let name = name.into_owned();
            let q = c.f64()?;
            out.insert(name, q);
        } else {
            c.skip_f64()?;
        }
        if !c.more(b'}')? {
            return Ok(());
        }
    }
}

fn contacts(c: &mut Cursor, proj: &Projection) -> Scan<Vec<[String; 2]>> {
    let mut out = Vec::new();
    c.eat(b'[', "expected an array")?;
    if c.empty(b']') {
        return Ok(out);
    }
    loop {
        c.eat(b'[', "expected an array")?;
        let a = c.str()?;
        let keep_a = proj.entity(&a);
        let a = keep_a.then(|| a.into_owned());
        c.eat(b',', "expected a pair")?;
        let b = c.str()?;
        if let (Some(a), true) = (a, proj.entity(&b)) {
            out.push([a, b.into_owned()]);
        }
        c.eat(b']', "expected a pair")?;
        if !c.more(b']')? {
            return Ok(out);
        }
    }
}

fn facts(c: &mut Cursor) -> Scan<Vec<Vec<String>>> {
    let mut out = Vec::new();
    c.eat(b'[', "expected an array")?;
    if c.empty(b']') {
        return Ok(out);
    }
    loop {
        let mut fact = Vec::new();
        c.eat(b'[', "expected an array")?;
        if !c.empty(b']') {
            loop {
                fact.push(c.str()?.into_owned());
                if !c.more(b']')? {
                    break;
                }
            }
        }
        out.push(fact);
        if !c.more(b']')? {
            return Ok(out);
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

/// [`decode_frame`], or the full `serde_json` decode when the scanner declines: the value the
/// full decoder gives, or its error message.
pub fn decode_frame_or_full(data: &[u8], proj: &Projection) -> Result<Frame, serde_json::Error> {
    match decode_frame(data, proj) {
        Ok(f) => Ok(f),
        Err(_) => serde_json::from_slice::<Frame>(data),
    }
}
