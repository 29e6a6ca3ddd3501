//! The LAMMPS hand-off (for systems too big for one node): a directory with a LAMMPS data
//! file and an input script that run one whole cycle — relax, inflate the central disk by
//! ε, relax, deflate, relax — with the paper's damped dynamics, and the analysis of the
//! three relaxed states LAMMPS dumps, into the `results.json` and profiles of a cycle run.
//!
//! ## The deck directory (written by [`write_deck`], `amorph lammps-deck`)
//! - `start.data`: the starting configuration (amorph-io's LAMMPS data writer).
//! - `in.cycle`: the input script. Every path in it is relative to the directory, so
//!   `cd DIR && lmp -in in.cycle` and `cd DIR && mpirun -np 64 lmp -in in.cycle` run it
//!   unchanged, and the directory can be copied to a cluster as it is.
//! - `amorph-deck.json` ([`Deck`]): the contact law, dynamics, radii, ε, f_tol and the
//!   step cap, so that [`analyse_deck`] needs nothing but the directory.
//!
//! ## What LAMMPS does
//! The model of [`crate::lammps::model_deck`] (`gran/hertz/history` with γ_n, the wall as
//! `fix wall/gran/region hertz/history`, `fix freeze` on the central disk, `fix
//! nve/sphere`, `fix enforce2d`, `fix viscous` when γ_v > 0). Each of the three stages
//! (`before`, `inflated`, `final`) sets the central disk's diameter (`set type 2
//! diameter`, for `inflated` and `final`), sets the mobile disks at rest, and runs until
//! F_max < f_tol, where F_max is the largest |F| on a mobile disk of the *total* force
//! (Hertz, dashpots and `fix viscous`: what the integrator sees, LAMMPS's `fmax` measured
//! as a vector length; LAMMPS's thermo keyword `fmax` is the largest single component,
//! up to √2 smaller). The criterion is checked after every step (`fix halt 1 ... error
//! continue`), and once before the first (a `run 0`), exactly as amorph-dynamics'
//! `ForceMeasure::Total` does, so both engines stop on the same step of the same
//! trajectory. A stage that reaches the step cap first writes `not-converged` to
//! `amorph-status.txt` and LAMMPS quits with status 3; a converged stage writes
//! `converged STEPS FMAX` there and dumps `STAGE.dump` (`id type x y radius vx vy`, full
//! precision, sorted by id, the central disk included).
//!
//! The same cycle in amorph is `amorph cycle --dynamics dem --stop-on total --dt DT
//! --gamma-n G --gamma-viscous G --dem-max-steps S --f-tol F --wall-reff lammps` on the
//! same packing (docs/physics.md §2.1).

use std::path::{Path, PathBuf};

use amorph_contact::{Config, ContactParams, DVec2, WallReff, observe};
use amorph_continuum::FitOptions;
use amorph_dynamics::{DemParams, DemReport, ForceMeasure};
use amorph_packing::{DemRelax, Dynamics, PackParams, RelaxReport, Target};
use serde::{Deserialize, Serialize};

use crate::analysis::{LegRelaxation, RelaxedState, analyse_cycle};
use crate::io::{self, ConfigFile, Metadata};
use crate::lammps::model_deck;
use crate::{CycleError, CycleParams, CycleResults, stage_tag};

/// The deck's record of its parameters.
pub const DECK_FILE: &str = "amorph-deck.json";
/// The LAMMPS input script.
pub const INPUT_FILE: &str = "in.cycle";
/// The starting configuration.
pub const DATA_FILE: &str = "start.data";
/// The file the script writes one line per finished stage to.
pub const STATUS_FILE: &str = "amorph-status.txt";
/// The three relaxed states, in order; each is dumped to `NAME.dump`.
pub const STAGES: [&str; 3] = ["before", "inflated", "final"];

const DECK_KIND: &str = "amorph-lammps-deck";
const DECK_VERSION: u32 = 1;

/// Everything a deck was made with (`amorph-deck.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Deck {
    /// `amorph-lammps-deck`.
    pub kind: String,
    /// Format version of this file (1).
    pub format_version: u32,
    /// The amorph that wrote it.
    pub created_by: String,
    /// Where the starting configuration came from (as given on the command line).
    pub source: String,
    /// Mobile disks.
    pub n: usize,
    /// Central disk radius before inflation.
    pub r_in: f64,
    /// Outer wall radius.
    pub r_out: f64,
    /// Inflation ε: the inflated central disk has radius r_in (1 + ε).
    pub inflation: f64,
    /// The contact law (always with the LAMMPS wall convention, [`WallReff::Lammps`]).
    pub contact: ContactParams,
    /// Time step and damping.
    pub dem: DemParams,
    /// A stage is relaxed when the largest total force on a mobile disk is below this.
    pub f_tol: f64,
    /// Step cap of each stage.
    pub max_steps: u64,
    /// Radial bin width of the profiles (for the analysis).
    pub bin_width: f64,
    /// Options of the screened-elasticity fits (for the analysis).
    pub fit: FitOptions,
}

