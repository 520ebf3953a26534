//! The `memjam` command line: the clap definition, one dispatcher, and the one place that
//! turns an outcome into an exit code. Each command family lives in its own module and
//! only parses, calls the library and prints.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod bench;
mod common;
mod compare;
mod results;
mod run;
mod signals;
mod store;
mod tables;

#[derive(Parser)]
#[command(
    name = "memjam",
    version,
    about = "Memory of jamming: the paper's study, reproducible"
)]
struct Cli {
    /// The store folder, for any command (the same as the command's own `--store`, which
    /// wins when both are given; default: $MEMJAM_STORE, else .memjam here).
    #[arg(
        short = 's',
        long = "store",
        id = "store_before_command",
        value_name = "DIR"
    )]
    store: Option<std::path::PathBuf>,
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run the stages a pipeline's targets need (cached ones are not run again).
    Run(run::RunArgs),
    /// Run every target of a pipeline (the embedded quick scene by default).
    ReproduceAll(run::ReproduceArgs),
    /// The plan: every stage, its key (when known), cached or not, estimated cost.
    Plan(run::PlanArgs),
    /// The Slurm worker: compute one planned stage (from `plan --emit slurm`), or take the
    /// cache hit if another worker was first.
    RunKey(run::RunKeyArgs),
    /// Per stage: cached, missing, stale, running or failed, and how long it took.
    Status(store::StatusArgs),
    /// The event history, of one stage or of all.
    Log(store::LogArgs),
    /// The constants of a pipeline's fit stage: ours ± standard error, seed spread, the
    /// paper's value and the difference in units of our error.
    Constants(results::ConstantsArgs),
    /// The constitutive model against the DEM: the RMS difference per quantity of the
    /// pipeline's `predict` stage (our constants) or `predict@paper` (the paper's).
    Predict(results::PredictArgs),
    /// The paper's figures and tables from a pipeline's runs: runs what its report stage
    /// needs (cached stages are not run again), then writes DIR/index.html, DIR/README.md and
    /// the figures (SVG and PNG) beside them.
    Report(results::ReportArgs),
    /// Scenes side by side from their stored analyses (one protocol at several materials,
    /// e.g. pipelines/friction/): φ_J against cycle and the jammed fraction of the sheared
    /// states against φ, as DIR/index.html, a figure and a table.
    Compare(compare::CompareArgs),
    /// A stored particle state for ParaView (vtu; network: the strong-force network as
    /// polylines) or OVITO (xyz).
    Export(results::ExportArgs),
    /// One stored table of a stage, by the stage's name: Parquet (as stored), CSV or JSON.
    Table(tables::TableArgs),
    /// A folder of links to every stored table of a pipeline, partitioned by stage (DuckDB,
    /// polars and pandas read a kind's table in one line), and catalog.csv listing them.
    Catalog(tables::CatalogArgs),
    /// Which part of a stage's key changed since its last run.
    Why(store::WhyArgs),
    /// The chain of stages, parameters and code hashes behind an object (a key prefix, or a
    /// path to a file inside the store).
    Provenance(store::ProvenanceArgs),
    /// Re-hash every object; corrupt or incomplete ones go to quarantine and are recomputed
    /// by the next run.
    Verify(store::VerifyArgs),
    /// Remove objects that no pipeline file reaches, and what dead processes left in tmp/.
    Gc(store::GcArgs),
    /// Measured benchmarks.
    Bench {
        #[command(subcommand)]
        which: bench::BenchCmd,
    },
    /// The material's derived quantities (radii, masses, t_c, dt, restitution).
    Material(bench::MaterialCmd),
    /// A shell completion script on standard output (e.g. `memjam completions bash >
    /// ~/.local/share/bash-completion/completions/memjam`).
    Completions {
        /// The shell to complete for.
        #[arg(value_parser = ["bash", "zsh", "fish", "elvish", "powershell"])]
        shell: String,
    },
    /// The manual page (roff) on standard output (`memjam man | man -l -`), or with `--out
    /// DIR` one page per command there (memjam.1, memjam-run.1, …: the pages SEE ALSO names).
    Man {
        /// The folder for memjam.1 and the memjam-COMMAND.1 pages.
        #[arg(short, long, value_name = "DIR")]
        out: Option<std::path::PathBuf>,
    },
}

