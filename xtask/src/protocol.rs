//! `cargo xtask protocol`: what the relaxation protocol does to the cycle.
//!
//! Groups of protocols (FIRE, quasi-static FIRE, damped dynamics with contact damping
//! γ_n from under- to overdamped, viscous damping γ_v, the research line's γ_n = 500 +
//! γ_v = 0.9) each run the same cycle on the same prepared packings (one per seed, FIRE
//! with the pressure search; the prepared stage is shared between groups). Per group and
//! ε it reports mean ± standard error over seeds of ΔE %, ΔP %, P_f, κe, κo, χ²/dof,
//! (ΔE/A)/(κo² I), how often E_1 < E_b, and the fraction of disks that rearranged
//! (|X_f − X_b| > 0.1 R1). Writes `target/paper/protocol.{md,csv}` and
//! `target/paper/protocol-runs.csv` (one line per run), over every seed whose run the
//! study's directory holds, not only the seeds this invocation runs; resumable (finished runs are
//! read back, interrupted ones resume from their checkpoints; a run's results.json is
//! written after each of its inflations, so `--report` tabulates a study still running
//! with the inflations it has finished). A run that fails (a
//! relaxation that does not converge, say) does not stop the study: its error goes to
//! its directory's `failed.txt`, the table lists it, later invocations skip it until
//! that file is deleted, and the invocation ends with an error naming it (after its
//! table; `--report` only tabulates and succeeds). A run another process holds (its directory is locked) is
//! skipped, not recorded as failed.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use amorph_cycle::{CycleParams, CycleResults, run_cycle};
use amorph_fire::{AdaptiveDtMax, FireParams};
use amorph_packing::{
    Anneal, DemParams, DemRelax, Dynamics, ForceMeasure, Handoff, PackParams, PressureSearch,
    Route, Target,
};
use anyhow::Context;

/// Arguments of `cargo xtask protocol`.
#[derive(clap::Args, Clone, Debug)]
pub struct ProtocolArgs {
    /// Paper size (N = 80,000) instead of the reduced default (N = 10,000).
    #[arg(long)]
    full: bool,
    /// Number of disks (overrides the default).
    #[arg(long)]
    n: Option<usize>,
    /// Run seeds 1..=S (or --seed-from..=S).
    #[arg(long, default_value_t = 6)]
    seeds: u64,
    /// Start at this seed instead of 1 (so that a second process can take the last seeds
    /// of a study). Whatever the range, the tables hold every seed of the study whose
    /// run has finished (or failed) on disk.
    #[arg(long, default_value_t = 1)]
    seed_from: u64,
    /// Inflations ε: runs lacking one are extended by it, and the tables show these. The
    /// runs CSV keeps every inflation the runs have, asked for or not.
    #[arg(long, value_delimiter = ',', default_value = "0.05,0.25")]
    inflations: Vec<f64>,
    /// Target pressure of the preparation.
    #[arg(long, default_value_t = 0.41)]
    pressure: f64,
    /// Run only these groups (names as in the table); default: all but fire-qs100 and the
    /// checks of another group (fire-adapt, fire-adapt-rr1024, visc-1-late,
    /// visc-1-dt2.5e-4, research-dt5e-4, research-dt1e-5, research-total, research-qs10).
    #[arg(long, value_delimiter = ',')]
    groups: Option<Vec<String>>,
    /// Only tabulate the runs that have finished (run nothing), e.g. while several
    /// processes share the study.
    #[arg(long)]
    report: bool,
    /// Tabulate and plot the runs of a runs CSV written by this study (e.g. the committed
    /// `docs/figures/protocol-n80000-runs.csv`, whose runs live in several directories)
    /// instead of the run directories; runs nothing. Repeat it to pool the CSVs of one
    /// study made in several sessions or on several machines (a run in two of them must
    /// be the same run, to the bit). `--n`, `--pressure` and `--groups` name the output
    /// and choose the groups, as for a run.
    #[arg(long, value_name = "CSV")]
    from_runs: Vec<PathBuf>,
    /// Preparation: `random` (placement, FIRE, pressure search), `compress` (the
    /// research line's stepwise compression of the wall by 0.05 from Φ = 0.80, FIRE after
    /// each step, then the pressure search), `compress-dem` (the same compression with each
    /// step relaxed as the research line prepares: γ_n = 500 + γ_v = 0.4, dt = 10⁻⁴, to
    /// rest, then FIRE) or `anneal` (random, then 3 cycles of a 5 % inflation, then the
    /// pressure search again).
    #[arg(long, default_value = "random", value_parser = ["random", "compress", "compress-dem", "anneal"])]
    prep: String,
    /// Stiffness of the outer wall as a multiple of k_n (the research line's: 5).
    #[arg(long, default_value_t = 1.0)]
    wall_kn_factor: f64,
    /// Time step of the `compress-dem` preparation's damped steps (the research line's
    /// 10⁻⁵; 5·10⁻⁴ is stable with the 5× wall and takes a fifth of the default's steps).
    #[arg(long, default_value_t = 1e-4, value_parser = positive_dt)]
    prep_dt: f64,
    /// Start the seed's preparation from FILE: a snapshot of the same stepwise compression
    /// (`--prep compress` or `compress-dem`) to a lower pressure, taken inside its
    /// compression (that run's `checkpoints/prepared.partial.cbor`, or a committed one in
    /// `data/checkpoints/`, unpacked). The steps up to there are the ones this pressure's
    /// compression makes, to the bit, so a study at P = 30 need not redo the hours of a
    /// P = 0.41 study's compression. One seed only (`--seed-from S --seeds S`); used when
    /// the seed's preparation has not started, ignored once it has.
    #[arg(long, value_name = "FILE")]
    prep_from: Option<PathBuf>,
}

/// A time step: a finite number > 0.
fn positive_dt(v: &str) -> Result<f64, String> {
    match v.trim().parse::<f64>() {
        Ok(x) if x > 0.0 && x.is_finite() => Ok(x),
        _ => Err(format!(
            "{v:?} is not a time step: give a finite number > 0, e.g. 5e-4"
        )),
    }
}

impl ProtocolArgs {
    /// What distinguishes this study's directory and tables from the default one: the
    /// preparation and the wall, when they are not the defaults.
    fn variant(&self) -> String {
        let mut v = String::new();
        if self.prep != "random" {
            v.push('-');
            v.push_str(&self.prep);
        }
        if self.wall_kn_factor != 1.0 {
            let _ = write!(v, "-wall{}", self.wall_kn_factor);
        }
        if self.prep == "compress-dem" && self.prep_dt != 1e-4 {
            let _ = write!(v, "-dt{:e}", self.prep_dt);
        }
        v
    }

    fn apply_prep(&self, pack: &mut PackParams) {
        pack.contact.wall_kn_factor = self.wall_kn_factor;
        match self.prep.as_str() {
            "compress" | "compress-dem" => {
                pack.route = Route::Compress {
                    step: 0.05,
                    phi_dilute: 0.80,
                };
                if self.prep == "compress-dem" {
                    pack.dynamics = dem(self.prep_dt, 500.0, 0.4, Handoff::default());
                }
            }
            "anneal" => {
                pack.anneal = Some(Anneal {
                    cycles: 3,
                    inflation: 0.05,
                })
            }
            _ => {}
        }
    }
}

/// One protocol: a name, what it is, and how it changes the cycle's parameters.
struct Group {
    name: &'static str,
    what: String,
    dynamics: Dynamics,
    substeps: usize,
    /// The FIRE of the cycle's relaxations (the preparation, shared by the groups, keeps
    /// the study's own).
    cycle_fire: CycleFire,
}

/// How a group's cycle relaxations change the preparation's FIRE.
#[derive(Clone, Copy)]
enum CycleFire {
    /// The preparation's FIRE, unchanged.
    Prep,
    /// dt_max from the contacts' stiffness (0.9 of the Gershgorin stable step), and
    /// optionally FIRE's restarts by regions of that many disks.
    Adaptive { restart_region: Option<u32> },
}

fn dem(dt: f64, gamma_n: f64, gamma_viscous: f64, handoff: Handoff) -> Dynamics {
    Dynamics::Dem(DemRelax {
        params: DemParams {
            dt,
            gamma_n,
            gamma_viscous,
            limit_damping: false,
        },
        handoff: Some(handoff),
        ..DemRelax::default()
    })
}

