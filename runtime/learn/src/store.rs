//! Named tensors and the model file format: safetensors, F32 little-endian, with a
//! `__metadata__` block of string → string (by convention one key, `"evwm"`, holding a JSON
//! document that describes the model).
//!
//! Reading goes through the `safetensors` crate, which validates the header and every
//! tensor's offsets; on top of that a load checks that the file is not truncated, that every
//! tensor is F32 with finite values, and (through [`Loader`]) that the names and shapes are
//! exactly the ones the model expects. Each failure is a [`ModelFileError`] naming the file.
//!
//! Writing is done here rather than by `safetensors::serialize`: that function takes the
//! metadata as a `std` `HashMap`, whose iteration order changes from process to process, so
//! with two or more metadata keys the same model would give different bytes. This writer
//! emits the same layout the crate does (tensors sorted by name, offsets contiguous, the
//! header padded with spaces to a multiple of 8) with the metadata keys sorted, so the same
//! parameters always give the same file; a test checks the bytes equal the crate's own
//! output when there is one metadata key.

use crate::nn::Params;
use safetensors::{tensor::SafeTensorError, Dtype, SafeTensors};
use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};

/// One named tensor: a shape and its row-major values.
#[derive(Clone, Debug, PartialEq)]
pub struct Tensor {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

/// What is wrong with a model file.
#[derive(Debug)]
pub enum ModelErrorKind {
    Io(std::io::Error),
    /// The file ends before the header or the tensor data it declares.
    Truncated {
        expected: u64,
        actual: u64,
    },
    /// Not a safetensors file, or a malformed one (the crate's message).
    Format(String),
    /// A tensor that is not F32.
    Dtype {
        tensor: String,
        dtype: String,
    },
    MissingTensor {
        tensor: String,
    },
    UnexpectedTensor {
        tensor: String,
    },
    Shape {
        tensor: String,
        expected: Vec<usize>,
        found: Vec<usize>,
    },
    /// A NaN or infinity in a tensor (the first one's flat index).
    NonFinite {
        tensor: String,
        index: usize,
        value: f32,
    },
    /// The metadata is missing, is not the JSON expected, or describes another model.
    Metadata(String),
}

/// A model file error: the file and what is wrong with it.
#[derive(Debug)]
pub struct ModelFileError {
    /// The file, or `<memory>` for bytes that never had one.
    pub path: PathBuf,
    pub kind: ModelErrorKind,
}

impl ModelFileError {
    pub fn new(path: impl Into<PathBuf>, kind: ModelErrorKind) -> ModelFileError {
        ModelFileError {
            path: path.into(),
            kind,
        }
    }
}

impl fmt::Display for ModelErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use ModelErrorKind::*;
        match self {
            Io(e) => write!(f, "{e}"),
            Truncated { expected, actual } => {
                write!(
                    f,
                    "truncated: the header declares {expected} bytes, the file has {actual}"
                )
            }
            Format(m) => write!(f, "not a valid safetensors file: {m}"),
            Dtype { tensor, dtype } => write!(f, "tensor `{tensor}` is {dtype}, expected F32"),
            MissingTensor { tensor } => write!(f, "tensor `{tensor}` is missing"),
            UnexpectedTensor { tensor } => {
                write!(f, "unexpected tensor `{tensor}` (not part of this model)")
            }
            Shape {
                tensor,
                expected,
                found,
            } => {
                write!(
                    f,
                    "tensor `{tensor}` has shape {found:?}, expected {expected:?}"
                )
            }
            NonFinite {
                tensor,
                index,
                value,
            } => {
                write!(f, "tensor `{tensor}` holds {value} at flat index {index}")
            }
            Metadata(m) => write!(f, "metadata: {m}"),
        }
    }
}

impl fmt::Display for ModelFileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.path.display(), self.kind)
    }
}

impl std::error::Error for ModelFileError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match &self.kind {
            ModelErrorKind::Io(e) => Some(e),
            _ => None,
        }
    }
}

/// A parameter container: named tensors (sorted by name) and string metadata.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ParamSet {
    pub tensors: BTreeMap<String, Tensor>,
    pub metadata: BTreeMap<String, String>,
    /// Where the set was loaded from (named in errors).
    pub source: Option<PathBuf>,
}

fn memory() -> PathBuf {
    PathBuf::from("<memory>")
}

impl ParamSet {
    pub fn new() -> ParamSet {
        ParamSet::default()
    }

    fn path(&self) -> PathBuf {
        self.source.clone().unwrap_or_else(memory)
    }

