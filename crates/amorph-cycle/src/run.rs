//! The protocol, checkpoints and results.

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::Instant;

use amorph_contact::{Config, Observables, observe};
use amorph_continuum::FitOptions;
use amorph_dynamics::DemSnapshot;
use amorph_dynamics::{InertialParams, damped_md};
use amorph_packing::{
    Dynamics, FireParams, FireSnapshot, PackParams, PackSnapshot, PackStore, Packing, Progress,
    RelaxReport, SnapshotStore, Target, pack_resumable, relax_dynamics_resumable,
};
use serde::{Deserialize, Serialize};

use crate::analysis::{LegRelaxation, RelaxedState, Row, analyse_cycle};
use crate::io::{self, ConfigFile, Metadata};

/// Parameters of a cycle run (also the schema of `amorph cycle --config run.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CycleParams {
    /// How the starting packing is made (N, seed, target pressure or geometry, contact
    /// law, minimiser).
    pub pack: PackParams,
    /// Inflations ε, each applied to the same prepared packing: r_in → r_in (1 + ε).
    pub inflations: Vec<f64>,
    /// Inflation (and deflation) applied in this many equal, relaxed sub-steps (default 1,
    /// as in the paper; larger approaches the quasi-static limit).
    pub substeps: usize,
    /// Radial bin width of the profiles (default 2.2, two mean diameters).
    pub bin_width: f64,
    /// Options of the screened-elasticity fits.
    pub fit: FitOptions,
    /// How each radius change of the cycle is relaxed: FIRE (default) or the paper's
    /// damped dynamics, possibly handing off to FIRE (docs/physics.md §2). The
    /// preparation's dynamics is `pack.dynamics`.
    pub dynamics: Dynamics,
    /// If set, every radius change of the cycle is first followed by this fixed-time,
    /// viscously damped stage, then relaxed by `dynamics`. Default: none.
    pub inertial: Option<InertialParams>,
    /// Inflation–deflation cycles per inflation (default 1, the paper's one cycle). Cycle
    /// c starts from the final state of cycle c − 1; every cycle is recorded in
    /// [`CycleResults::per_cycle`].
    #[serde(skip_serializing_if = "is_one")]
    pub cycles: usize,
    /// FIRE's parameters for the cycle's relaxations, when they differ from the
    /// preparation's (`pack.fire`, the default): e.g. the adaptive dt_max on a packing
    /// prepared without it, so that runs that differ only in the cycle's minimiser share
    /// their prepared packing. Not written when unset, so earlier runs keep their identity.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fire: Option<FireParams>,
}

impl CycleParams {
    /// The FIRE parameters of the cycle's relaxations: `fire`, else `pack.fire`.
    pub fn cycle_fire(&self) -> &FireParams {
        self.fire.as_ref().unwrap_or(&self.pack.fire)
    }
}

fn is_one(n: &usize) -> bool {
    *n == 1
}

/// Most cycles a run may ask for (each is two relaxations; more is a typo).
pub const MAX_CYCLES: usize = 10_000;

impl Default for CycleParams {
    fn default() -> Self {
        CycleParams {
            pack: PackParams::default(),
            inflations: vec![0.05, 0.10, 0.15, 0.25],
            substeps: 1,
            bin_width: 2.2,
            fit: FitOptions::default(),
            dynamics: Dynamics::Fire,
            inertial: None,
            cycles: 1,
            fire: None,
        }
    }
}

/// Errors of a cycle run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CycleError {
    /// Packing or relaxation failed.
    #[error("{stage}: {error}")]
    Packing {
        /// Stage name.
        stage: String,
        /// What went wrong.
        error: amorph_packing::PackingError,
    },
    /// Reading or writing a file failed.
    #[error(transparent)]
    Io(#[from] io::IoError),
    /// A parameter is out of range.
    #[error("bad cycle parameter: {0}")]
    BadParameter(String),
    /// The run directory holds another run, or something that is not a run.
    #[error("{0}")]
    Directory(String),
    /// A checkpoint was made with other parameters than this run's (so resuming from it
    /// would mix two runs).
    #[error(
        "{} was made with different parameters ({differences}), so resuming from it would mix two runs; resume with the run's own parameters, use another run directory, or delete this one to start over",
        path.display()
    )]
    ParamsMismatch {
        /// The checkpoint.
        path: PathBuf,
        /// What differs: `key: checkpoint's value → this run's value`, the first few.
        differences: String,
    },
    /// Another process writes the run directory, or its lock cannot be taken.
    #[error("{0}")]
    Locked(String),
    /// The caller asked to stop (progress callback returned Break); finished stages are
    /// checkpointed.
    #[error("stopped after stage {0}; resume the run to continue")]
    Interrupted(String),
    /// A contact-engine error.
    #[error(transparent)]
    Contact(#[from] amorph_contact::ContactError),
}

/// What the run reports to its caller while it works.
#[derive(Clone, Debug)]
pub enum CycleEvent<'a> {
    /// A stage begins.
    Stage(&'a str),
    /// A stage was found in the checkpoints and skipped.
    Resumed(&'a str),
    /// Relaxation progress.
    Relax(&'a Progress<'a>),
    /// A stage finished (wall seconds).
    Done(&'a str, f64),
    /// Something the user should know that is not an error (a stale lock taken over,
    /// leftover temporary files removed).
    Note(&'a str),
}

/// Everything a run produced (written as `results.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CycleResults {
    /// Tool and format version.
    pub version: String,
    /// The parameters.
    pub params: CycleParams,
    /// The prepared packing's observables.
    pub prepared: Observables,
    /// The container area A = π(r_out² − r_in²) of the prepared packing.
    pub area: f64,
    /// One row per inflation: the first cycle, relative to the prepared packing.
    pub rows: Vec<Row>,
    /// With `cycles` > 1: every cycle of every inflation, in order (inflation, then
    /// cycle), each relative to the state it started from. Empty for one cycle.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub per_cycle: Vec<CycleRecord>,
}

/// One cycle of a run with several (`cycles` > 1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CycleRecord {
    /// ε.
    pub inflation: f64,
    /// Cycle number, from 1.
    pub cycle: usize,
    /// Energy at the start of this cycle (E_b for cycle 1, else the previous E_f).
    pub e_start: f64,
    /// Pressure at the start of this cycle.
    pub p_start: f64,
    /// Energy dissipated by this cycle as a percentage of the prepared packing's E_b:
    /// 100 (E_start − E_f) / E_b, so the per-cycle values add up to the cumulative one.
    pub delta_e_percent_of_e_b: f64,
    /// 100 (E_b − E_f) / E_b after this cycle, relative to the prepared packing.
    pub cumulative_delta_e_percent: f64,
    /// Fraction of the disks that moved by more than 0.1 R1 over this cycle.
    pub rearranged_fraction: f64,
    /// The full analysis of this cycle with its start as the reference state (so its
    /// `e_b`, `p_b` are this cycle's start, and its fields are measured from it).
    pub row: Row,
}

/// A disk has rearranged over a cycle when it moved by more than this many small radii.
pub const REARRANGED_RADII: f64 = 0.1;

/// The displacement beyond which a disk of `cfg` has rearranged: [`REARRANGED_RADII`] R1,
/// R1 the smaller disk radius.
pub fn rearranged_distance(cfg: &Config) -> f64 {
    REARRANGED_RADII * cfg.radius.iter().copied().fold(f64::INFINITY, f64::min)
}

/// Fraction of the disks that moved by more than [`rearranged_distance`] between `a` and
/// `b` (same disks, same order).
pub fn rearranged_fraction(a: &Config, b: &Config) -> f64 {
    let limit = rearranged_distance(a);
    let n = a.pos.len();
    if n == 0 {
        return 0.0;
    }
    let moved = a
        .pos
        .iter()
        .zip(&b.pos)
        .filter(|(p, q)| (**p - **q).length() > limit)
        .count();
    moved as f64 / n as f64
}

const CHECKPOINT_KIND: &str = "amorph-checkpoint";
const CHECKPOINT_VERSION: u32 = 1;

#[derive(Serialize, Deserialize)]
struct Checkpoint {
    magic: String,
    format_version: u32,
    params: CycleParams,
    stage: String,
    config: Config,
    relax: Vec<RelaxReport>,
    /// Work done by the central disk's radius changes of this stage (Σ energy jumps).
    work: f64,
    packing: Option<Packing>,
}

const PARTIAL_KIND: &str = "amorph-partial-stage";
const PARTIAL_VERSION: u32 = 1;

/// Default wall seconds between snapshots of a damped or FIRE relaxation
/// (`AMORPH_SNAPSHOT_SECS` overrides it).
pub const SNAPSHOT_SECS: f64 = 300.0;

/// A stage interrupted inside a damped or FIRE relaxation
/// (`checkpoints/STAGE.partial.cbor`): where in the stage's radius path it was, what it
/// had done before, the input of the relaxation under way and the last snapshot of the
/// dynamics (`dem`) or of FIRE (`fire`), or both inside the FIRE tail after a damped
/// hand-off (the damped part's last snapshot). Removed when the stage is checkpointed.
/// (Files written before FIRE was snapshotted have `dem` alone, and read as such.)
#[derive(Serialize, Deserialize)]
struct Partial {
    magic: String,
    format_version: u32,
    params: CycleParams,
    stage: String,
    /// Index of the radius change under way.
    substep: usize,
    /// The input of its relaxation (after the radius change).
    config: Config,
    /// Reports and work of the stage so far, and the tallies of its finished relaxations.
    relax: Vec<RelaxReport>,
    work: f64,
    tally: Option<Vec<[f64; 2]>>,
    dem: Option<DemSnapshot>,
    #[serde(default)]
    fire: Option<FireSnapshot>,
}

/// [`Partial`] as it is written: the same fields in the same order, borrowed, so that a
/// snapshot is encoded from the stage's state without copying it (the same bytes,
/// `partial_by_reference_encodes_as_the_owned_one`).
#[derive(Serialize)]
struct PartialRef<'a> {
    magic: &'a str,
    format_version: u32,
    params: &'a CycleParams,
    stage: &'a str,
    substep: usize,
    config: &'a Config,
    relax: &'a [RelaxReport],
    work: f64,
    tally: &'a Option<Vec<[f64; 2]>>,
    dem: Option<&'a DemSnapshot>,
    fire: Option<&'a FireSnapshot>,
}