fn groups() -> Vec<Group> {
    let quiet = Handoff::default();
    // contact damping alone does not bring a packing near jamming to rest (measured with
    // LAMMPS): the trajectory runs for 10⁵ steps, then FIRE finishes
    let timed = Handoff {
        after_steps: 100_000,
        ..Handoff::default()
    };
    let mut g = vec![
        Group {
            name: "fire",
            what: "FIRE, instantaneous radius change".into(),
            dynamics: Dynamics::Fire,
            substeps: 1,
            cycle_fire: CycleFire::Prep,
        },
        Group {
            name: "fire-qs10",
            what: "FIRE, 10 relaxed sub-steps".into(),
            dynamics: Dynamics::Fire,
            substeps: 10,
            cycle_fire: CycleFire::Prep,
        },
        Group {
            name: "fire-qs100",
            what: "FIRE, 100 relaxed sub-steps".into(),
            dynamics: Dynamics::Fire,
            substeps: 100,
            cycle_fire: CycleFire::Prep,
        },
        Group {
            name: "fire-adapt",
            what: "FIRE with dt_max from the contacts' stiffness (0.9 of the Gershgorin stable step), instantaneous radius change".into(),
            dynamics: Dynamics::Fire,
            substeps: 1,
            cycle_fire: CycleFire::Adaptive { restart_region: None },
        },
        Group {
            name: "fire-adapt-rr1024",
            what: "fire-adapt with FIRE's restarts by regions of 1024 disks (docs/physics.md §2.2), instantaneous radius change".into(),
            dynamics: Dynamics::Fire,
            substeps: 1,
            cycle_fire: CycleFire::Adaptive {
                restart_region: Some(1024),
            },
        },
    ];
    for (name, gn, dt) in [
        ("dem-gn50", 50.0, 5e-4),
        ("dem-gn500", 500.0, 5e-4),
        ("dem-gn5000", 5000.0, 5e-4),
        ("dem-gn50000", 50000.0, 1e-4),
    ] {
        g.push(Group {
            name,
            what: format!(
                "γ_n = {gn}, dt = {dt:e}, 10⁵ steps (or rest: F_max < 10⁻³, KE/N < 10⁻⁸), then FIRE"
            ),
            dynamics: dem(dt, gn, 0.0, timed),
            substeps: 1,
            cycle_fire: CycleFire::Prep,
        });
    }
    for (name, gv) in [("visc-0.1", 0.1), ("visc-1", 1.0), ("visc-10", 10.0)] {
        g.push(Group {
            name,
            what: format!(
                "γ_v = {gv} only, dt = 5e-4, to rest (F_max < 10⁻³, KE/N < 10⁻⁸), then FIRE"
            ),
            dynamics: dem(5e-4, 0.0, gv, quiet),
            substeps: 1,
            cycle_fire: CycleFire::Prep,
        });
    }
    // the same viscous damping at half the time step: does ΔE depend on dt?
    g.push(Group {
        name: "visc-1-dt2.5e-4",
        what: "γ_v = 1 only, dt = 2.5e-4 (half visc-1's), to rest (F_max < 10⁻³, KE/N < 10⁻⁸), then FIRE"
            .into(),
        dynamics: dem(2.5e-4, 0.0, 1.0, quiet),
        substeps: 1,
        cycle_fire: CycleFire::Prep,
    });
    // the same viscous damping with a 100× later hand-off: does FIRE's part matter?
    g.push(Group {
        name: "visc-1-late",
        what:
            "γ_v = 1 only, dt = 5e-4, hand-off 100× later (F_max < 10⁻⁵, KE/N < 10⁻¹²), then FIRE"
                .into(),
        dynamics: dem(
            5e-4,
            0.0,
            1.0,
            Handoff {
                f_max: 1e-5,
                kinetic_per_disk: 1e-12,
                after_steps: 0,
            },
        ),
        substeps: 1,
        cycle_fire: CycleFire::Prep,
    });
    g.push(Group {
        name: "research",
        what: "research line: γ_n = 500 + γ_v = 0.9, dt = 1e-4 (theirs 1e-5), to rest, then FIRE"
            .into(),
        dynamics: dem(1e-4, 500.0, 0.9, quiet),
        substeps: 1,
        cycle_fire: CycleFire::Prep,
    });
    // the same at 5× the time step (dem-gn500's): does the research group's ΔE depend on dt?
    g.push(Group {
        name: "research-dt5e-4",
        what: "research line at dt = 5e-4 (5× the research group's): γ_n = 500 + γ_v = 0.9, to rest, then FIRE"
            .into(),
        dynamics: dem(5e-4, 500.0, 0.9, quiet),
        substeps: 1,
        cycle_fire: CycleFire::Prep,
    });
    // the paper's stopping rule: the "resultant force" on each disk (LAMMPS's fmax: the
    // dampers' forces included) below f_tol, checked every step, no FIRE. In overdamped
    // creep the viscous force balances the elastic one, so this can stop a packing that
    // still moves; does that change ΔE and ΔP?
    g.push(Group {
        name: "research-total",
        what: "research damping at dt = 5e-4 (γ_n = 500 + γ_v = 0.9), stopped when the total force (dampers included) on every disk is below f_tol, no FIRE"
            .into(),
        dynamics: Dynamics::Dem(DemRelax {
            params: DemParams {
                dt: 5e-4,
                gamma_n: 500.0,
                gamma_viscous: 0.9,
                limit_damping: false,
            },
            stop_on: ForceMeasure::Total,
            handoff: None,
            ..DemRelax::default()
        }),
        substeps: 1,
        cycle_fire: CycleFire::Prep,
    });
    // the inflation in 10 equal sub-steps, each relaxed to rest by the same damped
    // dynamics: no single shock, the quasi-static limit of a ramped radius (LAMMPS's
    // `fix adapt`); does the wave an instantaneous inflation sends out decide ΔE?
    g.push(Group {
        name: "research-qs10",
        what: "research damping at dt = 5e-4 (γ_n = 500 + γ_v = 0.9), the radius changed in 10 sub-steps, each relaxed to rest, then FIRE"
            .into(),
        dynamics: dem(5e-4, 500.0, 0.9, quiet),
        substeps: 10,
        cycle_fire: CycleFire::Prep,
    });
    // the research line's own time step, 10× fewer than the research group's: 10× the steps
    g.push(Group {
        name: "research-dt1e-5",
        what: "research line at its own dt = 1e-5 (a tenth of the research group's): γ_n = 500 + γ_v = 0.9, to rest, then FIRE"
            .into(),
        dynamics: dem(1e-5, 500.0, 0.9, quiet),
        substeps: 1,
        cycle_fire: CycleFire::Prep,
    });
    g
}

/// The group a check group is measured against, on the same packings: the paired table
/// of [`paired_table`] compares the two seed by seed.
fn partner(name: &str) -> Option<&'static str> {
    match name {
        "fire-qs10" | "fire-qs100" | "fire-adapt" => Some("fire"),
        "fire-adapt-rr1024" => Some("fire-adapt"),
        "visc-1-late" | "visc-1-dt2.5e-4" => Some("visc-1"),
        "research-dt5e-4" | "research-dt1e-5" => Some("research"),
        "research-total" | "research-qs10" => Some("research-dt5e-4"),
        _ => None,
    }
}

/// Whether a study without `--groups` runs this group: the check groups (those with a
/// [`partner`]) run only when named, except fire-qs10, the quasi-static limit the study
/// reports by default.
fn runs_by_default(name: &str) -> bool {
    name == "fire-qs10" || partner(name).is_none()
}

/// For each chosen check group whose partner ([`partner`]) is chosen too, and each ε:
/// the runs of both on the same seeds (the same prepared packing), the mean ± standard
/// error of the difference of ΔE % and of ΔP % (group minus partner), on how many seeds
/// ΔE has the same sign and agrees to 0.5 points, and the runs. Empty when no pair has
/// a seed in common.
fn paired_table(chosen: &[&Group], rows: &[RunRow], inflations: &[f64]) -> String {
    let mut md = String::new();
    for g in chosen {
        let Some(p) = partner(g.name) else { continue };
        if !chosen.iter().any(|c| c.name == p) {
            continue;
        }
        for &eps in inflations {
            let mut pairs: Vec<(u64, &RunRow, &RunRow)> = rows
                .iter()
                .filter(|r| r.group == g.name && r.eps == eps)
                .filter_map(|r| {
                    rows.iter()
                        .find(|q| q.group == p && q.eps == eps && q.seed == r.seed)
                        .map(|q| (r.seed, r, q))
                })
                .collect();
            if pairs.is_empty() {
                continue;
            }
            pairs.sort_by_key(|x| x.0);
            let d_e: Vec<f64> = pairs
                .iter()
                .map(|(_, r, q)| r.delta_e_percent - q.delta_e_percent)
                .collect();
            let d_p: Vec<f64> = pairs
                .iter()
                .map(|(_, r, q)| r.delta_p_percent - q.delta_p_percent)
                .collect();
            let same_sign = pairs
                .iter()
                .filter(|(_, r, q)| (r.delta_e_percent >= 0.0) == (q.delta_e_percent >= 0.0))
                .count();
            let close = d_e.iter().filter(|d| d.abs() <= 0.5).count();
            let runs = pairs
                .iter()
                .map(|(s, r, q)| {
                    format!("{s}: {:.2} / {:.2}", r.delta_e_percent, q.delta_e_percent)
                })
                .collect::<Vec<_>>()
                .join("; ");
            let _ = writeln!(
                md,
                "| {} | {p} | {eps} | {} | {} | {} | {same_sign}/{} | {close}/{} | {runs} |",
                g.name,
                pairs.len(),
                fmt_ms(&d_e, 2),
                fmt_ms(&d_p, 2),
                pairs.len(),
                pairs.len()
            );
        }
    }
    if md.is_empty() {
        return md;
    }
    format!(
        "\nPaired by seed (the same prepared packing): the check group minus the group it checks.\n\n| group | against | ε | seeds | ΔE % difference | ΔP % difference | same sign of ΔE | within 0.5 points | ΔE % per seed (group / against) |\n|---|---|---|---|---|---|---|---|---|\n{md}"
    )
}

