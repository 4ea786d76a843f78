//! The lowered program ([`evwm_compiler::lower`]) bound to a world layout and run over a batch
//! of states.
//!
//! Binding resolves every `atom` instruction to its kernel once. Evaluation is one forward loop
//! over the instructions; each register is a column of `batch.len()` verdicts and margins, and
//! each instruction is one pass over its operand columns (atoms call the batch kernels of
//! [`evwm_stdlib::batch`]). The result in every lane is the reference interpreter's
//! ([`crate::eval`]) on that lane's state, verdict and margin, NaN included: connectives fold in
//! the interpreter's order from the interpreter's identities, and the counting quantifiers call
//! the interpreter's own [`crate::eval::exactly`] and [`crate::eval::coverage`]. A property test
//! (`tests/program.rs`) checks the agreement on random graphs and states.

use crate::eval::{coverage, exactly};
use evwm_compiler::graph::Graph;
use evwm_compiler::lower::{Instr, Program, Reg, NO_CELL};
use evwm_stdlib::batch::{eval_event_batch, StateBatch};
use evwm_stdlib::kernels::events::{EventPred, Thresholds};
use evwm_stdlib::kernels::{Eval, Primitive, Profile, Truth};
use evwm_stdlib::registry::eval_atom_batch;
use evwm_stdlib::world::{Layout, Slot, WorldState};

/// The kernel of one `atom` instruction.
#[derive(Clone, Debug, PartialEq)]
enum Kernel {
    Prim(Primitive, Vec<Slot>),
    Event(EventPred, Vec<Slot>),
    /// No kernel (unknown predicate or wrong arity): always unknown.
    None,
}

/// A program bound to a layout.
#[derive(Clone, Debug)]
pub struct BoundProgram {
    program: Program,
    layout: Layout,
    /// Indexed by register; `Kernel::None` for non-atom registers.
    kernels: Vec<Kernel>,
}

/// One column per register: verdicts and margins of every lane.
#[derive(Clone, Debug, Default)]
pub struct Registers {
    n: usize,
    truth: Vec<Truth>,
    margin: Vec<f64>,
}

impl Registers {
    pub fn new() -> Self {
        Registers::default()
    }
    /// Lanes per register.
    pub fn lanes(&self) -> usize {
        self.n
    }
    pub fn truth(&self, r: Reg) -> &[Truth] {
        let r = r as usize;
        &self.truth[r * self.n..(r + 1) * self.n]
    }
    pub fn margin(&self, r: Reg) -> &[f64] {
        let r = r as usize;
        &self.margin[r * self.n..(r + 1) * self.n]
    }
    pub fn get(&self, r: Reg, lane: usize) -> Eval {
        let k = r as usize * self.n + lane;
        Eval::new(self.truth[k], self.margin[k])
    }
    fn resize(&mut self, regs: usize, n: usize) {
        self.n = n;
        self.truth.resize(regs * n, Truth::Unknown);
        self.margin.resize(regs * n, f64::NAN);
    }
}

impl BoundProgram {
    /// Bind `program` (lowered from `graph`) to `layout` (built from the same graph).
    pub fn new(graph: &Graph, program: Program, layout: Layout) -> Self {
        let mut kernels = vec![Kernel::None; program.len()];
        for &(reg, atom) in &program.atoms {
            let a = &graph.atoms[atom];
            let Some(prim) = Primitive::resolve(&layout, &a.predicate) else {
                continue;
            };
            if prim.arity().is_some_and(|n| n != a.args.len()) {
                continue;
            }
            let slots: Vec<Slot> = a.args.iter().map(|&e| layout.graph_slot(e)).collect();
            kernels[reg as usize] = match (prim, EventPred::from_name(&a.predicate)) {
                (Primitive::Event, Some(ev)) => Kernel::Event(ev, slots),
                _ => Kernel::Prim(prim, slots),
            };
        }
        BoundProgram {
            program,
            layout,
            kernels,
        }
    }

    pub fn program(&self) -> &Program {
        &self.program
    }
    pub fn layout(&self) -> &Layout {
        &self.layout
    }
    /// Number of `atom` instructions (atom evaluations per lane per run).
    pub fn atom_count(&self) -> usize {
        self.program.atoms.len()
    }

    /// Run the program on every lane of `batch`. With `events = Some((s0, th))`, event atoms
    /// (`moved`, `lifted`, `near`) compare each lane with `s0`; without, they are unknown.
    pub fn eval_batch(
        &self,
        batch: &StateBatch,
        profile: Profile,
        events: Option<(&WorldState, &Thresholds)>,
        regs: &mut Registers,
    ) {
        self.run(batch.len(), regs, |r, out_t, out_m| {
            match &self.kernels[r] {
                Kernel::Prim(prim, args) => {
                    eval_atom_batch(&self.layout, batch, profile, *prim, args, out_t, out_m)
                }
                Kernel::Event(ev, args) => match events {
                    Some((s0, th)) => {
                        eval_event_batch(&self.layout, s0, batch, *ev, args, th, out_t, out_m)
                    }
                    None => {
                        out_t.fill(Truth::Unknown);
                        out_m.fill(f64::NAN);
                    }
                },
                Kernel::None => {
                    out_t.fill(Truth::Unknown);
                    out_m.fill(f64::NAN);
                }
            }
        })
    }

