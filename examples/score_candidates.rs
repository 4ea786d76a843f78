//! Score random candidate states for the wine-rack task, as a planner would.
//!
//! ```text
//! cargo run --release -p evwm-runtime --example score_candidates [SEED] [N]
//! ```
//!
//! A planner imagines candidate futures (here: random placements of the wine bottle near the
//! rack, random jitter of everything else, a random end-effector position and a random contact
//! between the bottle and the rack) and asks the verifier which ones are good. The verifier is
//! compiled from `specs/libero_goal/put_the_wine_bottle_on_the_rack.bddl`; the candidates
//! are written straight into a structure-of-arrays [`StateBatch`], labelled against the
//! initial state and scored with the spec's weights. Same seed, same output.

use evwm_verify::state::{Scene, SceneEntity, SceneKind};
use evwm_verify::world::{ContactSet, WorldState};
use evwm_verify::{Profile, Verifier};
use nalgebra::{Matrix3, Vector3};
use std::time::Instant;

/// SplitMix64: a seeded generator, so every run with the same seed draws the same candidates.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [lo, hi).
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next() >> 11) as f64 / (1u64 << 53) as f64)
    }
}

const SPEC: &str = include_str!("../specs/libero_goal/put_the_wine_bottle_on_the_rack.bddl");

/// The tabletop at rest (the poses LIBERO's wine-rack scene records).
fn initial_state(v: &Verifier) -> WorldState {
    let mut st = v.new_state();
    let mut set = |name: &str, p: [f64; 3], rot: Option<[f64; 9]>| {
        let slot = v.slot(name).expect("entity of the spec");
        let r = rot.map_or(Matrix3::identity(), |r| Matrix3::from_row_slice(&r));
        st.set_pose(slot, Vector3::from(p), Some(r));
    };
    set("wine_bottle_1", [-0.2, -0.05, 0.91], None);
    set("akita_black_bowl_1", [-0.09, 0.0, 0.898], None);
    set("plate_1", [0.05, -0.02, 0.9025], None);
    set("cream_cheese_1", [-0.05, 0.13, 0.909], None);
    set("wooden_cabinet_1", [0.03, -0.24, 0.905], None);
    set("flat_stove_1", [-0.41, 0.21, 0.905], None);
    set("wine_rack_1", [-0.252, -0.2626, 0.92], None);
    // The rack's top region is tilted: its site frame as MuJoCo reports it.
    set(
        "wine_rack_1_top_region",
        [-0.252069, -0.182619, 1.13745],
        Some([
            -1.0, 0.0, 0.0, 0.0, -0.461749, -0.887011, 0.0, -0.887011, 0.461749,
        ]),
    );
    set("main_table_wine_bottle_region", [-0.2, -0.05, 0.895], None);
    set(
        "main_table_akita_black_bowl_region",
        [-0.09, 0.0, 0.895],
        None,
    );
    set("main_table_plate_region", [0.05, -0.02, 0.895], None);
    set("main_table_cream_cheese_region", [-0.05, 0.13, 0.895], None);
    set("robot0_eef", [-0.1, -0.1, 1.2], None);
    st.contacts = Some(ContactSet::new(v.layout().len()));
    st
}

fn main() {
    let mut args = std::env::args().skip(1);
    let seed: u64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(0);
    let n: usize = args
        .next()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10_000)
        .max(1);

    // The scene adds the end-effector (an `agent`); everything else comes from the spec and
    // the stdlib defaults.
    let mut scene = Scene::new();
    scene
        .entities
        .insert("robot0_eef".into(), SceneEntity::new(SceneKind::Agent));
    let verifier = match Verifier::from_spec_in(SPEC, Some(&scene), Profile::Libero) {
        Ok(v) => v,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    };
    let s0 = initial_state(&verifier);
    let slot = |name: &str| verifier.slot(name).expect("entity of the spec");
    let (bottle, rack, site, eef) = (
        slot("wine_bottle_1"),
        slot("wine_rack_1"),
        slot("wine_rack_1_top_region"),
        slot("robot0_eef"),
    );
    let movable = [
        slot("akita_black_bowl_1"),
        slot("plate_1"),
        slot("cream_cheese_1"),
    ];
    let site_pos = s0.position(site).expect("set above");
    let site_rot = s0.rotation(site).expect("set above");

    // Candidates, written column-wise into the batch.
    let mut rng = Rng(seed);
    let mut batch = verifier.new_batch(n);
    for i in 0..n {
        batch.set_state(i, &s0);
        // The bottle: half the candidates near the rack's top region (in its frame), half
        // anywhere between its start and the rack.
        let p = if rng.uniform(0.0, 1.0) < 0.5 {
            let d = Vector3::new(
                rng.uniform(-0.12, 0.12),
                rng.uniform(-0.04, 0.04),
                rng.uniform(-0.02, 0.12),
            );
            site_pos + site_rot.transpose() * d
        } else {
            Vector3::new(
                rng.uniform(-0.35, 0.0),
                rng.uniform(-0.3, 0.0),
                rng.uniform(0.9, 1.25),
            )
        };
        batch.set_position(i, bottle, p);
        for &o in &movable {
            if let Some(q) = s0.position(o) {
                let jitter = Vector3::new(rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), 0.0);
                batch.set_position(i, o, q + jitter);
            }
        }
        let e = p + Vector3::new(
            rng.uniform(-0.08, 0.08),
            rng.uniform(-0.08, 0.08),
            rng.uniform(0.0, 0.1),
        );
        batch.set_position(i, eef, e);
        if rng.uniform(0.0, 1.0) < 0.5 {
            batch.set_contact(i, bottle, rack);
        }
    }

    let start = Instant::now();
    let scores = verifier.score_batch(&s0, &batch);
    let elapsed = start.elapsed();

    let events = verifier.labels_batch(&s0, &batch);
    let success = verifier
        .schema()
        .index("success")
        .expect("every schema has it");
    let successes = (0..n).filter(|&i| events.get(success, i) == 1.0).count();
    let (best, best_score) = scores
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total.total_cmp(&b.1.total))
        .map(|(i, s)| (i, *s))
        .expect("n ≥ 1");
    let mean = scores.iter().map(|s| s.total).sum::<f64>() / n as f64;

    println!("spec: put_the_wine_bottle_on_the_rack (profile libero), seed {seed}");
    println!(
        "event schema: {} channels; program: {} instructions, {} atoms",
        verifier.schema().len(),
        verifier.program().program().len(),
        verifier.program().atom_count()
    );
    println!("candidates: {n}, successful: {successes}");
    println!(
        "best: candidate {best}, S = {:.4} (task {:.4}, semantic {:.4}, physical {:.4}, U {:.4})",
        best_score.total,
        best_score.task,
        best_score.semantic,
        best_score.physical,
        best_score.uncertainty
    );
    let bp = batch.position(best, bottle).expect("set above");
    println!(
        "best bottle position: ({:.4}, {:.4}, {:.4}), success {}",
        bp.x,
        bp.y,
        bp.z,
        events.get(success, best)
    );
    println!("mean S: {mean:.4}");
    println!(
        "labelled and scored in {:.2} ms ({:.0} candidates/ms)",
        elapsed.as_secs_f64() * 1e3,
        n as f64 / (elapsed.as_secs_f64() * 1e3)
    );
}