impl Partial {
    /// The step the snapshot was taken at (of the FIRE tail, after a damped hand-off).
    fn step(&self) -> u64 {
        self.fire
            .as_ref()
            .map(|f| f.fire.steps)
            .or(self.dem.as_ref().map(|d| d.step))
            .unwrap_or(0)
    }
}

/// Seconds between snapshots of a long relaxation: `AMORPH_SNAPSHOT_SECS` or
/// [`SNAPSHOT_SECS`].
fn snapshot_secs() -> Result<f64, CycleError> {
    match std::env::var("AMORPH_SNAPSHOT_SECS") {
        Err(_) => Ok(SNAPSHOT_SECS),
        Ok(v) => match v.trim().parse::<f64>() {
            Ok(x) if x >= 0.0 && x.is_finite() => Ok(x),
            _ => Err(CycleError::BadParameter(format!(
                "AMORPH_SNAPSHOT_SECS = {v:?}: give the seconds between snapshots of a damped or FIRE relaxation as a number ≥ 0 (default {SNAPSHOT_SECS})"
            ))),
        },
    }
}

/// The [`SnapshotStore`] of one relaxation of a stage: snapshots go, with the stage's
/// context, atomically into the stage's partial checkpoint.
struct StageStore<'a> {
    path: PathBuf,
    every_secs: f64,
    /// When the stage last kept a snapshot (or began): shared by the relaxations of its
    /// sub-steps, so that a quasi-static stage of many short relaxations is snapshotted.
    last_save: &'a std::cell::Cell<Instant>,
    resume: Option<DemSnapshot>,
    resume_fire: Option<FireSnapshot>,
    /// The damped part's last snapshot (saved or resumed from), kept beside the FIRE
    /// tail's snapshots after a hand-off.
    last_dem: Option<DemSnapshot>,
    params: &'a CycleParams,
    stage: &'a str,
    substep: usize,
    config: &'a Config,
    relax: &'a [RelaxReport],
    work: f64,
    tally: &'a Option<Vec<[f64; 2]>>,
}

impl SnapshotStore for StageStore<'_> {
    fn take(&mut self) -> Option<DemSnapshot> {
        self.last_dem.clone_from(&self.resume);
        self.resume.take()
    }

    fn save(&mut self, snapshot: &DemSnapshot) -> Result<(), String> {
        self.last_dem = Some(snapshot.clone());
        self.write(self.last_dem.as_ref(), None)?;
        self.last_save.set(Instant::now());
        Ok(())
    }

    fn take_fire(&mut self) -> Option<FireSnapshot> {
        self.resume_fire.take()
    }

    fn save_fire(&mut self, snapshot: FireSnapshot) -> Result<(), String> {
        // after a damped hand-off the damped part's snapshot goes with it: a resume
        // inside the FIRE tail does not redo the dynamics
        self.write(self.last_dem.as_ref(), Some(&snapshot))?;
        self.last_save.set(Instant::now());
        Ok(())
    }

    fn every_secs(&self) -> f64 {
        self.every_secs
    }

    fn since_save_secs(&self) -> f64 {
        self.last_save.get().elapsed().as_secs_f64()
    }
}

impl StageStore<'_> {
    fn write(&self, dem: Option<&DemSnapshot>, fire: Option<&FireSnapshot>) -> Result<(), String> {
        let p = PartialRef {
            magic: PARTIAL_KIND,
            format_version: PARTIAL_VERSION,
            params: self.params,
            stage: self.stage,
            substep: self.substep,
            config: self.config,
            relax: self.relax,
            work: self.work,
            tally: self.tally,
            dem,
            fire,
        };
        io::write_cbor_atomic(&self.path, &p).map_err(|e| e.to_string())
    }
}

const PREP_PARTIAL_KIND: &str = "amorph-partial-preparation";
const PREP_PARTIAL_VERSION: u32 = 1;

/// A preparation interrupted inside one of its minimisations
/// (`checkpoints/prepared.partial.cbor`): the preparation's parameters and its last
/// snapshot. Removed when the prepared packing is checkpointed.
#[derive(Serialize, Deserialize)]
struct PrepPartial {
    magic: String,
    format_version: u32,
    pack: PackParams,
    snapshot: PackSnapshot,
}

/// [`PrepPartial`] as it is written, borrowed (the same bytes).
#[derive(Serialize)]
struct PrepPartialRef<'a> {
    magic: &'a str,
    format_version: u32,
    pack: &'a PackParams,
    snapshot: &'a PackSnapshot,
}

/// The [`PackStore`] of the preparation: snapshots go atomically into its partial file.
struct PrepStore<'a> {
    path: PathBuf,
    every_secs: f64,
    /// When the preparation last kept a snapshot (or began): the interval spans its
    /// relaxations, which at N = 80,000 are each shorter than it in a stepwise
    /// compression of hours.
    last_save: Instant,
    resume: Option<PackSnapshot>,
    pack: &'a PackParams,
}

impl PackStore for PrepStore<'_> {
    fn take(&mut self) -> Option<PackSnapshot> {
        self.resume.take()
    }

    fn save(&mut self, snapshot: &PackSnapshot) -> Result<(), String> {
        let p = PrepPartialRef {
            magic: PREP_PARTIAL_KIND,
            format_version: PREP_PARTIAL_VERSION,
            pack: self.pack,
            snapshot,
        };
        io::write_cbor_atomic(&self.path, &p).map_err(|e| e.to_string())?;
        self.last_save = Instant::now();
        Ok(())
    }

    fn every_secs(&self) -> f64 {
        self.every_secs
    }

    fn since_save_secs(&self) -> f64 {
        self.last_save.elapsed().as_secs_f64()
    }
}