/// Why a command did not succeed; [`Failure::code`] is the exit code the README documents.
#[derive(Debug)]
pub enum Failure {
    /// Bad input: a malformed pipeline file, a bad argument, a path outside its place (2).
    Input(String),
    /// A stage, a check or an I/O operation failed (1).
    Run(String),
}

impl Failure {
    fn code(&self) -> u8 {
        match self {
            Failure::Input(_) => 2,
            Failure::Run(_) => 1,
        }
    }

    fn message(&self) -> &str {
        match self {
            Failure::Input(m) | Failure::Run(m) => m,
        }
    }
}

/// Lets library errors that are plain strings (pipeline validation, argument checks) be
/// propagated with `?` as bad input; failures of a run are mapped explicitly.
impl From<String> for Failure {
    fn from(s: String) -> Failure {
        Failure::Input(s)
    }
}

/// A failure of the program or the machine (I/O, a stage), not of the user's input.
pub fn failed(e: impl std::fmt::Display) -> Failure {
    Failure::Run(e.to_string())
}

fn completions(shell: &str) -> Result<(), Failure> {
    use clap::CommandFactory;
    use clap_complete::Shell;
    let sh: Shell = shell
        .parse()
        .map_err(|_| Failure::Input(format!("unknown shell '{shell}'")))?;
    let mut script = Vec::new();
    clap_complete::generate(sh, &mut Cli::command(), "memjam", &mut script);
    let script = String::from_utf8(script).map_err(failed)?;
    let script = if sh == Shell::Bash {
        bash_completes_files(&script, &file_commands(&Cli::command(), "memjam"))
    } else {
        script
    };
    print!("{script}");
    Ok(())
}

/// clap_complete's bash blocks (`memjam__subcmd__run` …) of the commands whose first
/// positional is a file (a pipeline, a state file).
fn file_commands(cmd: &clap::Command, block: &str) -> Vec<String> {
    let mut v = Vec::new();
    for sub in cmd.get_subcommands() {
        let name = format!(
            "{block}__subcmd__{}",
            sub.get_name().replace('-', "__subcmd__")
        );
        let file = sub
            .get_positionals()
            .next()
            .is_some_and(|a| a.get_value_hint() == clap::ValueHint::FilePath);
        if file {
            v.push(name.clone());
        }
        v.extend(file_commands(sub, &name));
    }
    v
}