    fn err(&self, kind: ModelErrorKind) -> ModelFileError {
        ModelFileError::new(self.path(), kind)
    }

    /// Adds a tensor (panics if `data.len()` does not match `shape`: a programming error).
    pub fn insert(&mut self, name: impl Into<String>, shape: Vec<usize>, data: Vec<f32>) {
        assert_eq!(
            shape.iter().product::<usize>(),
            data.len(),
            "ParamSet::insert: shape and data disagree"
        );
        self.tensors.insert(name.into(), Tensor { shape, data });
    }

    /// Adds every tensor of a module under `prefix.`.
    pub fn insert_module(&mut self, prefix: &str, module: &dyn Params) {
        for (name, shape, data) in module.named_tensors() {
            self.insert(format!("{prefix}.{name}"), shape, data.to_vec());
        }
    }

    pub fn get(&self, name: &str) -> Option<&Tensor> {
        self.tensors.get(name)
    }

    /// Stores `value` as JSON text under `key`.
    pub fn set_json(&mut self, key: &str, value: &serde_json::Value) {
        self.metadata.insert(key.to_string(), value.to_string());
    }

    /// Parses the JSON text under `key`.
    pub fn json(&self, key: &str) -> Result<serde_json::Value, ModelFileError> {
        let text = self.metadata.get(key).ok_or_else(|| {
            self.err(ModelErrorKind::Metadata(format!(
                "no `{key}` entry in __metadata__"
            )))
        })?;
        serde_json::from_str(text).map_err(|e| {
            self.err(ModelErrorKind::Metadata(format!(
                "`{key}` is not JSON: {e}"
            )))
        })
    }

    /// A tensor that must exist with this shape.
    pub fn expect(&self, name: &str, shape: &[usize]) -> Result<&Tensor, ModelFileError> {
        let t = self.get(name).ok_or_else(|| {
            self.err(ModelErrorKind::MissingTensor {
                tensor: name.to_string(),
            })
        })?;
        if t.shape != shape {
            return Err(self.err(ModelErrorKind::Shape {
                tensor: name.to_string(),
                expected: shape.to_vec(),
                found: t.shape.clone(),
            }));
        }
        Ok(t)
    }

    /// A loader that checks every tensor is used exactly once.
    pub fn loader(&self) -> Loader<'_> {
        Loader {
            set: self,
            used: BTreeSet::new(),
        }
    }

    /// The file's bytes (deterministic: the same set gives the same bytes).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut header = String::from("{");
        let mut first = true;
        if !self.metadata.is_empty() {
            header.push_str("\"__metadata__\":{");
            for (i, (k, v)) in self.metadata.iter().enumerate() {
                if i > 0 {
                    header.push(',');
                }
                header.push_str(&serde_json::to_string(k).expect("string"));
                header.push(':');
                header.push_str(&serde_json::to_string(v).expect("string"));
            }
            header.push('}');
            first = false;
        }
        let mut offset = 0usize;
        for (name, t) in &self.tensors {
            if !first {
                header.push(',');
            }
            first = false;
            let n = t.data.len() * 4;
            let shape: Vec<String> = t.shape.iter().map(|d| d.to_string()).collect();
            header.push_str(&format!(
                "{}:{{\"dtype\":\"F32\",\"shape\":[{}],\"data_offsets\":[{},{}]}}",
                serde_json::to_string(name).expect("string"),
                shape.join(","),
                offset,
                offset + n
            ));
            offset += n;
        }
        header.push('}');
        while header.len() % 8 != 0 {
            header.push(' ');
        }
        let mut out = Vec::with_capacity(8 + header.len() + offset);
        out.extend((header.len() as u64).to_le_bytes());
        out.extend(header.as_bytes());
        for t in self.tensors.values() {
            for v in &t.data {
                out.extend(v.to_le_bytes());
            }
        }
        out
    }

    /// Parses and validates a file's bytes; `path` is named in errors.
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<ParamSet, ModelFileError> {
        let err = |kind| ModelFileError::new(path, kind);
        let actual = bytes.len() as u64;
        if bytes.len() < 8 {
            return Err(err(ModelErrorKind::Truncated {
                expected: 8,
                actual,
            }));
        }
        let n = u64::from_le_bytes(bytes[..8].try_into().expect("8 bytes"));
        if n.saturating_add(8) > actual {
            return Err(err(ModelErrorKind::Truncated {
                expected: n.saturating_add(8),
                actual,
            }));
        }
        let st = SafeTensors::deserialize(bytes).map_err(|e| match e {
            SafeTensorError::MetadataIncompleteBuffer => match declared_len(bytes, n) {
                Some(expected) if expected > actual => {
                    ModelErrorKind::Truncated { expected, actual }
                }
                Some(expected) => ModelErrorKind::Format(format!(
                    "{} bytes after the last tensor's data",
                    actual - expected
                )),
                None => ModelErrorKind::Format(e.to_string()),
            },
            e => ModelErrorKind::Format(e.to_string()),
        });
        let st = st.map_err(err)?;
        let mut set = ParamSet {
            source: Some(path.to_path_buf()),
            ..ParamSet::default()
        };
        let (_, meta) = SafeTensors::read_metadata(bytes)
            .map_err(|e| err(ModelErrorKind::Format(e.to_string())))?;
        if let Some(m) = meta.metadata() {
            set.metadata = m.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
        }
        for (name, view) in st.iter() {
            if view.dtype() != Dtype::F32 {
                return Err(err(ModelErrorKind::Dtype {
                    tensor: name.to_string(),
                    dtype: format!("{:?}", view.dtype()),
                }));
            }
            let data: Vec<f32> = view
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
                .collect();
            if let Some((index, &value)) = data.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(err(ModelErrorKind::NonFinite {
                    tensor: name.to_string(),
                    index,
                    value,
                }));
            }
            set.tensors.insert(
                name.to_string(),
                Tensor {
                    shape: view.shape().to_vec(),
                    data,
                },
            );
        }
        Ok(set)
    }

    /// Writes atomically: a temporary file in the same directory, flushed, then renamed over
    /// `path`, so an interrupted write never leaves a half-written file under that name.
    pub fn save(&self, path: &Path) -> Result<(), ModelFileError> {
        write_atomic(path, &self.to_bytes())
            .map_err(|e| ModelFileError::new(path, ModelErrorKind::Io(e)))
    }

    pub fn load(path: &Path) -> Result<ParamSet, ModelFileError> {
        let bytes =
            std::fs::read(path).map_err(|e| ModelFileError::new(path, ModelErrorKind::Io(e)))?;
        ParamSet::from_bytes(&bytes, path)
    }
}

