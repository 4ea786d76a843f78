//! Drive a simulated task and score every step with the compiled verifier, in memory.
//!
//! ```text
//! cargo run --release -p evwm-runtime --example simulate [SPEC] [SEED]
//! ```
//!
//! The spec (default `specs/navigation/pointmaze_umaze.bddl`; `specs/navigation/wall_single.bddl`
//! and `specs/rope/push_rope.bddl` work too) decides the task and its success. The verifier is
//! built with the task's scene, which names the rope's links and the goal's points (the parts
//! the deformable kernel reads). The scripted expert drives it; every frame the
//! simulator emits is turned into a verifier state, labelled against the first frame (progress,
//! distance to the goal, success) and scored, exactly as a planner would score imagined states.
//! Same seed, same output.

use evwm_sim::policy::PolicyKind;
use evwm_sim::{EnvOptions, TaskSpec};
use evwm_stdlib::state::Scene;
use evwm_verify::{Profile, Verifier};

fn main() {
    let mut args = std::env::args().skip(1);
    let path = args
        .next()
        .unwrap_or_else(|| "specs/navigation/pointmaze_umaze.bddl".into());
    let seed: u64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(3);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("cannot read {path}: {e}");
            std::process::exit(2);
        }
    };
    let spec = match Verifier::from_spec(&text, Profile::Libero) {
        Ok(v) => v,
        Err(e) => {
            eprintln!("{path} does not compile: {e:?}");
            std::process::exit(2);
        }
    };
    let task = match TaskSpec::from_graph(spec.graph(), EnvOptions::default()) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("{path}: {e}");
            std::process::exit(2);
        }
    };
    let mut env = task.build();
    let scene: Scene = env.scene();
    let verifier = Verifier::new(spec.graph().clone(), Some(&scene), Profile::Libero);
    let noise = if env.name() == "rope" { 0.02 } else { 0.1 };
    let mut policy = PolicyKind::Expert { noise }.build();
    policy.reset(evwm_sim::policy::policy_seed(seed));
    let s0 = verifier.state(&env.reset(seed));
    let schema = verifier.schema();
    let channel = |ev: &[f64], name: &str| schema.index(name).map_or(f64::NAN, |i| ev[i]);
    let name = |t: &str| {
        verifier
            .graph()
            .entities
            .values()
            .iter()
            .find(|e| e.has_type(t))
            .map_or(String::new(), |e| e.name.clone())
    };
    let (dist, progress) = if env.name() == "rope" {
        let (rope, goal) = (name("deformable"), name("target_shape"));
        (
            format!("chamfer({rope}, {goal})"),
            format!("chamfer_progress({rope}, {goal})"),
        )
    } else {
        let (agent, goal) = (name("agent"), name("landmark"));
        (
            format!("dist({agent}, {goal})"),
            format!("progress({agent}, {goal})"),
        )
    };
    println!("step  dist(goal)  progress  success  score");
    for step in 1..=60 {
        let a = policy.act(env.as_mut());
        let frame = env.step(&a);
        let ev = verifier.labels(&s0, &verifier.state(&frame));
        if step % 5 == 0 {
            println!(
                "{step:>4}  {:>10.3}  {:>8.3}  {:>7}  {:.3}",
                channel(&ev, &dist),
                channel(&ev, &progress),
                channel(&ev, "success"),
                verifier.score(&ev).total
            );
        }
    }
}
