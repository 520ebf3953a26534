//! Cheap stages that exercise the store without the physics: a random column, its squares,
//! their sum, a slow checkpointing chain (for kill-and-resume tests) and a stage that fails.

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::time::Duration;

use crate::dem::rng::Rng;
use crate::pipeline::stage::{normalise, parse, Ctx, Params, StageError, StageKind};
use crate::pipeline::table::Table;

pub static KINDS: [StageKind; 5] = [
    StageKind {
        name: "toy.numbers",
        inputs: &[],
        params: normalise::<Numbers>,
        run: numbers,
    },
    StageKind {
        name: "toy.square",
        inputs: &["numbers"],
        params: normalise::<NoParams>,
        run: square,
    },
    StageKind {
        name: "toy.sum",
        inputs: &["values"],
        params: normalise::<Sum>,
        run: sum,
    },
    StageKind {
        name: "toy.slow",
        inputs: &[],
        params: normalise::<Slow>,
        run: slow,
    },
    StageKind {
        name: "toy.fail",
        inputs: &[],
        params: normalise::<Fail>,
        run: fail,
    },
];

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Numbers {
    count: u64,
    seed: u64,
    #[serde(default = "one")]
    scale: f64,
    /// Does not change the output: a parameter for testing early cutoff.
    #[serde(default)]
    note: String,
}

fn one() -> f64 {
    1.0
}

impl Params for Numbers {
    fn check(&self) -> Result<(), String> {
        if self.count == 0 || self.count > 10_000_000 {
            return Err(format!("count = {} must lie in 1..=10000000", self.count));
        }
        if !(self.scale.is_finite() && self.scale > 0.0) {
            return Err(format!(
                "scale = {} must be finite and positive",
                self.scale
            ));
        }
        Ok(())
    }
}

fn numbers(v: &Value, ctx: &mut Ctx) -> Result<(), StageError> {
    let p: Numbers = parse(v)?;
    let mut rng = Rng::from_seed(p.seed);
    let x: Vec<f64> = (0..p.count).map(|_| p.scale * rng.uniform()).collect();
    ctx.write_table(
        "numbers",
        &Table::new()
            .u64("i", "1", (0..p.count).collect())
            .f64("x", "m", x),
    )
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct NoParams {}

impl Params for NoParams {}

fn square(_: &Value, ctx: &mut Ctx) -> Result<(), StageError> {
    let t = ctx.input_table("numbers", "numbers")?;
    let sq: Vec<f64> = t.get_f64("x")?.iter().map(|x| x * x).collect();
    let i = t.get_u64("i")?.to_vec();
    ctx.write_table(
        "squares",
        &Table::new().u64("i", "1", i).f64("square", "m^2", sq),
    )
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Sum {
    #[serde(default = "squares")]
    table: String,
    #[serde(default = "square_col")]
    column: String,
}

fn squares() -> String {
    "squares".into()
}

fn square_col() -> String {
    "square".into()
}

impl Params for Sum {}

fn sum(v: &Value, ctx: &mut Ctx) -> Result<(), StageError> {
    let p: Sum = parse(v)?;
    let t = ctx.input_table("values", &p.table)?;
    // Integer columns (toy.slow's values) sum as well as float ones.
    let col: Vec<f64> = match t.get_u64(&p.column) {
        Ok(v) => v.iter().map(|&x| x as f64).collect(),
        Err(_) => t.get_f64(&p.column)?.to_vec(),
    };
    let total: f64 = col.iter().sum();
    ctx.write_json("total", &json!({ "sum": total, "rows": col.len() }))
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Slow {
    steps: u64,
    #[serde(default)]
    step_ms: u64,
    #[serde(default = "ten")]
    checkpoint_every: u64,
    #[serde(default)]
    seed: u64,
    /// Whether it checkpoints and stops when asked (false: a stage that cannot be
    /// interrupted, to test that a second signal ends the process anyway).
    #[serde(default = "yes")]
    honour_stop: bool,
}

fn yes() -> bool {
    true
}

fn ten() -> u64 {
    10
}

impl Params for Slow {
    fn check(&self) -> Result<(), String> {
        if self.steps == 0 || self.steps > 100_000 {
            return Err(format!("steps = {} must lie in 1..=100000", self.steps));
        }
        if self.checkpoint_every == 0 {
            return Err("checkpoint_every must be at least 1".into());
        }
        Ok(())
    }
}

#[derive(Serialize, Deserialize)]
struct SlowState {
    step: u64,
    chain: String,
    values: Vec<u64>,
}

fn slow(v: &Value, ctx: &mut Ctx) -> Result<(), StageError> {
    let p: Slow = parse(v)?;
    let resumed = ctx
        .checkpoint()
        .map(|b| serde_json::from_slice::<SlowState>(b).map_err(|e| e.to_string()));
    if let Some(Err(why)) = &resumed {
        ctx.discard_checkpoint(why);
    }
    let mut st = match resumed {
        Some(Ok(st)) => st,
        _ => SlowState {
            step: 0,
            chain: blake3::hash(&p.seed.to_le_bytes()).to_hex().to_string(),
            values: Vec::new(),
        },
    };
    while st.step < p.steps {
        if p.step_ms > 0 {
            std::thread::sleep(Duration::from_millis(p.step_ms));
        }
        let h = blake3::hash(format!("{}:{}", st.chain, st.step).as_bytes());
        st.chain = h.to_hex().to_string();
        st.values.push(u64::from_le_bytes(
            h.as_bytes()[..8].try_into().expect("8 bytes"),
        ));
        st.step += 1;
        ctx.progress(st.step, p.steps);
        let stop = p.honour_stop && ctx.should_stop();
        if st.step % p.checkpoint_every == 0 || stop {
            let bytes = serde_json::to_vec(&st).expect("state serialises");
            ctx.save_checkpoint(&bytes, (st.step, p.steps))?;
            if stop {
                return Err(StageError::Interrupted);
            }
        }
    }
    ctx.write_table(
        "chain",
        &Table::new()
            .u64("step", "1", (1..=p.steps).collect())
            .u64("value", "1", st.values),
    )
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Fail {
    #[serde(default)]
    message: String,
}

impl Params for Fail {}

fn fail(v: &Value, _: &mut Ctx) -> Result<(), StageError> {
    let p: Fail = parse(v)?;
    Err(StageError::Failed(format!("toy.fail: {}", p.message)))
}