/// One run's numbers for the tables.
#[derive(Clone, Debug)]
pub(crate) struct RunRow {
    pub(crate) group: String,
    pub(crate) seed: u64,
    pub(crate) eps: f64,
    pub(crate) delta_e_percent: f64,
    pub(crate) delta_p_percent: f64,
    pub(crate) e_b: f64,
    pub(crate) e_1: f64,
    pub(crate) p_f: f64,
    pub(crate) kappa_e: f64,
    pub(crate) kappa_o: f64,
    pub(crate) chi2_dof: f64,
    pub(crate) ratio: f64,
    pub(crate) rearranged: f64,
    pub(crate) dem_steps: u64,
    pub(crate) fire_steps: u64,
    pub(crate) dissipated: f64,
    /// Wall time of this inflation's cycle, its two relaxation stages (NaN when the run's
    /// `timing.json` lacks one). Runs CSVs written before 2026-12-21 hold instead the sum
    /// of the stages of the run's last invocation, whatever the inflation.
    pub(crate) seconds: f64,
}

/// A run whose rearranged fraction exceeds this has a system-spanning rearrangement.
const SPANNING: f64 = 0.5;

/// [`run_cycle`] one inflation at a time: the cycle of the first inflation, then of the
/// first two (resuming the first's stages from their checkpoints), and so on, so that
/// results.json holds each inflation as soon as it is done and a study that is stopped
/// or still running can be tabulated (`--report`) with the inflations it has. The last
/// run is the run of all the inflations; a run that results.json already holds is not
/// redone. The price is the analysis (profiles, fits) of the earlier inflations, redone
/// by each later run: at N = 80,000 a restart passed two finished inflations in under a
/// minute, against tens of minutes per leg.
fn run_by_inflation(
    params: &CycleParams,
    dir: &Path,
    resume: bool,
    events: &mut dyn FnMut(&amorph_cycle::CycleEvent) -> std::ops::ControlFlow<()>,
) -> anyhow::Result<CycleResults> {
    let have: Vec<f64> = std::fs::read(dir.join("results.json"))
        .ok()
        .and_then(|b| serde_json::from_slice::<CycleResults>(&b).ok())
        .map(|r| r.params.inflations)
        .unwrap_or_default();
    let all = &params.inflations;
    let mut last = None;
    for k in 1..=all.len() {
        if k < all.len() && have.len() >= k && have[..k] == all[..k] {
            continue;
        }
        let p = CycleParams {
            inflations: all[..k].to_vec(),
            ..params.clone()
        };
        last = Some(run_cycle(&p, dir, resume || k > 1, events)?);
    }
    last.ok_or_else(|| anyhow::anyhow!("no inflations to run"))
}

/// The fraction of disks with |X_f − X_b| > 0.1 R1 (`amorph_cycle::rearranged_fraction`)
/// between a run's stored prepared and final configurations.
fn fraction_rearranged(dir: &Path, eps: f64) -> anyhow::Result<f64> {
    let b = amorph_io::read_config(&dir.join("configs/prepared.cbor"))?.config;
    let f = amorph_io::read_config(&dir.join(format!("configs/eps-{eps:.4}-final.cbor")))?.config;
    Ok(amorph_cycle::rearranged_fraction(&b, &f))
}

pub(crate) fn mean_se(v: &[f64]) -> (f64, f64, usize) {
    let v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    let n = v.len();
    if n == 0 {
        return (f64::NAN, f64::NAN, 0);
    }
    let m = v.iter().sum::<f64>() / n as f64;
    if n == 1 {
        return (m, f64::NAN, 1);
    }
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64;
    (m, (var / n as f64).sqrt(), n)
}

fn fmt_ms(v: &[f64], prec: usize) -> String {
    let (m, se, n) = mean_se(v);
    if n == 0 {
        "–".into()
    } else if n == 1 {
        format!("{m:.prec$}")
    } else {
        format!("{m:.prec$} ± {se:.prec$}")
    }
}

/// The seeds run are `seed_from..=seeds`; an empty range would run nothing and print an
/// empty table, which looks like a finished study, so it is an error.
fn check_seed_range(seed_from: u64, seeds: u64) -> anyhow::Result<()> {
    if seed_from == 0 || seed_from > seeds {
        anyhow::bail!(
            "--seed-from {seed_from} with --seeds {seeds} selects no seed: seeds run from \
             --seed-from to --seeds inclusive, both counted from 1 (for seed 3 alone, pass \
             --seed-from 3 --seeds 3)"
        );
    }
    Ok(())
}

/// The parameters of group `g`'s run of `seed`: the study's preparation and inflations,
/// the group's dynamics and sub-steps.
fn run_params(args: &ProtocolArgs, n: usize, seed: u64, g: &Group) -> CycleParams {
    let mut pack = PackParams {
        n,
        seed,
        target: Target::Pressure {
            p: args.pressure,
            rel_tol: 0.01,
        },
        // the study's recorded results (docs/results.md) and its shared prepared
        // checkpoints were made by the bracket: keep it, so they resume and reproduce
        pressure_search: PressureSearch::Bracket,
        ..PackParams::default()
    };
    args.apply_prep(&mut pack);
    CycleParams {
        fire: match g.cycle_fire {
            CycleFire::Prep => None,
            CycleFire::Adaptive { restart_region } => Some(FireParams {
                adaptive_dt_max: Some(AdaptiveDtMax::with_fraction(
                    amorph_contact::CURVATURE_BOUND_DT_FRACTION,
                )),
                restart_region,
                ..pack.fire.clone()
            }),
        },
        pack,
        inflations: args.inflations.clone(),
        substeps: g.substeps,
        dynamics: g.dynamics,
        ..CycleParams::default()
    }
}

/// Check every chosen group's parameters before any run: a bad value (`--n 0`, a negative
/// pressure, an inflation outside (0, 1)) would otherwise fail each run in turn, each
/// recorded as a failed run of the study, and the study would end as if it had run.
fn check_params(args: &ProtocolArgs, n: usize, groups: &[&Group]) -> anyhow::Result<()> {
    for g in groups {
        amorph_cycle::validate(&run_params(args, n, args.seed_from, g))
            .map_err(|e| anyhow::anyhow!("{e} (group {}); nothing was run", g.name))?;
    }
    Ok(())
}

