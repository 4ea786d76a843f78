//! The world state every evaluator reads, as it travels: `evwm.scene/1` (once per episode) and
//! `evwm.frame/1` (once per time step), field for field as `../shared/schema/*.json` define them.
//!
//! These are plain structs a producer can fill in without JSON; serde reads and writes them in
//! exactly the schema's shape (absent optional fields stay absent). Evaluation does not read them
//! directly: [`crate::world::Layout`] looks every name up once and [`crate::world::WorldState`]
//! holds the same data in dense arrays indexed by entity and joint slots.

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use serde::de::{self, Deserializer, Visitor};
use serde::{Deserialize, Serialize, Serializer};
use std::collections::BTreeMap;
use std::fmt;

macro_rules! const_tag {
    ($(#[$m:meta])* $name:ident, $text:literal) => {
        $(#[$m])*
        #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
        pub struct $name;
        impl $name {
            pub const TEXT: &'static str = $text;
        }
        impl Serialize for $name {
            fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.serialize_str($text)
            }
        }
        impl<'de> Deserialize<'de> for $name {
            fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                struct V;
                impl<'de> Visitor<'de> for V {
                    type Value = $name;
                    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                        write!(f, "the string {:?}", $text)
                    }
                    fn visit_str<E: de::Error>(self, v: &str) -> Result<$name, E> {
                        if v == $text {
                            Ok($name)
                        } else {
                            Err(E::invalid_value(de::Unexpected::Str(v), &self))
                        }
                    }
                }
                d.deserialize_str(V)
            }
        }
    };
}

const_tag!(
    /// The `"type": "scene"` field of a scene record.
    SceneTag,
    "scene"
);
const_tag!(
    /// The `"schema": "evwm.scene/1"` field of a scene record.
    SceneSchema,
    "evwm.scene/1"
);
const_tag!(
    /// The `"type": "frame"` field of a frame record.
    FrameTag,
    "frame"
);

/// `evwm.scene/1`: what each named entity of an episode is.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    #[serde(rename = "type")]
    pub record: SceneTag,
    pub schema: SceneSchema,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
    /// Keyed by the entity's name as the spec spells it.
    pub entities: BTreeMap<String, SceneEntity>,
}

impl Scene {
    pub fn new() -> Self {
        Scene::default()
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SceneKind {
    Object,
    Fixture,
    Site,
    Agent,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneEntity {
    pub kind: SceneKind,
    /// The spec's type name, e.g. `wine_bottle`, `wooden_cabinet`, `table`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub category: Option<String>,
    /// Sites: `Some(Some(p))` attached to `p`, `Some(None)` a workspace zone (`"parent": null`),
    /// `None` when the field is absent (the spec decides).
    #[serde(
        default,
        deserialize_with = "double_option",
        skip_serializing_if = "Option::is_none"
    )]
    pub parent: Option<Option<String>>,
    /// Sites: box half-sizes in the site frame (metres).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub half_extents: Option<[f64; 3]>,
    /// Articulated fixtures and sites: the joints that decide Open/Close/TurnOn/TurnOff.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joints: Option<Vec<String>>,
}

impl SceneEntity {
    pub fn new(kind: SceneKind) -> Self {
        SceneEntity {
            kind,
            category: None,
            parent: None,
            half_extents: None,
            joints: None,
        }
    }
}

fn double_option<'de, D: Deserializer<'de>, T: Deserialize<'de>>(
    d: D,
) -> Result<Option<Option<T>>, D::Error> {
    Option::<T>::deserialize(d).map(Some)
}

/// A world-frame pose: a position and, optionally, an orientation given either as a unit
/// quaternion (w, x, y, z) or as a row-major 3x3 matrix (frame to world).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub pos: [f64; 3],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quat_wxyz: Option<[f64; 4]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rot: Option<[f64; 9]>,
}

