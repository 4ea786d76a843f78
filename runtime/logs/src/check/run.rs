//! The per-frame accumulator: one [`Run`] per log takes each frame's state through the
//! interpreter (atoms, the goal DAG, subgoals, constraint operands, labels) and, at the end,
//! makes the [`LogReport`].

use super::report::known_margin;
use super::*;
use crate::log::project::StateFrame;
use crate::log::Decoded;
use evwm_stdlib::kernels::{Eval, Truth};
use evwm_stdlib::state::Label;
use evwm_stdlib::world::WorldState;
use evwm_verify::eval::Interpreter;
use std::collections::BTreeMap;

impl<'g> Checker<'g> {
    /// [`Checker::check_records`] over records some of whose frames are already states (of the
    /// layout the interpreter builds for the same scene: see [`crate::log::project`]).
    pub(super) fn check_decoded(
        &self,
        name: &str,
        format: Option<Format>,
        records: impl IntoIterator<Item = Result<Decoded, LogError>>,
        on_frame: &mut dyn FnMut(&FrameView),
    ) -> LogReport {
        let mut run = Run::new(self, name);
        let mut scene: Option<Scene> = None;
        let mut interp: Option<Interpreter> = None;
        let mut error = None;
        for rec in records {
            let rec = match rec {
                Ok(r) => r,
                Err(e) => {
                    error = Some(e);
                    break;
                }
            };
            if let Decoded::Record(Record::Scene(s)) = rec {
                if interp.is_some() {
                    run.note(format!(
                        "a scene record after frame {} was ignored (the first frame fixes the scene)",
                        run.frames
                    ));
                } else {
                    scene = Some(s);
                }
                continue;
            }
            let it = interp.get_or_insert_with(|| {
                if scene.is_none() {
                    run.note(
                        "no scene record before the first frame: site sizes and joints come from the spec and the stdlib defaults".into(),
                    );
                }
                Interpreter::new(self.graph, scene.as_ref())
            });
            match rec {
                Decoded::Record(Record::Frame(f)) => {
                    let st = it.state(&f);
                    run.frame(it, f.frame, f.t, &st, &f.labels, on_frame);
                }
                Decoded::State(StateFrame {
                    frame,
                    t,
                    state,
                    labels,
                }) => run.frame(it, frame, t, &state, &labels, on_frame),
                Decoded::Record(Record::Scene(_)) => {}
            }
        }
        run.finish(format, error.map(ReadError::from))
    }
}

pub(super) struct Run<'c, 'g> {
    pub(super) c: &'c Checker<'g>,
    pub(super) name: String,
    pub(super) frames: u64,
    pub(super) t_first: Option<f64>,
    pub(super) t_last: Option<f64>,
    pub(super) goal: Track,
    pub(super) atoms: Vec<Track>,
    pub(super) atom_vals: Vec<Eval>,
    pub(super) subgoals: Vec<Track>,
    pub(super) times: Vec<f64>,
    pub(super) signals: Vec<Vec<Vec<Eval>>>,
    pub(super) labels: Option<LabelReport>,
    pub(super) explain: Vec<Explain>,
    pub(super) last_memo: Vec<Option<Eval>>,
    pub(super) last_at: Option<At>,
    pub(super) notes: Vec<String>,
}

impl<'c, 'g> Run<'c, 'g> {
    fn new(c: &'c Checker<'g>, name: &str) -> Self {
        Run {
            c,
            name: name.to_string(),
            frames: 0,
            t_first: None,
            t_last: None,
            goal: Track::new(),
            atoms: vec![Track::new(); c.keys.len()],
            atom_vals: vec![Eval::UNKNOWN; c.keys.len()],
            subgoals: vec![Track::new(); c.conjuncts.len()],
            times: Vec::new(),
            signals: c
                .constraints
                .iter()
                .map(|p| vec![Vec::new(); p.args.len()])
                .collect(),
            labels: c.opts.compare_labels.then(LabelReport::default),
            explain: Vec::new(),
            last_memo: Vec::new(),
            last_at: None,
            notes: Vec::new(),
        }
    }

    fn note(&mut self, s: String) {
        if !self.notes.contains(&s) {
            self.notes.push(s);
        }
    }

