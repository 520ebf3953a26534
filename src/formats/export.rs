//! A stored particle state for ParaView and OVITO (`memjam export`).
//!
//! - `vtu`: VTK XML unstructured grid of vertices, point data radius, velocity (m/s, the
//!   peculiar velocity the engine keeps), contact count and particle id; field data the time
//!   (`TimeValue`, which ParaView shows) and the box edges; ASCII, so it diffs.
//! - `xyz`: extended XYZ (OVITO): the box as `Lattice`, columns id, x, y, z, radius,
//!   vx, vy, vz, contacts.
//! - `network`: the strong-force network (contacts with f ≥ κ⟨f⟩, κ = 2.2) as VTK polylines
//!   (`.vtp`), one segment per contact from a particle centre along the minimum-image branch
//!   vector, so segments through the periodic boundary are drawn whole; cell data the force.
//! - `lammps-data`: a LAMMPS data file for `atom_style sphere` (`read_data`): the box at the
//!   origin, one atom type, per atom id (ours + 1: LAMMPS counts from 1), diameter, density
//!   (the particle's own mass over its volume), position, and the velocities (peculiar: equal
//!   to LAMMPS's for a box at rest) with the angular velocities (zero when frictionless).
//! - `lammps-dump`: one frame of a LAMMPS text dump (OVITO reads it): time, step, box, and
//!   per atom id, type, radius, mass, x, y, z, vx, vy, vz, the contact count and, for a
//!   frictional state, omegax, omegay, omegaz.
//! - `lammps-dump-local`: one frame of a LAMMPS local dump of the contacts (OVITO reads it as
//!   bonds): per contact the atom ids id1 < id2, the branch vector x₁ − x₂, the force on id1,
//!   its normal magnitude, the overlap, whether it slides, and the tangential spring ξ
//!   oriented from id1 (what LAMMPS's `linear_history` keeps per contact; zero without one).
//!   A data file has no place for a contact's history: this is where it goes.
//!
//! Numbers are written in the shortest form that reads back to the same f64.

use std::fmt::Write;

use crate::dem::{Contact, State};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Vtu,
    Xyz,
    Network,
    LammpsData,
    LammpsDump,
    LammpsDumpLocal,
}

impl std::str::FromStr for Format {
    type Err = String;
    fn from_str(s: &str) -> Result<Format, String> {
        match s {
            "vtu" => Ok(Format::Vtu),
            "xyz" => Ok(Format::Xyz),
            "network" => Ok(Format::Network),
            "lammps-data" => Ok(Format::LammpsData),
            "lammps-dump" => Ok(Format::LammpsDump),
            "lammps-dump-local" => Ok(Format::LammpsDumpLocal),
            _ => Err(format!(
                "unknown format '{s}': choose vtu, xyz, network, lammps-data, lammps-dump or \
                 lammps-dump-local"
            )),
        }
    }
}

fn counts(s: &State, contacts: &[Contact]) -> Vec<u32> {
    let mut n = vec![0u32; s.len()];
    for c in contacts {
        n[c.i] += 1;
        n[c.j] += 1;
    }
    n
}

fn array(
    out: &mut String,
    name: &str,
    ty: &str,
    comps: usize,
    values: impl Iterator<Item = String>,
) {
    let _ = writeln!(
        out,
        "        <DataArray type=\"{ty}\" Name=\"{name}\" NumberOfComponents=\"{comps}\" format=\"ascii\">"
    );
    for v in values {
        let _ = writeln!(out, "          {v}");
    }
    out.push_str("        </DataArray>\n");
}