/// A preparation outside a cycle that survives a kill (`amorph pack --resume`): it keeps
/// its snapshots, every `AMORPH_SNAPSHOT_SECS` seconds (default 300), in `partial` (the
/// file format of a cycle's `checkpoints/prepared.partial.cbor`), continues from that
/// file when `resume` is set, and removes it once the packing is made. The packing is
/// bitwise the one uninterrupted [`amorph_packing::pack`] makes. A partial file left
/// without `resume` is an error (it is not overwritten), and so is one of other
/// parameters (naming the differences). A preparation that is not snapshotted
/// ([`PackParams::snapshotted`]) writes no partial file. `note` hears what a resume
/// continues.
pub fn pack_with_partial(
    pack: &PackParams,
    partial: &Path,
    resume: bool,
    note: &mut dyn FnMut(&str),
    progress: &mut dyn FnMut(&Progress),
) -> Result<Packing, CycleError> {
    let every_secs = snapshot_secs()?;
    let snapshot = if partial.exists() {
        if !resume {
            return Err(CycleError::Directory(format!(
                "{} holds an interrupted preparation: pass --resume to continue it, or delete it to start again",
                partial.display()
            )));
        }
        let p: PrepPartial =
            io::read_cbor_versioned(partial, PREP_PARTIAL_KIND, PREP_PARTIAL_VERSION)?;
        same_preparation(&p.pack, pack, partial)?;
        note(&format!(
            "resuming the preparation inside its {} minimisation ({}at step {})",
            p.snapshot.stage,
            prep_part(&p.snapshot),
            p.snapshot.steps()
        ));
        Some(p.snapshot)
    } else {
        None
    };
    let mut store = PrepStore {
        path: partial.to_path_buf(),
        every_secs,
        last_save: Instant::now(),
        resume: snapshot,
        pack,
    };
    let pk = pack_resumable(pack, Some(&mut store), progress).map_err(|e| CycleError::Packing {
        stage: "prepare".into(),
        error: e,
    })?;
    if partial.exists() {
        std::fs::remove_file(partial).map_err(|e| {
            CycleError::Directory(format!("cannot remove {}: {e}", partial.display()))
        })?;
    }
    Ok(pk)
}

/// Starts the preparation `pack`, a stepwise compression to a target pressure, from the
/// snapshot of the same compression to a lower pressure, taken inside its compression
/// (`from`: the `checkpoints/prepared.partial.cbor` of that run, or `amorph pack`'s
/// partial file), by writing `to`, the partial file that `pack`'s run then resumes.
///
/// Why this is the preparation at the higher pressure, to the bit: the compression's
/// steps do not depend on the target until one's relaxed pressure exceeds it. Every step
/// before the snapshot's stayed below the lower target (else that compression would have
/// stopped), hence below the higher one, so `pack` makes those same steps, and the step
/// under way (its wall radius and its relaxation) does not depend on the target either.
/// At N = 80,000 that is the hours of the compression up to the lower pressure, which a
/// study at two pressures then runs once.
///
/// Refused, with the reason: a `to` that exists (a run already under way); a `from` of
/// other parameters than `pack` apart from the target pressure (naming the differences);
/// a route that is not the stepwise compression; a target that is not higher; a snapshot
/// taken in the pressure search, which depends on the target. Returns a note on what
/// the preparation continues.
pub fn branch_preparation(from: &Path, pack: &PackParams, to: &Path) -> Result<String, CycleError> {
    if to.exists() {
        return Err(CycleError::Directory(format!(
            "{} already holds a preparation's snapshot: resume it, or delete it to start the preparation from {}",
            to.display(),
            from.display()
        )));
    }
    if !matches!(pack.route, amorph_packing::Route::Compress { .. }) {
        return Err(CycleError::BadParameter(
            "only a stepwise compression (route Compress) can be continued to another pressure: its steps do not depend on the target, a random placement's pressure search does"
                .into(),
        ));
    }
    let p: PrepPartial = io::read_cbor_versioned(from, PREP_PARTIAL_KIND, PREP_PARTIAL_VERSION)?;
    let (Target::Pressure { p: lower, .. }, Target::Pressure { p: higher, .. }) =
        (p.pack.target, pack.target)
    else {
        return Err(CycleError::BadParameter(format!(
            "{} and this preparation must both be compressions to a target pressure",
            from.display()
        )));
    };
    if higher.partial_cmp(&lower) != Some(std::cmp::Ordering::Greater) {
        return Err(CycleError::BadParameter(format!(
            "{} compresses to P = {lower}; only a higher target pressure (not {higher}) makes the same compression steps",
            from.display()
        )));
    }
    let then = PackParams {
        target: pack.target,
        ..p.pack.clone()
    };
    same_preparation(&then, pack, from)?;
    let stage = &p.snapshot.stage;
    let in_compression = stage == "initial"
        || stage
            .strip_prefix("compress ")
            .is_some_and(|k| k.parse::<usize>().is_ok());
    if !in_compression {
        return Err(CycleError::BadParameter(format!(
            "{}'s snapshot is in the {stage:?} minimisation of the pressure search, which depends on the target pressure: only a snapshot inside the compression (stage \"initial\" or \"compress K\") can be continued to another pressure",
            from.display()
        )));
    }
    let reached = p
        .snapshot
        .compression
        .iter()
        .map(|s| s.pressure)
        .fold(0.0f64, f64::max);
    if reached > lower {
        return Err(CycleError::BadParameter(format!(
            "{}'s compression already reached P = {reached} > its target {lower}: it is not a snapshot of that compression",
            from.display()
        )));
    }
    if let Some(dir) = to.parent() {
        std::fs::create_dir_all(dir)
            .map_err(|e| CycleError::Directory(format!("cannot create {}: {e}", dir.display())))?;
    }
    let note = format!(
        "continuing the compression to P = {higher} from the snapshot of its compression to P = {lower} ({}), inside its {stage} minimisation ({}at step {}; the {} steps before it reached P ≤ {reached:.3e})",
        from.display(),
        prep_part(&p.snapshot),
        p.snapshot.steps(),
        p.snapshot.compression.len()
    );
    let branched = PrepPartial {
        pack: pack.clone(),
        ..p
    };
    io::write_cbor_atomic(to, &branched)?;
    Ok(note)
}

/// [`same_run`] for a preparation's parameters alone (a partial preparation file's).
fn same_preparation(stored: &PackParams, now: &PackParams, path: &Path) -> Result<(), CycleError> {
    let wrap = |pack: &PackParams| CycleParams {
        pack: pack.clone(),
        ..CycleParams::default()
    };
    same_run(&wrap(stored), &wrap(now), true, path)
}

/// Which part of a damped relaxation a preparation's snapshot is in, for the resume note.
fn prep_part(s: &PackSnapshot) -> &'static str {
    match (&s.fire, &s.dem) {
        (Some(_), Some(_)) => "in FIRE after the damped part, ",
        (None, Some(_)) => "in the damped part, ",
        _ => "",
    }
}

struct Ctx<'a, 'b> {
    params: &'a CycleParams,
    dir: PathBuf,
    resume: bool,
    events: &'b mut dyn FnMut(&CycleEvent) -> ControlFlow<()>,
    timing: Vec<(String, f64)>,
}

impl Ctx<'_, '_> {
    fn checkpoint_path(&self, stage: &str) -> PathBuf {
        self.dir.join("checkpoints").join(format!("{stage}.cbor"))
    }

    fn partial_path(&self, stage: &str) -> PathBuf {
        self.dir
            .join("checkpoints")
            .join(format!("{stage}.partial.cbor"))
    }

