//! Packings from other tools' files: a LAMMPS data file (`atom_style sphere`, as
//! `write_data` writes it) or an extended XYZ file (OVITO, ASE), read into the particles of
//! an orthogonal periodic box.
//!
//! What is read: the box (LAMMPS: `xlo xhi` … lines, a tilted box refused; XYZ: a diagonal
//! `Lattice`), and per particle its id, centre, radius and velocity (optional: zero where
//! the file has none). Positions are shifted to a box at the origin and wrapped into it.
//! LAMMPS's per-atom density is returned too (the caller holds it against its material);
//! XYZ has none. Every refusal names the line and what is wrong with it.
//!
//! [`Start`] is a stage's reference to such a file: [`resolve`] completes it when the plan is
//! made (absolute path, content hash, φ), [`load`] turns it into the engine's first state.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::dem::pbox::PeriodicBox;
use crate::dem::{state_from_particles, State};
use crate::material::Material;

/// An orthogonal periodic box of particles, as a file describes it.
#[derive(Clone, Debug, PartialEq)]
pub struct Particles {
    /// Edge lengths (the box spans [0, l) on each axis).
    pub l: [f64; 3],
    /// The file's particle ids (LAMMPS counts from 1), ascending: the particles are in id
    /// order, not file order (LAMMPS writes atoms in its processors' order, so two data files
    /// of one state give one packing).
    pub id: Vec<u64>,
    /// Centre and radius.
    pub pos: Vec<[f64; 4]>,
    pub vel: Vec<[f64; 3]>,
    /// Angular velocities [rad/s] (LAMMPS's wx wy wz; zero where the file has none).
    pub omega: Vec<[f64; 3]>,
    /// Why the file does not give every particle its spin (None: it does, or it gives no
    /// velocities at all, a packing at rest). A frictional material refuses such a file.
    pub spins_missing: Option<String>,
    /// LAMMPS's per-atom density (mass / volume); empty for XYZ.
    pub density: Vec<f64>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    LammpsData,
    Xyz,
}

impl std::str::FromStr for Format {
    type Err = String;
    fn from_str(s: &str) -> Result<Format, String> {
        match s {
            "lammps-data" => Ok(Format::LammpsData),
            "xyz" => Ok(Format::Xyz),
            _ => Err(format!(
                "unknown start file format '{s}': choose lammps-data or xyz"
            )),
        }
    }
}

pub fn read(text: &str, format: Format) -> Result<Particles, String> {
    let mut p = match format {
        Format::LammpsData => lammps_data(text)?,
        Format::Xyz => xyz(text)?,
    };
    finish(&mut p)?;
    Ok(p)
}

/// A token of a file as an error quotes it: at most 24 characters, control characters and
/// everything outside printable ASCII escaped (a hostile file's bytes never reach a terminal).
pub(crate) fn escaped(tok: &str) -> String {
    let mut out: String = tok
        .chars()
        .take(24)
        .flat_map(|c| {
            if c.is_ascii_graphic() || c == ' ' {
                vec![c]
            } else {
                c.escape_default().collect()
            }
        })
        .collect();
    if tok.chars().count() > 24 {
        out.push('…');
    }
    out
}

fn num(tok: &str, line: usize, what: &str) -> Result<f64, String> {
    tok.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| {
            format!(
                "line {line}: {what} '{}' is not a finite number",
                escaped(tok)
            )
        })
}

fn nums(toks: &[&str], line: usize, what: &str) -> Result<Vec<f64>, String> {
    toks.iter().map(|t| num(t, line, what)).collect()
}

fn int(tok: &str, line: usize, what: &str) -> Result<u64, String> {
    tok.parse::<u64>().map_err(|_| {
        format!(
            "line {line}: {what} '{}' is not a non-negative integer",
            escaped(tok)
        )
    })
}

