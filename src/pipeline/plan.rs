//! Pipeline files and the plan they make: stage instances, their parameters and inputs,
//! in dependency order, and the keys they compute to.
//!
//! ```toml
//! [pipeline]
//! name = "toy"
//! targets = ["total"]          # optional: every stage by default
//!
//! [stage.numbers]              # an instance, named by its table key
//! kind = "toy.numbers"
//! params = { count = 100, seed = 1 }
//!
//! [stage.total]
//! kind = "toy.sum"
//! inputs = { values = "numbers" }
//! ```
//! Every mistake is an error naming the file, the key and, where the TOML parser knows it,
//! the line.

use serde::Deserialize;
use serde_json::Value;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use toml::Spanned;

use super::stage::StageKind;

#[derive(Debug, Clone, PartialEq)]
pub struct PipelineError {
    pub file: PathBuf,
    pub line: Option<usize>,
    pub key: Option<String>,
    pub msg: String,
}

impl std::fmt::Display for PipelineError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some(l) = self.line {
            write!(f, ":{l}")?;
        }
        if let Some(k) = &self.key {
            write!(f, ": {k}")?;
        }
        write!(f, ": {}", self.msg)
    }
}

impl std::error::Error for PipelineError {}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    pipeline: RawHeader,
    #[serde(default)]
    scene: Option<Spanned<toml::Table>>,
    #[serde(default)]
    stage: BTreeMap<String, Spanned<RawStage>>,
}

/// What a plan needs to know of the stages: their kinds, and how a `[scene]` table expands
/// into stage instances.
pub trait Catalog {
    fn kind(&self, name: &str) -> Option<&'static StageKind>;
    /// The stage instances and named target groups of a scene; errors name the scene key.
    fn expand(&self, scene: &toml::Table) -> Result<Expanded, (String, String)>;
    /// Completes a stage's normalised parameters with what the key needs from outside the
    /// pipeline file (a start file's content hash); `dir` is the pipeline file's folder,
    /// which relative paths are relative to.
    fn resolve(&self, _kind: &str, _params: &mut Value, _dir: &Path) -> Result<(), String> {
        Ok(())
    }
    /// A kind's cost model, when it has one. It prices a stage and never runs it, so it is
    /// no part of the kind's code (nor of any key).
    fn cost(&self, _kind: &str) -> Option<CostFn> {
        None
    }
}

/// Estimated work in particle-steps of one stage, when its kind can tell.
pub type CostFn = fn(&CostInput) -> Option<f64>;

/// What a cost model sees: the stage's normalised parameters and its upstream stages',
/// nearest first (the particle count, the material and the prepared φ are set upstream of
/// most DEM stages). The pipeline knows no physics: which parameter matters is the kind's
/// business.
pub struct CostInput<'a> {
    pub params: &'a Value,
    pub upstream: Vec<&'a Value>,
}

impl CostInput<'_> {
    /// `key` from the stage's own parameters, else from the nearest upstream stage's. A
    /// null counts as not set (an overcompress stage's `phi_t = null` means "back to the
    /// prepared φ", which is upstream's).
    pub fn inherited(&self, key: &str) -> Option<&Value> {
        let set = |v: &&Value| !v.is_null();
        self.params
            .get(key)
            .filter(set)
            .or_else(|| self.upstream.iter().find_map(|u| u.get(key).filter(set)))
    }
}

/// A scene's stage instances, and target groups (name → stage names).
#[derive(Default)]
pub struct Expanded {
    pub stages: Vec<GenStage>,
    pub groups: BTreeMap<String, Vec<String>>,
}

pub struct GenStage {
    pub name: String,
    pub kind: String,
    pub params: Value,
    pub inputs: BTreeMap<String, String>,
}

