//! What a frozen PCA encoder keeps of a small moving blob (PointMaze's ball is ~10 pixels of
//! a 64×64 frame): a linear probe decodes the blob's position from the features on held-out
//! frames. Plain PCA's top directions of a tiny blob are an arbitrary mix of many equally
//! strong ones (its covariance spectrum is nearly flat); PCA fitted under a Gaussian blur
//! (`fit_pca_blurred`, folded into one linear map of the raw frames) keeps the smooth,
//! low-frequency directions that locate it.

use evwm_learn::encoder::{gaussian_blur, Blur, Encoder, LinearEncoder, PcaConfig};
use evwm_learn::rng::Rng;

const SIDE: usize = 32;

/// `n` RGB frames with a 2×2 red blob at a uniform position and a fixed grey wall band.
fn frames(n: usize, seed: u64) -> (Vec<f32>, Vec<[f32; 2]>) {
    let mut rng = Rng::new(seed);
    let d = SIDE * SIDE * 3;
    let mut x = vec![0.9f32; n * d];
    let mut pos = Vec::with_capacity(n);
    for i in 0..n {
        let im = &mut x[i * d..(i + 1) * d];
        for y in 0..SIDE {
            for c in 0..3 {
                im[(y * SIDE) * 3 + c] = 0.3; // a wall column
            }
        }
        let (px, py) = (1 + rng.below(SIDE - 2), rng.below(SIDE - 1));
        for (dy, dx) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
            let o = ((py + dy) * SIDE + (px + dx).min(SIDE - 1)) * 3;
            im[o..o + 3].copy_from_slice(&[0.86, 0.16, 0.12]);
        }
        pos.push([px as f32, py as f32]);
    }
    (x, pos)
}

/// Ridge regression of `y` on `[z, 1]` (normal equations in f64, Gaussian elimination).
fn ridge_fit_predict(z: &[f32], y: &[[f32; 2]], d: usize, zt: &[f32]) -> Vec<[f64; 2]> {
    let n = y.len();
    let p = d + 1;
    let mut a = vec![0f64; p * p];
    let mut b = vec![0f64; p * 2];
    for i in 0..n {
        let row: Vec<f64> = z[i * d..(i + 1) * d]
            .iter()
            .map(|v| *v as f64)
            .chain([1.0])
            .collect();
        for r in 0..p {
            for c in 0..p {
                a[r * p + c] += row[r] * row[c];
            }
            for k in 0..2 {
                b[r * 2 + k] += row[r] * y[i][k] as f64;
            }
        }
    }
    for r in 0..d {
        a[r * p + r] += 1e-6 * n as f64;
    }
    // solve a w = b
    for col in 0..p {
        let piv = (col..p)
            .max_by(|&i, &j| a[i * p + col].abs().total_cmp(&a[j * p + col].abs()))
            .unwrap();
        for c in 0..p {
            a.swap(col * p + c, piv * p + c);
        }
        b.swap(col * 2, piv * 2);
        b.swap(col * 2 + 1, piv * 2 + 1);
        let diag = a[col * p + col];
        for r in 0..p {
            if r != col {
                let f = a[r * p + col] / diag;
                for c in 0..p {
                    a[r * p + c] -= f * a[col * p + c];
                }
                b[r * 2] -= f * b[col * 2];
                b[r * 2 + 1] -= f * b[col * 2 + 1];
            }
        }
    }
    let w: Vec<[f64; 2]> = (0..p)
        .map(|r| [b[r * 2] / a[r * p + r], b[r * 2 + 1] / a[r * p + r]])
        .collect();
    (0..zt.len() / d)
        .map(|i| {
            let mut o = [w[d][0], w[d][1]];
            for j in 0..d {
                o[0] += zt[i * d + j] as f64 * w[j][0];
                o[1] += zt[i * d + j] as f64 * w[j][1];
            }
            o
        })
        .collect()
}