    /// The partial checkpoint of `stage`, if the run resumes and one was left.
    fn load_partial(&mut self, stage: &str) -> Result<Option<Partial>, CycleError> {
        let path = self.partial_path(stage);
        if !self.resume || !path.exists() {
            return Ok(None);
        }
        let p: Partial = io::read_cbor_versioned(&path, PARTIAL_KIND, PARTIAL_VERSION)?;
        if p.stage != stage {
            return Err(CycleError::Directory(format!(
                "partial checkpoint {} holds stage {:?}, not {stage:?} (a file was swapped or renamed); delete it to redo that stage",
                path.display(),
                p.stage
            )));
        }
        same_run(&p.params, self.params, false, &path)?;
        let _ = (self.events)(&CycleEvent::Note(&format!(
            "stage {stage}: resuming its {} relaxation at step {} of radius change {}",
            match (&p.dem, &p.fire) {
                (Some(_), Some(_)) => "FIRE (after the damped part)",
                (None, Some(_)) => "FIRE",
                _ => "damped",
            },
            p.step(),
            p.substep + 1
        )));
        Ok(Some(p))
    }

    /// The snapshot of an interrupted preparation, if the run resumes and one was left;
    /// one of another preparation is an error naming the differences.
    fn load_prep_partial(&mut self, path: &Path) -> Result<Option<PackSnapshot>, CycleError> {
        if !self.resume || !path.exists() {
            return Ok(None);
        }
        let p: PrepPartial =
            io::read_cbor_versioned(path, PREP_PARTIAL_KIND, PREP_PARTIAL_VERSION)?;
        let stored = CycleParams {
            pack: p.pack,
            ..self.params.clone()
        };
        same_run(&stored, self.params, true, path)?;
        let _ = (self.events)(&CycleEvent::Note(&format!(
            "stage prepare: resuming the preparation inside its {} minimisation ({}at step {})",
            p.snapshot.stage,
            prep_part(&p.snapshot),
            p.snapshot.steps()
        )));
        Ok(Some(p.snapshot))
    }

    fn load(&mut self, stage: &str) -> Result<Option<Checkpoint>, CycleError> {
        let path = self.checkpoint_path(stage);
        if !self.resume || !path.exists() {
            return Ok(None);
        }
        let c: Checkpoint = io::read_cbor_versioned(&path, CHECKPOINT_KIND, CHECKPOINT_VERSION)?;
        if c.stage != stage {
            return Err(CycleError::Directory(format!(
                "checkpoint {} holds stage {:?}, not {stage:?} (a file was swapped or renamed); delete it to recompute that stage",
                path.display(),
                c.stage
            )));
        }
        same_run(&c.params, self.params, stage == "prepared", &path)?;
        let _ = (self.events)(&CycleEvent::Resumed(stage));
        Ok(Some(c))
    }

    fn save(
        &mut self,
        stage: &str,
        config: &Config,
        relax: Vec<RelaxReport>,
        work: f64,
        packing: Option<Packing>,
    ) -> Result<(), CycleError> {
        let c = Checkpoint {
            magic: CHECKPOINT_KIND.into(),
            format_version: CHECKPOINT_VERSION,
            params: self.params.clone(),
            stage: stage.into(),
            config: config.clone(),
            relax,
            work,
            packing,
        };
        io::write_cbor_atomic(&self.checkpoint_path(stage), &c)?;
        self.write_config(stage, config)
    }

    /// The stage's configuration as a readable file under `configs/`.
    fn write_config(&self, stage: &str, config: &Config) -> Result<(), CycleError> {
        let mut meta = Metadata::new();
        meta.seed = Some(self.params.pack.seed);
        meta.n = Some(config.n());
        meta.contact = Some(self.params.pack.contact);
        meta.f_tol = Some(self.params.pack.fire.f_tol);
        meta.provenance.insert("stage".into(), stage.into());
        io::write_config(
            &self.dir.join("configs").join(format!("{stage}.cbor")),
            &ConfigFile::new(config.clone(), meta),
        )?;
        Ok(())
    }

    fn check_stop(&mut self, stage: &str, secs: f64) -> Result<(), CycleError> {
        self.timing.push((stage.to_string(), secs));
        write_timing(&self.dir, &self.timing)?;
        match (self.events)(&CycleEvent::Done(stage, secs)) {
            ControlFlow::Continue(()) => Ok(()),
            ControlFlow::Break(()) => Err(CycleError::Interrupted(stage.to_string())),
        }
    }

    /// Take `cfg` through the central-disk radii `r_in_path`, relaxing after each change,
    /// as stage `stage` (or load the stage). Returns the relaxation reports and the work
    /// W = Σ (energy just after a change − energy just before it).
    fn relax_stage(
        &mut self,
        stage: &str,
        cfg: &mut Config,
        r_in_path: &[f64],
    ) -> Result<(Vec<RelaxReport>, f64), CycleError> {
        if let Some(c) = self.load(stage)? {
            *cfg = c.config;
            return Ok((c.relax, c.work));
        }
        let _ = (self.events)(&CycleEvent::Stage(stage));
        let t0 = Instant::now();
        let mut reports = Vec::new();
        let mut work = 0.0;
        let mut tally: Option<Vec<[f64; 2]>> = None;
        // L-BFGS is not snapshotted: its relaxations are a stage's unit of resumption
        let snapshotted = matches!(self.params.dynamics, Dynamics::Dem(_) | Dynamics::Fire);
        let every_secs = if snapshotted { snapshot_secs()? } else { 0.0 };
        let mut partial = if snapshotted {
            self.load_partial(stage)?
        } else {
            None
        };
        let first = partial.as_ref().map_or(0, |p| p.substep);
        let last_save = std::cell::Cell::new(Instant::now());
        // wall time the stage had run before a kill: its finished relaxations and the one
        // under way, up to its snapshot (so that timing.json has the stage's whole time)
        let mut secs_before = 0.0;
        if let Some(p) = &partial {
            reports = p.relax.clone();
            work = p.work;
            tally = p.tally.clone();
            secs_before = p.relax.iter().map(|r| r.seconds).sum::<f64>()
                + p.dem.as_ref().map_or(0.0, |d| d.seconds)
                + p.fire.as_ref().map_or(0.0, |f| f.seconds);
        }
        for (k, &r_in) in r_in_path.iter().enumerate().skip(first) {
            let (mut resume, mut resume_fire) = (None, None);
            if let Some(p) = partial.take() {
                // the radius change (and any inertial stage) of this step was done
                *cfg = p.config;
                resume = p.dem;
                resume_fire = p.fire;
            } else {
                let before = energy_of(cfg, self.params)?.energy;
                cfg.r_in = r_in;
                work += energy_of(cfg, self.params)?.energy - before;
                if let Some(ip) = &self.params.inertial {
                    damped_md(cfg, self.params.pack.contact, ip).map_err(|e| {
                        CycleError::Packing {
                            stage: format!("{stage} (damped MD)"),
                            error: amorph_packing::PackingError::Dynamics {
                                stage: "inertial".into(),
                                error: e,
                            },
                        }
                    })?;
                }
            }
            let name = if r_in_path.len() > 1 {
                format!("{stage} {}/{}", k + 1, r_in_path.len())
            } else {
                stage.to_string()
            };
            let input = if snapshotted { Some(cfg.clone()) } else { None };
            let mut store = input.as_ref().map(|config| StageStore {
                path: self.partial_path(stage),
                every_secs,
                last_save: &last_save,
                resume: resume.take(),
                resume_fire: resume_fire.take(),
                last_dem: None,
                params: self.params,
                stage,
                substep: k,
                config,
                relax: &reports,
                work,
                tally: &tally,
            });
            let events = &mut *self.events;
            let (rep, t) = relax_dynamics_resumable(
                cfg,
                self.params.pack.contact,
                self.params.cycle_fire(),
                &self.params.dynamics,
                &name,
                store.as_mut().map(|s| s as &mut dyn SnapshotStore),
                &mut |p| {
                    let _ = events(&CycleEvent::Relax(p));
                },
            )
            .map_err(|e| CycleError::Packing {
                stage: name.clone(),
                error: e,
            })?;
            drop(store);
            if let Some(t) = t {
                let acc = tally.get_or_insert_with(|| vec![[0.0; 2]; t.len()]);
                for (a, b) in acc.iter_mut().zip(&t) {
                    a[0] += b[0];
                    a[1] += b[1];
                }
            }
            reports.push(rep);
        }
        if let Some(t) = &tally {
            write_dissipation(
                &self.dir.join("dissipation").join(format!("{stage}.csv")),
                cfg,
                t,
            )?;
        }
        self.save(stage, cfg, reports.clone(), work, None)?;
        // the stage is checkpointed: its partial state has served
        let partial = self.partial_path(stage);
        if partial.exists() {
            std::fs::remove_file(&partial).map_err(|e| {
                CycleError::Directory(format!("cannot remove {}: {e}", partial.display()))
            })?;
        }
        self.check_stop(stage, secs_before + t0.elapsed().as_secs_f64())?;
        Ok((reports, work))
    }
}