/// A stage declaration before validation, from the file or from a scene.
struct Decl {
    line: Option<usize>,
    kind: String,
    kind_line: Option<usize>,
    params: Value,
    params_line: Option<usize>,
    inputs: BTreeMap<String, (String, Option<usize>)>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHeader {
    name: String,
    #[serde(default)]
    #[allow(dead_code)]
    description: Option<String>,
    #[serde(default)]
    targets: Vec<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawStage {
    kind: Spanned<String>,
    #[serde(default)]
    params: Option<Spanned<toml::Table>>,
    #[serde(default)]
    inputs: BTreeMap<String, Spanned<String>>,
}

/// One stage instance of a plan.
#[derive(Clone)]
pub struct Instance {
    pub name: String,
    pub kind: &'static StageKind,
    /// Normalised parameters (defaults filled in): what enters the key.
    pub params: Value,
    /// Input name → upstream instance name.
    pub inputs: BTreeMap<String, String>,
    /// Its kind's cost model (from the catalog).
    pub cost: Option<CostFn>,
}

pub struct Plan {
    pub name: String,
    pub file: PathBuf,
    /// In dependency order: every instance after its inputs.
    pub instances: Vec<Instance>,
    pub targets: Vec<String>,
    /// Named groups of stages (from a scene) usable as targets.
    pub groups: BTreeMap<String, Vec<String>>,
    index: HashMap<String, usize>,
}

/// Line numbers of byte offsets, by binary search over the line starts (planning stays
/// linear in the file's size however many spans are asked for).
struct Lines(Vec<usize>);

impl Lines {
    fn of(text: &str) -> Lines {
        let starts = std::iter::once(0)
            .chain(text.match_indices('\n').map(|(k, _)| k + 1))
            .collect();
        Lines(starts)
    }

    fn line(&self, offset: usize) -> usize {
        self.0.partition_point(|&start| start <= offset).max(1)
    }
}

/// A source line quoted in a message, cut to a readable length.
fn quoted(src: &str) -> String {
    const MAX: usize = 120;
    match src.char_indices().nth(MAX) {
        Some((cut, _)) => format!("{}…", &src[..cut]),
        None => src.to_string(),
    }
}

/// The most stages a plan may hold: a scene that expands beyond it is a mistake (or needs a
/// planner that streams), and it is refused with the count before memory runs out.
pub const MAX_STAGES: usize = 100_000;

impl Plan {
    /// A stage's upstream parameters, nearest first (breadth-first over its inputs).
    pub fn upstream_params<'a>(&'a self, inst: &Instance) -> Vec<&'a Value> {
        let mut out = Vec::new();
        let mut seen = std::collections::BTreeSet::new();
        let mut queue: std::collections::VecDeque<&str> =
            inst.inputs.values().map(String::as_str).collect();
        while let Some(u) = queue.pop_front() {
            if !seen.insert(u) {
                continue;
            }
            if let Some(up) = self.get(u) {
                out.push(&up.params);
                queue.extend(up.inputs.values().map(String::as_str));
            }
        }
        out
    }

    /// A stage's estimated work in particle-steps (its kind's cost model; None without one).
    pub fn estimate(&self, inst: &Instance) -> Option<f64> {
        (inst.cost?)(&CostInput {
            params: &inst.params,
            upstream: self.upstream_params(inst),
        })
    }

    pub fn load(file: &Path, catalog: &dyn Catalog) -> Result<Plan, PipelineError> {
        let err = |line: Option<usize>, key: Option<String>, msg: String| PipelineError {
            file: file.to_path_buf(),
            line,
            key,
            msg,
        };
        let text = std::fs::read_to_string(file)
            .map_err(|e| err(None, None, format!("cannot read the pipeline file: {e}")))?;
        Plan::parse(file, &text, catalog)
    }