/// The total length the header's offsets declare, read leniently (for the truncation message).
fn declared_len(bytes: &[u8], n: u64) -> Option<u64> {
    let header = std::str::from_utf8(bytes.get(8..8 + n as usize)?).ok()?;
    let v: serde_json::Value = serde_json::from_str(header).ok()?;
    let end = v
        .as_object()?
        .iter()
        .filter(|(k, _)| *k != "__metadata__")
        .filter_map(|(_, t)| t.get("data_offsets")?.get(1)?.as_u64())
        .max()
        .unwrap_or(0);
    Some(8 + n + end)
}

/// Writes `bytes` to `path` through a temporary sibling and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| std::io::Error::new(std::io::ErrorKind::InvalidInput, "no file name"))?;
    let tmp = dir.join(format!(
        ".{}.tmp-{}-{}",
        name.to_string_lossy(),
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// A model part that lives in a model file: its tensors under a prefix, and a JSON
/// description (dimensions, configuration, statistics) that the caller places in the file's
/// `"evwm"` metadata document.
pub trait Component: Sized {
    /// Dimensions and configuration: everything besides the tensors needed to rebuild it.
    fn describe(&self) -> serde_json::Value;
    /// Adds the tensors under `prefix.`.
    fn write_tensors(&self, set: &mut ParamSet, prefix: &str);
    /// Rebuilds it from `describe`'s output and the tensors under `prefix.`.
    fn read(
        loader: &mut Loader<'_>,
        prefix: &str,
        description: &serde_json::Value,
    ) -> Result<Self, ModelFileError>;
}

/// Reads a `usize` field of a description.
pub fn json_usize(
    loader: &Loader<'_>,
    v: &serde_json::Value,
    key: &str,
) -> Result<usize, ModelFileError> {
    v.get(key)
        .and_then(|x| x.as_u64())
        .map(|x| x as usize)
        .ok_or_else(|| loader.metadata_error(format!("`{key}` missing or not a whole number")))
}

/// Reads a numeric array field of a description.
pub fn json_f32s(
    loader: &Loader<'_>,
    v: &serde_json::Value,
    key: &str,
) -> Result<Vec<f32>, ModelFileError> {
    v.get(key)
        .and_then(|x| x.as_array())
        .and_then(|a| {
            a.iter()
                .map(|x| x.as_f64().map(|f| f as f32))
                .collect::<Option<Vec<f32>>>()
        })
        .ok_or_else(|| loader.metadata_error(format!("`{key}` missing or not an array of numbers")))
}

/// Copies tensors from a [`ParamSet`] into modules, checking names and shapes, and at the
/// end that no tensor was left over.
pub struct Loader<'a> {
    set: &'a ParamSet,
    used: BTreeSet<String>,
}

impl<'a> Loader<'a> {
    /// Fills `module`'s tensors from `prefix.<name>`; each must exist with the module's shape.
    pub fn module(&mut self, prefix: &str, module: &mut dyn Params) -> Result<(), ModelFileError> {
        let expected: Vec<(String, Vec<usize>)> = module
            .named_tensors()
            .into_iter()
            .map(|(n, s, _)| (format!("{prefix}.{n}"), s))
            .collect();
        let mut sources = Vec::with_capacity(expected.len());
        for (name, shape) in &expected {
            sources.push(self.tensor(name, shape)?);
        }
        for (dst, src) in module.tensors_mut().into_iter().zip(sources) {
            dst.copy_from_slice(&src.data);
        }
        Ok(())
    }

    /// One tensor that must exist with this shape.
    pub fn tensor(&mut self, name: &str, shape: &[usize]) -> Result<&'a Tensor, ModelFileError> {
        let set: &'a ParamSet = self.set;
        let t = set.expect(name, shape)?;
        self.used.insert(name.to_string());
        Ok(t)
    }

    /// An error about this set's file (for a component's own metadata checks).
    pub fn error(&self, kind: ModelErrorKind) -> ModelFileError {
        self.set.err(kind)
    }

    /// A metadata error naming this set's file.
    pub fn metadata_error(&self, message: impl Into<String>) -> ModelFileError {
        self.set.err(ModelErrorKind::Metadata(message.into()))
    }

    /// Errors on the first tensor no module or `tensor` call asked for.
    pub fn finish(self) -> Result<(), ModelFileError> {
        match self.set.tensors.keys().find(|k| !self.used.contains(*k)) {
            Some(k) => Err(self
                .set
                .err(ModelErrorKind::UnexpectedTensor { tensor: k.clone() })),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
pub(crate) fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("evwm-learn-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{Activation, Mlp, MlpConfig};
    use crate::rng::Rng;

    fn sample() -> (Mlp, ParamSet) {
        let cfg = MlpConfig {
            input: 3,
            hidden: vec![5],
            output: 2,
            activation: Activation::Gelu,
            layer_norm: true,
        };
        let mlp = Mlp::new(cfg, &mut Rng::new(1));
        let mut set = ParamSet::new();
        set.insert_module("net", &mlp);
        set.insert(
            "stats.mean",
            vec![3],
            vec![0.1, -0.0, f32::MIN_POSITIVE / 2.0],
        ); // -0 and a subnormal
        set.set_json("evwm", &serde_json::json!({"kind": "test", "dims": [3, 2]}));
        set.metadata.insert("format".into(), "pt".into());
        (mlp, set)
    }

    #[test]
    fn round_trip_is_bit_for_bit() {
        let (mlp, set) = sample();
        let dir = temp_dir("store-rt");
        let path = dir.join("m.safetensors");
        set.save(&path).unwrap();
        let back = ParamSet::load(&path).unwrap();
        assert_eq!(back.metadata, set.metadata);
        for (k, t) in &set.tensors {
            let b = &back.tensors[k];
            assert_eq!(b.shape, t.shape);
            assert!(b
                .data
                .iter()
                .zip(&t.data)
                .all(|(x, y)| x.to_bits() == y.to_bits()));
        }
        assert_eq!(back.to_bytes(), std::fs::read(&path).unwrap());
        let mut m2 = mlp.zeros_like();
        let mut ld = back.loader();
        ld.module("net", &mut m2).unwrap();
        ld.tensor("stats.mean", &[3]).unwrap();
        ld.finish().unwrap();
        assert_eq!(m2, mlp);
        assert_eq!(back.json("evwm").unwrap()["kind"], "test");
        // no temporary file left behind
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn bytes_equal_the_crates_own_serializer() {
        let (_, mut set) = sample();
        set.metadata.remove("format");
        let views: Vec<(String, Vec<u8>, Vec<usize>)> = set
            .tensors
            .iter()
            .map(|(k, t)| {
                (
                    k.clone(),
                    t.data.iter().flat_map(|v| v.to_le_bytes()).collect(),
                    t.shape.clone(),
                )
            })
            .collect();
        let tv: Vec<(String, safetensors::tensor::TensorView)> = views
            .iter()
            .map(|(k, b, s)| {
                (
                    k.clone(),
                    safetensors::tensor::TensorView::new(Dtype::F32, s.clone(), b).unwrap(),
                )
            })
            .collect();
        let meta: std::collections::HashMap<String, String> =
            set.metadata.clone().into_iter().collect();
        let theirs = safetensors::serialize(tv, Some(meta)).unwrap();
        assert_eq!(set.to_bytes(), theirs);
    }

    #[test]
    fn bad_files_are_typed_errors() {
        let (mlp, set) = sample();
        let bytes = set.to_bytes();
        let p = Path::new("model.safetensors");
        for cut in [0, 5, 8, 20, bytes.len() - 1] {
            let e = ParamSet::from_bytes(&bytes[..cut], p).unwrap_err();
            assert!(
                matches!(e.kind, ModelErrorKind::Truncated { .. }),
                "cut {cut}: {e}"
            );
            assert!(
                e.to_string().starts_with("model.safetensors: truncated"),
                "{e}"
            );
        }
        let mut extra = bytes.clone();
        extra.push(0);
        assert!(matches!(
            ParamSet::from_bytes(&extra, p).unwrap_err().kind,
            ModelErrorKind::Format(_)
        ));
        let garbage = [
            16u8, 0, 0, 0, 0, 0, 0, 0, b'{', b'x', b'x', b'x', b' ', b' ', b' ', b' ', b' ', b' ',
            b' ', b' ', b' ', b' ', b' ', b' ',
        ];
        assert!(matches!(
            ParamSet::from_bytes(&garbage, p).unwrap_err().kind,
            ModelErrorKind::Format(_)
        ));

        let mut nan = set.clone();
        nan.tensors.get_mut("net.layers.1.bias").unwrap().data[1] = f32::NAN;
        let e = ParamSet::from_bytes(&nan.to_bytes(), p).unwrap_err();
        assert!(
            matches!(&e.kind, ModelErrorKind::NonFinite { tensor, index: 1, .. } if tensor == "net.layers.1.bias"),
            "{e}"
        );
        let mut inf = set.clone();
        inf.tensors.get_mut("stats.mean").unwrap().data[0] = f32::NEG_INFINITY;
        assert!(matches!(
            ParamSet::from_bytes(&inf.to_bytes(), p).unwrap_err().kind,
            ModelErrorKind::NonFinite { .. }
        ));

        // wrong shape, missing, unexpected
        let mut shape = set.clone();
        shape.tensors.get_mut("net.layers.0.weight").unwrap().shape = vec![3, 5];
        let shape = ParamSet::from_bytes(&shape.to_bytes(), p).unwrap();
        let e = shape
            .loader()
            .module("net", &mut mlp.zeros_like())
            .unwrap_err();
        assert!(matches!(e.kind, ModelErrorKind::Shape { .. }), "{e}");
        assert!(e.to_string().contains("net.layers.0.weight"), "{e}");
        let mut missing = set.clone();
        missing.tensors.remove("net.norms.0.weight");
        let e = missing
            .loader()
            .module("net", &mut mlp.zeros_like())
            .unwrap_err();
        assert!(
            matches!(e.kind, ModelErrorKind::MissingTensor { .. }),
            "{e}"
        );
        let mut ld = set.loader();
        ld.module("net", &mut mlp.zeros_like()).unwrap();
        let e = ld.finish().unwrap_err();
        assert!(
            matches!(&e.kind, ModelErrorKind::UnexpectedTensor { tensor } if tensor == "stats.mean"),
            "{e}"
        );
        assert!(set.json("nope").is_err());

        // a non-F32 tensor written by the crate
        let b = [1u8, 2];
        let tv = vec![(
            "x".to_string(),
            safetensors::tensor::TensorView::new(Dtype::U8, vec![2], &b).unwrap(),
        )];
        let other = safetensors::serialize(tv, None).unwrap();
        assert!(matches!(
            ParamSet::from_bytes(&other, p).unwrap_err().kind,
            ModelErrorKind::Dtype { .. }
        ));

        let e = ParamSet::load(Path::new("/nonexistent/dir/m.safetensors")).unwrap_err();
        assert!(
            matches!(e.kind, ModelErrorKind::Io(_))
                && e.to_string().contains("/nonexistent/dir/m.safetensors")
        );
    }

    #[test]
    fn failed_save_leaves_nothing() {
        let (_, set) = sample();
        let e = set
            .save(Path::new("/nonexistent/dir/m.safetensors"))
            .unwrap_err();
        assert!(matches!(e.kind, ModelErrorKind::Io(_)));
    }
}