/// The state in `format`; `kappa` sets the strong-force threshold of `network`.
pub fn export(s: &State, contacts: &[Contact], format: Format, kappa: f64) -> String {
    let n = s.len();
    let z = counts(s, contacts);
    let mut out = String::new();
    match format {
        Format::Vtu => {
            out.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\">\n  <UnstructuredGrid>\n");
            let l = s.pbox.l;
            let _ = writeln!(
                out,
                "    <FieldData>\n      <DataArray type=\"Float64\" Name=\"TimeValue\" NumberOfTuples=\"1\" format=\"ascii\">{:e}</DataArray>\n      <DataArray type=\"Float64\" Name=\"box\" NumberOfComponents=\"3\" NumberOfTuples=\"1\" format=\"ascii\">{:e} {:e} {:e}</DataArray>\n    </FieldData>",
                s.time, l[0], l[1], l[2]
            );
            let _ = writeln!(
                out,
                "    <Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\">"
            );
            out.push_str("      <PointData Scalars=\"radius\">\n");
            array(
                &mut out,
                "radius",
                "Float64",
                1,
                s.pos.iter().map(|p| format!("{:e}", p[3])),
            );
            array(
                &mut out,
                "velocity",
                "Float64",
                3,
                s.vel
                    .iter()
                    .map(|v| format!("{:e} {:e} {:e}", v[0], v[1], v[2])),
            );
            array(
                &mut out,
                "contacts",
                "Int32",
                1,
                z.iter().map(|c| c.to_string()),
            );
            array(
                &mut out,
                "id",
                "Int64",
                1,
                s.id.iter().map(|i| i.to_string()),
            );
            out.push_str("      </PointData>\n      <Points>\n");
            array(
                &mut out,
                "Points",
                "Float64",
                3,
                s.pos
                    .iter()
                    .map(|p| format!("{:e} {:e} {:e}", p[0], p[1], p[2])),
            );
            out.push_str("      </Points>\n      <Cells>\n");
            array(
                &mut out,
                "connectivity",
                "Int64",
                1,
                (0..n).map(|i| i.to_string()),
            );
            array(
                &mut out,
                "offsets",
                "Int64",
                1,
                (1..=n).map(|i| i.to_string()),
            );
            array(
                &mut out,
                "types",
                "UInt8",
                1,
                (0..n).map(|_| "1".to_string()),
            );
            out.push_str("      </Cells>\n    </Piece>\n  </UnstructuredGrid>\n</VTKFile>\n");
        }
        Format::Xyz => {
            let l = s.pbox.l;
            let _ = writeln!(out, "{n}");
            let _ = writeln!(
                out,
                "Lattice=\"{:e} 0 0 0 {:e} 0 0 0 {:e}\" Properties=id:I:1:pos:R:3:radius:R:1:velo:R:3:contacts:I:1 pbc=\"T T T\" Time={:e}",
                l[0], l[1], l[2], s.time
            );
            for k in 0..n {
                let (p, v) = (s.pos[k], s.vel[k]);
                let _ = writeln!(
                    out,
                    "{} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {}",
                    s.id[k], p[0], p[1], p[2], p[3], v[0], v[1], v[2], z[k]
                );
            }
        }
        Format::Network => {
            let mean = contacts.iter().map(|c| c.fnorm).sum::<f64>() / contacts.len().max(1) as f64;
            let strong: Vec<&Contact> = contacts
                .iter()
                .filter(|c| c.fnorm >= kappa * mean)
                .collect();
            let m = strong.len();
            out.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\">\n  <PolyData>\n");
            let _ = writeln!(
                out,
                "    <Piece NumberOfPoints=\"{}\" NumberOfLines=\"{m}\">",
                2 * m
            );
            out.push_str("      <Points>\n");
            array(
                &mut out,
                "Points",
                "Float64",
                3,
                strong.iter().flat_map(|c| {
                    let p = s.pos[c.i];
                    let q = [p[0] - c.branch[0], p[1] - c.branch[1], p[2] - c.branch[2]];
                    [
                        format!("{:e} {:e} {:e}", p[0], p[1], p[2]),
                        format!("{:e} {:e} {:e}", q[0], q[1], q[2]),
                    ]
                }),
            );
            out.push_str("      </Points>\n      <Lines>\n");
            array(
                &mut out,
                "connectivity",
                "Int64",
                1,
                (0..m).map(|k| format!("{} {}", 2 * k, 2 * k + 1)),
            );
            array(
                &mut out,
                "offsets",
                "Int64",
                1,
                (1..=m).map(|k| (2 * k).to_string()),
            );
            out.push_str("      </Lines>\n      <CellData Scalars=\"force\">\n");
            array(
                &mut out,
                "force",
                "Float64",
                1,
                strong.iter().map(|c| format!("{:e}", c.fnorm)),
            );
            out.push_str("      </CellData>\n    </Piece>\n  </PolyData>\n</VTKFile>\n");
        }
        Format::LammpsData => lammps_data(&mut out, s),
        Format::LammpsDump => lammps_dump(&mut out, s, &z),
        Format::LammpsDumpLocal => lammps_dump_local(&mut out, s, contacts),
    }
    out
}