/// Whether what was stored at `path` with `stored` serves a run with `now`: the same
/// parameters but `cycles` and `inflations` (a stage's result does not depend on how many
/// cycles follow it, nor on the other inflations, since every inflation's cycle starts
/// from the prepared packing; so a run resumed with more cycles or more inflations extends
/// the one it finds), or with `pack_only` the same `pack` (the prepared packing depends on
/// the preparation alone, so runs that differ in what follows can share it). Otherwise an
/// error naming the differences.
fn same_run(
    stored: &CycleParams,
    now: &CycleParams,
    pack_only: bool,
    path: &Path,
) -> Result<(), CycleError> {
    // the stored parameters, with what is not compared taken from `now`
    let compared = if pack_only {
        CycleParams {
            pack: stored.pack.clone(),
            ..now.clone()
        }
    } else {
        CycleParams {
            cycles: now.cycles,
            inflations: now.inflations.clone(),
            ..stored.clone()
        }
    };
    if compared == *now {
        return Ok(());
    }
    Err(CycleError::ParamsMismatch {
        differences: param_differences(&compared, now),
        path: path.to_path_buf(),
    })
}

/// The parameters in which `then` (a checkpoint's) and `now` differ, as
/// `pack.pressure_search: "Bracket" → "Enthalpy"` (dotted paths of their JSON form; the
/// first four, and how many more).
fn param_differences(then: &CycleParams, now: &CycleParams) -> String {
    fn walk(path: &str, a: &serde_json::Value, b: &serde_json::Value, out: &mut Vec<String>) {
        use serde_json::Value::Object;
        match (a, b) {
            (Object(x), Object(y)) => {
                let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
                keys.sort();
                keys.dedup();
                let null = serde_json::Value::Null;
                for k in keys {
                    let p = if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    };
                    walk(
                        &p,
                        x.get(k).unwrap_or(&null),
                        y.get(k).unwrap_or(&null),
                        out,
                    );
                }
            }
            _ if a != b => {
                let show = |v: &serde_json::Value| {
                    if v.is_null() {
                        "(absent)".to_string()
                    } else {
                        v.to_string()
                    }
                };
                out.push(format!("{path}: {} → {}", show(a), show(b)))
            }
            _ => {}
        }
    }
    let (Ok(a), Ok(b)) = (serde_json::to_value(then), serde_json::to_value(now)) else {
        return "unknown".into();
    };
    let mut out = Vec::new();
    walk("", &a, &b, &mut out);
    let more = out.len().saturating_sub(4);
    out.truncate(4);
    let mut s = out.join("; ");
    if more > 0 {
        s.push_str(&format!("; and {more} more"));
    }
    s
}

fn energy_of(cfg: &Config, params: &CycleParams) -> Result<Observables, CycleError> {
    Ok(observe(cfg, params.pack.contact)?.0)
}

/// The label of an inflation's stages and files (`eps-0.1500`).
pub fn stage_tag(eps: f64) -> String {
    format!("eps-{eps:.4}")
}

/// Check the whole of `params` before any work: the preparation (N, radii, target, contact
/// law, minimiser, its dynamics), the cycle's dynamics, the inertial stage, the inflations
/// (each in (0, 1), with distinct stage labels), the sub-steps, the bin width (against the
/// annulus when its width is known) and the fit options.
pub fn validate(params: &CycleParams) -> Result<(), CycleError> {
    let bad = |m: String| Err(CycleError::BadParameter(m));
    params
        .pack
        .validate()
        .map_err(|e| CycleError::BadParameter(format!("preparation: {e}")))?;
    if let Dynamics::Dem(d) = &params.dynamics {
        d.params
            .validate()
            .map_err(|e| CycleError::BadParameter(format!("cycle dynamics: {e}")))?;
        if let Some(h) = &d.handoff {
            if !(h.f_max > 0.0 && h.f_max.is_finite())
                || h.kinetic_per_disk.is_nan()
                || h.kinetic_per_disk <= 0.0
            {
                return bad(format!(
                    "cycle dynamics: the hand-off bounds f_max = {}, kinetic_per_disk = {} must be positive",
                    h.f_max, h.kinetic_per_disk
                ));
            }
        }
    }
    if let Some(ip) = &params.inertial {
        ip.validate()
            .map_err(|e| CycleError::BadParameter(format!("inertial stage: {e}")))?;
    }
    if params.inflations.is_empty() {
        return bad("give at least one inflation".into());
    }
    let mut tags: Vec<(String, f64)> = Vec::new();
    for &e in &params.inflations {
        if !(e > 0.0 && e < 1.0) {
            return bad(format!(
                "inflation {e} must be a fraction in (0, 1), e.g. 0.15 for 15 % (ε ≥ 1 would at least double the central disk, which then overlaps its neighbours by more than their size)"
            ));
        }
        let tag = stage_tag(e);
        if let Some((_, other)) = tags.iter().find(|(t, _)| *t == tag) {
            return bad(if *other == e {
                format!("inflation {e} is given twice")
            } else {
                format!(
                    "inflations {other} and {e} share the stage label {tag} (labels keep 4 decimals), so their files would overwrite each other: make them differ by at least 1e-4"
                )
            });
        }
        tags.push((tag, e));
    }
    if params.substeps == 0 {
        return bad("substeps must be at least 1".into());
    }
    if params.cycles == 0 || params.cycles > MAX_CYCLES {
        return bad(format!(
            "cycles = {} must be between 1 and {MAX_CYCLES} (each cycle is an inflation and a deflation of the same ε, the next starting where the last ended)",
            params.cycles
        ));
    }
    if !(params.bin_width > 0.0 && params.bin_width.is_finite()) {
        return bad(format!("bin width {} must be positive", params.bin_width));
    }
    // the annulus is known for a fixed wall radius or Φ; for a pressure target it is at
    // most as wide as at Φ = 0.5, far below jamming
    let r_out = match params.pack.target {
        amorph_packing::Target::Pressure { .. } => {
            amorph_packing::r_out_for_phi(params.pack.disk_area(), params.pack.r_in, 0.5)
        }
        _ => params.pack.start_r_out(),
    };
    check_bin_width(params.bin_width, params.pack.r_in, r_out)?;
    params
        .fit
        .validate()
        .map_err(|e| CycleError::BadParameter(format!("fit options: {e}")))?;
    Ok(())
}

fn check_bin_width(w: f64, r_in: f64, r_out: f64) -> Result<(), CycleError> {
    if w > r_out - r_in {
        return Err(CycleError::BadParameter(format!(
            "bin width {w} is wider than the annulus (r_in = {r_in}, r_out = {r_out:.4}: {:.4} wide), so the profiles would have a single bin and no fit could be made; give a bin width of a few disk diameters (default 2.2)",
            r_out - r_in
        )));
    }
    Ok(())
}