/// Held-out mean absolute position error (pixels) of a linear probe on `d` PCA features.
fn probe_mae(dim: usize, sigma: f32) -> f64 {
    let d_in = SIDE * SIDE * 3;
    let (fit, _) = frames(600, 1);
    let (tr, ytr) = frames(1500, 2);
    let (te, yte) = frames(500, 3);
    let cfg = PcaConfig {
        dim,
        max_samples: 600,
        seed: 4,
        whiten: true,
        ..Default::default()
    };
    let blur = Some(Blur {
        sigma,
        shape: (SIDE, SIDE, 3),
    });
    let enc = LinearEncoder::fit_pca_blurred(&fit, 600, d_in, &cfg, blur).unwrap();
    let p = ridge_fit_predict(
        &enc.encode_batch(&tr, 1500),
        &ytr,
        dim,
        &enc.encode_batch(&te, 500),
    );
    p.iter()
        .zip(&yte)
        .map(|(p, y)| ((p[0] - y[0] as f64).abs() + (p[1] - y[1] as f64).abs()) / 2.0)
        .sum::<f64>()
        / yte.len() as f64
}

#[test]
fn blurred_pca_keeps_a_small_blobs_position() {
    let plain = probe_mae(16, 0.0);
    let blurred = probe_mae(16, 2.0);
    eprintln!(
        "16 PCA features, linear probe MAE (pixels): plain {plain:.2}, blur σ=2 {blurred:.2}"
    );
    // predicting the mean would be ~7.5 px on this 32-pixel field
    assert!(blurred < 0.6 * plain, "plain {plain}, blurred {blurred}");
    assert!(blurred < 3.0, "{blurred}"); // measured: plain 6.53, blurred 2.43
}

#[test]
fn the_blur_is_folded_into_one_linear_map() {
    // encode(x) = V·(B x − B μ) ⊙ s for the stored P = V B: check against blurring first.
    let (fit, _) = frames(200, 5);
    let d_in = SIDE * SIDE * 3;
    let cfg = PcaConfig {
        dim: 8,
        max_samples: 200,
        seed: 6,
        whiten: false,
        ..Default::default()
    };
    let b = Blur {
        sigma: 1.5,
        shape: (SIDE, SIDE, 3),
    };
    let enc = LinearEncoder::fit_pca_blurred(&fit, 200, d_in, &cfg, Some(b)).unwrap();
    let (x, _) = frames(3, 7);
    let z = enc.encode_batch(&x, 3);
    // The raw fitting frames encoded by P = V B have, along each feature, the variance the
    // fit found for the blurred frames (same frames; up to the randomised range finder).
    let zf = enc.encode_batch(&fit, 200);
    if let evwm_learn::encoder::LinearKind::Pca {
        explained_variance,
        blur_sigma,
        ..
    } = &enc.kind
    {
        assert_eq!(*blur_sigma, 1.5);
        for c in 0..8 {
            let var: f64 = (0..200)
                .map(|i| (zf[i * 8 + c] as f64).powi(2))
                .sum::<f64>()
                / 199.0;
            assert!(
                (var / explained_variance[c] as f64 - 1.0).abs() < 5e-2,
                "{c}: {var} vs {}",
                explained_variance[c]
            );
        }
    } else {
        panic!("not PCA");
    }
    assert_eq!(z.len(), 24);
    // the blur operator is symmetric: <B u, v> = <u, B v>
    let mut rng = Rng::new(8);
    let mut u = vec![0f32; d_in];
    let mut v = vec![0f32; d_in];
    rng.fill_normal(&mut u, 1.0);
    rng.fill_normal(&mut v, 1.0);
    let (mut bu, mut bv) = (u.clone(), v.clone());
    gaussian_blur(&mut bu, b.shape, b.sigma);
    gaussian_blur(&mut bv, b.shape, b.sigma);
    let l: f64 = bu.iter().zip(&v).map(|(a, b)| *a as f64 * *b as f64).sum();
    let r: f64 = u.iter().zip(&bv).map(|(a, b)| *a as f64 * *b as f64).sum();
    assert!((l - r).abs() < 1e-3 * l.abs().max(1.0), "{l} vs {r}");
}