/// The particle's density: its own mass over its volume (LAMMPS recomputes the mass).
fn density(s: &State, k: usize) -> f64 {
    let r = s.pos[k][3];
    s.mass[k] / (4.0 / 3.0 * std::f64::consts::PI * r * r * r)
}

fn lammps_data(out: &mut String, s: &State) {
    let (n, l) = (s.len(), s.pbox.l);
    let _ = writeln!(
        out,
        "LAMMPS data file (atom_style sphere, units si) from memjam: step {}, time {:e} s\n",
        s.step, s.time
    );
    let _ = writeln!(out, "{n} atoms\n1 atom types\n");
    for (a, lo_hi) in ["x", "y", "z"].iter().enumerate() {
        let _ = writeln!(out, "0 {:e} {lo_hi}lo {lo_hi}hi", l[a]);
    }
    out.push_str("\nAtoms # sphere\n\n");
    for k in 0..n {
        let p = s.pos[k];
        let _ = writeln!(
            out,
            "{} 1 {:e} {:e} {:e} {:e} {:e}",
            s.id[k] as u64 + 1,
            2.0 * p[3],
            density(s, k),
            p[0],
            p[1],
            p[2]
        );
    }
    out.push_str("\nVelocities\n\n");
    for k in 0..n {
        let v = s.vel[k];
        // A frictional state's angular velocities; a frictionless one has none.
        let w = match s.omega.get(k) {
            Some(w) => format!("{:e} {:e} {:e}", w[0], w[1], w[2]),
            None => "0 0 0".into(),
        };
        let _ = writeln!(
            out,
            "{} {:e} {:e} {:e} {w}",
            s.id[k] as u64 + 1,
            v[0],
            v[1],
            v[2]
        );
    }
}

fn lammps_dump(out: &mut String, s: &State, z: &[u32]) {
    let (n, l) = (s.len(), s.pbox.l);
    let _ = writeln!(
        out,
        "ITEM: TIME\n{:e}\nITEM: TIMESTEP\n{}\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS pp pp pp",
        s.time, s.step
    );
    for e in l {
        let _ = writeln!(out, "0 {e:e}");
    }
    let spins = s.omega.len() == n && s.material.friction.is_some();
    out.push_str("ITEM: ATOMS id type radius mass x y z vx vy vz contacts");
    out.push_str(if spins {
        " omegax omegay omegaz\n"
    } else {
        "\n"
    });
    for k in 0..n {
        let (p, v) = (s.pos[k], s.vel[k]);
        let _ = write!(
            out,
            "{} 1 {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {}",
            s.id[k] as u64 + 1,
            p[3],
            s.mass[k],
            p[0],
            p[1],
            p[2],
            v[0],
            v[1],
            v[2],
            z[k]
        );
        if spins {
            let w = s.omega[k];
            let _ = write!(out, " {:e} {:e} {:e}", w[0], w[1], w[2]);
        }
        out.push('\n');
    }
}