    /// One frame: its `frame` field, time, state (in the interpreter's layout) and labels.
    fn frame(
        &mut self,
        it: &Interpreter,
        frame: Option<u64>,
        t: f64,
        st: &WorldState,
        labels: &BTreeMap<String, Label>,
        on_frame: &mut dyn FnMut(&FrameView),
    ) {
        let c = self.c;
        let profile = c.opts.profile;
        let number = frame.unwrap_or(self.frames);
        let at = At { frame: number, t };
        if let Some(prev) = self.t_last {
            if t < prev {
                self.note(format!(
                    "log time goes backwards at frame {number} (t={t} after t={prev}); windows use the larger time",
                ));
            }
        }
        self.frames += 1;
        self.t_first.get_or_insert(t);
        self.t_last = Some(t);
        for (i, v) in self.atom_vals.iter_mut().enumerate() {
            *v = it.atom(st, profile, evwm_compiler::graph::AtomId::from_index(i));
        }
        for (track, &v) in self.atoms.iter_mut().zip(&self.atom_vals) {
            track.push(at, v);
        }
        let memo = it.eval_all(st, profile, c.graph.goal);
        let get = |memo: &[Option<Eval>], n: NodeId| memo[n.index()].unwrap_or(Eval::UNKNOWN);
        let goal = get(&memo, c.graph.goal);
        self.goal.push(at, goal);
        for (track, &k) in self.subgoals.iter_mut().zip(&c.conjuncts) {
            track.push(at, get(&memo, k));
        }
        if !c.constraints.is_empty() {
            self.times.push(t);
            for (plan, sig) in c.constraints.iter().zip(self.signals.iter_mut()) {
                for (&a, s) in plan.args.iter().zip(sig.iter_mut()) {
                    s.push(it.eval(st, profile, a));
                }
            }
        }
        if let Some(lr) = self.labels.as_mut() {
            for (key, label) in labels {
                let want = match label {
                    Label::Bool(b) => Truth::from_bool(*b),
                    Label::Null => Truth::Unknown,
                    Label::Number(_) => {
                        lr.numeric_skipped += 1;
                        continue;
                    }
                };
                let got = if key == "check_success" {
                    goal
                } else {
                    match it.atom_text(st, profile, key) {
                        Ok(e) => e,
                        Err(e) => {
                            if !lr.unevaluable.contains_key(key) {
                                lr.unevaluable.insert(key.clone(), e.to_string());
                            }
                            continue;
                        }
                    }
                };
                lr.compared += 1;
                if got.truth == want {
                    lr.agree += 1;
                } else {
                    lr.disagree += 1;
                    if lr.disagreements.len() < MAX_DISAGREEMENTS {
                        lr.disagreements.push(Disagreement {
                            frame: number,
                            t,
                            label: key.clone(),
                            expected: want.known(),
                            got: got.truth.known(),
                            margin: known_margin(got),
                        });
                    }
                }
            }
        }
        if c.opts.explain == Some(number) && !self.explain.iter().any(|e| e.frame == number) {
            self.explain.push(self.explain_at(&memo, at, "requested"));
        }
        on_frame(&FrameView {
            log: &self.name,
            frame: number,
            t,
            goal,
            keys: &c.keys,
            atoms: &self.atom_vals,
        });
        self.last_memo = memo;
        self.last_at = Some(at);
    }

    fn finish(mut self, format: Option<Format>, error: Option<ReadError>) -> LogReport {
        let c = self.c;
        let constraints: Vec<ConstraintReport> = c
            .constraints
            .iter()
            .zip(&self.signals)
            .map(|(plan, sig)| {
                let args: Vec<&[Eval]> = sig.iter().map(|s| s.as_slice()).collect();
                let v = temporal::evaluate(plan.op, &plan.bounds, &self.times, &args);
                ConstraintReport {
                    text: c.graph.node_text(plan.node),
                    at: c.at(plan.node),
                    op: plan.op.name().to_string(),
                    verdict: v.value.into(),
                    clipped: v.clipped,
                }
            })
            .collect();
        let subgoals: Vec<SubgoalReport> = c
            .conjuncts
            .iter()
            .zip(std::mem::take(&mut self.subgoals))
            .map(|(&k, track)| SubgoalReport {
                text: c.graph.node_text(k),
                at: c.at(k),
                reached: track.first_true.is_some(),
                track,
            })
            .collect();
        let never_reached = subgoals
            .iter()
            .filter(|s| !s.reached)
            .map(|s| s.text.clone())
            .collect();
        let mut report = LogReport {
            log: self.name.clone(),
            format: format.map(|f| match f {
                Format::Mcap => "mcap",
                Format::JsonLines => "jsonl",
            }),
            outcome: Outcome::Pass,
            frames: self.frames,
            t_first: self.t_first,
            t_last: self.t_last,
            error,
            goal: self.goal.clone(),
            atoms: c
                .keys
                .iter()
                .zip(std::mem::take(&mut self.atoms))
                .map(|(k, track)| AtomReport {
                    atom: k.clone(),
                    track,
                })
                .collect(),
            subgoals,
            never_reached,
            constraints,
            labels: self.labels.take(),
            explain: std::mem::take(&mut self.explain),
            notes: std::mem::take(&mut self.notes),
            warnings: Vec::new(),
        };
        if let Some(n) = c.opts.explain {
            if self.frames > 0 && !report.explain.iter().any(|e| e.frame == n) {
                report
                    .notes
                    .push(format!("--explain {n}: the log has no frame {n}"));
            }
        }
        let satisfied = report.satisfied();
        if !satisfied {
            if let Some(at) = self.last_at {
                if !report.explain.iter().any(|e| e.frame == at.frame) {
                    let memo = std::mem::take(&mut self.last_memo);
                    report.explain.push(self.explain_at(&memo, at, "final"));
                }
            }
        }
        if report
            .labels
            .as_ref()
            .is_some_and(|l| l.compared == 0 && l.unevaluable.is_empty())
            && report.frames > 0
        {
            report
                .notes
                .push("--compare-labels: the log has no boolean or null labels to compare".into());
        }
        if report.frames == 0 && report.error.is_none() {
            report.notes.push("the log has no frames".into());
        }
        report.outcome = if report.error.is_some()
            || report.frames == 0
            || report
                .labels
                .as_ref()
                .is_some_and(|l| !l.unevaluable.is_empty())
        {
            Outcome::Error
        } else if match &report.labels {
            Some(l) => l.disagree > 0,
            None => !satisfied,
        } {
            Outcome::Fail
        } else {
            Outcome::Pass
        };
        report
    }
}