/// Run the study.
pub fn run(args: &ProtocolArgs) -> anyhow::Result<()> {
    let n = args.n.unwrap_or(if args.full { 80_000 } else { 10_000 });
    check_seed_range(args.seed_from, args.seeds)?;
    if let Some(f) = &args.prep_from {
        if !args.prep.starts_with("compress") || args.seed_from != args.seeds {
            anyhow::bail!(
                "--prep-from {} continues one seed's stepwise compression: give it with --prep compress or compress-dem and one seed (--seed-from S --seeds S)",
                f.display()
            );
        }
    }
    if args.prep_dt != 1e-4 && args.prep != "compress-dem" {
        anyhow::bail!(
            "--prep-dt sets the time step of the damped preparation: give it with --prep compress-dem"
        );
    }
    let all = groups();
    let chosen: Vec<&Group> = match &args.groups {
        Some(names) => {
            for nm in names {
                if !all.iter().any(|g| g.name == nm) {
                    anyhow::bail!(
                        "unknown group {nm:?}; groups: {}",
                        all.iter().map(|g| g.name).collect::<Vec<_>>().join(", ")
                    );
                }
            }
            all.iter()
                .filter(|g| names.iter().any(|n| n == g.name))
                .collect()
        }
        None => all.iter().filter(|g| runs_by_default(g.name)).collect(),
    };
    check_params(args, n, &chosen)?;
    let out = crate::root().join("target/paper");
    if !args.from_runs.is_empty() {
        let mut files = Vec::new();
        for csv in &args.from_runs {
            let text = std::fs::read_to_string(csv)
                .with_context(|| format!("reading the runs CSV {}", csv.display()))?;
            let rows = parse_runs(&text).with_context(|| format!("in {}", csv.display()))?;
            files.push((csv.display().to_string(), rows));
        }
        let rows = merge_runs(files)?;
        std::fs::create_dir_all(&out)?;
        write_tables(&out, n, args, &chosen, &rows, &[])?;
        println!(
            "{}",
            std::fs::read_to_string(out.join(format!("{}.md", stem(n, args))))?
        );
        return Ok(());
    }
    let base: PathBuf = crate::root().join(format!(
        "target/protocol/n{n}-p{}{}",
        args.pressure,
        args.variant()
    ));
    std::fs::create_dir_all(&out)?;
    let mut rows: Vec<RunRow> = Vec::new();
    // (group, seed, error) of the runs that failed
    let mut failed: Vec<(String, u64, String)> = Vec::new();
    // run the seeds asked for; tabulate every seed the study holds on disk, so that the
    // table and runs CSV of each of several processes sharing the study (`--seed-from`)
    // are the whole study's, whichever finishes last. The seeds on disk are listed when
    // the process starts; a second pass lists them again at its end and tabulates those
    // another process finished meanwhile (all outside this one's range), so that they are
    // counted too (session 23: two N = 20,000 processes started together each wrote a runs
    // CSV of its own seed alone)
    let first = study_seeds(&base, &chosen, args.seed_from..=args.seeds)?;
    let mut seeds = first.clone();
    // (seed, group) of the runs this process skipped because another one held them: the
    // second pass tabulates those the other process finished meanwhile (before session
    // 24 they were left out of the tables of a process that finished last)
    let mut locked: Vec<(u64, &str)> = Vec::new();
    for pass in 0..2 {
        if pass == 1 {
            if args.report {
                break;
            }
            seeds = study_seeds(&base, &chosen, args.seed_from..=args.seeds)?;
            seeds.retain(|s| !first.contains(s));
            seeds.extend(locked.iter().map(|(s, _)| *s));
            seeds.sort_unstable();
            seeds.dedup();
        }
        for seed in seeds.iter().copied() {
            // a run skipped for its lock is revisited alone, and only tabulated
            let revisit = pass == 1 && first.contains(&seed);
            // a seed outside the range is only tabulated, as with --report
            let report = args.report || revisit || !(args.seed_from..=args.seeds).contains(&seed);
            let shared = base.join(format!("prepared-seed-{seed}"));
            // the error of this seed's preparation, if it failed: the groups share it, so the
            // others fail with it instead of preparing again
            let mut prep_failed: Option<String> = None;
            for g in &chosen {
                if revisit && !locked.contains(&(seed, g.name)) {
                    continue;
                }
                let mut params = run_params(args, n, seed, g);
                let dir = base.join(g.name).join(format!("seed-{seed}"));
                let failed_file = dir.join(FAILED_FILE);
                if let Some(why) = &prep_failed {
                    if !dir.join("results.json").exists() && !report {
                        std::fs::create_dir_all(&dir)?;
                        amorph_io::write_atomic(&failed_file, format!("{why}\n").as_bytes())?;
                        failed.push((g.name.to_string(), seed, why.clone()));
                        continue;
                    }
                }
                // a finished run serves the study if it ran every inflation asked for (with the
                // same parameters otherwise); one that lacks some is extended by them below
                let mut finished: Option<CycleResults> = None;
                if dir.join("results.json").exists() {
                    let res: CycleResults =
                        serde_json::from_slice(&std::fs::read(dir.join("results.json"))?)?;
                    let mut want = params.clone();
                    want.inflations = res.params.inflations.clone();
                    if res.params != want {
                        anyhow::bail!(
                            "{} holds a finished run with other parameters; move it away to rerun it with these",
                            dir.display(),
                        );
                    }
                    let missing: Vec<f64> = args
                        .inflations
                        .iter()
                        .copied()
                        .filter(|e| !res.params.inflations.contains(e))
                        .collect();
                    if missing.is_empty() || report {
                        // (tabulating only, a run with fewer inflations contributes those it has)
                        finished = Some(res);
                    } else {
                        // its own inflations first (their rows are kept), then the new ones,
                        // each a cycle from the same prepared packing
                        want.inflations.extend(&missing);
                        eprintln!(
                            "protocol: {} seed {seed} extended by ε = {missing:?} ...",
                            g.name
                        );
                        params = want;
                    }
                }
                let res: CycleResults = if let Some(res) = finished {
                    res
                } else if !dir.join("results.json").exists() && failed_file.exists() {
                    // a run that failed is not retried by itself (it may have spent an hour
                    // failing); the study goes on without it and lists it
                    let why = std::fs::read_to_string(&failed_file)?;
                    if !report {
                        eprintln!(
                            "protocol: {} seed {seed} failed before; delete {} to retry it",
                            g.name,
                            failed_file.display()
                        );
                    }
                    failed.push((g.name.to_string(), seed, why.trim().to_string()));
                    continue;
                } else if report {
                    continue;
                } else {
                    // share the prepared packing of this seed between the groups
                    let ck = shared.join("checkpoints/prepared.cbor");
                    if ck.exists() && !dir.join("checkpoints/prepared.cbor").exists() {
                        std::fs::create_dir_all(dir.join("checkpoints"))?;
                        std::fs::copy(&ck, dir.join("checkpoints/prepared.cbor"))?;
                    }
                    if let Some(from) = &args.prep_from
                        && !ck.exists()
                        && !dir.join("checkpoints").exists()
                    {
                        let to = dir.join("checkpoints/prepared.partial.cbor");
                        let note = amorph_cycle::branch_preparation(from, &params.pack, &to)?;
                        eprintln!("protocol: {} seed {seed}: {note}", g.name);
                    }
                    let resume = dir.join("checkpoints").exists();
                    eprintln!("protocol: {} seed {seed} (N = {n}) ...", g.name);
                    // long runs (a damped leg at N = 80,000 takes hours) say where they are
                    let mut printer = crate::paper_cycle::progress_printer_every(60.0);
                    let res = match run_by_inflation(&params, &dir, resume, &mut printer) {
                        Ok(res) => res,
                        Err(e)
                            if matches!(
                                e.downcast_ref::<amorph_cycle::CycleError>(),
                                Some(amorph_cycle::CycleError::Locked(_))
                            ) =>
                        {
                            // another process runs it (a study shared by processes): not a
                            // failure of the run, so nothing is recorded against it
                            eprintln!("protocol: {} seed {seed} skipped: {e}", g.name);
                            locked.push((seed, g.name));
                            continue;
                        }
                        Err(e) => {
                            // one failed run (a relaxation that does not converge near
                            // jamming, say) must not stop an ensemble: record it and go on
                            let why = e.to_string();
                            eprintln!("protocol: {} seed {seed} failed: {why}", g.name);
                            if !dir.join("checkpoints/prepared.cbor").exists() {
                                prep_failed = Some(why.clone());
                            }
                            std::fs::create_dir_all(&dir)?;
                            amorph_io::write_atomic(&failed_file, format!("{why}\n").as_bytes())?;
                            failed.push((g.name.to_string(), seed, why));
                            write_tables(&out, n, args, &chosen, &rows, &failed)?;
                            continue;
                        }
                    };
                    if !ck.exists() {
                        // atomically: another process of the study may be reading it
                        std::fs::create_dir_all(shared.join("checkpoints"))?;
                        amorph_io::write_atomic(
                            &ck,
                            &std::fs::read(dir.join("checkpoints/prepared.cbor"))?,
                        )?;
                    }
                    res
                };
                // every inflation the run has, asked for or not: the runs CSV keeps them all
                // (a later `--inflations 0.05` would otherwise rewrite it with ε = 5 % only);
                // the tables show those asked for
                for rr in run_rows(g.name, seed, &dir, &res)? {
                    if !report {
                        eprintln!(
                            "  {} seed {seed} ε = {}: ΔE {:.2} %, ΔP {:.2} %, κo {:.3}, rearranged {:.3}, {} DEM + {} FIRE steps, cycle {:.0} s",
                            g.name,
                            rr.eps,
                            rr.delta_e_percent,
                            rr.delta_p_percent,
                            rr.kappa_o,
                            rr.rearranged,
                            rr.dem_steps,
                            rr.fire_steps,
                            rr.seconds
                        );
                    }
                    rows.push(rr);
                }
                if !report {
                    write_tables(&out, n, args, &chosen, &rows, &failed)?;
                }
            }
        }
    }
    write_tables(&out, n, args, &chosen, &rows, &failed)?;
    let stem = stem(n, args);
    println!(
        "{}",
        std::fs::read_to_string(out.join(format!("{stem}.md")))?
    );
    failures_are_an_error(&failed, args.report, &base)
}

