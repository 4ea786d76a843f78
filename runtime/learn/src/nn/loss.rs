//! Losses, each returning its value and its gradient with respect to the prediction.
//!
//! Elementwise losses take optional per-element weights (a mask: 0 for an unknown label) and
//! average over the weights: `L = Σ wᵢ ℓᵢ / Σ wᵢ` (0 with zero gradient when `Σ w = 0`).
//! Sums are accumulated in f64.

use super::Matrix;

/// A loss value and its gradient with respect to the prediction.
#[derive(Clone, Debug)]
pub struct LossGrad {
    pub loss: f32,
    pub grad: Matrix,
}

#[inline]
pub fn sigmoid(x: f32) -> f32 {
    if x >= 0.0 {
        1.0 / (1.0 + (-x).exp())
    } else {
        let e = x.exp();
        e / (1.0 + e)
    }
}

/// `Σ w ℓ(p, t)` and `w ∂ℓ/∂p`, unnormalised.
pub(crate) fn weighted_sum(
    pred: &Matrix,
    target: &Matrix,
    weights: Option<&Matrix>,
    f: impl Fn(f32, f32) -> (f64, f32),
) -> (f64, f64, Matrix) {
    assert_eq!(
        pred.shape(),
        target.shape(),
        "loss: prediction and target shapes differ"
    );
    if let Some(w) = weights {
        assert_eq!(w.shape(), pred.shape(), "loss: weight shape differs");
    }
    let mut grad = Matrix::zeros(pred.rows(), pred.cols());
    let (mut total, mut wsum) = (0f64, 0f64);
    for i in 0..pred.data().len() {
        let w = weights.map_or(1.0, |w| w.data()[i]);
        if w == 0.0 {
            continue;
        }
        let (l, g) = f(pred.data()[i], target.data()[i]);
        total += w as f64 * l;
        wsum += w as f64;
        grad.data_mut()[i] = w * g;
    }
    (total, wsum, grad)
}

fn mean(
    pred: &Matrix,
    target: &Matrix,
    weights: Option<&Matrix>,
    f: impl Fn(f32, f32) -> (f64, f32),
) -> LossGrad {
    let (total, wsum, mut grad) = weighted_sum(pred, target, weights, f);
    if wsum == 0.0 {
        return LossGrad { loss: 0.0, grad };
    }
    let inv = (1.0 / wsum) as f32;
    for g in grad.data_mut() {
        *g *= inv;
    }
    LossGrad {
        loss: (total / wsum) as f32,
        grad,
    }
}

pub(crate) fn mse_elem(p: f32, t: f32) -> (f64, f32) {
    let d = p - t;
    ((d as f64) * (d as f64), 2.0 * d)
}

/// Logits `x`, targets `y ∈ [0,1]`: `max(x,0) − x·y + ln(1 + e^{−|x|})`, gradient `σ(x) − y`.
pub(crate) fn bce_elem(x: f32, y: f32) -> (f64, f32) {
    let l = x.max(0.0) as f64 - x as f64 * y as f64 + (-(x.abs() as f64)).exp().ln_1p();
    (l, sigmoid(x) - y)
}

/// PyTorch's `smooth_l1_loss`: `½d²/β` for `|d| < β`, else `|d| − ½β`.
pub(crate) fn smooth_l1_elem(p: f32, t: f32, beta: f32) -> (f64, f32) {
    let d = p - t;
    if d.abs() < beta {
        (0.5 * (d as f64).powi(2) / beta as f64, d / beta)
    } else {
        (d.abs() as f64 - 0.5 * beta as f64, d.signum())
    }
}

/// Mean squared error.
pub fn mse(pred: &Matrix, target: &Matrix, weights: Option<&Matrix>) -> LossGrad {
    mean(pred, target, weights, mse_elem)
}

/// Binary cross-entropy on logits (numerically stable; PyTorch's `BCEWithLogitsLoss`).
pub fn bce_with_logits(logits: &Matrix, targets: &Matrix, weights: Option<&Matrix>) -> LossGrad {
    mean(logits, targets, weights, bce_elem)
}

/// Smooth L1 (Huber with slope 1) with threshold `beta` > 0.
pub fn smooth_l1(pred: &Matrix, target: &Matrix, beta: f32, weights: Option<&Matrix>) -> LossGrad {
    mean(pred, target, weights, |p, t| smooth_l1_elem(p, t, beta))
}

/// The pairwise ranking loss on score differences `Δ = s⁺ − s⁻`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RankLoss {
    /// `ln(1 + e^{−Δ})` (RankNet).
    Logistic,
    /// `max(0, m − Δ)`.
    Margin(f32),
}