/// Shifted to the origin is done by the readers; here: ids unique, radii positive, every
/// particle wrapped into the box, the particles in id order.
fn finish(p: &mut Particles) -> Result<(), String> {
    if p.pos.is_empty() {
        return Err("the file has no particles".into());
    }
    if let Some(a) = (0..3).find(|&a| p.l[a] <= 0.0 || p.l[a].is_nan()) {
        return Err(format!(
            "the box edge along {} is {} (it must be positive)",
            ["x", "y", "z"][a],
            p.l[a]
        ));
    }
    let mut seen = std::collections::BTreeSet::new();
    for (k, &i) in p.id.iter().enumerate() {
        if !seen.insert(i) {
            return Err(format!("particle id {i} appears twice"));
        }
        let r = p.pos[k][3];
        if r <= 0.0 || r.is_nan() {
            return Err(format!("particle {i} has radius {r} (it must be positive)"));
        }
        for a in 0..3 {
            let x = p.pos[k][a].rem_euclid(p.l[a]);
            // rem_euclid can round up to the edge itself.
            p.pos[k][a] = if x >= p.l[a] { 0.0 } else { x };
        }
    }
    let mut order: Vec<usize> = (0..p.id.len()).collect();
    order.sort_by_key(|&k| p.id[k]);
    p.id = order.iter().map(|&k| p.id[k]).collect();
    p.pos = order.iter().map(|&k| p.pos[k]).collect();
    p.vel = order.iter().map(|&k| p.vel[k]).collect();
    p.omega = order.iter().map(|&k| p.omega[k]).collect();
    if !p.density.is_empty() {
        p.density = order.iter().map(|&k| p.density[k]).collect();
    }
    Ok(())
}