impl Pose {
    pub fn at(pos: [f64; 3]) -> Self {
        Pose {
            pos,
            quat_wxyz: None,
            rot: None,
        }
    }
    #[inline]
    pub fn position(&self) -> Vector3<f64> {
        Vector3::from(self.pos)
    }
    /// The orientation matrix: `rot` when given (used as is, as LIBERO uses MuJoCo's site
    /// matrix), else the normalised quaternion, else `None`. A zero or non-finite quaternion
    /// gives `None`.
    #[inline]
    pub fn rotation(&self) -> Option<Matrix3<f64>> {
        if let Some(r) = self.rot {
            return Some(Matrix3::from_row_slice(&r));
        }
        let [w, x, y, z] = self.quat_wxyz?;
        let q = Quaternion::new(w, x, y, z);
        let n = q.norm();
        if !(n.is_finite() && n > 0.0) {
            return None;
        }
        Some(
            UnitQuaternion::from_quaternion(q)
                .to_rotation_matrix()
                .into_inner(),
        )
    }
}

/// A label recorded by the producer: a verdict, a number, or `null` (the producer's own check
/// raised, so the value is undefined).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Label {
    Bool(bool),
    Number(f64),
    Null,
}

impl Serialize for Label {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match *self {
            Label::Bool(b) => s.serialize_bool(b),
            Label::Number(x) => s.serialize_f64(x),
            Label::Null => s.serialize_unit(),
        }
    }
}

impl<'de> Deserialize<'de> for Label {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Label;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a boolean, a number or null")
            }
            fn visit_bool<E>(self, v: bool) -> Result<Label, E> {
                Ok(Label::Bool(v))
            }
            fn visit_f64<E>(self, v: f64) -> Result<Label, E> {
                Ok(Label::Number(v))
            }
            fn visit_i64<E>(self, v: i64) -> Result<Label, E> {
                Ok(Label::Number(v as f64))
            }
            fn visit_u64<E>(self, v: u64) -> Result<Label, E> {
                Ok(Label::Number(v as f64))
            }
            fn visit_unit<E>(self) -> Result<Label, E> {
                Ok(Label::Null)
            }
            fn visit_none<E>(self) -> Result<Label, E> {
                Ok(Label::Null)
            }
        }
        d.deserialize_any(V)
    }
}

/// `evwm.frame/1`: one time step of an episode.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    #[serde(rename = "type")]
    pub record: FrameTag,
    /// Seconds since the start of the episode.
    pub t: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame: Option<u64>,
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub poses: BTreeMap<String, Pose>,
    /// Joint positions by joint name (metres or radians).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub joints: BTreeMap<String, f64>,
    /// Unordered pairs of entities in contact. `None`: not recorded (unknown); empty: none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contacts: Option<Vec<[String; 2]>>,
    /// Symbolic ground atoms that hold, e.g. `["cooked", "egg.n.02_1"]`. `None`: symbolic atoms
    /// are unknown; present: every atom not listed is false (closed world).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub facts: Option<Vec<Vec<String>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action: Option<Vec<f64>>,
    /// Verdicts recorded by the producer, keyed `check_success` or an atom's text.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub labels: BTreeMap<String, Label>,
}

impl Frame {
    pub fn new(t: f64) -> Self {
        Frame {
            t,
            ..Frame::default()
        }
    }
}

/// Either record of a log.
#[derive(Clone, Debug, PartialEq)]
pub enum Record {
    Scene(Scene),
    Frame(Frame),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_from_quaternion_and_matrix() {
        let p = Pose {
            pos: [0.0; 3],
            quat_wxyz: Some([0.0, 0.0, 0.0, 1.0]),
            rot: None,
        };
        let r = p.rotation().unwrap();
        assert!(
            (r[(0, 0)] + 1.0).abs() < 1e-12
                && (r[(1, 1)] + 1.0).abs() < 1e-12
                && (r[(2, 2)] - 1.0).abs() < 1e-12
        );
        let m = Pose {
            pos: [0.0; 3],
            quat_wxyz: None,
            rot: Some([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]),
        };
        assert_eq!(m.rotation().unwrap()[(0, 1)], 2.0);
        assert!(Pose {
            pos: [0.0; 3],
            quat_wxyz: Some([0.0; 4]),
            rot: None
        }
        .rotation()
        .is_none());
    }
}