/// A study with failed runs is not finished: after its table, the invocation fails,
/// naming them (a script or a Slurm array must not read exit code 0 as "all ran";
/// until session 24 it did). `--report` only tabulates, so it succeeds.
fn failures_are_an_error(
    failed: &[(String, u64, String)],
    report: bool,
    base: &Path,
) -> anyhow::Result<()> {
    if failed.is_empty() || report {
        return Ok(());
    }
    let which: Vec<String> = failed
        .iter()
        .map(|(g, seed, _)| format!("{g} seed {seed}"))
        .collect();
    anyhow::bail!(
        "{} run(s) of the study failed: {} (left out of the table above; each one's error is in its failed.txt under {}; delete that file to run it again)",
        failed.len(),
        which.join(", "),
        base.display()
    )
}

/// The study's rows of one finished run (group `group`, seed `seed`, run directory `dir`):
/// one per inflation of `res`, with the rearranged fraction read from the run's
/// configurations and the cycle's wall time from its timing.json.
fn run_rows(group: &str, seed: u64, dir: &Path, res: &CycleResults) -> anyhow::Result<Vec<RunRow>> {
    // wall time of each inflation's cycle: its two relaxation stages (timing.json
    // keeps every stage's time over resumes and extensions)
    let timing = std::fs::read(dir.join("timing.json"))
        .ok()
        .and_then(|b| serde_json::from_slice::<std::collections::BTreeMap<String, f64>>(&b).ok())
        .unwrap_or_default();
    let cycle_secs = |eps: f64| {
        let tag = amorph_cycle::stage_tag(eps);
        ["inflated", "final"]
            .iter()
            .map(|leg| timing.get(&format!("{tag}-{leg}")).copied())
            .sum::<Option<f64>>()
            .unwrap_or(f64::NAN)
    };
    res.rows
        .iter()
        .map(|r| {
            Ok(RunRow {
                group: group.to_string(),
                seed,
                eps: r.inflation,
                delta_e_percent: r.delta_e_percent,
                delta_p_percent: 100.0 * (r.p_b - r.p_f) / r.p_b,
                e_b: r.e_b,
                e_1: r.e_1,
                p_f: r.p_f,
                kappa_e: r.kappa_e,
                kappa_o: r.kappa_o,
                chi2_dof: r.chi2_dof,
                ratio: r.ratio,
                rearranged: fraction_rearranged(dir, r.inflation)
                    .with_context(|| format!("{group} seed {seed}"))?,
                dem_steps: r.dem_steps.iter().sum(),
                fire_steps: r.fire_steps.iter().sum(),
                dissipated: r.dissipated_normal.iter().sum::<f64>()
                    + r.dissipated_viscous.iter().sum::<f64>(),
                seconds: cycle_secs(r.inflation),
            })
        })
        .collect()
}

/// The seeds a study invocation visits, in order: those of `run` (to run), and every other
/// seed for which one of the `groups` holds a finished or failed run under `base` (to
/// tabulate).
fn study_seeds(
    base: &Path,
    groups: &[&Group],
    run: std::ops::RangeInclusive<u64>,
) -> anyhow::Result<Vec<u64>> {
    let mut seeds: std::collections::BTreeSet<u64> = run.collect();
    for g in groups {
        let Ok(entries) = std::fs::read_dir(base.join(g.name)) else {
            continue;
        };
        for e in entries {
            let e = e?;
            let Some(seed) = e
                .file_name()
                .to_str()
                .and_then(|s| s.strip_prefix("seed-"))
                .and_then(|s| s.parse::<u64>().ok())
            else {
                continue;
            };
            if e.path().join("results.json").exists() || e.path().join(FAILED_FILE).exists() {
                seeds.insert(seed);
            }
        }
    }
    Ok(seeds.into_iter().collect())
}

/// In a run directory: the error of a run that failed (the study skips it until deleted).
const FAILED_FILE: &str = "failed.txt";

/// The default study writes protocol.*, others carry N, P and the variant in the name.
fn stem(n: usize, args: &ProtocolArgs) -> String {
    if n == 10_000 && args.pressure == 0.41 && args.variant().is_empty() {
        "protocol".to_string()
    } else {
        format!("protocol-n{n}-p{}{}", args.pressure, args.variant())
    }
}

/// The header of the runs CSV, one line per run.
pub(crate) const RUNS_HEADER: &str = "group,seed,inflation,delta_e_percent,delta_p_percent,e_b,e_1,p_f,kappa_e,kappa_o,chi2_dof,ratio,rearranged_fraction,dem_steps,fire_steps,dissipated,seconds";

/// The runs of several runs CSVs of one study (named by their files), each run once:
/// a run (group, seed, ε) found in two files must be the same run, every field but its
/// wall time equal to the bit (a resume or a rerun of the same code reproduces it); one
/// that differs is an error naming both files, since pooling it would count two
/// different runs as one seed.
pub(crate) fn merge_runs(files: Vec<(String, Vec<RunRow>)>) -> anyhow::Result<Vec<RunRow>> {
    let mut seen: std::collections::BTreeMap<(String, u64, u64), (String, RunRow)> =
        std::collections::BTreeMap::new();
    let mut out = Vec::new();
    for (name, rows) in files {
        for r in rows {
            let key = (r.group.clone(), r.seed, r.eps.to_bits());
            if let Some((first, was)) = seen.get(&key) {
                let same = |a: &RunRow, b: &RunRow| {
                    let bits = |x: &RunRow| {
                        [
                            x.delta_e_percent,
                            x.delta_p_percent,
                            x.e_b,
                            x.e_1,
                            x.p_f,
                            x.kappa_e,
                            x.kappa_o,
                            x.chi2_dof,
                            x.ratio,
                            x.rearranged,
                            x.dissipated,
                        ]
                        .map(f64::to_bits)
                    };
                    bits(a) == bits(b) && (a.dem_steps, a.fire_steps) == (b.dem_steps, b.fire_steps)
                };
                if !same(was, &r) {
                    anyhow::bail!(
                        "{} seed {} at ε = {} is in {first} and in {name} with different numbers \
                         (ΔE {} % and {} %): they are two different runs, not one seed of one study; \
                         pool only CSVs of the same study (same N, P, preparation and code)",
                        r.group,
                        r.seed,
                        r.eps,
                        was.delta_e_percent,
                        r.delta_e_percent
                    );
                }
                continue;
            }
            seen.insert(key, (name.clone(), r.clone()));
            out.push(r);
        }
    }
    Ok(out)
}

/// Read the runs CSV that [`write_tables`] writes.
pub(crate) fn parse_runs(text: &str) -> anyhow::Result<Vec<RunRow>> {
    let mut lines = text.lines();
    if lines.next().map(str::trim) != Some(RUNS_HEADER) {
        anyhow::bail!(
            "not a runs CSV of `cargo xtask protocol`: the first line must be\n{RUNS_HEADER}"
        );
    }
    let mut rows = Vec::new();
    for (i, line) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let f: Vec<&str> = line.trim().split(',').collect();
        let lineno = i + 2;
        if f.len() != 17 {
            anyhow::bail!("line {lineno}: {} fields, expected 17", f.len());
        }
        let x = |k: usize| -> anyhow::Result<f64> {
            f[k].parse::<f64>().with_context(|| {
                format!("line {lineno}, field {} = {:?}: not a number", k + 1, f[k])
            })
        };
        let u = |k: usize| -> anyhow::Result<u64> {
            f[k].parse::<u64>().with_context(|| {
                format!(
                    "line {lineno}, field {} = {:?}: not a whole number",
                    k + 1,
                    f[k]
                )
            })
        };
        rows.push(RunRow {
            group: f[0].to_string(),
            seed: u(1)?,
            eps: x(2)?,
            delta_e_percent: x(3)?,
            delta_p_percent: x(4)?,
            e_b: x(5)?,
            e_1: x(6)?,
            p_f: x(7)?,
            kappa_e: x(8)?,
            kappa_o: x(9)?,
            chi2_dof: x(10)?,
            ratio: x(11)?,
            rearranged: x(12)?,
            dem_steps: u(13)?,
            fire_steps: u(14)?,
            dissipated: x(15)?,
            seconds: x(16)?,
        });
    }
    Ok(rows)
}

/// The runs CSV: [`RUNS_HEADER`], then one line per run (floats in Rust's shortest
/// round-trip form, so [`parse_runs`] reads back the same values).
fn runs_csv(rows: &[RunRow]) -> String {
    let mut runs = format!("{RUNS_HEADER}\n");
    for r in rows {
        let _ = writeln!(
            runs,
            "{},{},{},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{},{},{:?},{:.1}",
            r.group,
            r.seed,
            r.eps,
            r.delta_e_percent,
            r.delta_p_percent,
            r.e_b,
            r.e_1,
            r.p_f,
            r.kappa_e,
            r.kappa_o,
            r.chi2_dof,
            r.ratio,
            r.rearranged,
            r.dem_steps,
            r.fire_steps,
            r.dissipated,
            r.seconds
        );
    }
    runs
}

