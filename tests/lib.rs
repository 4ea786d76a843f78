//! Helpers shared by the cross-crate tests: where `../shared` is, the stdlib domains, and a
//! span-free rendering of a graph for comparing two compilations.

use evwm_compiler::{DomainSet, Graph};
use std::path::{Path, PathBuf};

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ has a parent")
        .to_path_buf()
}

/// `../shared` beside the checkout (override with `EVWM_SHARED`).
pub fn shared() -> PathBuf {
    std::env::var_os("EVWM_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo().join("..").join("shared"))
}

/// The stdlib domains, asserting they compile cleanly.
pub fn stdlib() -> DomainSet {
    let (set, reports) = evwm_stdlib::domain_set();
    for r in reports {
        assert!(
            r.diagnostics.is_empty(),
            "stdlib domain {} has diagnostics: {:?}",
            r.origin,
            r.diagnostics
        );
    }
    set
}

/// Files under `dir` with extension `ext`, sorted, recursively.
pub fn files(dir: &Path, ext: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == ext) {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// Everything in a graph except spans, so two compilations can be compared for equality.
pub fn structure(g: &Graph) -> String {
    format!(
        "{:?}\n{:?}\n{:?}\n{:?}\n{:?}\n{:?}\n{:?}\n{:?}\n{:?}\n{:?}\n{:?}",
        g.problem,
        g.domain,
        g.language,
        g.entities.values(),
        g.atoms.values(),
        g.nodes.values(),
        g.init,
        g.goal,
        g.constraints,
        g.obj_of_interest,
        g.verifier
    )
}

/// Every diagnostic rendered without colour, as the CLI prints it.
pub fn render_all(origin: &str, text: &str, diags: &[evwm_compiler::Diagnostic]) -> String {
    diags
        .iter()
        .map(|d| format!("{}\n", d.render(origin, text, false)))
        .collect()
}

/// A fresh scratch directory for one test (`<tmp>/evwm-test-<tag>-XXXXXX`), removed with
/// everything in it when the value is dropped — at the end of the test, whether it passes or
/// fails (a panic unwinds through the drop). Use `.path()`.
pub fn temp_dir(tag: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("evwm-test-{tag}-"))
        .tempdir()
        .expect("create a scratch directory")
}

/// Run one simulated episode with `policy` and return it as MCAP bytes, the spec attached as
/// `spec_name`.
pub fn record_mcap(
    env: &mut dyn evwm_sim::Env,
    policy: evwm_sim::policy::PolicyKind,
    seed: u64,
    steps: usize,
    spec_name: &str,
    text: &str,
) -> Vec<u8> {
    let mut p = policy.build();
    let ep = evwm_sim::run_episode(env, p.as_mut(), seed, steps);
    let info = evwm_logs::record::LogInfo {
        task: Some(env.name().into()),
        source: Some("evwm sim test".into()),
        spec: Some((spec_name.into(), text.into())),
    };
    evwm_logs::record::write_episode(
        std::io::Cursor::new(Vec::new()),
        &info,
        &ep.scene,
        &ep.frames,
    )
    .expect("write to memory")
    .into_inner()
}

/// xorshift64*: a small seeded generator, so every test run draws the same cases.
pub struct Rng(u64);
impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    pub fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    pub fn below(&mut self, n: u64) -> u64 {
        self.next() % n.max(1)
    }
    pub fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    pub fn pick<'a>(&mut self, xs: &[&'a str]) -> &'a str {
        xs[self.below(xs.len() as u64) as usize]
    }
}

/// The episode logs (`.mcap` and `.jsonl`) of one fixture task directory, sorted.
pub fn episode_logs(task_dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(task_dir)
        .unwrap_or_else(|e| panic!("{}: {e}", task_dir.display()))
        .map(|e| e.expect("directory entry").path())
        .filter(|f| {
            matches!(
                f.extension().and_then(|e| e.to_str()),
                Some("mcap" | "jsonl")
            )
        })
        .collect();
    files.sort();
    files
}

/// The LIBERO fixture episode the log tests and the check bench cycle
/// (`open_the_top_drawer_and_put_the_bowl_inside`, scripted, init 0).
pub fn fixture_episode() -> evwm_logs::log::Episode {
    evwm_logs::log::read_episode(
        shared()
            .join("fixtures/libero-logs")
            .join("open_the_top_drawer_and_put_the_bowl_inside")
            .join("episode_00_init_scripted.mcap"),
    )
    .expect("the fixture episode")
}

/// Frame `i` of `ep`'s frames cycled: frame `i % len`, with time `i` × 0.05 s and number `i`.
pub fn cycled_frame(ep: &evwm_logs::log::Episode, i: usize) -> evwm_verify::state::Frame {
    let mut f = ep.frames[i % ep.frames.len()].clone();
    f.t = i as f64 * 0.05;
    f.frame = Some(i as u64);
    f
}

/// The fixture episode's scene and `n` of its frames cycled ([`cycled_frame`]).
pub fn fixture_frames(n: usize) -> (evwm_verify::state::Scene, Vec<evwm_verify::state::Frame>) {
    let ep = fixture_episode();
    let frames = (0..n).map(|i| cycled_frame(&ep, i)).collect();
    (ep.scene.clone().expect("the fixture has a scene"), frames)
}