    /// The program's one forward loop over `n` lanes: `atom(r, truths, margins)` fills the lanes
    /// of each atom register `r`; every connective is evaluated here, as the interpreter
    /// evaluates it. [`BoundProgram::eval_batch`] fills atoms from the kernels; the verifier's
    /// composite channel fills them from proxy events — one evaluator for both.
    pub fn run(
        &self,
        n: usize,
        regs: &mut Registers,
        mut atom: impl FnMut(usize, &mut [Truth], &mut [f64]),
    ) {
        let p = &self.program;
        regs.resize(p.len(), n);
        let mut scratch: Vec<Eval> = Vec::new();
        let mut grid: Vec<Option<Eval>> = Vec::new();
        for (r, ins) in p.instrs.iter().enumerate() {
            let (lo_t, hi_t) = regs.truth.split_at_mut(r * n);
            let (lo_m, hi_m) = regs.margin.split_at_mut(r * n);
            let (out_t, out_m) = (&mut hi_t[..n], &mut hi_m[..n]);
            let col_t = |x: Reg| &lo_t[x as usize * n..(x as usize + 1) * n];
            let col_m = |x: Reg| &lo_m[x as usize * n..(x as usize + 1) * n];
            match *ins {
                Instr::Const(b) => {
                    out_t.fill(Truth::from_bool(b));
                    out_m.fill(if b { f64::INFINITY } else { f64::NEG_INFINITY });
                }
                Instr::Atom(_) => atom(r, out_t, out_m),
                Instr::Not(x) => {
                    let (xt, xm) = (col_t(x), col_m(x));
                    for i in 0..n {
                        out_t[i] = !xt[i];
                        out_m[i] = -xm[i];
                    }
                }
                Instr::And(o) => {
                    out_t.fill(Truth::True);
                    out_m.fill(f64::INFINITY);
                    for &x in p.args(o) {
                        let (xt, xm) = (col_t(x), col_m(x));
                        for i in 0..n {
                            out_t[i] = out_t[i].and(xt[i]);
                            out_m[i] = out_m[i].min(xm[i]);
                        }
                    }
                }
                Instr::Or(o) => {
                    out_t.fill(Truth::False);
                    out_m.fill(f64::NEG_INFINITY);
                    for &x in p.args(o) {
                        let (xt, xm) = (col_t(x), col_m(x));
                        for i in 0..n {
                            out_t[i] = out_t[i].or(xt[i]);
                            out_m[i] = out_m[i].max(xm[i]);
                        }
                    }
                }
                Instr::Imply(a, c) => {
                    let (at, am, ct, cm) = (col_t(a), col_m(a), col_t(c), col_m(c));
                    for i in 0..n {
                        // or([not a, c]), folded from (false, −∞) as the interpreter does.
                        out_t[i] = Truth::False.or(!at[i]).or(ct[i]);
                        out_m[i] = f64::NEG_INFINITY.max(-am[i]).max(cm[i]);
                    }
                }
                Instr::Exactly { n: k, args } => {
                    let args = p.args(args);
                    for i in 0..n {
                        scratch.clear();
                        scratch.extend(args.iter().map(|&x| Eval::new(col_t(x)[i], col_m(x)[i])));
                        let e = exactly(k, &scratch);
                        out_t[i] = e.truth;
                        out_m[i] = e.margin;
                    }
                }
                Instr::Cover {
                    need,
                    rows,
                    cols,
                    cells,
                } => {
                    let cells = p.args(cells);
                    for i in 0..n {
                        grid.clear();
                        grid.extend(
                            cells.iter().map(|&x| {
                                (x != NO_CELL).then(|| Eval::new(col_t(x)[i], col_m(x)[i]))
                            }),
                        );
                        let e = coverage(need, rows as usize, cols as usize, &grid);
                        out_t[i] = e.truth;
                        out_m[i] = e.margin;
                    }
                }
                Instr::Unknown => {
                    out_t.fill(Truth::Unknown);
                    out_m.fill(f64::NAN);
                }
            }
        }
    }

    /// Run the program on one state (a batch of one).
    pub fn eval_state(
        &self,
        st: &WorldState,
        profile: Profile,
        events: Option<(&WorldState, &Thresholds)>,
    ) -> Registers {
        let batch = StateBatch::from_states(&self.layout, std::slice::from_ref(st));
        let mut regs = Registers::new();
        self.eval_batch(&batch, profile, events, &mut regs);
        regs
    }
}