fn write_tables(
    out: &Path,
    n: usize,
    args: &ProtocolArgs,
    chosen: &[&Group],
    rows: &[RunRow],
    failed: &[(String, u64, String)],
) -> anyhow::Result<()> {
    let runs = runs_csv(rows);
    let stem = stem(n, args);
    amorph_io::write_atomic(&out.join(format!("{stem}-runs.csv")), runs.as_bytes())?;
    let mut md = format!(
        "# Protocol study: N = {n}, P = {}, preparation {}{}, wall k_n × {}, mean ± standard error over seeds\n\n",
        args.pressure,
        args.prep,
        if args.prep == "compress-dem" {
            format!(" (dt = {:e})", args.prep_dt)
        } else {
            String::new()
        },
        args.wall_kn_factor
    );
    md.push_str("| group | ε | seeds | ΔE % | ΔP % | P_f | κe | κo | χ²/dof | (ΔE/A)/(κo² I) | E_1 < E_b | rearranged fraction | spanning | fractions (sorted) | steps (DEM + FIRE) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    let mut csv = String::from(
        "group,inflation,seeds,delta_e_percent_mean,delta_e_percent_se,delta_p_percent_mean,delta_p_percent_se,p_f_mean,p_f_se,kappa_e_mean,kappa_e_se,kappa_o_mean,kappa_o_se,chi2_dof_mean,chi2_dof_se,ratio_mean,ratio_se,e1_below_eb,rearranged_mean,rearranged_se\n",
    );
    for g in chosen {
        for &eps in &args.inflations {
            let sel: Vec<&RunRow> = rows
                .iter()
                .filter(|r| r.group == g.name && r.eps == eps)
                .collect();
            if sel.is_empty() {
                continue;
            }
            let col = |f: fn(&RunRow) -> f64| sel.iter().map(|r| f(r)).collect::<Vec<f64>>();
            let below = sel.iter().filter(|r| r.e_1 < r.e_b).count();
            let spanning = sel.iter().filter(|r| r.rearranged > SPANNING).count();
            let mut fr = col(|r| r.rearranged);
            fr.sort_by(f64::total_cmp);
            let dist = fr
                .iter()
                .map(|f| format!("{f:.2}"))
                .collect::<Vec<_>>()
                .join(" ");
            let steps = sel
                .iter()
                .map(|r| (r.dem_steps + r.fire_steps) as f64)
                .sum::<f64>()
                / sel.len() as f64;
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {}/{} | {} | {}/{} | {} | {:.0} |",
                g.name,
                eps,
                sel.len(),
                fmt_ms(&col(|r| r.delta_e_percent), 2),
                fmt_ms(&col(|r| r.delta_p_percent), 2),
                fmt_ms(&col(|r| r.p_f), 4),
                fmt_ms(&col(|r| r.kappa_e), 3),
                fmt_ms(&col(|r| r.kappa_o), 3),
                fmt_ms(&col(|r| r.chi2_dof), 2),
                fmt_ms(&col(|r| r.ratio), 2),
                below,
                sel.len(),
                fmt_ms(&col(|r| r.rearranged), 3),
                spanning,
                sel.len(),
                dist,
                steps
            );
            let mut line = format!("{},{eps},{}", g.name, sel.len());
            for f in [
                (|r: &RunRow| r.delta_e_percent) as fn(&RunRow) -> f64,
                |r| r.delta_p_percent,
                |r| r.p_f,
                |r| r.kappa_e,
                |r| r.kappa_o,
                |r| r.chi2_dof,
                |r| r.ratio,
            ] {
                let (m, se, _) = mean_se(&col(f));
                let _ = write!(line, ",{m:?},{se:?}");
            }
            let (m, se, _) = mean_se(&col(|r| r.rearranged));
            let _ = writeln!(line, ",{below},{m:?},{se:?}");
            csv.push_str(&line);
        }
    }
    md.push_str(&paired_table(chosen, rows, &args.inflations));
    if !failed.is_empty() {
        md.push_str("\nFailed runs (not in the table; delete the run's `failed.txt` to retry):\n");
        for (g, seed, why) in failed {
            let _ = writeln!(md, "- `{g}` seed {seed}: {why}");
        }
    }
    md.push_str("\nGroups:\n");
    for g in chosen {
        let _ = writeln!(md, "- `{}`: {}", g.name, g.what);
    }
    md.push_str("\nRearranged fraction: disks with |X_f − X_b| > 0.1 R1 = 0.045; a run is spanning when that fraction exceeds 0.5. The paper: ΔE 7.9–21.6 % with ΔP 7.3–21.5 % at P = 0.41; ΔE/E_b ~ 10⁻⁵ at P = 30.\n");
    amorph_io::write_atomic(&out.join(format!("{stem}.md")), md.as_bytes())?;
    amorph_io::write_atomic(&out.join(format!("{stem}.csv")), csv.as_bytes())?;
    let paper = if args.pressure == 0.41 {
        crate::paper::paper_table(&crate::root())?
    } else {
        Vec::new()
    };
    let panels = figure_panels(chosen, rows, &paper);
    if !panels.is_empty() {
        amorph_plot::plot_panels(&out.join(&stem), &panels, 2)?;
    }
    Ok(())
}