impl Deck {
    /// A deck of the cycle of inflation `eps` on `cfg` (positions, radii, r_in, r_out) with
    /// contact law `contact` (its wall convention is replaced by LAMMPS's) and the damped
    /// dynamics `dem`, stages relaxed to total F_max < `f_tol` within `max_steps` steps;
    /// profiles in bins of 2.2 with the default fit options.
    pub fn new(
        cfg: &Config,
        source: &str,
        eps: f64,
        contact: ContactParams,
        dem: DemParams,
        f_tol: f64,
        max_steps: u64,
    ) -> Deck {
        let defaults = CycleParams::default();
        Deck {
            kind: DECK_KIND.into(),
            format_version: DECK_VERSION,
            created_by: format!("amorph {}", env!("CARGO_PKG_VERSION")),
            source: source.into(),
            n: cfg.n(),
            r_in: cfg.r_in,
            r_out: cfg.r_out,
            inflation: eps,
            contact: ContactParams {
                wall_reff: WallReff::Lammps,
                ..contact
            },
            dem,
            f_tol,
            max_steps,
            bin_width: defaults.bin_width,
            fit: defaults.fit,
        }
    }

    /// The central disk's radius in each of the three stages.
    pub fn stage_r_in(&self) -> [f64; 3] {
        // the same arithmetic as run_cycle's one sub-step, so the radii are the same bits
        let up = self.r_in * (1.0 + self.inflation);
        [self.r_in, up, self.r_in]
    }

    /// Check the parameters (the same ranges as a cycle run's, and the wall convention).
    pub fn validate(&self) -> Result<(), CycleError> {
        let bad = |m: String| Err(CycleError::BadParameter(m));
        if self.kind != DECK_KIND || self.format_version != DECK_VERSION {
            return bad(format!(
                "{DECK_FILE} is a {:?} version {}, not an {DECK_KIND} version {DECK_VERSION}",
                self.kind, self.format_version
            ));
        }
        if !(self.inflation > 0.0 && self.inflation < 1.0) {
            return bad(format!(
                "inflation {} must be a fraction in (0, 1), e.g. 0.05 for 5 %",
                self.inflation
            ));
        }
        if !(self.f_tol > 0.0 && self.f_tol.is_finite()) {
            return bad(format!("f_tol {} must be positive", self.f_tol));
        }
        if self.max_steps == 0 {
            return bad("the step cap must be at least 1".into());
        }
        if self.contact.wall_reff != WallReff::Lammps {
            return bad(
                "a LAMMPS deck's wall has LAMMPS's effective radius (wall_reff Lammps)".into(),
            );
        }
        self.contact.validate()?;
        self.dem
            .validate()
            .map_err(|e| CycleError::BadParameter(e.to_string()))?;
        if !(self.bin_width > 0.0 && self.bin_width <= self.r_out - self.r_in) {
            return bad(format!(
                "bin width {} must be positive and at most the annulus' width {}",
                self.bin_width,
                self.r_out - self.r_in
            ));
        }
        self.fit
            .validate()
            .map_err(|e| CycleError::BadParameter(format!("fit options: {e}")))?;
        Ok(())
    }

    /// The cycle parameters these stand for (the `params` of `results.json`): the packing
    /// as far as the deck knows it (N, r_in, radii, the fixed wall radius, the contact
    /// law, f_tol), one inflation, and damped dynamics stopped on the total force.
    pub fn cycle_params(&self, radii: (f64, f64)) -> CycleParams {
        let mut pack = PackParams {
            n: self.n,
            r_in: self.r_in,
            radii,
            target: Target::ROut(self.r_out),
            contact: self.contact,
            ..PackParams::default()
        };
        pack.fire.f_tol = self.f_tol;
        CycleParams {
            pack,
            inflations: vec![self.inflation],
            substeps: 1,
            bin_width: self.bin_width,
            fit: self.fit.clone(),
            dynamics: Dynamics::Dem(DemRelax {
                params: self.dem,
                stop_on: ForceMeasure::Total,
                handoff: None,
                max_steps: self.max_steps,
            }),
            inertial: None,
            cycles: 1,
            fire: None,
        }
    }
}

