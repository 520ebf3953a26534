//! LAMMPS on the benchmark's packing: the same state, contact law, time step, skin and
//! steps, timed by LAMMPS itself (its "Loop time"), so that `memjam bench dem --lammps` can
//! interleave the two engines on one host.

use serde::Serialize;
use std::path::Path;
use std::process::Command;

use crate::dem::State;
use crate::formats::export::{export, lammps_input_lines, Format};
use crate::material::Material;

/// One timed LAMMPS run, from its own log.
#[derive(Clone, Debug, Serialize)]
pub struct LammpsTiming {
    /// MPI ranks (LAMMPS's way of using more than one core; this build has no OPENMP).
    pub procs: usize,
    pub steps: u64,
    pub atoms: usize,
    /// "Loop time of T on P procs": the timed steps only, setup excluded.
    pub seconds: f64,
    pub particle_steps_per_s: f64,
    /// The MPI task timing breakdown's average column [s].
    pub pair_s: f64,
    pub neigh_s: f64,
    pub comm_s: f64,
    pub modify_s: f64,
    pub neighbor_builds: u64,
}

/// The LAMMPS executable: `$MEMJAM_LAMMPS` or `lmp` on the PATH.
pub fn executable() -> String {
    std::env::var("MEMJAM_LAMMPS").unwrap_or_else(|_| "lmp".into())
}

/// LAMMPS's version ("LAMMPS 29 Sep 2021 - Update 2", from its `-h` banner), or why it
/// cannot be run.
pub fn version() -> Result<String, String> {
    let exe = executable();
    let o = Command::new(&exe).arg("-h").output().map_err(|e| {
        format!("{exe}: {e} (install LAMMPS, e.g. Debian's `lammps`, or set MEMJAM_LAMMPS)")
    })?;
    let text = String::from_utf8_lossy(&o.stdout);
    Ok(text
        .lines()
        .find_map(|l| l.split_once("Simulator - "))
        .map(|(_, v)| format!("LAMMPS {}", v.trim()))
        .unwrap_or_else(|| exe.clone()))
}

/// Writes `state` and an input into `dir` (once per directory; later calls reuse them).
/// LAMMPS's defaults are kept where they are its fast ones (`newton on`, `atom_modify sort`),
/// and the neighbour list is checked every step with memjam's skin, as memjam's is.
pub fn write_inputs(
    dir: &Path,
    state: &State,
    m: &Material,
    skin: f64,
    steps: u64,
) -> Result<(), String> {
    let io = |e: std::io::Error| format!("{}: {e}", dir.display());
    std::fs::create_dir_all(dir).map_err(io)?;
    std::fs::write(
        dir.join("state.data"),
        export(state, &[], Format::LammpsData, 2.2),
    )
    .map_err(io)?;
    let lines = lammps_input_lines(m);
    let (head, tail) = lines
        .split_once("pair_style")
        .ok_or("the material's LAMMPS lines have no pair_style")?;
    let input = format!(
        "{head}read_data state.data\nneighbor {skin:e} bin\nneigh_modify delay 0 every 1 check yes\n\
         pair_style{tail}thermo {steps}\nrun {steps}\n"
    );
    std::fs::write(dir.join("in.bench"), input).map_err(io)
}

/// Runs the input `write_inputs` left in `dir` on `procs` ranks and reads its timing.
pub fn run(dir: &Path, procs: usize) -> Result<LammpsTiming, String> {
    let exe = executable();
    let mut cmd = if procs > 1 {
        let mut c = Command::new("mpirun");
        c.args(["-np", &procs.to_string(), &exe])
            // OpenMPI refuses root without these; harmless for other users.
            .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
            .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1");
        c
    } else {
        Command::new(&exe)
    };
    let o = cmd
        .args([
            "-in", "in.bench", "-log", "none", "-echo", "none", "-screen", "out.txt",
        ])
        .current_dir(dir)
        .output()
        .map_err(|e| {
            let prog = if procs > 1 { "mpirun" } else { exe.as_str() };
            format!("{prog}: {e} (LAMMPS on {procs} ranks)")
        })?;
    let out = std::fs::read_to_string(dir.join("out.txt")).unwrap_or_default();
    if !o.status.success() {
        let tail: Vec<&str> = out.lines().rev().take(15).collect();
        return Err(format!(
            "LAMMPS failed ({}):\n{}\n{}",
            o.status,
            tail.into_iter().rev().collect::<Vec<_>>().join("\n"),
            String::from_utf8_lossy(&o.stderr)
        ));
    }
    parse(&out, procs)
}

/// The timing of a LAMMPS screen output: the "Loop time" line, the task timing breakdown
/// and the neighbour list builds.
pub fn parse(out: &str, procs: usize) -> Result<LammpsTiming, String> {
    let loop_line = out
        .lines()
        .find(|l| l.starts_with("Loop time of"))
        .ok_or("LAMMPS printed no 'Loop time' line")?;
    // "Loop time of 3.45 on 1 procs for 3000 steps with 9261 atoms"
    let w: Vec<&str> = loop_line.split_whitespace().collect();
    let num = |i: usize| -> Result<f64, String> {
        w.get(i)
            .and_then(|x| x.parse().ok())
            .ok_or_else(|| format!("unreadable LAMMPS line: {loop_line}"))
    };
    let (seconds, steps, atoms) = (num(3)?, num(8)? as u64, num(11)? as usize);
    let section = |name: &str| -> f64 {
        out.lines()
            .find(|l| l.split('|').next().map(str::trim) == Some(name))
            .and_then(|l| l.split('|').nth(2))
            .and_then(|x| x.trim().parse().ok())
            .unwrap_or(f64::NAN)
    };
    let neighbor_builds = out
        .lines()
        .find_map(|l| l.strip_prefix("Neighbor list builds ="))
        .and_then(|x| x.trim().parse().ok())
        .unwrap_or(0);
    Ok(LammpsTiming {
        procs,
        steps,
        atoms,
        seconds,
        particle_steps_per_s: atoms as f64 * steps as f64 / seconds,
        pair_s: section("Pair"),
        neigh_s: section("Neigh"),
        comm_s: section("Comm"),
        modify_s: section("Modify"),
        neighbor_builds,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_lammps_timing() {
        let out = "Loop time of 3.5 on 2 procs for 3000 steps with 9261 atoms\n\n\
                   Section |  min time  |  avg time  |  max time  |%varavg| %total\n\
                   ---------------------------------------------------------------\n\
                   Pair    | 2.0        | 2.1        | 2.2        |   1.0 | 60.00\n\
                   Neigh   | 0.3        | 0.35       | 0.4        |   1.0 | 10.00\n\
                   Neighbor list builds = 19\n";
        let t = parse(out, 2).unwrap();
        assert_eq!((t.steps, t.atoms, t.neighbor_builds), (3000, 9261, 19));
        assert_eq!((t.seconds, t.pair_s, t.neigh_s), (3.5, 2.1, 0.35));
        assert!(t.comm_s.is_nan());
        assert!((t.particle_steps_per_s - 9261.0 * 3000.0 / 3.5).abs() < 1e-6);
        assert!(parse("no timing here", 1).is_err());
    }
}
