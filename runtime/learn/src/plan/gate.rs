//! The conservative hybrid gate (the paper's tabletop setting): for each action window,
//! compare the verifier's score of the CEM window with that of the demonstration window and
//! execute CEM only when
//!
//! `S(cem) − S(demo) ≥ margin` **and** `U(cem) ≤ max_uncertainty`,
//!
//! else execute the demonstration. Both scores are the verifier's S of *predicted* events
//! (deployable). The thresholds are fitted on training windows only ([`fit`]): each training
//! window records both predicted scores, the CEM window's U, and whether each window
//! actually succeeded when executed (the compiled goal on the simulator's frames); the fit
//! picks the (margin, max_uncertainty) pair, from the observed values, that maximises the
//! gated choice's training success, preferring the more conservative pair on ties (larger
//! margin, then smaller uncertainty bound).

/// The gate's thresholds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gate {
    pub margin: f64,
    pub max_uncertainty: f64,
}

/// What the gate decided for one window.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Choice {
    Cem,
    Demo,
}

/// The inputs of one decision.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Candidates {
    pub cem_score: f64,
    pub demo_score: f64,
    pub cem_uncertainty: f64,
}

impl Gate {
    /// Never accepts CEM.
    pub const DEMO_ONLY: Gate = Gate {
        margin: f64::INFINITY,
        max_uncertainty: f64::NEG_INFINITY,
    };

    pub fn decide(&self, c: &Candidates) -> Choice {
        let m = c.cem_score - c.demo_score;
        // NaN anywhere fails both tests: the demonstration is executed
        if m >= self.margin && c.cem_uncertainty <= self.max_uncertainty {
            Choice::Cem
        } else {
            Choice::Demo
        }
    }

    /// The window to execute: CEM's only when accepted.
    pub fn select<'a>(
        &self,
        c: &Candidates,
        cem: &'a [f32],
        demo: &'a [f32],
    ) -> (Choice, &'a [f32]) {
        match self.decide(c) {
            Choice::Cem => (Choice::Cem, cem),
            Choice::Demo => (Choice::Demo, demo),
        }
    }
}

/// One training window for [`fit`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrainingWindow {
    pub candidates: Candidates,
    /// Whether executing the CEM window reached the goal (the simulator, training only).
    pub cem_success: bool,
    pub demo_success: bool,
}

/// Fits the thresholds on training windows (see the module docs). With no windows, or when
/// no pair beats always executing the demonstration, the gate is [`Gate::DEMO_ONLY`].
pub fn fit(windows: &[TrainingWindow]) -> Gate {
    let success = |g: &Gate| {
        windows
            .iter()
            .filter(|w| match g.decide(&w.candidates) {
                Choice::Cem => w.cem_success,
                Choice::Demo => w.demo_success,
            })
            .count()
    };
    let mut best = (success(&Gate::DEMO_ONLY), Gate::DEMO_ONLY);
    let mut margins: Vec<f64> = windows
        .iter()
        .map(|w| w.candidates.cem_score - w.candidates.demo_score)
        .filter(|m| m.is_finite())
        .collect();
    let mut us: Vec<f64> = windows
        .iter()
        .map(|w| w.candidates.cem_uncertainty)
        .filter(|u| u.is_finite())
        .collect();
    // most conservative first, so a later pair must be strictly better
    margins.sort_by(|a, b| b.total_cmp(a));
    margins.dedup();
    us.sort_by(|a, b| a.total_cmp(b));
    us.dedup();
    for &m in &margins {
        for &u in &us {
            let g = Gate {
                margin: m,
                max_uncertainty: u,
            };
            let s = success(&g);
            if s > best.0 {
                best = (s, g);
            }
        }
    }
    best.1
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn cands(rng: &mut Rng) -> Candidates {
        Candidates {
            cem_score: rng.uniform(-1.0, 1.0) as f64,
            demo_score: rng.uniform(-1.0, 1.0) as f64,
            cem_uncertainty: rng.uniform(0.0, 0.5) as f64,
        }
    }

    #[test]
    fn never_executes_a_window_it_rejected() {
        let mut rng = Rng::new(5);
        let cem = [1.0f32, 2.0];
        let demo = [3.0f32, 4.0];
        for _ in 0..2000 {
            let g = Gate {
                margin: rng.uniform(-0.5, 0.5) as f64,
                max_uncertainty: rng.uniform(0.0, 0.5) as f64,
            };
            let mut c = cands(&mut rng);
            if rng.below(10) == 0 {
                c.cem_score = f64::NAN;
            }
            let (choice, exec) = g.select(&c, &cem, &demo);
            let accepted =
                c.cem_score - c.demo_score >= g.margin && c.cem_uncertainty <= g.max_uncertainty;
            assert_eq!(choice == Choice::Cem, accepted);
            if !accepted {
                assert_eq!(exec, &demo, "executed a rejected CEM window");
            } else {
                assert_eq!(exec, &cem);
            }
        }
        let c = Candidates {
            cem_score: 9.0,
            demo_score: 0.0,
            cem_uncertainty: 0.0,
        };
        assert_eq!(Gate::DEMO_ONLY.decide(&c), Choice::Demo);
    }

    #[test]
    fn fit_uses_the_margin_that_separates_training_windows() {
        // CEM succeeds exactly when its margin is ≥ 0.3 and its U ≤ 0.2.
        let mut rng = Rng::new(9);
        let ws: Vec<TrainingWindow> = (0..300)
            .map(|_| {
                let c = cands(&mut rng);
                let m = c.cem_score - c.demo_score;
                TrainingWindow {
                    candidates: c,
                    cem_success: m >= 0.3 && c.cem_uncertainty <= 0.2,
                    demo_success: false,
                }
            })
            .collect();
        let g = fit(&ws);
        let correct = ws
            .iter()
            .filter(|w| (g.decide(&w.candidates) == Choice::Cem) == w.cem_success)
            .count();
        assert_eq!(correct, 300);
        // a demonstration that always succeeds is never overridden
        let ws2: Vec<TrainingWindow> = ws
            .iter()
            .map(|w| TrainingWindow {
                demo_success: true,
                ..*w
            })
            .collect();
        assert_eq!(fit(&ws2), Gate::DEMO_ONLY);
        assert_eq!(fit(&[]), Gate::DEMO_ONLY);
    }
}