/// Errors of the hand-off.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum HandoffError {
    /// A parameter, or the cycle analysis, failed.
    #[error(transparent)]
    Cycle(#[from] CycleError),
    /// Reading or writing a file failed.
    #[error(transparent)]
    Io(#[from] io::IoError),
    /// The deck directory is missing, holds no deck, or already holds one.
    #[error("{0}")]
    Directory(String),
    /// A file of the deck directory is not what the deck wrote or LAMMPS should have.
    #[error("{}: {msg}", path.display())]
    Bad {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        msg: String,
    },
    /// LAMMPS has not (or not yet, or not completely) run the deck.
    #[error("{0}")]
    NotRun(String),
    /// A stage reached its step cap before F_max < f_tol.
    #[error(
        "LAMMPS did not relax stage {stage:?}: after {steps} steps (the cap) F_max = {f_max:e} ≥ f_tol = {f_tol:e}; make a new deck with a larger --max-steps or more damping (--gamma-viscous)"
    )]
    NotConverged {
        /// The stage.
        stage: String,
        /// Steps taken.
        steps: u64,
        /// Total F_max at the end.
        f_max: f64,
        /// The tolerance.
        f_tol: f64,
    },
    /// A contact-engine error.
    #[error(transparent)]
    Contact(#[from] amorph_contact::ContactError),
}

fn bad(path: &Path, msg: impl Into<String>) -> HandoffError {
    HandoffError::Bad {
        path: path.to_path_buf(),
        msg: msg.into(),
    }
}

/// The LAMMPS input script of `deck` (reads [`DATA_FILE`], writes [`STATUS_FILE`] and
/// the dumps; all paths relative to the deck directory).
pub fn cycle_script(deck: &Deck) -> String {
    let [_, r_up, r_down] = deck.stage_r_in();
    let mut s = format!(
        "# amorph {ver}: one inflation-deflation cycle of the central disk, ε = {eps:?},
# with the damped dynamics of amorph-dynamics (dt {dt:?}, gamma_n {gn:?}, gamma_viscous {gv:?}).
# Each stage runs until the largest total force on a mobile disk is below f_tol
# (Hertz + dashpots + fix viscous, as a vector length), checked every step.
# Run in this directory:  lmp -in {INPUT_FILE}   or   mpirun -np K lmp -in {INPUT_FILE}
# then:                   amorph analyze . --out RUN
",
        ver = env!("CARGO_PKG_VERSION"),
        eps = deck.inflation,
        dt = deck.dem.dt,
        gn = deck.dem.gamma_n,
        gv = deck.dem.gamma_viscous,
    );
    s.push_str(&model_deck(DATA_FILE, &deck.contact, &deck.dem, deck.r_out));
    s.push_str(&format!(
        "variable ftol equal {ftol:?}
variable maxsteps equal {max}
variable fm atom sqrt(fx*fx+fy*fy)
compute fmax mobile reduce max v_fm
variable fmax equal c_fmax
variable conv equal c_fmax<v_ftol
thermo_style custom step ke pe c_fmax
thermo_modify norm no
thermo 10000
print \"amorph-deck started N = {n} eps = {eps:?}\" file {STATUS_FILE}
",
        ftol = deck.f_tol,
        max = deck.max_steps,
        n = deck.n,
        eps = deck.inflation,
    ));
    for (k, stage) in STAGES.iter().enumerate() {
        s.push_str(&format!("\n# ---- stage {stage} ----\n"));
        match k {
            1 => s.push_str(&format!("set type 2 diameter {:?}\n", 2.0 * r_up)),
            2 => s.push_str(&format!("set type 2 diameter {:?}\n", 2.0 * r_down)),
            _ => {}
        }
        s.push_str(&format!(
            "velocity mobile set 0.0 0.0 0.0
variable s0 equal $(step)
run 0 post no
if \"${{conv}} == 0\" then \"fix halt all halt 1 v_fmax < ${{ftol}} error continue message no\" \"run ${{maxsteps}} post no\" \"unfix halt\"
if \"${{conv}} == 0\" then \"print 'amorph-stage {stage} not-converged $(step-v_s0) $(c_fmax:%.17g)' append {STATUS_FILE}\" \"quit 3\"
print \"amorph-stage {stage} converged $(step-v_s0) $(c_fmax:%.17g)\" append {STATUS_FILE}
write_dump all custom {stage}.dump id type x y radius vx vy modify sort id format float %.17g
"
        ));
    }
    s.push_str(&format!(
        "print \"amorph-deck done\" append {STATUS_FILE}\n"
    ));
    s
}