/// The LAMMPS data file: header keywords, then `Atoms` (sphere: id type diameter density x
/// y z [ix iy iz]) and optionally `Velocities` (id vx vy vz [wx wy wz]).
fn lammps_data(text: &str) -> Result<Particles, String> {
    let mut n: Option<usize> = None;
    let mut lo = [f64::NAN; 3];
    let mut hi = [f64::NAN; 3];
    let mut section = String::new();
    let mut atoms: BTreeMap<u64, ([f64; 4], f64)> = BTreeMap::new();
    let mut vel: BTreeMap<u64, [f64; 3]> = BTreeMap::new();
    let mut spin: BTreeMap<u64, [f64; 3]> = BTreeMap::new();
    let mut no_spin: Option<String> = None;
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        if k == 0 {
            continue; // the title line
        }
        let body = raw.split('#').next().unwrap_or("").trim();
        if body.is_empty() {
            continue;
        }
        let toks: Vec<&str> = body.split_whitespace().collect();
        let first = toks[0];
        if first
            .chars()
            .next()
            .is_some_and(|c| c.is_ascii_alphabetic())
        {
            // A section header (`Atoms # sphere`): the style comment, if any, must be sphere.
            section = first.to_string();
            if section == "Atoms" {
                if let Some(style) = raw.split('#').nth(1).map(str::trim) {
                    if !style.is_empty() && style != "sphere" {
                        return Err(format!(
                            "line {line}: Atoms section of atom_style '{}'; memjam reads atom_style sphere",
                            escaped(style)
                        ));
                    }
                }
            }
            continue;
        }
        match section.as_str() {
            "" => match toks.as_slice() {
                [v, "atoms"] => n = Some(int(v, line, "the atom count")? as usize),
                [a, b, lo_kw, hi_kw] if lo_kw.ends_with("lo") && hi_kw.ends_with("hi") => {
                    let axis = match *lo_kw {
                        "xlo" => 0,
                        "ylo" => 1,
                        "zlo" => 2,
                        _ => {
                            return Err(format!(
                                "line {line}: unknown box line '{}'",
                                escaped(body)
                            ))
                        }
                    };
                    lo[axis] = num(a, line, "a box bound")?;
                    hi[axis] = num(b, line, "a box bound")?;
                }
                [_, _, _, "xy", "xz", "yz"] => {
                    return Err(format!(
                        "line {line}: a triclinic (tilted) box; memjam's box is orthogonal"
                    ))
                }
                _ => {} // atom types, bonds, … : nothing a sphere packing needs
            },
            "Atoms" => {
                if toks.len() != 7 && toks.len() != 10 {
                    return Err(format!(
                        "line {line}: an atom_style sphere line has 7 fields (id type diameter density x y z) or 10 (with image flags); this one has {}",
                        toks.len()
                    ));
                }
                let id = int(toks[0], line, "the atom id")?;
                let d = num(toks[2], line, "the diameter")?;
                let rho = num(toks[3], line, "the density")?;
                let x = nums(&toks[4..7], line, "a coordinate")?;
                if atoms
                    .insert(id, ([x[0], x[1], x[2], d / 2.0], rho))
                    .is_some()
                {
                    return Err(format!("line {line}: atom id {id} appears twice"));
                }
            }
            "Velocities" => {
                if toks.len() != 4 && toks.len() != 7 {
                    return Err(format!(
                        "line {line}: a Velocities line of atom_style sphere has 7 fields (id vx vy vz wx wy wz); this one has {}",
                        toks.len()
                    ));
                }
                let id = int(toks[0], line, "the atom id")?;
                let v = nums(&toks[1..4], line, "a velocity")?;
                vel.insert(id, [v[0], v[1], v[2]]);
                if toks.len() == 7 {
                    let w = nums(&toks[4..7], line, "an angular velocity")?;
                    spin.insert(id, [w[0], w[1], w[2]]);
                } else if no_spin.is_none() {
                    no_spin = Some(format!(
                        "line {line}: a Velocities line without wx wy wz (angular velocities)"
                    ));
                }
            }
            _ => {} // Masses, Bonds, …
        }
    }
    let n = n.ok_or("no 'N atoms' line in the header")?;
    if atoms.len() != n {
        return Err(format!(
            "the header says {n} atoms, the Atoms section has {}",
            atoms.len()
        ));
    }
    if let Some(id) = vel.keys().find(|i| !atoms.contains_key(i)) {
        return Err(format!("Velocities names atom {id}, which is not in Atoms"));
    }
    if let Some(a) = (0..3).find(|&a| !lo[a].is_finite()) {
        return Err(format!(
            "no '{0}lo {0}hi' line in the header",
            ["x", "y", "z"][a]
        ));
    }
    // Velocities for some atoms only leave the others at rest, spins included.
    if no_spin.is_none() && !vel.is_empty() && spin.len() != vel.len() {
        no_spin = Some("some Velocities lines lack wx wy wz".into());
    }
    let mut p = Particles {
        l: std::array::from_fn(|a| hi[a] - lo[a]),
        id: Vec::new(),
        pos: Vec::new(),
        vel: Vec::new(),
        omega: Vec::new(),
        spins_missing: no_spin,
        density: Vec::new(),
    };
    // The map's order is the ids' (finish keeps it).
    for (&id, &(x, rho)) in &atoms {
        p.id.push(id);
        p.pos.push([x[0] - lo[0], x[1] - lo[1], x[2] - lo[2], x[3]]);
        p.vel.push(vel.get(&id).copied().unwrap_or([0.0; 3]));
        p.omega.push(spin.get(&id).copied().unwrap_or([0.0; 3]));
        p.density.push(rho);
    }
    Ok(p)
}

/// `key=value` pairs of an extended XYZ comment line (values may be double-quoted).
fn pairs(line: &str) -> Result<BTreeMap<String, String>, String> {
    let mut out = BTreeMap::new();
    let mut rest = line.trim();
    while !rest.is_empty() {
        let eq = rest
            .find('=')
            .ok_or_else(|| format!("line 2: '{}' is not key=value", escaped(rest)))?;
        let key = rest[..eq].trim().to_string();
        let after = &rest[eq + 1..];
        let (value, tail) = if let Some(q) = after.strip_prefix('"') {
            let end = q
                .find('"')
                .ok_or_else(|| format!("line 2: the value of {key} has no closing quote"))?;
            (&q[..end], &q[end + 1..])
        } else {
            let end = after.find(char::is_whitespace).unwrap_or(after.len());
            (&after[..end], &after[end..])
        };
        out.insert(key.to_ascii_lowercase(), value.to_string());
        rest = tail.trim_start();
    }
    Ok(out)
}

