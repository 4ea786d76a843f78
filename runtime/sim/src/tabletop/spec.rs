//! What a robosuite spec asks of the tabletop: its fixtures, objects, placements, sites and goal.

use super::*;

// ---- what the spec asks for ----

/// The object shapes the tabletop knows, by category.
pub const OBJECT_CATEGORIES: &[&str] =
    &["plate", "akita_black_bowl", "cream_cheese", "wine_bottle"];

/// A site the spec's regions name.
#[derive(Clone, Debug, PartialEq)]
pub enum SiteKind {
    /// A workspace zone on the table: its `:ranges` rectangle.
    Zone([f64; 4]),
    /// A site on a fixture (`parent`), attached to the fixture body or to drawer `drawer`.
    Fixture {
        parent: String,
        local: Iso,
        drawer: Option<usize>,
        half: V3,
        joints: Vec<String>,
    },
}

#[derive(Clone, Debug, PartialEq)]
pub struct SiteSpec {
    pub name: String,
    pub kind: SiteKind,
}

/// Where an entity starts: a zone's rectangle and yaw range.
#[derive(Clone, Debug, PartialEq)]
pub struct Placement {
    pub rect: [f64; 4],
    pub yaw: [f64; 2],
}

#[derive(Clone, Debug, PartialEq)]
pub struct ObjectSpec {
    pub name: String,
    pub category: String,
    pub place: Placement,
}

/// The compiled spec a tabletop keeps (compared by identity).
#[derive(Clone, Copy)]
pub struct SpecGraph(pub &'static Graph);

impl PartialEq for SpecGraph {
    fn eq(&self, o: &SpecGraph) -> bool {
        std::ptr::eq(self.0, o.0)
    }
}
impl std::fmt::Debug for SpecGraph {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "SpecGraph({})", self.0.problem)
    }
}

/// Initial joint ranges from `:init` (joint name, [lo, hi]).
#[derive(Clone, Debug, PartialEq)]
pub struct TabletopSpec {
    pub problem: String,
    pub table: String,
    pub cabinet: (String, Placement),
    pub stove: (String, Placement),
    pub rack: (String, Placement),
    pub objects: Vec<ObjectSpec>,
    pub sites: Vec<SiteSpec>,
    pub joint_init: Vec<(String, [f64; 2])>,
    /// The compiled spec (kept for the verifier the skills and the planner consult; shared,
    /// never freed: one per spec a process simulates).
    pub graph: SpecGraph,
    /// The goal as a disjunction of conjunctions of literals (or why it has none).
    pub goal: Result<Vec<Vec<crate::plan::Literal>>, crate::plan::PlanError>,
}

fn err<T>(s: impl Into<String>) -> Result<T, SimError> {
    Err(SimError(s.into()))
}