/// Write the deck directory `dir` (created; refused if it already holds a deck): the data
/// file of `cfg`, the input script and `amorph-deck.json`.
pub fn write_deck(dir: &Path, cfg: &Config, deck: &Deck) -> Result<(), HandoffError> {
    deck.validate()?;
    if cfg.n() != deck.n || cfg.r_in != deck.r_in || cfg.r_out != deck.r_out {
        return Err(CycleError::BadParameter(
            "the configuration is not the one the deck was made for".into(),
        )
        .into());
    }
    if dir.join(DECK_FILE).exists() {
        return Err(HandoffError::Directory(format!(
            "{} already holds a LAMMPS deck; choose another directory, or delete it to start over",
            dir.display()
        )));
    }
    std::fs::create_dir_all(dir)
        .map_err(|e| HandoffError::Directory(format!("cannot create {}: {e}", dir.display())))?;
    io::write_lammps_data(&dir.join(DATA_FILE), cfg)?;
    io::write_atomic(&dir.join(INPUT_FILE), cycle_script(deck).as_bytes())?;
    let json = serde_json::to_vec_pretty(deck).map_err(|e| io::IoError::Encode(e.to_string()))?;
    io::write_atomic(&dir.join(DECK_FILE), &json)?;
    Ok(())
}

/// The record of the deck an analysis directory holds (written by [`analyse_deck`]).
const ANALYSED_DECK: &str = "lammps-deck.json";

/// An analysis goes into a new or empty directory, or replaces an analysis of the same
/// deck (the same inputs give the same files); anything else (an `amorph cycle` run, an
/// analysis of another deck, unrelated files) would be overwritten, so it is refused.
fn check_analysis_dir(out: &Path, deck: &Deck) -> Result<(), HandoffError> {
    let Ok(mut entries) = std::fs::read_dir(out) else {
        if out.exists() {
            return Err(HandoffError::Directory(format!(
                "{} is not a directory: give a new or empty directory for the analysis",
                out.display()
            )));
        }
        return Ok(());
    };
    let Some(first) = entries.next() else {
        return Ok(());
    };
    let record = out.join(ANALYSED_DECK);
    if let Ok(bytes) = std::fs::read(&record) {
        return match serde_json::from_slice::<Deck>(&bytes) {
            Ok(d) if d == *deck => Ok(()),
            _ => Err(HandoffError::Directory(format!(
                "{} holds the analysis of another deck ({}); analysing this one there would mix the two: give a new or empty directory",
                out.display(),
                record.display()
            ))),
        };
    }
    let name = first
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .unwrap_or_default();
    Err(HandoffError::Directory(format!(
        "{} is not empty (it holds {name:?}, …) and is not an analysis of this deck; `amorph analyze` writes results.json, profiles/ and configs/ there and would overwrite them: give a new or empty directory",
        out.display()
    )))
}

/// Read and check `dir/amorph-deck.json`.
pub fn read_deck(dir: &Path) -> Result<Deck, HandoffError> {
    let path = dir.join(DECK_FILE);
    let bytes = std::fs::read(&path).map_err(|e| {
        HandoffError::Directory(format!(
            "{} is not a LAMMPS deck directory: cannot read {} ({e}); make one with `amorph lammps-deck`",
            dir.display(),
            path.display()
        ))
    })?;
    let deck: Deck = serde_json::from_slice(&bytes)
        .map_err(|e| bad(&path, format!("not an amorph deck record: {e}")))?;
    deck.validate().map_err(|e| bad(&path, e.to_string()))?;
    Ok(deck)
}

/// How LAMMPS finished one stage (a line of `amorph-status.txt`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StageStatus {
    /// Whether F_max < f_tol was reached.
    pub converged: bool,
    /// Steps of the stage's relaxation.
    pub steps: u64,
    /// The largest total force on a mobile disk at the end.
    pub f_max_total: f64,
}

/// The status of each of the three stages that LAMMPS finished, from `amorph-status.txt`
/// (`None` for a stage it did not reach).
pub fn read_status(dir: &Path) -> Result<[Option<StageStatus>; 3], HandoffError> {
    let path = dir.join(STATUS_FILE);
    let text = std::fs::read_to_string(&path).map_err(|_| {
        HandoffError::NotRun(format!(
            "LAMMPS has not run the deck in {}: there is no {STATUS_FILE} (run `lmp -in {INPUT_FILE}` there)",
            dir.display()
        ))
    })?;
    let mut out = [None; 3];
    for (ln, line) in text.lines().enumerate() {
        let t: Vec<&str> = line.split_whitespace().collect();
        if t.first() != Some(&"amorph-stage") {
            continue;
        }
        let err = |m: &str| bad(&path, format!("line {}: {m}: {line:?}", ln + 1));
        if t.len() != 5 {
            return Err(err("a stage line has 5 fields"));
        }
        let k = STAGES
            .iter()
            .position(|s| *s == t[1])
            .ok_or_else(|| err("unknown stage"))?;
        let converged = match t[2] {
            "converged" => true,
            "not-converged" => false,
            _ => return Err(err("neither converged nor not-converged")),
        };
        let steps = t[3]
            .parse::<f64>()
            .ok()
            .filter(|s| *s >= 0.0 && s.fract() == 0.0)
            .ok_or_else(|| err("the step count is not a count"))? as u64;
        let f_max_total = t[4]
            .parse::<f64>()
            .map_err(|_| err("F_max is not a number"))?;
        out[k] = Some(StageStatus {
            converged,
            steps,
            f_max_total,
        });
    }
    Ok(out)
}