    pub fn parse(file: &Path, text: &str, catalog: &dyn Catalog) -> Result<Plan, PipelineError> {
        let err = |line: Option<usize>, key: Option<String>, msg: String| PipelineError {
            file: file.to_path_buf(),
            line,
            key,
            msg,
        };
        let lines = Lines::of(text);
        let line_of = |_: &str, offset: usize| lines.line(offset);
        let raw: RawFile = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| line_of(text, s.start));
            let mut msg = e.message().trim().to_string();
            // Quote the offending line: the parser's message may not name the key.
            if let Some(src) = line.and_then(|l| text.lines().nth(l - 1)).map(str::trim) {
                if !src.is_empty() {
                    msg.push_str(&format!(" (at `{}`)", quoted(src)));
                }
            }
            err(line, None, msg)
        })?;
        if raw.pipeline.name.trim().is_empty() {
            return Err(err(
                None,
                Some("pipeline.name".into()),
                "must not be empty".into(),
            ));
        }
        let mut decls: BTreeMap<String, Decl> = BTreeMap::new();
        let mut groups = BTreeMap::new();
        if let Some(scene) = &raw.scene {
            let at = Some(line_of(text, scene.span().start));
            let ex = catalog.expand(scene.get_ref()).map_err(|(k, m)| {
                let key = if k.is_empty() {
                    "scene".to_string()
                } else {
                    format!("scene.{k}")
                };
                err(at, Some(key), m)
            })?;
            for g in ex.stages {
                decls.insert(
                    g.name.clone(),
                    Decl {
                        line: at,
                        kind: g.kind,
                        kind_line: at,
                        params: g.params,
                        params_line: at,
                        inputs: g.inputs.into_iter().map(|(k, v)| (k, (v, at))).collect(),
                    },
                );
            }
            groups = ex.groups;
        }
        for (name, st) in &raw.stage {
            let line = Some(line_of(text, st.span().start));
            let st = st.get_ref();
            let params_toml = st
                .params
                .as_ref()
                .map(|p| p.get_ref().clone())
                .unwrap_or_default();
            let params_line = st
                .params
                .as_ref()
                .map(|p| line_of(text, p.span().start))
                .or(line);
            let params = serde_json::to_value(&params_toml).map_err(|e| {
                err(
                    params_line,
                    Some(format!("stage.{name}.params")),
                    e.to_string(),
                )
            })?;
            let decl = Decl {
                line,
                kind: st.kind.get_ref().clone(),
                kind_line: Some(line_of(text, st.kind.span().start)),
                params,
                params_line,
                inputs: st
                    .inputs
                    .iter()
                    .map(|(k, v)| {
                        (
                            k.clone(),
                            (v.get_ref().clone(), Some(line_of(text, v.span().start))),
                        )
                    })
                    .collect(),
            };
            if decls.insert(name.clone(), decl).is_some() {
                return Err(err(
                    line,
                    Some(format!("stage.{name}")),
                    "the scene already defines a stage of this name".into(),
                ));
            }
        }
        if decls.len() > MAX_STAGES {
            return Err(err(
                None,
                Some("stage".into()),
                format!(
                    "the pipeline has {} stages; at most {MAX_STAGES} are planned at once \
                     (split it into several pipelines over one store)",
                    decls.len()
                ),
            ));
        }
        if decls.is_empty() {
            return Err(err(
                None,
                Some("stage".into()),
                "the pipeline declares no stages".into(),
            ));
        }
        let mut instances = BTreeMap::new();
        for (name, d) in &decls {
            let at = d.line;
            let key = |k: &str| Some(format!("stage.{name}{k}"));
            if !name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "_-.@".contains(c))
            {
                return Err(err(
                    at,
                    key(""),
                    "stage names may use letters, digits and _-.@ only".into(),
                ));
            }
            let kind = catalog.kind(&d.kind).ok_or_else(|| {
                err(
                    d.kind_line,
                    key(".kind"),
                    format!("unknown stage kind '{}'", d.kind),
                )
            })?;
            let mut params =
                (kind.params)(&d.params).map_err(|m| err(d.params_line, key(".params"), m))?;
            let dir = file.parent().unwrap_or(Path::new(""));
            catalog
                .resolve(kind.name, &mut params, dir)
                .map_err(|m| err(d.params_line, key(".params"), m))?;
            for (input, (up, l)) in &d.inputs {
                if !kind.accepts(input) {
                    return Err(err(
                        *l,
                        key(&format!(".inputs.{input}")),
                        format!(
                            "stage kind '{}' has no input '{input}' (its inputs: {})",
                            kind.name,
                            if kind.inputs.is_empty() {
                                "none".to_string()
                            } else {
                                kind.inputs.join(", ")
                            }
                        ),
                    ));
                }
                if !decls.contains_key(up) {
                    return Err(err(
                        *l,
                        key(&format!(".inputs.{input}")),
                        format!("no stage named '{up}' in this pipeline"),
                    ));
                }
                if up == name {
                    return Err(err(
                        *l,
                        key(&format!(".inputs.{input}")),
                        "a stage cannot be its own input".into(),
                    ));
                }
            }
            for needed in kind.inputs.iter().filter(|i| !i.ends_with('*')) {
                if !d.inputs.contains_key(*needed) {
                    return Err(err(
                        at,
                        key(".inputs"),
                        format!("stage kind '{}' needs input '{needed}'", kind.name),
                    ));
                }
            }
            instances.insert(
                name.clone(),
                Instance {
                    name: name.clone(),
                    kind,
                    cost: catalog.cost(kind.name),
                    params,
                    inputs: d
                        .inputs
                        .iter()
                        .map(|(k, (v, _))| (k.clone(), v.clone()))
                        .collect(),
                },
            );
        }
        // Kahn's algorithm by levels, in name order within a level (a deterministic plan):
        // each level is every stage whose inputs all lie in earlier levels.
        let mut waiting: HashMap<&str, usize> = HashMap::new();
        let mut consumers: HashMap<&str, Vec<&str>> = HashMap::new();
        for (name, inst) in &instances {
            let ups: std::collections::BTreeSet<&str> =
                inst.inputs.values().map(String::as_str).collect();
            waiting.insert(name, ups.len());
            for u in ups {
                consumers.entry(u).or_default().push(name);
            }
        }
        let mut level: Vec<&str> = waiting
            .iter()
            .filter(|(_, &w)| w == 0)
            .map(|(n, _)| *n)
            .collect();
        let mut ordered: Vec<String> = Vec::with_capacity(instances.len());
        while !level.is_empty() {
            level.sort_unstable();
            let mut next = Vec::new();
            for &n in &level {
                for &c in consumers.get(n).into_iter().flatten() {
                    let w = waiting.get_mut(c).expect("a stage");
                    *w -= 1;
                    if *w == 0 {
                        next.push(c);
                    }
                }
            }
            ordered.extend(level.iter().map(|n| n.to_string()));
            level = next;
        }
        if ordered.len() < instances.len() {
            let placed: std::collections::HashSet<&str> =
                ordered.iter().map(String::as_str).collect();
            let names: Vec<&str> = instances
                .keys()
                .map(String::as_str)
                .filter(|n| !placed.contains(n))
                .collect();
            return Err(err(
                decls[names[0]].line,
                Some(format!("stage.{}", names[0])),
                format!("the inputs form a cycle among: {}", names.join(", ")),
            ));
        }
        let order: Vec<Instance> = ordered
            .iter()
            .map(|n| instances.remove(n).expect("present"))
            .collect();
        let index: HashMap<String, usize> = order
            .iter()
            .enumerate()
            .map(|(k, i)| (i.name.clone(), k))
            .collect();
        let mut targets = Vec::new();
        for t in &raw.pipeline.targets {
            if !index.contains_key(t.get_ref()) && !groups.contains_key(t.get_ref()) {
                return Err(err(
                    Some(line_of(text, t.span().start)),
                    Some("pipeline.targets".into()),
                    format!(
                        "target '{}' is neither a stage nor a target group of this pipeline",
                        t.get_ref()
                    ),
                ));
            }
            targets.push(t.get_ref().clone());
        }
        Ok(Plan {
            name: raw.pipeline.name.clone(),
            file: file.to_path_buf(),
            instances: order,
            targets,
            groups,
            index,
        })
    }

    pub fn get(&self, name: &str) -> Option<&Instance> {
        self.index.get(name).map(|&k| &self.instances[k])
    }

    /// The instances the targets need (all instances for no targets), in dependency order.
    pub fn needed(&self, targets: &[String]) -> Result<Vec<&Instance>, String> {
        let wanted: Vec<String> = if targets.is_empty() {
            if self.targets.is_empty() {
                return Ok(self.instances.iter().collect());
            }
            self.targets.clone()
        } else {
            targets.to_vec()
        };
        let mut need = std::collections::HashSet::new();
        let mut stack = Vec::new();
        for t in &wanted {
            if let Some(g) = self.groups.get(t) {
                stack.extend(g.iter().cloned());
            } else if self.index.contains_key(t) {
                stack.push(t.clone());
            } else {
                return Err(format!(
                    "'{t}' is neither a stage nor a target group of pipeline '{}'",
                    self.name
                ));
            }
        }
        while let Some(n) = stack.pop() {
            if need.insert(n.clone()) {
                stack.extend(self.get(&n).expect("checked").inputs.values().cloned());
            }
        }
        Ok(self
            .instances
            .iter()
            .filter(|i| need.contains(&i.name))
            .collect())
    }
}

pub use super::key::key_of;