impl TabletopSpec {
    /// Read a robosuite-domain spec: one table, one `wooden_cabinet`, one `flat_stove`, one
    /// `wine_rack`, objects of the categories in [`OBJECT_CATEGORIES`], each placed by an
    /// `:init` literal `(On x zone)` on a table zone.
    pub fn from_graph(g: &Graph) -> Result<TabletopSpec, SimError> {
        if g.domain != "robosuite" {
            return err(format!(
                "the tabletop simulates robosuite specs, not `{}`",
                g.domain
            ));
        }
        let ents = g.entities.values();
        let mut table_name = None;
        let mut fixtures: Vec<(String, &str)> = Vec::new();
        for e in ents.iter().filter(|e| e.kind == EntityKind::Fixture) {
            let cat = e.category.as_deref().unwrap_or("");
            if e.has_type("table") || table::TABLE_SURFACES.contains(&cat) {
                if table_name.is_some() {
                    return err("the tabletop has one table; the spec declares two");
                }
                table_name = Some(e.name.clone());
            } else if matches!(cat, "wooden_cabinet" | "flat_stove" | "wine_rack") {
                if fixtures.iter().any(|(_, c)| *c == cat) {
                    return err(format!(
                        "the tabletop has one `{cat}`; the spec declares two"
                    ));
                }
                fixtures.push((e.name.clone(), cat));
            } else {
                return err(format!(
                    "the tabletop has no fixture of category `{cat}` (`{}`): it simulates a \
                     table, a wooden_cabinet, a flat_stove and a wine_rack",
                    e.name
                ));
            }
        }
        let Some(table_name) = table_name else {
            return err("the spec declares no table fixture");
        };
        // Placements from `(On x zone)` init literals, joint ranges from Open/Close/...
        let mut place: Vec<(String, Placement)> = Vec::new();
        let mut joint_init = Vec::new();
        for &n in &g.init {
            let (atom, negated) = match &g.nodes[n] {
                Node::Atom { atom } => (*atom, false),
                Node::Not { arg } => match &g.nodes[*arg] {
                    Node::Atom { atom } => (*atom, true),
                    _ => return err("an `:init` literal the tabletop cannot set up"),
                },
                _ => return err("an `:init` literal the tabletop cannot set up"),
            };
            let a = &g.atoms[atom];
            let args: Vec<&evwm_compiler::graph::Entity> =
                a.args.iter().map(|&e| &g.entities[e]).collect();
            let text = g.atom_text(atom);
            if negated {
                return err(format!(
                    "the tabletop cannot set up the negated init literal {text}"
                ));
            }
            match (a.predicate.as_str(), args.as_slice()) {
                ("on", [x, z]) => {
                    let r = z.region.as_ref().filter(|r| r.target == table_name);
                    let Some(rect) = r.and_then(|r| r.ranges.first().copied()) else {
                        return err(format!(
                            "init literal {text}: the tabletop places things only on table zones \
                             with `:ranges`"
                        ));
                    };
                    let yaw = r
                        .and_then(|r| r.yaw_rotation.first().copied())
                        .unwrap_or([0.0, 0.0]);
                    if place.iter().any(|(n, _)| *n == x.name) {
                        return err(format!("init literal {text}: `{}` is placed twice", x.name));
                    }
                    place.push((x.name.clone(), Placement { rect, yaw }));
                }
                (p @ ("open" | "close" | "turnon" | "turnoff"), [x]) => {
                    // A drawer's region (`wooden_cabinet_1_top_region`) sets that drawer only.
                    let drawer_region = x.region.as_ref().and_then(|r| {
                        let level = r.local_name.strip_suffix("_region")?;
                        LEVELS
                            .iter()
                            .any(|(l, _)| *l == level)
                            .then(|| (r.target.clone(), level.to_string()))
                    });
                    if let Some((target, level)) = drawer_region {
                        let range = match p {
                            "open" => [-0.16, -0.14],
                            "close" => [0.0, 0.005],
                            _ => {
                                return err(format!(
                                    "init literal {text}: not settable on this scene"
                                ))
                            }
                        };
                        joint_init.push((format!("{target}_{level}_level"), range));
                        continue;
                    }
                    let cat = x.category.as_deref().unwrap_or("");
                    let range = match (cat, p) {
                        ("wooden_cabinet", "open") => [-0.16, -0.14],
                        ("wooden_cabinet", "close") => [0.0, 0.005],
                        ("flat_stove", "turnon") => [0.5, 2.1],
                        ("flat_stove", "turnoff") => [-0.005, 0.0],
                        _ => {
                            return err(format!("init literal {text}: not settable on this scene"))
                        }
                    };
                    let joints: Vec<String> = match cat {
                        "flat_stove" => vec![format!("{}_button", x.name)],
                        _ => LEVELS
                            .iter()
                            .map(|(l, _)| format!("{}_{l}_level", x.name))
                            .collect(),
                    };
                    for j in joints {
                        joint_init.push((j, range));
                    }
                }
                _ => {
                    return err(format!(
                        "init literal {text}: the tabletop cannot set it up"
                    ))
                }
            }
        }
        let placed = |name: &str| -> Result<Placement, SimError> {
            place
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, p)| p.clone())
                .ok_or_else(|| {
                    SimError(format!(
                        "`{name}` has no `(On {name} <table zone>)` in `:init`, so the tabletop \
                         cannot place it"
                    ))
                })
        };
        let fixture = |cat: &str| -> Result<(String, Placement), SimError> {
            let Some((n, _)) = fixtures.iter().find(|(_, c)| *c == cat) else {
                return err(format!(
                    "the tabletop needs a `{cat}` fixture; the spec has none"
                ));
            };
            Ok((n.clone(), placed(n)?))
        };
        let cabinet = fixture("wooden_cabinet")?;
        let stove = fixture("flat_stove")?;
        let rack = fixture("wine_rack")?;
        let mut objects = Vec::new();
        for e in ents.iter().filter(|e| e.kind == EntityKind::Object) {
            let cat = e.category.clone().unwrap_or_default();
            if !OBJECT_CATEGORIES.contains(&cat.as_str()) {
                return err(format!(
                    "the tabletop has no object of category `{cat}` (`{}`); it has {}",
                    e.name,
                    OBJECT_CATEGORIES.join(", ")
                ));
            }
            objects.push(ObjectSpec {
                name: e.name.clone(),
                category: cat,
                place: placed(&e.name)?,
            });
        }
        // Sites: every region the spec names on the table or on a known fixture.
        let mut sites = Vec::new();
        for e in ents.iter().filter(|e| e.kind == EntityKind::Region) {
            let Some(r) = &e.region else { continue };
            if r.target == table_name {
                let Some(rect) = r.ranges.first().copied() else {
                    return err(format!("table zone `{}` has no `:ranges`", e.name));
                };
                sites.push(SiteSpec {
                    name: e.name.clone(),
                    kind: SiteKind::Zone(rect),
                });
                continue;
            }
            let Some((fx, cat)) = fixtures.iter().find(|(n, _)| *n == r.target) else {
                // A region on an undeclared target (LIBERO's `bowl_drainer_1`): no site.
                continue;
            };
            let Some(d) = table::site_default(cat, &r.local_name) else {
                return err(format!(
                    "the tabletop's `{cat}` has no site `{}` (`{}`)",
                    r.local_name, e.name
                ));
            };
            let (local, drawer) = fixture_site(cat, &r.local_name);
            sites.push(SiteSpec {
                name: e.name.clone(),
                kind: SiteKind::Fixture {
                    parent: fx.clone(),
                    local,
                    drawer,
                    half: d.half_extents,
                    joints: d.joints.iter().map(|j| format!("{fx}_{j}")).collect(),
                },
            });
        }
        let graph = SpecGraph(Box::leak(Box::new(g.clone())));
        let goal = crate::plan::goal_branches(g);
        Ok(TabletopSpec {
            graph,
            goal,
            problem: g.problem.clone(),
            table: table_name,
            cabinet,
            stove,
            rack,
            objects,
            sites,
            joint_init,
        })
    }
}