/// One relaxed state as LAMMPS dumped it.
#[derive(Clone, Debug, PartialEq)]
pub struct DumpedState {
    /// The configuration (mobile disks in id order; r_in the stage's).
    pub config: Config,
    /// The mobile disks' velocities.
    pub velocities: Vec<DVec2>,
    /// The timestep of the snapshot.
    pub timestep: u64,
}

/// Read `dir/STAGE.dump` of stage `k` and check it against the deck: N + 1 atoms with ids
/// 1..=N+1, mobile disks of type 1 and the central disk (type 2, id N+1) at the origin
/// with the stage's radius.
pub fn read_stage(dir: &Path, deck: &Deck, k: usize) -> Result<DumpedState, HandoffError> {
    let stage = STAGES[k];
    let path = dir.join(format!("{stage}.dump"));
    let text = std::fs::read_to_string(&path).map_err(|e| {
        HandoffError::NotRun(format!(
            "the dump of stage {stage:?} is missing ({}: {e}); LAMMPS has not finished the deck in {} (see its log.lammps)",
            path.display(),
            dir.display()
        ))
    })?;
    let mut lines = text.lines();
    let mut timestep = None;
    let mut count = None;
    let mut rows: Vec<[f64; 7]> = Vec::new();
    while let Some(l) = lines.next() {
        if l.starts_with("ITEM: TIMESTEP") {
            timestep = lines.next().and_then(|t| t.trim().parse::<u64>().ok());
        } else if l.starts_with("ITEM: NUMBER OF ATOMS") {
            count = lines.next().and_then(|t| t.trim().parse::<usize>().ok());
        } else if let Some(cols) = l.strip_prefix("ITEM: ATOMS") {
            let cols: Vec<&str> = cols.split_whitespace().collect();
            if cols != ["id", "type", "x", "y", "radius", "vx", "vy"] {
                return Err(bad(
                    &path,
                    format!("columns {cols:?}, expected id type x y radius vx vy"),
                ));
            }
            for (j, l) in lines.by_ref().enumerate() {
                if l.starts_with("ITEM:") {
                    return Err(bad(&path, "more than one snapshot"));
                }
                let v: Vec<f64> = l
                    .split_whitespace()
                    .map(|t| t.parse::<f64>())
                    .collect::<Result<_, _>>()
                    .map_err(|e| bad(&path, format!("atom line {}: {e}", j + 1)))?;
                let row: [f64; 7] = v.try_into().map_err(|v: Vec<f64>| {
                    bad(
                        &path,
                        format!("atom line {}: {} columns, expected 7", j + 1, v.len()),
                    )
                })?;
                rows.push(row);
            }
            break;
        }
    }
    let timestep = timestep.ok_or_else(|| bad(&path, "no ITEM: TIMESTEP"))?;
    let count = count.ok_or_else(|| bad(&path, "no ITEM: NUMBER OF ATOMS"))?;
    let want = deck.n + 1;
    if count != want {
        return Err(bad(
            &path,
            format!(
                "{count} atoms, but the deck has {} mobile disks and the central one ({want}): a dump of another system",
                deck.n
            ),
        ));
    }
    if rows.len() != count {
        return Err(bad(
            &path,
            format!(
                "{} atom lines for {count} atoms (a truncated file?)",
                rows.len()
            ),
        ));
    }
    let mut pos = Vec::with_capacity(deck.n);
    let mut radius = Vec::with_capacity(deck.n);
    let mut vel = Vec::with_capacity(deck.n);
    let r_stage = deck.stage_r_in()[k];
    for (j, r) in rows.iter().enumerate() {
        let id = j + 1;
        if r[0] != id as f64 {
            return Err(bad(
                &path,
                format!(
                    "atom line {id} has id {}, expected {id} (ids 1..={want}, sorted)",
                    r[0]
                ),
            ));
        }
        if id == want {
            if r[1] != 2.0 {
                return Err(bad(
                    &path,
                    format!("atom {id} (the central disk) has type {}", r[1]),
                ));
            }
            if r[2].hypot(r[3]) > io::ORIGIN_TOL {
                return Err(bad(
                    &path,
                    format!(
                        "the central disk is at ({}, {}), not at the origin",
                        r[2], r[3]
                    ),
                ));
            }
            if (r[4] - r_stage).abs() > 1e-12 * r_stage {
                return Err(bad(
                    &path,
                    format!(
                        "the central disk has radius {}, but stage {stage:?} of the deck has r_in = {r_stage}",
                        r[4]
                    ),
                ));
            }
            continue;
        }
        if r[1] != 1.0 {
            return Err(bad(
                &path,
                format!("atom {id} has type {}, expected 1 (mobile)", r[1]),
            ));
        }
        pos.push(DVec2::new(r[2], r[3]));
        radius.push(r[4]);
        vel.push(DVec2::new(r[5], r[6]));
    }
    let config = Config::new(pos, radius, r_stage, deck.r_out)
        .map_err(|e| bad(&path, format!("not a valid configuration: {e}")))?;
    Ok(DumpedState {
        config,
        velocities: vel,
        timestep,
    })
}