/// The study's figure: ΔE %, ΔP % and κo against ε, mean ± standard error per group, with
/// the paper's Table 1 as a line (`paper` empty when the study is not at the paper's
/// pressure), and the rearranged fraction of every run, so that its distribution shows.
/// No panels when no run has finished.
fn figure_panels(
    chosen: &[&Group],
    rows: &[RunRow],
    paper: &[crate::paper::PaperRow],
) -> Vec<amorph_plot::Panel> {
    use amorph_plot::{Panel, Series};
    if rows.is_empty() {
        return Vec::new();
    }
    let groups: Vec<&str> = chosen
        .iter()
        .map(|g| g.name)
        .filter(|name| rows.iter().any(|r| r.group == *name))
        .collect();
    let mut eps: Vec<f64> = rows.iter().map(|r| r.eps).collect();
    eps.sort_by(f64::total_cmp);
    eps.dedup();
    let mean_series = |name: &str, f: fn(&RunRow) -> f64| {
        let (mut x, mut y, mut e) = (Vec::new(), Vec::new(), Vec::new());
        for &eps_k in &eps {
            let v: Vec<f64> = rows
                .iter()
                .filter(|r| r.group == name && r.eps == eps_k)
                .map(f)
                .collect();
            let (m, se, k) = mean_se(&v);
            if k > 0 {
                x.push(eps_k);
                y.push(m);
                e.push(if se.is_finite() { se } else { 0.0 });
            }
        }
        let seeds = rows
            .iter()
            .filter(|r| r.group == name)
            .map(|r| r.seed)
            .collect::<std::collections::BTreeSet<_>>()
            .len();
        Series::with_err(format!("{name} ({seeds} seeds)"), x, y, e)
    };
    let paper_line = |label: &str, f: fn(&crate::paper::PaperRow) -> f64| {
        Series::new(
            label,
            paper.iter().map(|r| r.epsilon()).collect(),
            paper.iter().map(f).collect(),
        )
    };
    // the paper's P_b
    const P_B: f64 = 0.41;
    let mut panels = Vec::new();
    for (title, y_label, f, pf) in [
        (
            "(a) energy lost over the cycle",
            "ΔE %",
            (|r: &RunRow| r.delta_e_percent) as fn(&RunRow) -> f64,
            (|r: &crate::paper::PaperRow| r.delta_e_percent) as fn(&crate::paper::PaperRow) -> f64,
        ),
        (
            "(b) pressure drop",
            "ΔP % = 100 (P_b − P_f)/P_b",
            |r| r.delta_p_percent,
            |r| 100.0 * (P_B - r.p_f) / P_B,
        ),
        ("(c) odd screening", "κo", |r| r.kappa_o, |r| r.kappa_o),
    ] {
        let mut lines = Vec::new();
        if !paper.is_empty() {
            lines.push(paper_line("paper, N = 80,000", pf));
        }
        panels.push(Panel {
            title: title.into(),
            x_label: "ε".into(),
            y_label: y_label.into(),
            points: groups.iter().map(|g| mean_series(g, f)).collect(),
            lines,
        });
    }
    // every run, each group's points shifted a little in ε so that they do not overlap
    let width = eps.windows(2).map(|w| w[1] - w[0]).fold(0.05, f64::min);
    let k = groups.len().max(1) as f64;
    let points = groups
        .iter()
        .enumerate()
        .map(|(gi, g)| {
            let shift = width * 0.5 * ((gi as f64 + 0.5) / k - 0.5);
            let sel: Vec<&RunRow> = rows.iter().filter(|r| r.group == *g).collect();
            Series::new(
                g.to_string(),
                sel.iter().map(|r| r.eps + shift).collect(),
                sel.iter().map(|r| r.rearranged).collect(),
            )
        })
        .collect();
    panels.push(Panel {
        title: "(d) every run: disks moved by > 0.1 R1".into(),
        x_label: "ε (groups offset)".into(),
        y_label: "rearranged fraction".into(),
        points,
        lines: vec![],
    });
    panels
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_empty_seed_range_is_an_error_that_names_the_fix() {
        // `--seeds 1 --seed-from 2` ran nothing and printed an empty table
        let e = check_seed_range(2, 1).unwrap_err().to_string();
        assert!(
            e.contains("--seed-from 2") && e.contains("--seeds 1"),
            "{e}"
        );
        assert!(check_seed_range(0, 3).is_err());
        assert!(check_seed_range(3, 3).is_ok());
        assert!(check_seed_range(1, 6).is_ok());
    }

    #[test]
    fn the_table_holds_every_seed_on_disk_not_only_those_run() {
        // two processes share a study (`--seed-from 5 --seeds 6`, `--seed-from 7 --seeds
        // 8`): each wrote the table of its own seeds, so the one that finished last threw
        // away the other's runs from the runs CSV
        let base = std::env::temp_dir().join(format!("amorph-study-seeds-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&base);
        let all = groups();
        let (a, b) = (&all[0], &all[1]);
        let mk = |g: &Group, d: &str, file: Option<&str>| {
            let dir = base.join(g.name).join(d);
            std::fs::create_dir_all(&dir).unwrap();
            if let Some(f) = file {
                std::fs::write(dir.join(f), "{}").unwrap();
            }
        };
        mk(a, "seed-2", Some("results.json"));
        mk(b, "seed-9", Some(FAILED_FILE));
        mk(a, "seed-5", None); // still preparing: nothing to tabulate yet
        mk(a, "seed-x", Some("results.json")); // not a seed's directory
        mk(a, "seed-11", Some("timing.json"));
        assert_eq!(
            study_seeds(&base, &[a, b], 3..=4).unwrap(),
            vec![2, 3, 4, 9]
        );
        // a group not chosen does not bring in its seeds
        assert_eq!(study_seeds(&base, &[a], 3..=4).unwrap(), vec![2, 3, 4]);
        // a study with nothing on disk visits the seeds asked for
        assert_eq!(
            study_seeds(&base.join("none"), &[a], 1..=3).unwrap(),
            vec![1, 2, 3]
        );
        std::fs::remove_dir_all(&base).unwrap();
    }

    fn row(group: &str, seed: u64, eps: f64, de: f64, rearranged: f64) -> RunRow {
        RunRow {
            group: group.into(),
            seed,
            eps,
            delta_e_percent: de,
            delta_p_percent: de / 2.0,
            e_b: 1.0,
            e_1: 1.1,
            p_f: 0.4,
            kappa_e: 0.1,
            kappa_o: 0.05,
            chi2_dof: 3.0,
            ratio: f64::NAN,
            rearranged,
            dem_steps: 0,
            fire_steps: 10,
            dissipated: 0.0,
            seconds: 1.0,
        }
    }

    #[test]
    fn runs_csvs_of_one_study_pool_each_run_once_and_refuse_two_runs_as_one_seed() {
        // seeds 1-2 from one session, 2-3 from the next (seed 2 rerun: the same bits, its
        // wall time aside; a NaN ratio compares by its bits)
        let mut rerun = row("research", 2, 0.05, 4.0, 0.1);
        rerun.seconds = 99.0;
        let a = vec![
            row("research", 1, 0.05, 2.0, 0.1),
            row("research", 2, 0.05, 4.0, 0.1),
        ];
        let b = vec![rerun, row("research", 3, 0.05, 6.0, 0.1)];
        let m = merge_runs(vec![("a.csv".into(), a.clone()), ("b.csv".into(), b)]).unwrap();
        let seeds: Vec<u64> = m.iter().map(|r| r.seed).collect();
        assert_eq!(seeds, vec![1, 2, 3]);
        // the same seed at another ε is another run
        let m = merge_runs(vec![
            ("a.csv".into(), a.clone()),
            ("c.csv".into(), vec![row("research", 2, 0.25, 9.0, 0.1)]),
        ])
        .unwrap();
        assert_eq!(m.len(), 3);
        // a seed whose numbers differ (another study, other code) is refused, naming both
        let e = merge_runs(vec![
            ("a.csv".into(), a),
            ("d.csv".into(), vec![row("research", 2, 0.05, 4.5, 0.1)]),
        ])
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("a.csv") && e.contains("d.csv") && e.contains("seed 2"),
            "{e}"
        );
    }

    #[test]
    fn bad_study_parameters_are_refused_before_any_run() {
        use clap::Parser;
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            p: ProtocolArgs,
        }
        // `--n 0` used to fail every run in turn, record each as a failed run and end
        // with exit code 0; now the study refuses it once, naming the value and the group
        for (a, want) in [
            (&["--n", "0", "--seeds", "1"][..], "n must be at least 1"),
            (
                &["--n", "50", "--seeds", "1", "--inflations", "1.5"][..],
                "inflation 1.5",
            ),
        ] {
            let p = Cli::try_parse_from([&["protocol"][..], a].concat())
                .unwrap()
                .p;
            let e = check_params(&p, p.n.unwrap(), &groups().iter().collect::<Vec<_>>())
                .unwrap_err()
                .to_string();
            assert!(e.contains(want) && e.contains("nothing was run"), "{e}");
        }
        // the study's defaults pass
        let p = Cli::try_parse_from(["protocol", "--n", "50"]).unwrap().p;
        assert!(check_params(&p, 50, &groups().iter().collect::<Vec<_>>()).is_ok());
    }

    #[test]
    fn a_study_with_failed_runs_ends_in_an_error_that_names_them() {
        let base = Path::new("/study");
        assert!(failures_are_an_error(&[], false, base).is_ok());
        let failed = vec![
            ("fire".to_string(), 2, "did not converge".to_string()),
            ("visc-1".to_string(), 5, "did not converge".to_string()),
        ];
        let e = failures_are_an_error(&failed, false, base)
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("2 run(s)")
                && e.contains("fire seed 2, visc-1 seed 5")
                && e.contains("failed.txt under /study"),
            "{e}"
        );
        // --report only tabulates: it succeeds whatever the runs did
        assert!(failures_are_an_error(&failed, true, base).is_ok());
    }

    #[test]
    fn the_damped_preparation_step_names_its_study_and_is_checked() {
        use clap::Parser;
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            p: ProtocolArgs,
        }
        let parse = |a: &[&str]| Cli::try_parse_from([&["protocol"][..], a].concat());
        let v = |a: &[&str]| parse(a).unwrap().p.variant();
        assert_eq!(v(&["--prep", "compress-dem"]), "-compress-dem");
        // another step is another study directory (other packings)
        assert_eq!(
            v(&[
                "--prep",
                "compress-dem",
                "--prep-dt",
                "5e-4",
                "--wall-kn-factor",
                "5"
            ]),
            "-compress-dem-wall5-dt5e-4"
        );
        for bad in ["0", "-1e-4", "inf", "x"] {
            assert!(parse(&["--prep-dt", bad]).is_err(), "{bad}");
        }
        // a step for a preparation without damped dynamics is refused before any work
        let a = parse(&["--prep-dt", "5e-4", "--n", "50", "--seeds", "1"])
            .unwrap()
            .p;
        let e = run(&a).unwrap_err().to_string();
        assert!(e.contains("--prep compress-dem"), "{e}");
        // a branched preparation needs a compression and one seed, checked before any work
        for a in [
            &["--prep-from", "x.cbor", "--n", "50", "--seeds", "1"][..],
            &[
                "--prep-from",
                "x.cbor",
                "--prep",
                "compress",
                "--n",
                "50",
                "--seeds",
                "2",
            ],
        ] {
            let e = run(&parse(a).unwrap().p).unwrap_err().to_string();
            assert!(
                e.contains("--prep-from x.cbor") && e.contains("one seed"),
                "{e}"
            );
        }
    }

    #[test]
    fn the_runs_csv_reads_back_the_runs_it_was_written_from() {
        let mut rows = vec![
            row("fire", 1, 0.05, 0.1631521931646821, 0.0001875),
            row("dem-gn5000", 3, 0.25, 11.53, 0.12),
        ];
        rows[0].ratio = f64::NAN;
        rows[1].dissipated = -0.0;
        rows[1].dem_steps = 400_000;
        let text = runs_csv(&rows);
        let back = parse_runs(&text).unwrap();
        assert_eq!(format!("{rows:?}"), format!("{back:?}"));
        // the wrong file, a short line and a bad number are errors that say where
        assert!(
            parse_runs("a,b\n")
                .unwrap_err()
                .to_string()
                .contains("first line")
        );
        let short = format!("{RUNS_HEADER}\nfire,1,0.05\n");
        assert!(format!("{:#}", parse_runs(&short).unwrap_err()).contains("line 2: 3 fields"));
        let bad = text.replacen("0.1631521931646821", "x", 1);
        let e = format!("{:#}", parse_runs(&bad).unwrap_err());
        assert!(e.contains("line 2, field 4"), "{e}");
    }

    /// The FIRE groups change the cycle's relaxations only, each as its name says; the
    /// preparation, shared by all groups on the same packings, keeps the study's FIRE.
    #[test]
    fn the_fire_groups_change_the_cycle_fire_only() {
        use clap::Parser;
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            p: ProtocolArgs,
        }
        let args = Cli::try_parse_from(["protocol", "--n", "50"]).unwrap().p;
        let gs = groups();
        let params = |name: &str| {
            let g = gs.iter().find(|g| g.name == name).unwrap();
            run_params(&args, 50, 1, g)
        };
        let (fire, adapt, rr) = (
            params("fire"),
            params("fire-adapt"),
            params("fire-adapt-rr1024"),
        );
        assert_eq!(fire.pack, adapt.pack);
        assert_eq!(fire.pack, rr.pack);
        assert_eq!(fire.cycle_fire(), &fire.pack.fire);
        let (a, r) = (adapt.cycle_fire(), rr.cycle_fire());
        assert!(a.adaptive_dt_max.is_some() && a.restart_region.is_none());
        assert_eq!(r.restart_region, Some(1024));
        assert_eq!(
            &FireParams {
                restart_region: None,
                ..r.clone()
            },
            a
        );
        assert_eq!(partner("fire-adapt-rr1024"), Some("fire-adapt"));
    }

    #[test]
    fn the_default_groups_leave_out_the_checks() {
        let default: Vec<&str> = groups()
            .iter()
            .map(|g| g.name)
            .filter(|n| runs_by_default(n))
            .collect();
        for check in [
            "fire-qs100",
            "fire-adapt",
            "fire-adapt-rr1024",
            "visc-1-late",
            "visc-1-dt2.5e-4",
            "research-dt5e-4",
            "research-dt1e-5",
            "research-total",
            "research-qs10",
        ] {
            assert!(!default.contains(&check), "{check} runs by default");
        }
        for main in ["fire", "fire-qs10", "visc-1", "dem-gn5000", "research"] {
            assert!(default.contains(&main), "{main} does not run by default");
        }
    }

    #[test]
    fn a_check_group_is_paired_with_its_partner_seed_by_seed() {
        let gs = groups();
        let chosen: Vec<&Group> = gs
            .iter()
            .filter(|g| ["visc-1", "visc-1-dt2.5e-4", "fire"].contains(&g.name))
            .collect();
        let rows = vec![
            row("visc-1", 1, 0.05, 1.0, 0.0),
            row("visc-1", 2, 0.05, 9.0, 0.0),
            row("visc-1", 3, 0.05, -2.0, 0.0),
            row("visc-1-dt2.5e-4", 1, 0.05, 1.3, 0.0),
            row("visc-1-dt2.5e-4", 2, 0.05, 5.0, 0.0),
            row("visc-1-dt2.5e-4", 3, 0.05, 2.0, 0.0),
            // a seed its partner lacks is not paired
            row("visc-1-dt2.5e-4", 4, 0.05, 50.0, 0.0),
            row("fire", 1, 0.05, 0.5, 0.0),
        ];
        let md = paired_table(&chosen, &rows, &[0.05, 0.25]);
        // differences 0.3, −4, 4: mean 0.1, SE = sd/√3 with sd = √((0.04 + 16.81 + 15.21)/2)
        let se = ((0.04f64 + 16.81 + 15.21) / 2.0).sqrt() / 3f64.sqrt();
        let want = format!(
            "| visc-1-dt2.5e-4 | visc-1 | 0.05 | 3 | 0.10 ± {se:.2} | 0.05 ± {:.2} | 2/3 | 1/3 | 1: 1.30 / 1.00; 2: 5.00 / 9.00; 3: 2.00 / -2.00 |",
            se / 2.0
        );
        assert!(md.contains(&want), "{md}\nwanted {want}");
        // one line: no ε = 0.25 runs, and fire checks nothing
        assert_eq!(
            md.lines().filter(|l| l.starts_with("| visc")).count(),
            1,
            "{md}"
        );
        // without its partner among the chosen groups, no table
        let alone: Vec<&Group> = gs.iter().filter(|g| g.name == "visc-1-dt2.5e-4").collect();
        assert!(paired_table(&alone, &rows, &[0.05]).is_empty());
    }

    #[test]
    fn figure_has_group_means_the_paper_and_every_run() {
        let gs = groups();
        let chosen: Vec<&Group> = gs
            .iter()
            .filter(|g| ["fire", "visc-1", "dem-gn50"].contains(&g.name))
            .collect();
        assert!(figure_panels(&chosen, &[], &[]).is_empty());
        let rows = vec![
            row("fire", 1, 0.05, 1.0, 0.01),
            row("fire", 2, 0.05, 3.0, 0.02),
            row("fire", 1, 0.25, 10.0, 0.1),
            row("visc-1", 1, 0.25, 20.0, 0.6),
        ];
        let paper = crate::paper::paper_table(&crate::root()).unwrap();
        let panels = figure_panels(&chosen, &rows, &paper);
        assert_eq!(panels.len(), 4);
        // a group without runs gets no series
        let de = &panels[0];
        assert_eq!(de.points.len(), 2);
        assert_eq!(de.points[0].label, "fire (2 seeds)");
        assert_eq!(de.points[0].x, [0.05, 0.25]);
        assert_eq!(de.points[0].y, [2.0, 10.0]);
        let se = de.points[0].err.as_ref().unwrap();
        assert!((se[0] - 1.0).abs() < 1e-12, "{se:?}");
        assert_eq!(se[1], 0.0, "one run has no standard error");
        assert_eq!(de.points[1].y, [20.0]);
        // the paper's line: ΔE at ε = 25 % is 21.58 %, ΔP from its P_f = 0.322
        assert_eq!(de.lines[0].y[3], 21.58);
        let dp = &panels[1].lines[0];
        assert!(
            (dp.y[3] - 100.0 * (0.41 - 0.322) / 0.41).abs() < 1e-9,
            "{:?}",
            dp.y
        );
        // every run appears in the last panel, the groups side by side
        let every = &panels[3];
        assert_eq!(every.points[0].y, [0.01, 0.02, 0.1]);
        assert!(every.points[0].x[0] < 0.05 && every.points[1].x[0] > 0.25);
        // away from the paper's pressure, no paper line
        assert!(figure_panels(&chosen, &rows, &[])[0].lines.is_empty());
    }

    /// One inflation at a time gives the one-shot run's results.json, and after the
    /// first inflation results.json holds it alone.
    #[test]
    fn a_cycle_run_by_inflation_is_the_one_shot_cycle() {
        let tmp = std::env::temp_dir().join(format!("amorph-by-inflation-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&tmp);
        let params = CycleParams {
            pack: amorph_packing::PackParams {
                n: 120,
                seed: 3,
                ..Default::default()
            },
            inflations: vec![0.05, 0.2],
            ..CycleParams::default()
        };
        let mut quiet = |_: &amorph_cycle::CycleEvent| std::ops::ControlFlow::Continue(());
        let one = run_cycle(&params, &tmp.join("one"), false, &mut quiet).unwrap();
        // stop after the first inflation: a study stopped there
        let first = CycleParams {
            inflations: vec![0.05],
            ..params.clone()
        };
        run_by_inflation(&first, &tmp.join("by"), false, &mut quiet).unwrap();
        let partial: CycleResults =
            serde_json::from_slice(&std::fs::read(tmp.join("by/results.json")).unwrap()).unwrap();
        assert_eq!(partial.params.inflations, [0.05]);
        let by = run_by_inflation(&params, &tmp.join("by"), true, &mut quiet).unwrap();
        assert_eq!(by.rows.len(), 2);
        assert_eq!(
            std::fs::read(tmp.join("one/results.json")).unwrap(),
            std::fs::read(tmp.join("by/results.json")).unwrap(),
            "results.json differs"
        );
        assert_eq!(one.rows[1].delta_e_percent, by.rows[1].delta_e_percent);
        // the study's rows of a run are every inflation it has, whatever a later
        // invocation asks for, so that its runs CSV never loses one
        let rows = run_rows("fire", 3, &tmp.join("by"), &by).unwrap();
        assert_eq!(rows.iter().map(|r| r.eps).collect::<Vec<_>>(), [0.05, 0.2]);
        assert_eq!(rows[1].delta_e_percent, by.rows[1].delta_e_percent);
        assert!(rows.iter().all(|r| (0.0..=1.0).contains(&r.rearranged)));
        std::fs::remove_dir_all(&tmp).unwrap();
    }
}