/// Run the cycle of `params` in directory `dir` (created if needed). With `resume`,
/// finished stages are read from `dir/checkpoints`; without it, a directory that already
/// holds a run is an error. `events` sees progress and may stop the run after any stage.
pub fn run_cycle(
    params: &CycleParams,
    dir: &Path,
    resume: bool,
    events: &mut dyn FnMut(&CycleEvent) -> ControlFlow<()>,
) -> Result<CycleResults, CycleError> {
    // everything is checked before anything is created, so a refused run leaves nothing
    validate(params)?;
    if matches!(params.dynamics, Dynamics::Dem(_)) {
        snapshot_secs()?;
    }
    crate::lock::refuse_if_live(dir)?;
    check_directory(dir, resume)?;
    std::fs::create_dir_all(dir)
        .map_err(|e| CycleError::Directory(format!("cannot create {}: {e}", dir.display())))?;
    // held until this function returns, on success or error
    let _lock = crate::lock::RunLock::acquire(dir, &mut |m| {
        let _ = events(&CycleEvent::Note(m));
    })?;
    if resume {
        let removed = remove_stale_temporaries(dir);
        if removed > 0 {
            let _ = events(&CycleEvent::Note(&format!(
                "removed {removed} temporary file(s) left by an interrupted write in {}",
                dir.display()
            )));
        }
    }
    // a finished run resumed with other parameters would compute the new stages and
    // replace its results.json with theirs: refused (more cycles extend the run)
    if resume && let Ok(bytes) = std::fs::read(dir.join("results.json")) {
        let old = serde_json::from_slice::<serde_json::Value>(&bytes)
            .ok()
            .and_then(|v| serde_json::from_value::<CycleParams>(v.get("params")?.clone()).ok());
        if let Some(old) = old {
            same_run(&old, params, false, &dir.join("results.json"))?;
            // more inflations extend a finished run; fewer would replace its results.json
            // by one without the rows of the others
            let dropped: Vec<String> = old
                .inflations
                .iter()
                .filter(|e| !params.inflations.contains(e))
                .map(|e| format!("{e}"))
                .collect();
            if !dropped.is_empty() {
                return Err(CycleError::ParamsMismatch {
                    differences: format!(
                        "inflations: {:?} → {:?}, without {} (resume with all of the run's inflations, plus any new ones, to extend it)",
                        old.inflations,
                        params.inflations,
                        dropped.join(", ")
                    ),
                    path: dir.join("results.json"),
                });
            }
        }
    }
    for sub in ["checkpoints", "configs", "profiles", "dissipation"] {
        std::fs::create_dir_all(dir.join(sub)).map_err(|e| {
            CycleError::Directory(format!("cannot create {}: {e}", dir.join(sub).display()))
        })?;
    }
    let mut ctx = Ctx {
        params,
        dir: dir.to_path_buf(),
        resume,
        events,
        timing: Vec::new(),
    };

    // 1–2: prepare
    let packing = match ctx.load("prepared")? {
        Some(c) => {
            let pk = c.packing.ok_or_else(|| {
                CycleError::Directory("prepared checkpoint holds no packing".into())
            })?;
            // a checkpoint shared from another run directory comes without its config file
            if !dir.join("configs/prepared.cbor").exists() {
                ctx.write_config("prepared", &pk.config)?;
            }
            pk
        }
        None => {
            let _ = (ctx.events)(&CycleEvent::Stage("prepare"));
            let t0 = Instant::now();
            let path = ctx.partial_path("prepared");
            let resume_prep = ctx.load_prep_partial(&path)?;
            // the preparation's wall time before a kill, up to its snapshot
            let secs_before = resume_prep.as_ref().map_or(0.0, |s| {
                s.relaxations.iter().map(|r| r.seconds).sum::<f64>() + s.seconds()
            });
            let every_secs = snapshot_secs()?;
            let events = &mut *ctx.events;
            let mut store = PrepStore {
                path: path.clone(),
                every_secs,
                last_save: Instant::now(),
                resume: resume_prep,
                pack: &params.pack,
            };
            let pk = pack_resumable(&params.pack, Some(&mut store), &mut |p| {
                let _ = events(&CycleEvent::Relax(p));
            })
            .map_err(|e| CycleError::Packing {
                stage: "prepare".into(),
                error: e,
            })?;
            ctx.save(
                "prepared",
                &pk.config,
                pk.relaxations.clone(),
                0.0,
                Some(pk.clone()),
            )?;
            // the preparation is checkpointed: its snapshot has served
            if path.exists() {
                std::fs::remove_file(&path).map_err(|e| {
                    CycleError::Directory(format!("cannot remove {}: {e}", path.display()))
                })?;
            }
            ctx.check_stop("prepared", secs_before + t0.elapsed().as_secs_f64())?;
            pk
        }
    };
    let x_b = packing.config.clone();
    let (obs_b, counts_b) = observe(&x_b, params.pack.contact)?;
    let r_in = x_b.r_in;
    let r_out = x_b.r_out;
    let area = x_b.area();
    let k = params.substeps;
    // the pressure search decided the annulus: check the bins against it (the prepared
    // packing is checkpointed, so a rerun with a narrower bin resumes from it)
    check_bin_width(params.bin_width, r_in, r_out)?;

    let mut rows = Vec::new();
    let mut per_cycle = Vec::new();
    for &eps in &params.inflations {
        let eps_tag = stage_tag(eps);
        // cycle c starts where cycle c − 1 ended; the first cycle keeps the stage and
        // file names of a one-cycle run, so a one-cycle run's files are unchanged
        let mut x_start = x_b.clone();
        let (mut obs_start, mut counts_start) = (obs_b.clone(), counts_b.clone());
        for c in 1..=params.cycles {
            let tag = if c == 1 {
                eps_tag.clone()
            } else {
                format!("{eps_tag}-cycle{c}")
            };
            // 3: inflate (K sub-steps), relax
            let up: Vec<f64> = (1..=k)
                .map(|j| r_in * (1.0 + eps * j as f64 / k as f64))
                .collect();
            let down: Vec<f64> = (0..k)
                .rev()
                .map(|j| r_in * (1.0 + eps * j as f64 / k as f64))
                .collect();
            let mut x_1 = x_start.clone();
            let (rep1, w_in) = ctx.relax_stage(&format!("{tag}-inflated"), &mut x_1, &up)?;
            let (obs_1, counts_1) = observe(&x_1, params.pack.contact)?;
            // 4: deflate, relax
            let mut x_f = x_1.clone();
            let (rep2, w_out) = ctx.relax_stage(&format!("{tag}-final"), &mut x_f, &down)?;
            let (obs_f, counts_f) = observe(&x_f, params.pack.contact)?;
            let analysis = analyse_cycle(
                eps,
                [
                    RelaxedState {
                        config: &x_start,
                        observables: &obs_start,
                        counts: &counts_start,
                    },
                    RelaxedState {
                        config: &x_1,
                        observables: &obs_1,
                        counts: &counts_1,
                    },
                    RelaxedState {
                        config: &x_f,
                        observables: &obs_f,
                        counts: &counts_f,
                    },
                ],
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
                params.bin_width,
                &params.fit,
            )?;
            analysis.write_profiles(dir, &tag)?;
            if params.cycles > 1 {
                per_cycle.push(CycleRecord {
                    inflation: eps,
                    cycle: c,
                    e_start: obs_start.energy,
                    p_start: obs_start.pressure,
                    delta_e_percent_of_e_b: 100.0 * (obs_start.energy - obs_f.energy)
                        / obs_b.energy,
                    cumulative_delta_e_percent: 100.0 * (obs_b.energy - obs_f.energy)
                        / obs_b.energy,
                    rearranged_fraction: rearranged_fraction(&x_start, &x_f),
                    row: analysis.row.clone(),
                });
            }
            if c == 1 {
                rows.push(analysis.row);
            }
            x_start = x_f;
            obs_start = obs_f;
            counts_start = counts_f;
        }
    }
    if params.cycles > 1 {
        write_per_cycle_csv(&dir.join("per-cycle.csv"), &per_cycle)?;
    }
    let results = CycleResults {
        version: format!("amorph {}", env!("CARGO_PKG_VERSION")),
        params: params.clone(),
        prepared: obs_b,
        area,
        rows,
        per_cycle,
    };
    let json = serde_json::to_vec_pretty(&results)
        .map_err(|e| CycleError::Io(io::IoError::Encode(e.to_string())))?;
    io::write_atomic(&dir.join("results.json"), &json)?;
    Ok(results)
}