/// The three relaxed states of a deck that LAMMPS ran to the end, with their status;
/// clear errors for a deck that has not run, did not converge, or whose dumps do not fit.
pub fn read_states(
    dir: &Path,
    deck: &Deck,
) -> Result<Vec<(DumpedState, StageStatus)>, HandoffError> {
    let status = read_status(dir)?;
    // every stage's status first: a stage that did not converge is the error to report,
    // not the dumps LAMMPS never wrote after it quit
    let mut done = Vec::new();
    for (k, st) in status.iter().enumerate() {
        let st = st.ok_or_else(|| {
            HandoffError::NotRun(format!(
                "LAMMPS stopped before stage {:?} finished ({} has no line for it; see log.lammps in {})",
                STAGES[k],
                STATUS_FILE,
                dir.display()
            ))
        })?;
        if !st.converged {
            return Err(HandoffError::NotConverged {
                stage: STAGES[k].into(),
                steps: st.steps,
                f_max: st.f_max_total,
                f_tol: deck.f_tol,
            });
        }
        done.push(st);
    }
    done.into_iter()
        .enumerate()
        .map(|(k, st)| Ok((read_stage(dir, deck, k)?, st)))
        .collect()
}

/// Analyse the deck directory `dir` that LAMMPS ran: the three dumped states, energies and
/// pressures recomputed by amorph's engine with the deck's contact law, the analysis of
/// [`analyse_cycle`], written to `out` as a cycle run writes them (`results.json`,
/// `profiles/eps-E-{inflation,deflation,fit}.csv`, `configs/{prepared,eps-E-inflated,eps-E-final}.cbor`)
/// with a copy of the deck record (`lammps-deck.json`).
///
/// The rows' damped-dynamics fields come from LAMMPS: `dem_steps` (from the status file),
/// `kinetic_at_stop` (from the dumped velocities); LAMMPS does not tally the energy by
/// damping channel, so `dissipated_normal` and `dissipated_viscous` are NaN (`null`); the
/// energy books (`energies`) are complete.
pub fn analyse_deck(dir: &Path, out: &Path) -> Result<CycleResults, HandoffError> {
    let deck = read_deck(dir)?;
    check_analysis_dir(out, &deck)?;
    let states = read_states(dir, &deck)?;
    let c = deck.contact;
    let observed: Vec<_> = states
        .iter()
        .map(|(s, _)| observe(&s.config, c))
        .collect::<Result<_, _>>()?;
    let (x_b, x_1, x_f) = (
        &states[0].0.config,
        &states[1].0.config,
        &states[2].0.config,
    );
    if x_b.radius != x_1.radius || x_b.radius != x_f.radius {
        return Err(bad(
            &dir.join("inflated.dump"),
            "the disks' radii differ between the dumps",
        ));
    }
    // the work of the instantaneous radius changes, in amorph's engine
    let jump = |x: &Config, r: f64| -> Result<f64, HandoffError> {
        let mut y = x.clone();
        y.r_in = r;
        Ok(observe(&y, c)?.0.energy - observe(x, c)?.0.energy)
    };
    let w_in = jump(x_b, x_1.r_in)?;
    let w_out = jump(x_1, x_f.r_in)?;
    let report = |k: usize| -> RelaxReport {
        let (s, st) = &states[k];
        let kinetic = s.velocities.iter().map(|v| 0.5 * v.length_squared()).sum();
        RelaxReport {
            fire: None,
            dem: Some(DemReport {
                steps: st.steps,
                f_max: observed[k].0.f_max,
                f_max_total: st.f_max_total,
                kinetic_energy: kinetic,
                energy: observed[k].0.energy,
                dissipated_normal: f64::NAN,
                dissipated_viscous: f64::NAN,
                list_builds: 0,
                seconds: 0.0,
            }),
            lbfgs: None,
            list_builds: 0,
            seconds: 0.0,
        }
    };
    let (rep1, rep2) = ([report(1)], [report(2)]);
    let state = |k: usize| RelaxedState {
        config: &states[k].0.config,
        observables: &observed[k].0,
        counts: &observed[k].1,
    };
    let eps = deck.inflation;
    let analysis = analyse_cycle(
        eps,
        [state(0), state(1), state(2)],
        [
            LegRelaxation {
                reports: &rep1,
                work: w_in,
            },
            LegRelaxation {
                reports: &rep2,
                work: w_out,
            },
        ],
        deck.bin_width,
        &deck.fit,
    )?;
    let radii = x_b
        .radius
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &r| {
            (a.min(r), b.max(r))
        });
    let results = CycleResults {
        version: format!("amorph {}", env!("CARGO_PKG_VERSION")),
        params: deck.cycle_params(radii),
        prepared: observed[0].0.clone(),
        area: x_b.area(),
        rows: vec![analysis.row.clone()],
        per_cycle: Vec::new(),
    };
    let tag = stage_tag(eps);
    for sub in ["profiles", "configs"] {
        std::fs::create_dir_all(out.join(sub)).map_err(|e| {
            HandoffError::Directory(format!("cannot create {}: {e}", out.join(sub).display()))
        })?;
    }
    analysis.write_profiles(out, &tag)?;
    for ((s, _), name) in states.iter().zip([
        "prepared".to_string(),
        format!("{tag}-inflated"),
        format!("{tag}-final"),
    ]) {
        let mut meta = Metadata::new();
        meta.n = Some(s.config.n());
        meta.contact = Some(c);
        meta.f_tol = Some(deck.f_tol);
        meta.provenance.insert("stage".into(), name.clone());
        meta.provenance
            .insert("engine".into(), format!("LAMMPS, deck {}", dir.display()));
        io::write_config(
            &out.join("configs").join(format!("{name}.cbor")),
            &ConfigFile::new(s.config.clone(), meta).with_velocities(Some(s.velocities.clone())),
        )?;
    }
    let json = serde_json::to_vec_pretty(&deck).map_err(|e| io::IoError::Encode(e.to_string()))?;
    io::write_atomic(&out.join(ANALYSED_DECK), &json)?;
    let json =
        serde_json::to_vec_pretty(&results).map_err(|e| io::IoError::Encode(e.to_string()))?;
    io::write_atomic(&out.join("results.json"), &json)?;
    Ok(results)
}