/// Mean pairwise ranking loss over pairs `(pos[i], neg[i])`, with its gradients with respect
/// to `pos` and `neg`.
pub fn ranking_loss(pos: &[f32], neg: &[f32], kind: RankLoss) -> (f32, Vec<f32>, Vec<f32>) {
    assert_eq!(
        pos.len(),
        neg.len(),
        "ranking_loss: pair lists differ in length"
    );
    let n = pos.len().max(1) as f32;
    let mut total = 0f64;
    let mut gp = vec![0f32; pos.len()];
    let mut gn = vec![0f32; pos.len()];
    for i in 0..pos.len() {
        let d = pos[i] - neg[i];
        let (l, dl) = match kind {
            RankLoss::Logistic => {
                let d64 = d as f64;
                ((-d64).max(0.0) + (-d64.abs()).exp().ln_1p(), -sigmoid(-d))
            }
            RankLoss::Margin(m) => {
                if d < m {
                    ((m - d) as f64, -1.0)
                } else {
                    (0.0, 0.0)
                }
            }
        };
        total += l;
        gp[i] = dl / n;
        gn[i] = -dl / n;
    }
    ((total / n as f64) as f32, gp, gn)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{check, random, EPS};
    use std::cell::RefCell;

    fn check_loss(name: &str, f: impl Fn(&Matrix) -> LossGrad, pred: Matrix) {
        let lg = f(&pred);
        let p = RefCell::new(pred);
        let n = lg.grad.data().len();
        check(
            name,
            lg.grad.data(),
            n,
            |i, d| p.borrow_mut().data_mut()[i] += d,
            || f(&p.borrow()).loss as f64,
        );
    }

    #[test]
    fn elementwise_losses_match_finite_differences() {
        let target = random(4, 3, 2);
        let mut probs = random(4, 3, 3);
        for v in probs.data_mut() {
            *v = sigmoid(*v);
        }
        let mut weights = Matrix::from_fn(4, 3, |i, j| ((i + j) % 3) as f32 * 0.5);
        weights.data_mut()[0] = 0.0;
        let mut pred = random(4, 3, 1);
        // keep smooth-L1's differences away from the |d| = β switch (its second derivative)
        for (p, t) in pred.data_mut().iter_mut().zip(target.data()) {
            if ((*p - t).abs() - 0.5).abs() < 2.0 * EPS {
                *p += 0.1;
            }
        }
        check_loss("mse", |p| mse(p, &target, None), pred.clone());
        check_loss(
            "mse weighted",
            |p| mse(p, &target, Some(&weights)),
            pred.clone(),
        );
        check_loss("bce", |p| bce_with_logits(p, &probs, None), pred.clone());
        check_loss(
            "bce weighted",
            |p| bce_with_logits(p, &probs, Some(&weights)),
            pred.clone(),
        );
        check_loss(
            "smooth_l1",
            |p| smooth_l1(p, &target, 0.5, None),
            pred.clone(),
        );
        check_loss(
            "smooth_l1 weighted",
            |p| smooth_l1(p, &target, 0.5, Some(&weights)),
            pred,
        );
    }

    #[test]
    fn ranking_losses_match_finite_differences() {
        let pos = random(1, 8, 5).into_vec();
        let mut neg = random(1, 8, 6).into_vec();
        for kind in [RankLoss::Logistic, RankLoss::Margin(0.5)] {
            // keep the hinge away from its kink
            for i in 0..8 {
                if ((pos[i] - neg[i]) - 0.5).abs() < 0.05 {
                    neg[i] -= 0.1;
                }
            }
            let (_, gp, gn) = ranking_loss(&pos, &neg, kind);
            let p = RefCell::new(pos.clone());
            check(
                "rank pos",
                &gp,
                8,
                |i, d| p.borrow_mut()[i] += d,
                || ranking_loss(&p.borrow(), &neg, kind).0 as f64,
            );
            let q = RefCell::new(neg.clone());
            check(
                "rank neg",
                &gn,
                8,
                |i, d| q.borrow_mut()[i] += d,
                || ranking_loss(&pos, &q.borrow(), kind).0 as f64,
            );
        }
    }

    #[test]
    fn known_values() {
        let p = Matrix::from_vec(1, 2, vec![0.0, 100.0]);
        let t = Matrix::from_vec(1, 2, vec![1.0, 1.0]);
        let l = bce_with_logits(&p, &t, None);
        assert!((l.loss - std::f32::consts::LN_2 / 2.0).abs() < 1e-6);
        let l = bce_with_logits(
            &Matrix::from_vec(1, 1, vec![-100.0]),
            &Matrix::from_vec(1, 1, vec![1.0]),
            None,
        );
        assert!((l.loss - 100.0).abs() < 1e-4 && l.loss.is_finite());
        let l = smooth_l1(
            &Matrix::from_vec(1, 2, vec![0.5, 3.0]),
            &Matrix::zeros(1, 2),
            1.0,
            None,
        );
        assert!((l.loss - (0.125 + 2.5) / 2.0).abs() < 1e-6);
        let z = Matrix::zeros(1, 2);
        let l = mse(&z, &t, Some(&Matrix::zeros(1, 2)));
        assert_eq!(l.loss, 0.0);
        let (l, _, _) = ranking_loss(&[0.0], &[0.0], RankLoss::Logistic);
        assert!((l - std::f32::consts::LN_2).abs() < 1e-6);
    }
}