/// The contacts as a LAMMPS local dump, each once with the smaller id first, and its spring.
fn lammps_dump_local(out: &mut String, s: &State, contacts: &[Contact]) {
    // Each contact's spring, oriented from its i (the engine's lookup by ids).
    let pairs: Vec<[u32; 2]> = contacts.iter().map(|c| [c.i as u32, c.j as u32]).collect();
    let (springs, held) = crate::dem::friction::align(&pairs, &s.id, &s.springs);
    let _ = writeln!(
        out,
        "ITEM: TIME\n{:e}\nITEM: TIMESTEP\n{}\nITEM: NUMBER OF ENTRIES\n{}\nITEM: BOX BOUNDS pp pp pp",
        s.time,
        s.step,
        contacts.len()
    );
    for e in s.pbox.l {
        let _ = writeln!(out, "0 {e:e}");
    }
    out.push_str("ITEM: ENTRIES id1 id2 bx by bz fx fy fz fn overlap sliding xix xiy xiz\n");
    for ((c, xi), held) in contacts.iter().zip(&springs).zip(held) {
        let (a, b) = (s.id[c.i], s.id[c.j]);
        // Seen from the smaller id: branch, force and spring change sign when it is j.
        let sign = if a < b { 1.0 } else { -1.0 };
        let [br, f, xi] = [c.branch, c.force, *xi].map(|v| v.map(|x| sign * x));
        // No spring is written 0, not −0.
        let xi = if held { xi } else { [0.0; 3] };
        let _ = writeln!(
            out,
            "{} {} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {} {:e} {:e} {:e}",
            a.min(b) as u64 + 1,
            a.max(b) as u64 + 1,
            br[0],
            br[1],
            br[2],
            f[0],
            f[1],
            f[2],
            c.fnorm,
            c.overlap,
            u8::from(c.sliding),
            xi[0],
            xi[1],
            xi[2]
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::init::{random_gas, GasSpec};
    use crate::material::Material;

    #[test]
    fn lammps_files_carry_every_particle_and_the_box_exactly() {
        let s = random_gas(
            &Material::default(),
            &GasSpec {
                n: 40,
                phi: 0.3,
                seed: 5,
                v0: 0.01,
            },
        )
        .unwrap();
        let data = export(&s, &[], Format::LammpsData, 2.2);
        let atoms: Vec<&str> = data
            .split("Atoms # sphere\n\n")
            .nth(1)
            .unwrap()
            .lines()
            .take_while(|l| !l.is_empty())
            .collect();
        assert_eq!(atoms.len(), 40);
        assert!(data.contains("40 atoms\n1 atom types\n"));
        // Every number reads back to the same f64: diameter and x of the first atom.
        let w: Vec<f64> = atoms[0].split(' ').map(|x| x.parse().unwrap()).collect();
        assert_eq!(
            (w[0] as u32 - 1, w[2], w[4]),
            (s.id[0], 2.0 * s.pos[0][3], s.pos[0][0])
        );
        let m = w[3] * 4.0 / 3.0 * std::f64::consts::PI * s.pos[0][3].powi(3);
        assert!((m / s.mass[0] - 1.0).abs() < 1e-15);
        assert!(data.contains(&format!("0 {:e} xlo xhi", s.pbox.l[0])));
        let dump = export(&s, &[], Format::LammpsDump, 2.2);
        assert!(dump.starts_with("ITEM: TIME\n"));
        assert_eq!(dump.lines().count(), 11 + 40);
        let vtu = export(&s, &[], Format::Vtu, 2.2);
        assert!(vtu.contains("Name=\"TimeValue\"") && vtu.contains("Name=\"box\""));
        assert!("lammps-dump".parse::<Format>().is_ok());
        assert!("lammps"
            .parse::<Format>()
            .unwrap_err()
            .contains("lammps-data"));
    }
}

/// The LAMMPS input lines that give `m`'s contact law, background damping and time step
/// (`pair_style granular` with `hooke k γ … damping velocity`: LAMMPS's F = k·δ + γ·v_n, or
/// `hertz/material E η ν … damping viscoelastic`; `fix viscous γ_b`), for a state exported
/// as a data file in SI units.
pub fn lammps_input_lines(m: &crate::material::Material) -> String {
    // The tangential dashpot is LAMMPS's xgammat times the normal one's prefactor.
    let tangential = match (m.friction, m.tangential_stiffness()) {
        (Some(f), Some(kt)) => format!(
            "tangential linear_history {:e} {:e} {:e}",
            kt, f.damping_t_over_n, f.mu
        ),
        _ => "tangential linear_nohistory 0 0".to_string(),
    };
    let normal = match m.normal.hertz() {
        None => format!("hooke {:e} {:e}", m.k, m.gamma),
        Some(h) => format!(
            "hertz/material {:e} {:e} {:e}",
            h.youngs, h.damping, h.poisson
        ),
    };
    let damping = if m.normal.is_hooke() {
        "velocity"
    } else {
        "viscoelastic"
    };
    format!(
        "units si\natom_style sphere\nboundary p p p\ncomm_modify vel yes\n\
         pair_style granular\n\
         pair_coeff * * {normal} {tangential} damping {damping}\n\
         fix 1 all nve/sphere\nfix 2 all viscous {:e}\ntimestep {:e}\n",
        m.gamma_b,
        m.dt()
    )
}