#[cfg(test)]
mod tests {
    use super::*;
    use amorph_packing::{
        FireParams, bidisperse_disk_area, r_out_for_phi, random_placement, relax,
    };

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("amorph-handoff-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    /// A dump as LAMMPS's `write_dump ... id type x y radius vx vy` writes it.
    fn dump(cfg: &Config, step: u64) -> String {
        let n = cfg.n();
        let r = cfg.r_out;
        let mut s = format!(
            "ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{}\nITEM: BOX BOUNDS ff ff pp\n{:?} {r:?}\n{:?} {r:?}\n-0.5 0.5\nITEM: ATOMS id type x y radius vx vy\n",
            n + 1,
            -r,
            -r
        );
        for (i, p) in cfg.pos.iter().enumerate() {
            s.push_str(&format!(
                "{} 1 {:?} {:?} {:?} 0 0\n",
                i + 1,
                p.x,
                p.y,
                cfg.radius[i]
            ));
        }
        s.push_str(&format!("{} 2 0 0 {:?} 0 0\n", n + 1, cfg.r_in));
        s
    }

    /// A deck directory with the dumps and status of a cycle relaxed by FIRE here.
    fn ran_deck(name: &str) -> (PathBuf, Deck, [Config; 3]) {
        let (n, radii, r_in) = (80, (0.45, 0.65), 0.65);
        let r_out = r_out_for_phi(bidisperse_disk_area(n, radii), r_in, 0.88);
        let contact = ContactParams {
            wall_reff: WallReff::Lammps,
            ..ContactParams::default()
        };
        let mut x_b = random_placement(n, radii, r_in, r_out, 4).unwrap();
        relax(&mut x_b, contact, &FireParams::default()).unwrap();
        let deck = Deck {
            bin_width: 1.5,
            ..Deck::new(
                &x_b,
                "test",
                0.05,
                contact,
                DemParams::default(),
                1e-6,
                1000,
            )
        };
        let dir = scratch(name);
        write_deck(&dir, &x_b, &deck).unwrap();
        let [_, up, down] = deck.stage_r_in();
        let mut x_1 = x_b.clone();
        x_1.r_in = up;
        relax(&mut x_1, contact, &FireParams::default()).unwrap();
        let mut x_f = x_1.clone();
        x_f.r_in = down;
        relax(&mut x_f, contact, &FireParams::default()).unwrap();
        let mut status = String::from("amorph-deck started\n");
        for (k, x) in [&x_b, &x_1, &x_f].into_iter().enumerate() {
            std::fs::write(
                dir.join(format!("{}.dump", STAGES[k])),
                dump(x, 100 * k as u64),
            )
            .unwrap();
            status.push_str(&format!(
                "amorph-stage {} converged {} 9.5e-07\n",
                STAGES[k],
                100 * k
            ));
        }
        std::fs::write(dir.join(STATUS_FILE), status).unwrap();
        (dir, deck, [x_b, x_1, x_f])
    }

    #[test]
    fn the_script_runs_every_stage_from_relative_paths() {
        let (dir, deck, _) = ran_deck("script");
        let s = std::fs::read_to_string(dir.join(INPUT_FILE)).unwrap();
        assert_eq!(s, cycle_script(&deck));
        for want in [
            "read_data start.data",
            "fix halt all halt 1 v_fmax < ${ftol} error continue",
            "set type 2 diameter",
            "write_dump all custom final.dump id type x y radius vx vy",
            "pair_style gran/hertz/history",
            "fix frz central freeze",
        ] {
            assert!(s.contains(want), "{want}");
        }
        assert!(!s.contains(&*dir.to_string_lossy()), "no absolute paths");
        assert_eq!(read_deck(&dir).unwrap(), deck);
        // a second deck into the same directory is refused
        let x = read_stage(&dir, &deck, 0).unwrap().config;
        assert!(matches!(
            write_deck(&dir, &x, &deck),
            Err(HandoffError::Directory(_))
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_dumped_states_give_the_results_of_the_cycle() {
        let (dir, deck, [x_b, x_1, x_f]) = ran_deck("analyse");
        let out = dir.join("run");
        let res = analyse_deck(&dir, &out).unwrap();
        let row = &res.rows[0];
        let e = |x: &Config| observe(x, deck.contact).unwrap().0.energy;
        assert_eq!((row.e_b, row.e_1, row.e_f), (e(&x_b), e(&x_1), e(&x_f)));
        assert_eq!(row.dem_steps, [100, 200]);
        assert!(row.dissipated_normal[0].is_nan());
        for f in [
            "results.json",
            "lammps-deck.json",
            "profiles/eps-0.0500-inflation.csv",
            "profiles/eps-0.0500-deflation.csv",
            "profiles/eps-0.0500-fit.csv",
            "configs/prepared.cbor",
            "configs/eps-0.0500-final.cbor",
        ] {
            assert!(out.join(f).is_file(), "{f}");
        }
        // results.json reads back as a cycle run's
        let back: CycleResults =
            serde_json::from_slice(&std::fs::read(out.join("results.json")).unwrap()).unwrap();
        assert_eq!(back.rows[0].e_f, row.e_f);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_deck_that_did_not_run_through_is_a_clear_error() {
        let (dir, deck, [x_b, ..]) = ran_deck("errors");
        let out = dir.join("run");
        let err = |dir: &Path| analyse_deck(dir, &out).unwrap_err().to_string();
        // a dump of another system
        let mut small = x_b.clone();
        small.pos.pop();
        small.radius.pop();
        std::fs::write(dir.join("inflated.dump"), dump(&small, 1)).unwrap();
        let e = err(&dir);
        assert!(e.contains("80 atoms") || e.contains("80 mobile"), "{e}");
        assert!(e.contains("inflated.dump"), "{e}");
        // a missing dump
        std::fs::remove_file(dir.join("inflated.dump")).unwrap();
        let e = err(&dir);
        assert!(e.contains("missing") && e.contains("inflated"), "{e}");
        // a stage that hit the cap
        let status = std::fs::read_to_string(dir.join(STATUS_FILE)).unwrap();
        let capped: String = status
            .lines()
            .map(|l| {
                if l.contains("final") {
                    "amorph-stage final not-converged 1000 3.5e-3".to_string()
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n");
        std::fs::write(dir.join(STATUS_FILE), capped).unwrap();
        let e = err(&dir);
        assert!(
            e.contains("did not relax stage \"final\"") && e.contains("1000 steps"),
            "{e}"
        );
        // a stage LAMMPS never reached, and a deck LAMMPS never ran
        std::fs::write(dir.join(STATUS_FILE), "amorph-deck started\n").unwrap();
        assert!(err(&dir).contains("stopped before stage \"before\""));
        std::fs::remove_file(dir.join(STATUS_FILE)).unwrap();
        assert!(err(&dir).contains("has not run"));
        assert!(err(&dir.join("nothing")).contains("not a LAMMPS deck directory"));
        let _ = deck;
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