/// `timing.json`: each stage's wall time, in seconds. Written as each stage finishes; a
/// stage loaded from its checkpoint keeps the time it took when it ran (an earlier
/// invocation's entry), so that the file of a run killed and resumed, or extended by more
/// inflations, has every stage.
fn write_timing(dir: &Path, stages: &[(String, f64)]) -> Result<(), CycleError> {
    let path = dir.join("timing.json");
    let mut timing: std::collections::BTreeMap<String, f64> = std::fs::read(&path)
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .unwrap_or_default();
    timing.extend(stages.iter().cloned());
    let tj = serde_json::to_vec_pretty(&timing)
        .map_err(|e| CycleError::Io(io::IoError::Encode(e.to_string())))?;
    io::write_atomic(&path, &tj)?;
    Ok(())
}

/// The per-cycle table of a many-cycle run, one line per cycle, for plotting.
fn write_per_cycle_csv(path: &Path, records: &[CycleRecord]) -> Result<(), CycleError> {
    let mut s = String::from(
        "inflation,cycle,e_start,e_1,e_f,p_start,p_f,delta_e_percent_of_e_b,cumulative_delta_e_percent,delta_p_percent,kappa_e,kappa_o,chi2_dof,rearranged_fraction,fire_steps,dem_steps\n",
    );
    for r in records {
        s.push_str(&format!(
            "{:?},{},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{},{}\n",
            r.inflation,
            r.cycle,
            r.e_start,
            r.row.e_1,
            r.row.e_f,
            r.p_start,
            r.row.p_f,
            r.delta_e_percent_of_e_b,
            r.cumulative_delta_e_percent,
            r.row.delta_p_percent,
            r.row.kappa_e,
            r.row.kappa_o,
            r.row.chi2_dof,
            r.rearranged_fraction,
            r.row.fire_steps[0] + r.row.fire_steps[1],
            r.row.dem_steps[0] + r.row.dem_steps[1],
        ));
    }
    io::write_atomic(path, s.as_bytes())?;
    Ok(())
}

/// Whether `dir` holds a run (or the start of one): `checkpoints/`, `results.json` or a lock.
pub fn is_run_directory(dir: &Path) -> bool {
    dir.join("checkpoints").is_dir()
        || dir.join("results.json").is_file()
        || dir.join(crate::lock::LOCK_FILE).exists()
}

/// A run goes into a new or empty directory, or (with `resume`) into a run directory;
/// never into a directory of other files, and never over a run without `resume`.
fn check_directory(dir: &Path, resume: bool) -> Result<(), CycleError> {
    if dir.exists() && !dir.is_dir() {
        return Err(CycleError::Directory(format!(
            "{} exists and is not a directory; choose another run directory",
            dir.display()
        )));
    }
    if !resume && (dir.join("checkpoints").exists() || dir.join("results.json").exists()) {
        return Err(CycleError::Directory(format!(
            "{} already holds a run; resume it to continue, or choose another run directory",
            dir.display()
        )));
    }
    if dir.is_dir() && !is_run_directory(dir) {
        let mut entries = std::fs::read_dir(dir)
            .map_err(|e| CycleError::Directory(format!("cannot read {}: {e}", dir.display())))?;
        if let Some(first) = entries.next() {
            let name = first.map_or_else(
                |_| "?".into(),
                |e| e.file_name().to_string_lossy().into_owned(),
            );
            return Err(CycleError::Directory(format!(
                "{} is not empty (it holds {name:?}, …) and is not a run directory (no checkpoints/ or results.json): a run would mix its files with those; choose a new or empty run directory",
                dir.display()
            )));
        }
    }
    Ok(())
}

/// Remove the temporary files of atomic writes (`.NAME.PID.K.tmp`, amorph-io) that a
/// killed run left in the run directory and its subdirectories; returns how many. Called
/// with the lock held, so no live writer owns them.
fn remove_stale_temporaries(dir: &Path) -> usize {
    let mut removed = 0;
    for d in [
        dir.to_path_buf(),
        dir.join("checkpoints"),
        dir.join("configs"),
        dir.join("profiles"),
        dir.join("dissipation"),
    ] {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries.flatten() {
            let name = e.file_name();
            let name = name.to_string_lossy();
            if io::is_temporary_name(&name)
                && e.file_type().is_ok_and(|t| t.is_file())
                && std::fs::remove_file(e.path()).is_ok()
            {
                removed += 1;
            }
        }
    }
    removed
}

