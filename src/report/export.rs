//! A stored particle state for ParaView and OVITO (`memjam export`).
//!
//! - `vtu`: VTK XML unstructured grid of vertices, point data radius, velocity (m/s, the
//!   peculiar velocity the engine keeps), contact count and particle id; ASCII, so it diffs.
//! - `xyz`: extended XYZ (OVITO): the box as `Lattice`, columns id, x, y, z, radius,
//!   vx, vy, vz, contacts.
//! - `network`: the strong-force network (contacts with f ≥ κ⟨f⟩, κ = 2.2) as VTK polylines
//!   (`.vtp`), one segment per contact from a particle centre along the minimum-image branch
//!   vector, so segments through the periodic boundary are drawn whole; cell data the force.

use std::fmt::Write;

use crate::dem::{Contact, State};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Vtu,
    Xyz,
    Network,
}

impl std::str::FromStr for Format {
    type Err = String;
    fn from_str(s: &str) -> Result<Format, String> {
        match s {
            "vtu" => Ok(Format::Vtu),
            "xyz" => Ok(Format::Xyz),
            "network" => Ok(Format::Network),
            _ => Err(format!("unknown format '{s}': choose vtu, xyz or network")),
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
    }
    out
}
