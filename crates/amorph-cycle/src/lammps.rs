//! LAMMPS as the reference engine: input decks that run our model with LAMMPS's DEM
//! styles, running `lmp`, and reading its dumps back.
//!
//! The model in LAMMPS: `atom_style sphere`, `dimension 2`, every mobile disk of mass 1
//! (`set type 1 mass 1.0`), `pair_style gran/hertz/history k_n NULL γ_n NULL 0 0`
//! (frictionless, so no tangential force), the outer wall as `fix wall/gran/region
//! hertz/history` on a cylinder with the same k_n and γ_n (its R_eff is amorph's
//! [`WallReff::Lammps`](amorph_contact::WallReff::Lammps)), the central disk (type 2)
//! held by `fix freeze` (infinite mass for the dashpot's m_eff), `fix nve/sphere`,
//! `fix enforce2d`, and `fix viscous γ_v` on the mobile disks when γ_v > 0.

use std::path::Path;
use std::process::Command;

use amorph_contact::ContactParams;
use amorph_dynamics::DemParams;

/// Whether the `lmp` binary (LAMMPS) can be run.
pub fn lmp_available() -> bool {
    Command::new("lmp")
        .arg("-h")
        .output()
        .is_ok_and(|o| o.status.success())
}

/// The disks and their contact law, common to every deck: `atom_style sphere` in 2D from
/// the data file `data`, unit masses, `gran/hertz/history` with k_n and the normal damping
/// of `p` (frictionless), the neighbour list, and the groups `mobile` (type 1) and
/// `central` (type 2). No wall, integrator or time step: what follows decides those.
pub fn model_head(data: &str, contact: &ContactParams, p: &DemParams) -> String {
    let limit = if p.limit_damping {
        " limit_damping"
    } else {
        ""
    };
    format!(
        "dimension 2
units lj
atom_style sphere
boundary f f p
comm_modify vel yes
newton off
read_data {data}
set type 1 mass 1.0
pair_style gran/hertz/history {kn:?} NULL {gn:?} NULL 0.0 0{limit}
pair_coeff * *
neighbor 0.3 bin
group mobile type 1
group central type 2
",
        kn = contact.kn,
        gn = p.gamma_n,
    )
}

/// The shared head of every dynamics deck: [`model_head`], the outer wall of radius
/// `r_out` (`fix wall/gran/region`, k_n × `wall_kn_factor`, the same damping), the central
/// disk frozen, `nve/sphere`, 2D, the time step of `p`, and `fix viscous` when γ_v > 0.
pub fn model_deck(data: &str, contact: &ContactParams, p: &DemParams, r_out: f64) -> String {
    let kn_wall = contact.wall_kn();
    let limit = if p.limit_damping {
        " limit_damping"
    } else {
        ""
    };
    let mut s = model_head(data, contact, p);
    s.push_str(&format!(
        "region wall cylinder z 0 0 {r_out:?} INF INF side in units box
fix w mobile wall/gran/region hertz/history {kn_wall:?} NULL {gn:?} NULL 0.0 0 region wall{limit}
fix frz central freeze
fix int all nve/sphere
fix twod all enforce2d
timestep {dt:?}
",
        gn = p.gamma_n,
        dt = p.dt,
    ));
    if p.gamma_viscous > 0.0 {
        s.push_str(&format!("fix visc mobile viscous {:?}\n", p.gamma_viscous));
    }
    s
}

/// A deck that sets the central disk's radius to `r_in` (an inflation or deflation),
/// runs `steps` steps of the damped dynamics from rest, and dumps the mobile disks'
/// positions and velocities to `traj.dump` with full precision, sorted by id.
pub fn md_deck(
    data: &str,
    contact: &ContactParams,
    p: &DemParams,
    r_out: f64,
    r_in: f64,
    steps: u64,
) -> String {
    let mut s = model_deck(data, contact, p, r_out);
    s.push_str(&format!(
        "set group central diameter {:?}
thermo_style custom step ke pe
thermo 1000
run {steps}
write_dump mobile custom traj.dump id x y vx vy modify sort id format float %.17g
",
        2.0 * r_in
    ));
    s
}

/// Run `lmp -in input` in `dir` (the input written there first), with `-log log.lammps`.
/// Returns standard output; a failed run is an error with LAMMPS's last lines.
pub fn run_lmp(dir: &Path, input_name: &str, input: &str) -> Result<String, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    std::fs::write(dir.join(input_name), input)
        .map_err(|e| format!("cannot write the LAMMPS input: {e}"))?;
    let out = Command::new("lmp")
        .current_dir(dir)
        .args(["-in", input_name, "-log", "log.lammps", "-nocite"])
        .output()
        .map_err(|e| format!("cannot run lmp (apt-get install lammps): {e}"))?;
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    if !out.status.success() {
        let tail: Vec<&str> = text.lines().rev().take(15).collect();
        return Err(format!(
            "LAMMPS failed ({}):\n{}",
            out.status,
            tail.into_iter().rev().collect::<Vec<_>>().join("\n")
        ));
    }
    Ok(text)
}

/// One atom of a `custom id x y vx vy` dump.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DumpAtom {
    /// LAMMPS atom id (amorph's disk index + 1).
    pub id: usize,
    /// Position.
    pub x: [f64; 2],
    /// Velocity.
    pub v: [f64; 2],
}

/// Parse the atoms of a `custom id x y vx vy` dump (one snapshot), in file order.
pub fn parse_dump(text: &str) -> Result<Vec<DumpAtom>, String> {
    let mut lines = text.lines();
    let mut atoms = Vec::new();
    while let Some(l) = lines.next() {
        if l.starts_with("ITEM: ATOMS") {
            let cols: Vec<&str> = l.split_whitespace().skip(2).collect();
            if cols != ["id", "x", "y", "vx", "vy"] {
                return Err(format!("unexpected dump columns {cols:?}"));
            }
            for (k, l) in lines.by_ref().enumerate() {
                if l.starts_with("ITEM:") {
                    break;
                }
                let v: Vec<f64> = l
                    .split_whitespace()
                    .map(|t| t.parse::<f64>())
                    .collect::<Result<_, _>>()
                    .map_err(|e| format!("dump atom line {}: {e}", k + 1))?;
                if v.len() != 5 {
                    return Err(format!("dump atom line {}: {} columns", k + 1, v.len()));
                }
                atoms.push(DumpAtom {
                    id: v[0] as usize,
                    x: [v[1], v[2]],
                    v: [v[3], v[4]],
                });
            }
            return Ok(atoms);
        }
    }
    Err("no ITEM: ATOMS section in the dump".into())
}