/// Per-disk energy removed by the dampers in one stage, with the disk's position at the
/// end of the stage: `id,x,y,radius,dissipated_normal,dissipated_viscous` (id from 1, as
/// LAMMPS's; the central disk is not listed).
fn write_dissipation(path: &Path, cfg: &Config, t: &[[f64; 2]]) -> Result<(), CycleError> {
    let mut s = String::from("id,x,y,radius,dissipated_normal,dissipated_viscous\n");
    for (i, (p, d)) in cfg.pos.iter().zip(t).enumerate() {
        s.push_str(&format!(
            "{},{:?},{:?},{:?},{:?},{:?}\n",
            i + 1,
            p.x,
            p.y,
            cfg.radius[i],
            d[0],
            d[1]
        ));
    }
    io::write_atomic(path, s.as_bytes())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use amorph_contact::DVec2;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("amorph-run-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    fn refused(p: &CycleParams) -> String {
        match validate(p) {
            Err(CycleError::BadParameter(m)) => m,
            other => panic!("expected a BadParameter, got {other:?}"),
        }
    }

    /// The partial files are written from borrowed mirrors of their structs: the same
    /// bytes as the owned structs (field names and order), so they read back as those.
    #[test]
    fn partial_by_reference_encodes_as_the_owned_one() {
        let pos = vec![DVec2::new(2.0, 0.5), DVec2::new(-3.0, 1.0 / 3.0)];
        let config = Config::new(pos, vec![0.45, 0.65], 0.65, 10.0).unwrap();
        let params = CycleParams::default();
        let tally = Some(vec![[1.0, 2.0]]);
        let owned = Partial {
            magic: PARTIAL_KIND.into(),
            format_version: PARTIAL_VERSION,
            params: params.clone(),
            stage: "eps-0.0500-inflated".into(),
            substep: 2,
            config: config.clone(),
            relax: Vec::new(),
            work: 0.25,
            tally: tally.clone(),
            dem: None,
            fire: None,
        };
        let borrowed = PartialRef {
            magic: PARTIAL_KIND,
            format_version: PARTIAL_VERSION,
            params: &params,
            stage: "eps-0.0500-inflated",
            substep: 2,
            config: &config,
            relax: &[],
            work: 0.25,
            tally: &tally,
            dem: None,
            fire: None,
        };
        assert_eq!(
            io::encode_cbor_checked(&owned).unwrap(),
            io::encode_cbor_checked(&borrowed).unwrap()
        );
        let snapshot = PackSnapshot {
            stage: "enthalpy 1".into(),
            config,
            relaxations: Vec::new(),
            search: Vec::new(),
            compression: Vec::new(),
            p_h: 0.5,
            fire: None,
            dem: None,
        };
        let owned = PrepPartial {
            magic: PREP_PARTIAL_KIND.into(),
            format_version: PREP_PARTIAL_VERSION,
            pack: params.pack.clone(),
            snapshot: snapshot.clone(),
        };
        let borrowed = PrepPartialRef {
            magic: PREP_PARTIAL_KIND,
            format_version: PREP_PARTIAL_VERSION,
            pack: &params.pack,
            snapshot: &snapshot,
        };
        assert_eq!(
            io::encode_cbor_checked(&owned).unwrap(),
            io::encode_cbor_checked(&borrowed).unwrap()
        );
    }

    #[test]
    fn the_whole_run_is_validated_with_reasons() {
        assert!(validate(&CycleParams::default()).is_ok());
        let with = |f: &dyn Fn(&mut CycleParams)| {
            let mut p = CycleParams::default();
            f(&mut p);
            p
        };
        for (p, what) in [
            (with(&|p| p.fit.n_kappa = 0), "n_kappa"),
            (
                with(&|p| p.inflations = vec![0.10001, 0.10004]),
                "eps-0.1000",
            ),
            (with(&|p| p.inflations = vec![0.1, 0.2, 0.1]), "twice"),
            (with(&|p| p.inflations = vec![1.0]), "(0, 1)"),
            (with(&|p| p.bin_width = 1e3), "wider than the annulus"),
            (
                with(&|p| {
                    p.pack.target = amorph_packing::Target::ROut(12.0);
                    p.pack.n = 300;
                    p.bin_width = 12.0;
                }),
                "wider than the annulus",
            ),
            (
                with(&|p| {
                    p.inertial = Some(InertialParams {
                        gamma: -1.0,
                        ..Default::default()
                    })
                }),
                "inertial",
            ),
            (with(&|p| p.pack.n = 3), "too few"),
            (with(&|p| p.cycles = 0), "cycles = 0"),
            (with(&|p| p.cycles = MAX_CYCLES + 1), "between 1 and"),
            (with(&|p| p.pack.contact.kn = -1.0), "k_n"),
        ] {
            let m = refused(&p);
            assert!(m.contains(what), "{what}: {m}");
        }
    }

    #[test]
    fn rearranged_fraction_counts_disks_moved_beyond_a_tenth_of_r1() {
        let pos: Vec<DVec2> = (0..4)
            .map(|i| DVec2::new(3.0 + 2.5 * i as f64, 0.0))
            .collect();
        let a = Config::new(pos.clone(), vec![0.5, 0.5, 0.7, 0.7], 1.0, 20.0).unwrap();
        assert_eq!(rearranged_fraction(&a, &a), 0.0);
        let mut b = a.clone();
        // R1 = 0.5: 0.06 is beyond 0.05, 0.04 is not
        b.pos[0].y += 0.06;
        b.pos[3].x -= 0.04;
        assert_eq!(rearranged_fraction(&a, &b), 0.25);
    }

    #[test]
    fn a_refused_run_creates_nothing() {
        let dir = scratch("refused");
        let p = CycleParams {
            fit: FitOptions {
                n_kappa: 0,
                ..FitOptions::default()
            },
            ..CycleParams::default()
        };
        let e = run_cycle(&p, &dir, false, &mut |_| ControlFlow::Continue(())).unwrap_err();
        assert!(matches!(e, CycleError::BadParameter(_)), "{e}");
        assert!(!dir.exists(), "a refused run left {}", dir.display());
    }

    #[test]
    fn a_directory_of_other_files_is_not_a_run_directory() {
        let dir = scratch("foreign");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("thesis.tex"), "mine").unwrap();
        let e = run_cycle(&CycleParams::default(), &dir, false, &mut |_| {
            ControlFlow::Continue(())
        })
        .unwrap_err();
        assert!(e.to_string().contains("not a run directory"), "{e}");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        // nor with --resume
        assert!(
            run_cycle(&CycleParams::default(), &dir, true, &mut |_| {
                ControlFlow::Continue(())
            })
            .is_err()
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Keeps every snapshot of a preparation (a snapshot at each opportunity).
    #[derive(Default)]
    struct Recorder(Vec<PackSnapshot>);

    impl PackStore for Recorder {
        fn take(&mut self) -> Option<PackSnapshot> {
            None
        }
        fn save(&mut self, s: &PackSnapshot) -> Result<(), String> {
            self.0.push(s.clone());
            Ok(())
        }
        fn every_secs(&self) -> f64 {
            0.0
        }
    }

    fn positions_bits(c: &Config) -> Vec<u64> {
        c.pos
            .iter()
            .flat_map(|p| [p.x.to_bits(), p.y.to_bits()])
            .chain([c.r_out.to_bits()])
            .collect()
    }

    /// A stepwise compression to P = 20, branched from inside the last step of the same
    /// compression to P = 1 (the step whose pressure first exceeded 1), is bitwise the
    /// uninterrupted compression to 20: the same packing, compression steps and
    /// search. What the branch refuses is refused with its reason.
    #[test]
    fn a_compression_branched_to_a_higher_pressure_is_the_uninterrupted_one() {
        let at = |p: f64| PackParams {
            n: 300,
            seed: 3,
            target: Target::Pressure { p, rel_tol: 0.02 },
            route: amorph_packing::Route::Compress {
                step: 0.01,
                phi_dilute: 0.80,
            },
            pressure_search: amorph_packing::PressureSearch::Bracket,
            ..PackParams::default()
        };
        let (lo, hi) = (at(1.0), at(20.0));
        let mut rec = Recorder::default();
        let low = pack_resumable(&lo, Some(&mut rec), &mut |_| {}).unwrap();
        let last = low.compression.len();
        assert!(last >= 3, "a compression of {last} steps says little");
        let snap = rec
            .0
            .iter()
            .rfind(|s| s.stage == format!("compress {last}") && s.steps() > 0)
            .expect("a snapshot inside the last compression step")
            .clone();
        let dir = scratch("branch");
        std::fs::create_dir_all(&dir).unwrap();
        let write = |name: &str, pack: &PackParams, snapshot: &PackSnapshot| {
            let f = dir.join(name);
            io::write_cbor_atomic(
                &f,
                &PrepPartial {
                    magic: PREP_PARTIAL_KIND.into(),
                    format_version: PREP_PARTIAL_VERSION,
                    pack: pack.clone(),
                    snapshot: snapshot.clone(),
                },
            )
            .unwrap();
            f
        };
        let from = write("low.partial.cbor", &lo, &snap);
        let to = dir.join("high/prepared.partial.cbor");
        let note = branch_preparation(&from, &hi, &to).unwrap();
        assert!(note.contains(&format!("compress {last}")), "{note}");
        let branched = pack_with_partial(&hi, &to, true, &mut |_| {}, &mut |_| {}).unwrap();
        let whole = amorph_packing::pack(&hi, &mut |_| {}).unwrap();
        assert!(
            whole.compression.len() > last,
            "P = 20 needs more steps: {:?} and {:?}",
            low.compression
                .iter()
                .map(|s| s.pressure)
                .collect::<Vec<_>>(),
            whole
                .compression
                .iter()
                .map(|s| s.pressure)
                .collect::<Vec<_>>()
        );
        assert!(
            positions_bits(&branched.config) == positions_bits(&whole.config),
            "the branched preparation is another packing"
        );
        assert_eq!(branched.compression, whole.compression);
        assert_eq!(branched.search, whole.search);
        assert!(!to.exists(), "the partial file outlived the preparation");

        let refused = |from: &Path, pack: &PackParams| match branch_preparation(
            from,
            pack,
            &dir.join("x.cbor"),
        ) {
            Err(e) => e.to_string(),
            Ok(n) => panic!("branched: {n}"),
        };
        // not a higher pressure
        assert!(refused(&from, &lo).contains("only a higher target"));
        // another compression (seed) is named
        let e = refused(
            &from,
            &PackParams {
                seed: 4,
                ..hi.clone()
            },
        );
        assert!(e.contains("seed: 3 → 4"), "{e}");
        // another route
        let e = refused(
            &from,
            &PackParams {
                route: amorph_packing::Route::Random,
                ..hi.clone()
            },
        );
        assert!(e.contains("stepwise compression"), "{e}");
        // a snapshot of the pressure search
        let search = rec
            .0
            .iter()
            .find(|s| s.stage.starts_with("P search"))
            .expect("a snapshot of the search");
        let e = refused(&write("search.partial.cbor", &lo, search), &hi);
        assert!(e.contains("pressure search"), "{e}");
        // a run already under way is not overwritten
        std::fs::write(dir.join("x.cbor"), b"mine").unwrap();
        assert!(refused(&from, &hi).contains("already holds"));
        assert_eq!(std::fs::read(dir.join("x.cbor")).unwrap(), b"mine");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