/// Extended XYZ: the count, a comment with `Lattice` and `Properties`, one line per
/// particle. Needs `pos` and `radius`; reads `id` and `velo` where present.
fn xyz(text: &str) -> Result<Particles, String> {
    let mut lines = text.lines();
    let n = lines.next().ok_or("the file is empty")?.trim();
    let n = int(n, 1, "the particle count")? as usize;
    let meta = pairs(lines.next().ok_or("line 2 (the comment) is missing")?)?;
    let lattice = meta
        .get("lattice")
        .ok_or("line 2: no Lattice=\"…\" (the periodic box)")?;
    let m = nums(
        &lattice.split_whitespace().collect::<Vec<_>>(),
        2,
        "a Lattice entry",
    )?;
    if m.len() != 9 {
        return Err(format!("line 2: Lattice has {} numbers, not 9", m.len()));
    }
    if [1, 2, 3, 5, 6, 7].iter().any(|&i| m[i] != 0.0) {
        return Err("line 2: a Lattice that is not diagonal; memjam's box is orthogonal".into());
    }
    let props = meta
        .get("properties")
        .ok_or("line 2: no Properties=… (which columns hold what)")?;
    let spec: Vec<&str> = props.split(':').collect();
    if spec.len() % 3 != 0 {
        return Err(format!(
            "line 2: Properties '{}' is not name:type:count triples",
            escaped(props)
        ));
    }
    // Column of each property and its width.
    let mut cols: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    let mut at = 0;
    for t in spec.chunks(3) {
        let count = int(t[2], 2, "a Properties count")?;
        // A property is at least one column; more than 64 is no particle property (and a
        // huge count would wrap the column sum).
        if !(1..=64).contains(&count) {
            return Err(format!(
                "line 2: property {} has {count} columns (a property has 1 to 64)",
                escaped(t[0])
            ));
        }
        cols.insert(t[0].to_ascii_lowercase(), (at, count as usize));
        at += count as usize;
    }
    let width = at;
    let need = |name: &str, count: usize| -> Result<usize, String> {
        match cols.get(name) {
            Some(&(c, k)) if k == count => Ok(c),
            Some(&(_, k)) => Err(format!(
                "line 2: property {name} has {k} columns, expected {count}"
            )),
            None => Err(format!("line 2: Properties has no {name}")),
        }
    };
    let pos = need("pos", 3)?;
    let radius = need("radius", 1)?;
    let id = match cols.get("id") {
        Some(_) => Some(need("id", 1)?),
        None => None,
    };
    let velo = match cols.get("velo") {
        Some(_) => Some(need("velo", 3)?),
        None => None,
    };
    let mut p = Particles {
        l: [m[0], m[4], m[8]],
        id: Vec::new(),
        pos: Vec::new(),
        vel: Vec::new(),
        omega: Vec::new(),
        spins_missing: velo.map(|_| "extended XYZ carries no angular velocities".to_string()),
        density: Vec::new(),
    };
    for k in 0..n {
        let line = k + 3;
        let raw = lines
            .next()
            .ok_or_else(|| format!("the header says {n} particles, the file ends after {k}"))?;
        let toks: Vec<&str> = raw.split_whitespace().collect();
        if toks.len() != width {
            return Err(format!(
                "line {line}: {} columns, Properties describes {width}",
                toks.len()
            ));
        }
        let f = |c: usize, what: &str| num(toks[c], line, what);
        p.id.push(match id {
            Some(c) => int(toks[c], line, "the id")?,
            None => k as u64,
        });
        p.pos.push([
            f(pos, "a coordinate")?,
            f(pos + 1, "a coordinate")?,
            f(pos + 2, "a coordinate")?,
            f(radius, "the radius")?,
        ]);
        p.vel.push(match velo {
            Some(c) => [
                f(c, "a velocity")?,
                f(c + 1, "a velocity")?,
                f(c + 2, "a velocity")?,
            ],
            None => [0.0; 3],
        });
        p.omega.push([0.0; 3]);
    }
    if lines.any(|l| !l.trim().is_empty()) {
        return Err(format!(
            "the header says {n} particles, the file has more lines"
        ));
    }
    Ok(p)
}

