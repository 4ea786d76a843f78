//! Retrieval initialisation: the action window of the dataset trajectory whose latent is
//! nearest the current one (squared Euclidean distance over the latent features; ties to the
//! lower index), to start a conservative CEM around ([`super::cem::Init::around`]).

/// Dataset windows: a key latent per window and the window's normalised actions.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Retrieval {
    pub key_dim: usize,
    /// `n × key_dim`.
    pub keys: Vec<f32>,
    /// Values per window (`horizon × A`).
    pub window_len: usize,
    /// `n × window_len`.
    pub actions: Vec<f32>,
}

impl Retrieval {
    pub fn new(key_dim: usize, window_len: usize) -> Retrieval {
        Retrieval {
            key_dim,
            window_len,
            ..Retrieval::default()
        }
    }
    pub fn len(&self) -> usize {
        self.keys.len() / self.key_dim.max(1)
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    pub fn push(&mut self, key: &[f32], actions: &[f32]) {
        assert_eq!(key.len(), self.key_dim, "retrieval: key length");
        assert_eq!(actions.len(), self.window_len, "retrieval: window length");
        self.keys.extend_from_slice(key);
        self.actions.extend_from_slice(actions);
    }
    /// The nearest window's index and squared distance (None when empty).
    pub fn nearest(&self, z: &[f32]) -> Option<(usize, f32)> {
        let d = self.key_dim;
        let mut best: Option<(usize, f32)> = None;
        for (i, k) in self.keys.chunks_exact(d).enumerate() {
            let dist: f32 = k.iter().zip(z).map(|(a, b)| (a - b) * (a - b)).sum();
            if best.is_none_or(|(_, bd)| dist < bd) {
                best = Some((i, dist));
            }
        }
        best
    }
    pub fn window(&self, i: usize) -> &[f32] {
        &self.actions[i * self.window_len..(i + 1) * self.window_len]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_latent_returns_its_window() {
        let mut r = Retrieval::new(2, 3);
        r.push(&[0.0, 0.0], &[1.0, 1.0, 1.0]);
        r.push(&[5.0, 5.0], &[2.0, 2.0, 2.0]);
        r.push(&[1.0, 1.0], &[3.0, 3.0, 3.0]);
        let (i, d) = r.nearest(&[4.0, 4.5]).unwrap();
        assert_eq!((i, d), (1, 1.25));
        assert_eq!(r.window(i), &[2.0, 2.0, 2.0]);
        assert!(Retrieval::new(2, 3).nearest(&[0.0, 0.0]).is_none());
    }
}