/// clap_complete's bash script offers only the flags where a command's positional goes
/// (`memjam run <TAB>` never lists the pipeline files): in the blocks of `file_commands`,
/// flags only after a `-`, files otherwise (the block's last, least indented fallback).
fn bash_completes_files(script: &str, blocks: &[String]) -> String {
    let mut out = String::with_capacity(script.len());
    let mut inside = false;
    for line in script.lines() {
        let t = line.trim();
        if let Some(name) = t.strip_suffix(')').filter(|n| n.starts_with("memjam")) {
            if line.starts_with("        ") && !line.starts_with("         ") {
                inside = blocks.iter().any(|b| b == name);
            }
        }
        let line = if inside && t.starts_with("if [[ ${cur} == -* || ${COMP_CWORD} -eq ") {
            line.replace(
                &t["if [[ ${cur} == -*".len()..t.find(" ]]").unwrap_or(t.len())],
                "",
            )
        } else if inside
            && line == r#"            COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )"#
        {
            line.replace(r#"-W "${opts}""#, "-f")
        } else {
            line.to_string()
        };
        out.push_str(&line);
        out.push('\n');
    }
    out
}

/// The sections clap_mangen does not write: what the exit codes mean and which environment
/// variables are read.
const MAN_TAIL: &str = r#".SH "EXIT STATUS"
.TP
\fB0\fR
success (and \fB--help\fR, \fB--version\fR).
.TP
\fB1\fR
a stage, a check or an I/O operation failed; what was computed before stays in the store.
.TP
\fB2\fR
bad input: a malformed pipeline file or argument, a store that is not there for a command that only reads it.
.SH ENVIRONMENT
.TP
\fBMEMJAM_STORE\fR
the store folder when \fB--store\fR is not given (default: .memjam in the working directory).
.TP
\fBMEMJAM_CACHE_DIR\fR
where the throughput calibration is cached (else $XDG_CACHE_HOME/memjam, else ~/.cache/memjam).
.TP
\fBMEMJAM_CHECKPOINT_SECS\fR
seconds between two checkpoints of a running DEM stage (default 60).
.TP
\fBMEMJAM_PROGRESS_SECS\fR
seconds between two progress lines (default 30).
.TP
\fBMEMJAM_LOCK_STALE_SECS\fR
seconds without heartbeat after which a stage's lock counts as abandoned (default 60).
.TP
\fBSLURM_CPUS_PER_TASK\fR
the threads of \fBrun-key\fR inside a Slurm task.
"#;

fn man_page(cmd: clap::Command, out: &mut dyn std::io::Write) -> std::io::Result<()> {
    clap_mangen::Man::new(cmd).render(out)?;
    out.write_all(MAN_TAIL.as_bytes())
}

fn man(out: Option<&std::path::Path>) -> Result<(), Failure> {
    use clap::CommandFactory;
    let mut top = Cli::command();
    top.build();
    let Some(dir) = out else {
        return man_page(top, &mut std::io::stdout()).map_err(failed);
    };
    std::fs::create_dir_all(dir).map_err(|e| Failure::Run(format!("{}: {e}", dir.display())))?;
    let mut pages = vec![("memjam".to_string(), top.clone())];
    for sub in top.get_subcommands() {
        let name = format!("memjam-{}", sub.get_name());
        // clap names are &'static (its `string` feature is not built); the process ends soon.
        let leaked: &'static str = Box::leak(name.clone().into_boxed_str());
        pages.push((name, sub.clone().name(leaked)));
    }
    for (name, cmd) in pages {
        let mut bytes = Vec::new();
        man_page(cmd, &mut bytes).map_err(failed)?;
        common::write_output(&dir.join(format!("{name}.1")), &bytes)?;
    }
    eprintln!(
        "wrote {} (man -l {}/memjam.1)",
        dir.display(),
        dir.display()
    );
    Ok(())
}

pub fn main() -> ExitCode {
    signals::default_sigpipe();
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    if let Some(dir) = &cli.store {
        // Read where every command finds its default store; still single-threaded here.
        std::env::set_var("MEMJAM_STORE", dir);
    }
    let r = match cli.cmd {
        Cmd::Run(a) => run::run(a),
        Cmd::ReproduceAll(a) => run::reproduce_all(a),
        Cmd::Plan(a) => run::plan(a),
        Cmd::RunKey(a) => run::run_key(a),
        Cmd::Status(a) => store::status(a),
        Cmd::Log(a) => store::log(a),
        Cmd::Why(a) => store::why(a),
        Cmd::Provenance(a) => store::provenance(a),
        Cmd::Verify(a) => store::verify(a),
        Cmd::Gc(a) => store::gc(a),
        Cmd::Constants(a) => results::constants(a),
        Cmd::Predict(a) => results::predict(a),
        Cmd::Report(a) => results::report(a),
        Cmd::Compare(a) => compare::compare(a),
        Cmd::Export(a) => results::export(a),
        Cmd::Table(a) => tables::table(a),
        Cmd::Catalog(a) => tables::catalog(a),
        Cmd::Bench { which } => bench::bench(which),
        Cmd::Material(a) => bench::material(a),
        Cmd::Completions { shell } => completions(&shell),
        Cmd::Man { out } => man(out.as_deref()),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("memjam: {}", f.message());
            ExitCode::from(f.code())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Cli;
    use clap::CommandFactory;

    /// Every flag and argument of every command says what it is (and a fixed set of values
    /// is listed by clap from its value parser).
    #[test]
    fn every_argument_has_help_text() {
        fn walk(cmd: &clap::Command, path: &str, missing: &mut Vec<String>) {
            for a in cmd.get_arguments() {
                let id = a.get_id().as_str();
                if id == "help" || id == "version" {
                    continue;
                }
                if a.get_help().is_none() && a.get_long_help().is_none() {
                    missing.push(format!("{path} {id}"));
                }
            }
            for sub in cmd.get_subcommands() {
                walk(sub, &format!("{path} {}", sub.get_name()), missing);
            }
        }
        let mut missing = Vec::new();
        walk(&Cli::command(), "memjam", &mut missing);
        assert!(missing.is_empty(), "arguments without help: {missing:#?}");
    }

    /// No two flags of a command share a short or long name (clap checks it in debug builds
    /// only, and a release binary would silently take one of them).
    #[test]
    fn the_flags_are_consistent() {
        Cli::command().debug_assert();
        let parsed = |args: &[&str]| Cli::try_parse_from(args).is_ok();
        use clap::Parser;
        assert!(parsed(&["memjam", "run", "p.toml", "-j", "2", "-s", "st"]));
        assert!(parsed(&["memjam", "gc", "-n", "-y"]));
        assert!(parsed(&["memjam", "catalog", "p.toml", "-o", "cat"]));
        assert!(parsed(&["memjam", "--store", "st", "status", "p.toml"]));
        assert!(parsed(&[
            "memjam", "-s", "st", "run", "p.toml", "-s", "other"
        ]));
    }

    /// `memjam man --out DIR` writes every page the top page's SEE ALSO names, each with the
    /// exit-status and environment sections.
    #[test]
    fn every_man_page_see_also_names_is_written() {
        let dir = std::env::temp_dir().join(format!("memjam-man-{}", std::process::id()));
        super::man(Some(&dir)).unwrap();
        let top = std::fs::read_to_string(dir.join("memjam.1")).unwrap();
        let named: Vec<&str> = top
            .split("memjam\\-")
            .skip(1)
            .filter_map(|t| t.split_once("(1)").map(|(n, _)| n))
            .collect();
        assert!(named.len() > 15, "{named:?}");
        for n in named {
            let page =
                std::fs::read_to_string(dir.join(format!("memjam-{}.1", n.replace("\\-", "-"))))
                    .unwrap_or_else(|e| panic!("memjam-{n}.1: {e}"));
            assert!(page.contains(".SH \"EXIT STATUS\"") && page.contains(".SH ENVIRONMENT"));
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// `memjam run <TAB>` completes a pipeline file in bash, `memjam run --jo<TAB>` the flag.
    #[test]
    fn bash_completes_a_pipeline_file() {
        let mut script = Vec::new();
        clap_complete::generate(
            clap_complete::Shell::Bash,
            &mut Cli::command(),
            "memjam",
            &mut script,
        );
        let script = super::bash_completes_files(
            &String::from_utf8(script).unwrap(),
            &super::file_commands(&Cli::command(), "memjam"),
        );
        let dir = std::env::temp_dir().join(format!("memjam-compl-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("memjam.bash"), script).unwrap();
        std::fs::write(dir.join("study.toml"), "").unwrap();
        let probe = r#"source memjam.bash
COMP_WORDS=(memjam run stu); COMP_CWORD=2; _memjam memjam stu run; echo "${COMPREPLY[@]}"
COMP_WORDS=(memjam run --jo); COMP_CWORD=2; _memjam memjam --jo run; echo "${COMPREPLY[@]}"
"#;
        let o = std::process::Command::new("bash")
            .arg("-c")
            .arg(probe)
            .current_dir(&dir)
            .output()
            .unwrap();
        let out = String::from_utf8_lossy(&o.stdout);
        assert_eq!(
            out,
            "study.toml\n--jobs\n",
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