/// A start file's bytes: a regular file only (a FIFO or a device would block or never end),
/// and no larger than `n` particles can take (a line per particle of at most 1 KiB, and 64 KiB
/// of header), so a huge or sparse file is refused before it is read.
fn read_bounded(path: &Path, n: usize) -> Result<Vec<u8>, String> {
    use std::io::Read;
    let not_regular = "not a regular file (a FIFO, a device or a folder cannot be a packing)";
    // Judged before it is opened (opening a FIFO waits for a writer) and again by the open
    // handle, so a file swapped for a device after the first look is still refused.
    if !std::fs::metadata(path)
        .map_err(|e| e.to_string())?
        .is_file()
    {
        return Err(not_regular.into());
    }
    let f = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let meta = f.metadata().map_err(|e| e.to_string())?;
    if !meta.is_file() {
        return Err(not_regular.into());
    }
    let bound = (n as u64).saturating_add(64).saturating_mul(1024);
    if meta.len() > bound {
        return Err(format!(
            "{} bytes, more than {n} particles can take ({bound} bytes at most)",
            meta.len()
        ));
    }
    let mut bytes = Vec::new();
    f.take(bound + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| e.to_string())?;
    if bytes.len() as u64 > bound {
        return Err(format!("grew beyond {bound} bytes while it was read"));
    }
    Ok(bytes)
}

/// A study's first packing from another tool's file: a stage's `start = { file, format }`.
/// The key holds the file's content hash (filled in when the plan is made, checked when the
/// stage runs), so an edited file reruns the study from it and an unchanged one is cached.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Start {
    /// The file; a pipeline names it relative to its own folder, the plan makes it absolute.
    pub file: String,
    /// `lammps-data` (atom_style sphere) or `xyz` (extended XYZ).
    pub format: String,
    /// blake3 of the file's bytes. Given in a pipeline, it pins the file: planning refuses
    /// any other content.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub blake3: Option<String>,
    /// The file's volume fraction (measured when planned: the cost estimate starts there).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phi: Option<f64>,
}

