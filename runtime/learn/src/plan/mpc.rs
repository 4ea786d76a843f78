//! Model-predictive control: plan, execute, re-observe, replan, within a fixed budget.
//!
//! DINO-WM's `MPCPlanner` executes `n_taken_actions` model steps of each plan (5: the whole
//! 5-step plan, 25 environment steps at frameskip 5) and replans from the new observation,
//! warm-starting the next plan with the plan's unexecuted tail (none when the whole plan is
//! executed). evwm fixes the budget in environment steps (PointMaze and Wall-Single: 250 = 10
//! replans) and never consults the simulator inside planning; the controller only records,
//! at each replanning boundary, whether the goal holds then (the compiled verifier on the true
//! frame, through [`Plant::goal_holds`]) so DINO-WM's any-boundary success can be reported
//! beside the headline end-of-budget success from the same run.

/// What an MPC loop drives (the control-theory plant): one episode of the real environment
/// behind a planner.
pub trait Plant {
    /// Model steps per plan.
    fn horizon(&self) -> usize;
    /// Environment steps per model step.
    fn frameskip(&self) -> usize;
    /// Plans from the current observation; `warm` is the previous plan's unexecuted tail
    /// (normalised, `t × A`, `t < horizon`) to start from, empty at the first plan.
    /// Returns `horizon × A` normalised actions.
    fn plan(&mut self, replan: usize, warm: &[f32]) -> Vec<f32>;
    /// Executes the first `steps` model steps of `plan` in the environment (at most `limit`
    /// environment steps); returns the environment steps taken.
    fn execute(&mut self, plan: &[f32], steps: usize, limit: usize) -> usize;
    /// Whether the goal holds now (the compiled verifier on the true state; reporting only).
    fn goal_holds(&mut self) -> bool;
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MpcConfig {
    /// Environment steps per episode.
    pub budget: usize,
    /// Model steps executed per plan (DINO-WM: the whole plan).
    pub execute: usize,
}

/// What an MPC episode did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MpcReport {
    pub replans: usize,
    pub env_steps: usize,
    /// Goal holds at the end of the budget (the headline, deployable rule).
    pub success: bool,
    /// Goal held at some replanning boundary (DINO-WM's rule), including the end.
    pub success_any_boundary: bool,
    /// The goal's verdict at each boundary, after each executed plan.
    pub boundaries: Vec<bool>,
}

pub fn run(ep: &mut dyn Plant, cfg: &MpcConfig) -> MpcReport {
    let h = ep.horizon();
    let exec = cfg.execute.clamp(1, h.max(1));
    let mut r = MpcReport::default();
    let mut warm: Vec<f32> = Vec::new();
    while r.env_steps < cfg.budget {
        let plan = ep.plan(r.replans, &warm);
        let a = plan.len() / h.max(1);
        let taken = ep.execute(&plan, exec, cfg.budget - r.env_steps);
        r.replans += 1;
        r.env_steps += taken;
        let holds = ep.goal_holds();
        r.boundaries.push(holds);
        r.success_any_boundary |= holds;
        warm = plan[(exec * a).min(plan.len())..].to_vec();
        if taken == 0 {
            break;
        }
    }
    r.success = r
        .boundaries
        .last()
        .copied()
        .unwrap_or_else(|| ep.goal_holds());
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 1-D integrator: x += a per env step; goal |x − 10| < 1; the "planner" pushes +1.
    struct Line {
        x: f64,
        plans: usize,
        overshoot: bool,
    }
    impl Plant for Line {
        fn horizon(&self) -> usize {
            5
        }
        fn frameskip(&self) -> usize {
            5
        }
        fn plan(&mut self, replan: usize, warm: &[f32]) -> Vec<f32> {
            assert_eq!(replan, self.plans);
            assert!(warm.is_empty(), "the whole plan is executed: no tail");
            self.plans += 1;
            vec![
                if self.overshoot || self.x < 10.0 {
                    0.2
                } else {
                    0.0
                };
                5
            ]
        }
        fn execute(&mut self, plan: &[f32], steps: usize, limit: usize) -> usize {
            let n = (steps * 5).min(limit);
            for i in 0..n {
                self.x += plan[i / 5] as f64;
            }
            n
        }
        fn goal_holds(&mut self) -> bool {
            (self.x - 10.0).abs() < 1.0
        }
    }

    #[test]
    fn fixed_budget_and_both_success_rules() {
        let cfg = MpcConfig {
            budget: 250,
            execute: 5,
        };
        let mut ep = Line {
            x: 0.0,
            plans: 0,
            overshoot: false,
        };
        let r = run(&mut ep, &cfg);
        assert_eq!((r.replans, r.env_steps), (10, 250));
        assert!(r.success && r.success_any_boundary);
        // one that passes through the goal and leaves it: any-boundary yes, final no
        let mut ep = Line {
            x: 0.0,
            plans: 0,
            overshoot: true,
        };
        let r = run(&mut ep, &cfg);
        assert!(!r.success && r.success_any_boundary);
        assert_eq!(r.boundaries.iter().filter(|b| **b).count(), 1);
        // a budget that is not a multiple of the plan length ends mid-plan
        let mut ep = Line {
            x: 0.0,
            plans: 0,
            overshoot: false,
        };
        let r = run(
            &mut ep,
            &MpcConfig {
                budget: 30,
                execute: 5,
            },
        );
        assert_eq!((r.replans, r.env_steps), (2, 30));
    }
}