/// Completes a planned `start`: the file made absolute (a relative name is relative to the
/// pipeline's folder `dir`), its blake3 and its φ. A file that cannot start a stage of `n`
/// particles of `material` (unreadable, malformed, another N, particles the material does
/// not describe) is refused now, when the plan is made, not when the stage runs.
pub fn resolve(st: &mut Start, dir: &Path, n: usize, material: &Material) -> Result<(), String> {
    let path = dir.join(&st.file);
    let path = path
        .canonicalize()
        .map_err(|e| format!("start file {}: {e}", path.display()))?;
    st.file = path
        .to_str()
        .ok_or_else(|| format!("start file {}: the path is not UTF-8", path.display()))?
        .to_string();
    let (state, hash) = load(st, n, material, 0)?;
    // What the stage would refuse when it starts (a box too short for the interaction range,
    // overlaps beyond the smaller radius, particles at one centre), refused now with the
    // engine's own message.
    let name = path.display();
    let phi = state.volume_fraction();
    // A box of ±1e308 (or any box so large that its cell grid would not fit in memory).
    if !(phi.is_finite() && phi >= 1e-3) {
        return Err(format!(
            "start file {name}: the box {:?} m gives φ = {phi:e}: a packing for this study is \
             denser than 10⁻³ (its cell grid would not fit in memory)",
            state.pbox.l
        ));
    }
    let dt = material.dt();
    if let Some(k) = (0..state.len()).find(|&k| {
        let v = state.vel[k];
        !((v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt() * dt <= material.r_min())
    }) {
        return Err(format!(
            "start file {name}: particle {} has velocity {:?} m/s, which moves it more than \
             the smallest radius ({:e} m) in one step of dt = {dt:e} s: the run would blow up \
             at its first step",
            state.id[k],
            state.vel[k],
            material.r_min()
        ));
    }
    crate::dem::Engine::new(state.clone(), crate::dem::EngineConfig::default())
        .map_err(|e| format!("start file {name} cannot start the stage: {e}"))?;
    st.blake3 = Some(hash);
    let phi = state.volume_fraction();
    if let Some(given) = st.phi {
        if given != phi {
            return Err(format!(
                "start.phi = {given}, but the file's volume fraction is {phi} (memjam measures \
                 it: leave start.phi out)"
            ));
        }
    }
    st.phi = Some(phi);
    Ok(())
}

/// The state a `start` file describes (its particles in id order, their velocities, the
/// engine's RNG seeded with `seed`) and the file's blake3, which must be the planned or
/// pinned one.
pub fn load(
    st: &Start,
    n: usize,
    material: &Material,
    seed: u64,
) -> Result<(State, String), String> {
    let path = PathBuf::from(&st.file);
    let name = path.display();
    let bytes = read_bounded(&path, n).map_err(|e| format!("start file {name}: {e}"))?;
    let hash = blake3::hash(&bytes).to_hex().to_string();
    if let Some(want) = &st.blake3 {
        if *want != hash {
            return Err(format!(
                "start file {name} has blake3 {hash}, not the {want} it was planned (or \
                 pinned) with: the file changed; plan again to start from its new content"
            ));
        }
    }
    let format: Format = st.format.parse()?;
    let text =
        std::str::from_utf8(&bytes).map_err(|e| format!("start file {name}: not text ({e})"))?;
    let q = read(text, format).map_err(|e| format!("start file {name}: {e}"))?;
    if q.pos.len() != n {
        return Err(format!(
            "start file {name} has {} particles, the stage's n is {n}: set n = {}",
            q.pos.len(),
            q.pos.len()
        ));
    }
    let m = material;
    // The time step is chosen for the material's smallest particle, and pressures are in
    // units of its ⟨r⟩: the file's particles must be the material's.
    let (lo, hi) = (m.r_min() * (1.0 - 1e-9), m.r_max() * (1.0 + 1e-9));
    if let Some(k) = q.pos.iter().position(|x| x[3] < lo || x[3] > hi) {
        return Err(format!(
            "start file {name}: particle {} has radius {:e}, outside the material's [{:e}, \
             {:e}] (r_mean = {:e}, w = {}); set material.r_mean and material.w to describe \
             the file's particles",
            q.id[k],
            q.pos[k][3],
            m.r_min(),
            m.r_max(),
            m.r_mean,
            m.w
        ));
    }
    if let Some(k) = q
        .density
        .iter()
        .position(|d| (d / m.rho - 1.0).abs() > 1e-6)
    {
        return Err(format!(
            "start file {name}: atom {} has density {}, the material's rho is {}: set \
             material.rho to the file's",
            q.id[k], q.density[k], m.rho
        ));
    }
    if let (Some(f), Some(why)) = (&m.friction, &q.spins_missing) {
        return Err(format!(
            "start file {name}: a frictional material (mu = {}) needs every particle's angular              velocity, and this file has none ({why}); write it with LAMMPS's atom_style sphere              (write_data gives Velocities as id vx vy vz wx wy wz), or give no velocities for a              packing at rest",
            f.mu
        ));
    }
    let mut s = state_from_particles(m.clone(), PeriodicBox { l: q.l }, q.pos, q.vel, seed);
    if m.friction.is_some() {
        // In the state's storage order (state_from_particles keeps the file's id order).
        s.omega = q.omega;
    }
    Ok((s, hash))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::pbox::PeriodicBox;
    use crate::dem::state_from_particles;
    use crate::formats::export::{export, Format as Out};
    use crate::material::Material;

    fn state() -> crate::dem::State {
        let m = Material::default();
        let r = m.r_mean;
        let pos = vec![
            [1.0 * r, 1.5 * r, 2.0 * r, 0.9 * r],
            [3.5 * r, 1.0 * r, 0.5 * r, 1.1 * r],
            [2.0 * r, 3.7 * r, 3.9 * r, 1.0 * r],
        ];
        let vel = vec![[0.1, -0.2, 0.3], [0.0, 0.0, 0.0], [-1e-3, 2e-3, 5e-4]];
        state_from_particles(
            m,
            PeriodicBox {
                l: [4.0 * r, 4.2 * r, 4.4 * r],
            },
            pos,
            vel,
            7,
        )
    }

    #[test]
    fn our_exports_read_back_exactly() {
        let s = state();
        for (out, fmt) in [
            (Out::LammpsData, Format::LammpsData),
            (Out::Xyz, Format::Xyz),
        ] {
            let p = read(&export(&s, &[], out, 2.2), fmt).unwrap();
            assert_eq!(p.l, s.pbox.l, "{fmt:?}");
            assert_eq!(p.pos, s.pos, "{fmt:?}");
            assert_eq!(p.vel, s.vel, "{fmt:?}");
            let first = if fmt == Format::LammpsData { 1 } else { 0 };
            assert_eq!(p.id, [first, first + 1, first + 2]);
        }
        let p = read(&export(&s, &[], Out::LammpsData, 2.2), Format::LammpsData).unwrap();
        for (k, rho) in p.density.iter().enumerate() {
            let r = s.pos[k][3];
            let expected = s.mass[k] / (4.0 / 3.0 * std::f64::consts::PI * r * r * r);
            assert!((rho / expected - 1.0).abs() < 1e-15);
        }
    }

    #[test]
    fn a_box_off_the_origin_is_shifted_and_positions_wrapped() {
        let text = "title\n\n2 atoms\n1 atom types\n-1 1 xlo xhi\n-1 1 ylo yhi\n0 2 zlo zhi\n\nAtoms # sphere\n\n1 1 0.2 1000 -0.5 0.5 1.0\n2 1 0.2 1000 1.5 -0.5 2.5 0 0 0\n";
        let p = read(text, Format::LammpsData).unwrap();
        assert_eq!(p.l, [2.0, 2.0, 2.0]);
        assert_eq!(p.pos[0], [0.5, 1.5, 1.0, 0.1]);
        // 1.5 − (−1) = 2.5 → 0.5; −0.5 + 1 = 0.5; 2.5 → 0.5.
        assert_eq!(p.pos[1], [0.5, 0.5, 0.5, 0.1]);
        assert_eq!(p.vel, [[0.0; 3]; 2], "no Velocities section: at rest");
    }

    #[test]
    fn particles_come_in_id_order_whatever_the_file_order() {
        let text = "t\n\n3 atoms\n0 4 xlo xhi\n0 4 ylo yhi\n0 4 zlo zhi\n\nAtoms # sphere\n\n3 1 0.2 1000 3 3 3\n1 1 0.4 1000 1 1 1\n2 1 0.6 1000 2 2 2\n\nVelocities\n\n2 0 0.2 0\n3 0 0.3 0\n1 0 0.1 0\n";
        let p = read(text, Format::LammpsData).unwrap();
        assert_eq!(p.id, [1, 2, 3]);
        assert_eq!(
            p.pos.iter().map(|x| x[0]).collect::<Vec<_>>(),
            [1.0, 2.0, 3.0]
        );
        assert_eq!(
            p.pos.iter().map(|x| x[3]).collect::<Vec<_>>(),
            [0.2, 0.3, 0.1]
        );
        assert_eq!(
            p.vel.iter().map(|v| v[1]).collect::<Vec<_>>(),
            [0.1, 0.2, 0.3]
        );
        assert_eq!(p.density, [1000.0; 3]);
    }

    #[test]
    fn bad_files_are_refused_with_the_line_and_the_reason() {
        let head = "t\n\n1 atoms\n0 1 xlo xhi\n0 1 ylo yhi\n0 1 zlo zhi\n\n";
        let cases = [
            (
                format!("{head}Atoms # atomic\n\n1 1 0.5 0.5 0.5\n"),
                "atom_style 'atomic'",
            ),
            (
                format!("{head}Atoms # sphere\n\n1 1 0.1 1 0.5 0.5\n"),
                "has 6",
            ),
            (
                format!("{head}Atoms # sphere\n\n1 1 0.1 1 0.5 x 0.5\n"),
                "line 10: a coordinate 'x'",
            ),
            (
                format!("{head}Atoms # sphere\n\n1 1 0 1 0.5 0.5 0.5\n"),
                "radius 0",
            ),
            (
                format!("{head}Atoms # sphere\n\n"),
                "the header says 1 atoms, the Atoms section has 0",
            ),
            (
                head.replace("1 atoms", "0 atoms"),
                "the file has no particles",
            ),
            (
                "t\n\n1 atoms\n0 1 xlo xhi\n0 1 ylo yhi\n0 1 zlo zhi\n0.1 0 0 xy xz yz\n".into(),
                "triclinic",
            ),
            (
                "t\n\n1 atoms\n0 1 xlo xhi\n\nAtoms\n\n1 1 0.1 1 0.5 0.5 0.5\n".into(),
                "no 'ylo yhi' line",
            ),
        ];
        for (text, why) in cases {
            let e = read(&text, Format::LammpsData).unwrap_err();
            assert!(e.contains(why), "{why}: {e}");
        }
        let xyz = [
            ("1\nProperties=pos:R:3:radius:R:1\n0 0 0 1\n", "no Lattice"),
            (
                "1\nLattice=\"1 0 0 0 1 0 0.5 0 1\" Properties=pos:R:3:radius:R:1\n0 0 0 1\n",
                "not diagonal",
            ),
            (
                "1\nLattice=\"1 0 0 0 1 0 0 0 1\" Properties=pos:R:3\n0 0 0\n",
                "no radius",
            ),
            (
                "2\nLattice=\"1 0 0 0 1 0 0 0 1\" Properties=pos:R:3:radius:R:1\n0 0 0 0.1\n",
                "ends after 1",
            ),
            (
                "1\nLattice=\"1 0 0 0 1 0 0 0 1\" Properties=pos:R:3:radius:R:1\n0 0 0.1\n",
                "line 3: 3 columns",
            ),
        ];
        for (text, why) in xyz {
            let e = read(text, Format::Xyz).unwrap_err();
            assert!(e.contains(why), "{why}: {e}");
        }
    }

    #[test]
    fn a_frictional_material_takes_the_spins_and_refuses_a_file_without_them() {
        use crate::material::Friction;
        let m = Material {
            friction: Some(Friction {
                mu: 0.5,
                kt_over_kn: 2.0 / 7.0,
                damping_t_over_n: 0.0,
            }),
            ..Material::default()
        };
        let r = m.r_mean;
        let (d, rho) = (2.0 * r, m.rho);
        let head = format!(
            "t\n\n2 atoms\n1 atom types\n0 {l} xlo xhi\n0 {l} ylo yhi\n0 {l} zlo zhi\n\nAtoms # sphere\n\n\
             1 1 {d} {rho} {a} {a} {a}\n2 1 {d} {rho} {b} {a} {a}\n",
            l = 10.0 * r,
            a = 2.0 * r,
            b = 6.0 * r
        );
        let dir = std::env::temp_dir().join(format!("memjam-spins-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let load_text = |name: &str, text: &str, mat: &Material| {
            let f = dir.join(name);
            std::fs::write(&f, text).unwrap();
            let st = Start {
                file: f.to_str().unwrap().into(),
                format: "lammps-data".into(),
                blake3: None,
                phi: None,
            };
            load(&st, 2, mat, 0).map(|(s, _)| s)
        };
        let with = format!("{head}\nVelocities\n\n1 0 0 0 1 2 3\n2 0 0 0 -1 0 0.5\n");
        let s = load_text("with.data", &with, &m).unwrap();
        assert_eq!(s.omega, [[1.0, 2.0, 3.0], [-1.0, 0.0, 0.5]]);
        // At rest: no Velocities at all is a packing whose spins are zero.
        let s = load_text("rest.data", &head, &m).unwrap();
        assert!(s.omega.iter().all(|w| *w == [0.0; 3]));
        let without = format!("{head}\nVelocities\n\n1 0.1 0 0\n2 0 0 0\n");
        let e = load_text("without.data", &without, &m).unwrap_err();
        assert!(
            e.contains("frictional material (mu = 0.5)") && e.contains("without wx wy wz"),
            "{e}"
        );
        // A frictionless material reads the same file (its spins are not state).
        assert!(load_text("without.data", &without, &Material::default()).is_ok());
        std::fs::remove_dir_all(&dir).ok();
    }
}
