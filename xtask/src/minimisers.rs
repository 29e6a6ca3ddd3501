//! `cargo xtask minimisers`: force evaluations to F_max < f_tol by FIRE (and variants of
//! its parameters), L-BFGS and nonlinear conjugate gradient, on the same starts over
//! seeds (the speed issue's "fewer force evaluations").
//!
//! Starts, per seed s:
//! - `random`: amorph's random placement at Φ = 0.85 (central disk counted over π r_out²,
//!   as `cargo xtask bench`), seed s;
//! - `inflate-5`, `inflate-25`: the FIRE-prepared packing at P = 0.41 of seed s with the
//!   central disk inflated by 5 % or 25 % (the first relaxation of a cycle). The packing
//!   is the protocol study's (`target/protocol/nN-p0.41/visc-1/seed-s/configs/prepared.cbor`)
//!   when it exists, else `target/minimisers/nN/prepared-seed-s.cbor` when it exists (put
//!   there by hand, e.g. from `amorph pack -o`, to prepare large N once and elsewhere),
//!   else prepared here and cached under `target/minimisers/`.
//!
//! Every run counts calls of the force routine (energy and forces together) until
//! F_max < f_tol. Output: one line per run as it finishes, then a table of median and
//! range per start and method, written to `target/minimisers/nN/summary.md` (or `--out`)
//! with the raw runs in `runs.json`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use amorph_contact::{Config, ContactParams, ForceField};
use amorph_fire::{
    AdaptiveDtMax, FireError, FireParams, GradientError, GradientMethod, GradientParams,
    LineSearchKind, minimize, minimize_gradient,
};
use amorph_packing::{PackParams, pack, random_placement};
use serde::Serialize;

use crate::bench::{Disks, cached_config, r_out_lammps_phi};

/// Arguments of `cargo xtask minimisers`.
#[derive(clap::Args)]
pub struct MinimisersArgs {
    /// Number of disks.
    #[arg(long, default_value_t = 10_000)]
    n: usize,
    /// Seeds 1..=S.
    #[arg(long, default_value_t = 5)]
    seeds: u64,
    /// Starts: random, inflate-5, inflate-25.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "random,inflate-5,inflate-25"
    )]
    starts: Vec<String>,
    /// Methods: fire, fire-dtmax6 (dt_max 6·10⁻³), fire-ndelay5 (N_delay 5), fire-adapt
    /// and fire-adapt-F (dt_max from the curvature bound, fraction 0.9 or F of its
    /// stable step), fire-jacobi and fire-jacobi-F (fire-adapt with a mass per disk in
    /// proportion to its stiffness at the start, floor F of the stiffest, default 0.05),
    /// fire-nocap (no displacement cap), lbfgs-M (memory M), cg (Polak–Ribière+, restart
    /// every 200 iterations, first trial step 10⁻³), cg-STEP (first trial step STEP); a
    /// suffix -hz on lbfgs-M or cg[-STEP] takes the Hager–Zhang line search instead of
    /// More–Thuente; newton (a shifted Newton method on the sparse Cholesky of the exact
    /// Hessian) and fire-newton-F (FIRE down to F_max < F, then newton). A suffix -ndK on
    /// a FIRE method sets its N_delay to K (fire-adapt-nd5), -rrK its regional restarts
    /// over K disks (fire-adapt-rr1024).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "fire,fire-dtmax6,lbfgs-5,lbfgs-20,cg"
    )]
    methods: Vec<String>,
    /// Force tolerance.
    #[arg(long, default_value_t = 1e-6)]
    f_tol: f64,
    /// Force-evaluation budget of a run; beyond it the run counts as not converged.
    #[arg(long, default_value_t = 1_000_000)]
    max_evaluations: u64,
    /// Output directory [default: target/minimisers/nN]; give another one for a second
    /// comparison at the same N, or it replaces the first one's runs.json and summary.md.
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(Clone, Debug)]
enum Method {
    Fire(FireParams),
    /// FIRE with per-disk masses from the contacts' stiffness at the start (floor: the
    /// lightest mass, as a fraction of the stiffest disk's).
    Jacobi(FireParams, f64),
    Gradient(GradientParams),
    /// Newton with a shifted sparse Cholesky (crate::newton), after FIRE down to
    /// F_max < the first number (0: Newton from the start).
    Newton(f64, f64, u64),
}

fn method_by_name(name: &str, f_tol: f64, budget: u64) -> anyhow::Result<Method> {
    // a FIRE method with the suffix -ndK takes N_delay = K (fire-adapt-nd5), with -rrK
    // regional restarts over K disks (fire-adapt-rr1024)
    for (suffix, what) in [("-nd", "N_delay K"), ("-rr", "restart regions of K disks")] {
        if let Some((head, k)) = name.rsplit_once(suffix)
            && !k.is_empty()
            && k.bytes().all(|b| b.is_ascii_digit())
        {
            let k: u32 = k.parse()?;
            let set = |p: FireParams| match suffix {
                "-nd" => FireParams { n_delay: k, ..p },
                _ => FireParams {
                    restart_region: Some(k),
                    ..p
                },
            };
            return match method_by_name(head, f_tol, budget)? {
                Method::Fire(p) => Ok(Method::Fire(set(p))),
                Method::Jacobi(p, floor) => Ok(Method::Jacobi(set(p), floor)),
                _ => anyhow::bail!(
                    "method {name:?}: the suffix {suffix}K ({what}) is for FIRE methods only"
                ),
            };
        }
    }
    let fire = FireParams {
        f_tol,
        max_steps: budget,
        ..FireParams::default()
    };
    // a name ending in -hz takes the Hager–Zhang line search, else More–Thuente
    let (base, line_search) = match name.strip_suffix("-hz") {
        Some(base) => (base, LineSearchKind::HagerZhang { epsilon: 1e-6 }),
        None => (name, LineSearchKind::MoreThuente),
    };
    let grad = |method| {
        Method::Gradient(GradientParams {
            method,
            line_search,
            f_tol,
            // an iteration costs at least one evaluation; the budget is checked after
            max_iters: budget,
        })
    };
    Ok(match name {
        "fire" => Method::Fire(fire),
        "newton" => Method::Newton(0.0, f_tol, budget),
        _ if name.starts_with("fire-newton-") => {
            let switch = name["fire-newton-".len()..].parse().map_err(|_| {
                anyhow::anyhow!("method {name:?}: the F_max after fire-newton- must be a number, e.g. fire-newton-1e-3")
            })?;
            Method::Newton(switch, f_tol, budget)
        }
        "fire-dtmax6" => Method::Fire(FireParams {
            dt_max: 6e-3,
            ..fire
        }),
        "fire-ndelay5" => Method::Fire(FireParams { n_delay: 5, ..fire }),
        _ if base.starts_with("fire-adapt") => {
            let fraction = match base.strip_prefix("fire-adapt-") {
                None if base == "fire-adapt" => amorph_contact::CURVATURE_BOUND_DT_FRACTION,
                Some(f) => f.parse().map_err(|_| {
                    anyhow::anyhow!("method {name:?}: the fraction after fire-adapt- must be a number, e.g. fire-adapt-0.5")
                })?,
                None => anyhow::bail!("unknown method {name:?}: did you mean fire-adapt or fire-adapt-F?"),
            };
            Method::Fire(FireParams {
                adaptive_dt_max: Some(AdaptiveDtMax::with_fraction(fraction)),
                ..fire
            })
        }
        _ if base.starts_with("fire-jacobi") => {
            let floor = match base.strip_prefix("fire-jacobi-") {
                None if base == "fire-jacobi" => 0.05,
                Some(f) => f.parse().ok().filter(|f: &f64| *f > 0.0 && *f <= 1.0).ok_or_else(|| {
                    anyhow::anyhow!("method {name:?}: the mass floor after fire-jacobi- must be a number in (0, 1], e.g. fire-jacobi-0.05")
                })?,
                None => anyhow::bail!("unknown method {name:?}: did you mean fire-jacobi or fire-jacobi-F?"),
            };
            Method::Jacobi(
                FireParams {
                    adaptive_dt_max: Some(AdaptiveDtMax::default()),
                    ..fire
                },
                floor,
            )
        }
        "fire-nocap" => Method::Fire(FireParams {
            max_displacement: None,
            ..fire
        }),
        _ if base == "cg" => grad(GradientMethod::Cg {
            restart_iters: 200,
            initial_step: 1e-3,
        }),
        _ => {
            if let Some(m) = base.strip_prefix("lbfgs-") {
                grad(GradientMethod::Lbfgs {
                    memory: m.parse().map_err(|_| {
                        anyhow::anyhow!("method {name:?}: the memory after lbfgs- must be an integer, e.g. lbfgs-10")
                    })?,
                })
            } else if let Some(s) = base.strip_prefix("cg-") {
                grad(GradientMethod::Cg {
                    restart_iters: 200,
                    initial_step: s.parse().map_err(|_| {
                        anyhow::anyhow!("method {name:?}: the first trial step after cg- must be a number, e.g. cg-1e-4")
                    })?,
                })
            } else {
                anyhow::bail!(
                    "unknown method {name:?}: use fire, fire-dtmax6, fire-ndelay5, fire-adapt[-F], fire-jacobi[-F], fire-nocap, fire-newton-F, newton, lbfgs-M or cg[-STEP]"
                )
            }
        }
    })
}

/// One run's outcome.
#[derive(Clone, Debug, Serialize)]
struct Run {
    start: String,
    seed: u64,
    method: String,
    converged: bool,
    evaluations: u64,
    energy: f64,
    f_max: f64,
    seconds: f64,
    note: String,
}

fn prepared(root: &Path, n: usize, seed: u64) -> anyhow::Result<Config> {
    let protocol = root.join(format!(
        "target/protocol/n{n}-p0.41/visc-1/seed-{seed}/configs/prepared.cbor"
    ));
    // else a packing prepared elsewhere, e.g. by `amorph pack -o`, in any format amorph reads
    let given = root.join(format!("target/minimisers/n{n}/prepared-seed-{seed}.cbor"));
    if let Some(p) = [protocol, given].into_iter().find(|p| p.exists()) {
        return Ok(amorph_io::read_any(&p, None)?.config);
    }
    let cache = root.join(format!("target/minimisers/n{n}/prepared-seed-{seed}.json"));
    cached_config(
        &cache,
        &format!("minimisers: preparing N = {n}, P = 0.41, seed {seed}"),
        || {
            let params = PackParams {
                n,
                seed,
                ..PackParams::default()
            };
            Ok(pack(&params, &mut |_| {})?.config)
        },
    )
}

fn start(root: &Path, name: &str, n: usize, seed: u64) -> anyhow::Result<Config> {
    Ok(match name {
        "random" => random_placement(n, (0.45, 0.65), 0.65, r_out_lammps_phi(n, 0.65, 0.85), seed)?,
        "inflate-5" | "inflate-25" => {
            let eps = if name == "inflate-5" { 0.05 } else { 0.25 };
            let mut c = prepared(root, n, seed)?;
            c.r_in *= 1.0 + eps;
            c
        }
        _ => anyhow::bail!("unknown start {name:?}: use random, inflate-5 or inflate-25"),
    })
}

fn run_one(cfg: &Config, method: &Method) -> anyhow::Result<(bool, u64, f64, f64, String)> {
    let mut c = cfg.clone();
    let mut ff = ForceField::new(&c, ContactParams::default())?;
    if let Method::Newton(switch, f_tol, budget) = method {
        let mut fire_evals = 0;
        if *switch > 0.0 {
            let p = FireParams {
                f_tol: *switch,
                max_steps: *budget,
                ..FireParams::default()
            };
            let x: &mut [f64] = bytemuck::cast_slice_mut(&mut c.pos);
            fire_evals = match minimize(&mut Disks(&mut ff), x, &p) {
                Ok(r) => r.evaluations,
                Err(FireError::NotConverged { report, .. } | FireError::Stalled { report, .. }) => {
                    report.evaluations
                }
                Err(e) => return Err(e.into()),
            };
        }
        let t0 = Instant::now();
        let r = crate::newton::newton(&mut ff, &mut c.pos, *f_tol, *budget);
        return Ok((
            r.converged,
            fire_evals + r.evaluations,
            r.energy,
            r.f_max,
            format!(
                "{fire_evals} FIRE evaluations, then {} iterations, {} factorisations, {} symbolic, {:.2} s linear algebra, {:.2} s Newton",
                r.iterations,
                r.factorisations,
                r.symbolic,
                r.secs_linear,
                t0.elapsed().as_secs_f64()
            ),
        ));
    }
    let x: &mut [f64] = bytemuck::cast_slice_mut(&mut c.pos);
    let mut obj = Disks(&mut ff);
    Ok(match method {
        Method::Jacobi(p, floor) => return run_jacobi(obj.0, x, p, *floor),
        Method::Newton(..) => unreachable!("handled above"),
        Method::Fire(p) => match minimize(&mut obj, x, p) {
            Ok(r) => (
                true,
                r.evaluations,
                r.energy,
                r.f_max,
                format!("{} uphill", r.uphill_steps),
            ),
            Err(FireError::NotConverged { report, .. } | FireError::Stalled { report, .. }) => (
                false,
                report.evaluations,
                report.energy,
                report.f_max,
                "not converged".into(),
            ),
            Err(e) => return Err(e.into()),
        },
        Method::Gradient(p) => match minimize_gradient(&mut obj, x, p) {
            Ok(r) => (
                true,
                r.evaluations,
                r.energy,
                r.f_max,
                format!("{} iterations", r.iterations),
            ),
            Err(GradientError::NotConverged { report, .. }) => (
                false,
                report.evaluations,
                report.energy,
                report.f_max,
                report.termination.clone(),
            ),
            Err(e) => return Err(e.into()),
        },
    })
}

/// The disks' problem in the coordinates y = √m x of per-disk masses m (FIRE's unit
/// masses in y are masses m in x): E(y) = E(x), F_y = F_x/√m. The masses are fixed at
/// the start, m_i = clamp(row_i / row_max, floor, 1) with row_i disk i's Gershgorin row
/// ([`ForceField::curvature_rows`]): soft disks are light and move further per step.
/// Since m ≤ 1, |F_y| ≥ |F_x| disk by disk, so FIRE's F_max < f_tol in y implies it in x.
struct Jacobi<'a> {
    ff: &'a mut ForceField,
    /// √m per disk.
    s: Vec<f64>,
    x: Vec<f64>,
    fx: Vec<f64>,
}

impl Jacobi<'_> {
    fn set_x(&mut self, y: &[f64]) {
        unscale(&self.s, y, &mut self.x);
    }
}

/// out = v/√m, block by block (x from y, and F_y from F_x).
fn unscale(s: &[f64], v: &[f64], out: &mut [f64]) {
    for ((o, v), s) in out.chunks_exact_mut(2).zip(v.chunks_exact(2)).zip(s) {
        o[0] = v[0] / s;
        o[1] = v[1] / s;
    }
}

impl amorph_fire::Objective for Jacobi<'_> {
    fn block(&self) -> usize {
        2
    }
    fn evaluate(&mut self, y: &[f64], f: &mut [f64]) -> f64 {
        self.set_x(y);
        let e = self.ff.compute_flat(&self.x, &mut self.fx).energy;
        unscale(&self.s, &self.fx, f);
        e
    }
    /// max_i row_i / m_i: the bound of the scaled Hessian's diagonal blocks, not of
    /// its off-diagonal ones between masses of different size (a heuristic, not a
    /// bound; FIRE's uphill test catches a step too long).
    fn curvature_bound(&mut self, y: &[f64]) -> Option<f64> {
        self.set_x(y);
        let rows = self.ff.curvature_rows(bytemuck::cast_slice(&self.x));
        Some(
            rows.iter()
                .zip(&self.s)
                .fold(0.0, |m: f64, (r, s)| m.max(r / (s * s))),
        )
    }
}

fn run_jacobi(
    ff: &mut ForceField,
    x0: &[f64],
    p: &FireParams,
    floor: f64,
) -> anyhow::Result<(bool, u64, f64, f64, String)> {
    let rows = ff.curvature_rows(bytemuck::cast_slice(x0));
    let top = rows.iter().copied().fold(0.0, f64::max);
    anyhow::ensure!(top > 0.0, "no contacts: nothing to precondition");
    let s: Vec<f64> = rows
        .iter()
        .map(|r| (r / top).clamp(floor, 1.0).sqrt())
        .collect();
    let mut y: Vec<f64> = x0.iter().enumerate().map(|(k, x)| x * s[k / 2]).collect();
    let n2 = x0.len();
    let mut obj = Jacobi {
        ff,
        s,
        x: vec![0.0; n2],
        fx: vec![0.0; n2],
    };
    let (converged, report, note) = match minimize(&mut obj, &mut y, p) {
        Ok(r) => (true, r, "converged"),
        Err(FireError::NotConverged { report, .. } | FireError::Stalled { report, .. }) => {
            (false, *report, "not converged")
        }
        Err(e) => return Err(e.into()),
    };
    // F_max in x, the quantity the other methods report
    let mut f = vec![0.0; n2];
    obj.set_x(&y);
    let t = obj.ff.compute_flat(&obj.x, &mut f);
    let f_max = f
        .chunks_exact(2)
        .map(|b| b[0].hypot(b[1]))
        .fold(0.0, f64::max);
    Ok((
        converged,
        report.evaluations,
        t.energy,
        f_max,
        format!("{} uphill, {note}", report.uphill_steps),
    ))
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let k = v.len();
    if k % 2 == 1 {
        v[k / 2]
    } else {
        0.5 * (v[k / 2 - 1] + v[k / 2])
    }
}

/// The starts `start` knows.
const STARTS: [&str; 3] = ["random", "inflate-5", "inflate-25"];

/// Check the comparison's arguments before anything is written: `--seeds 0` printed a
/// table of NaN and replaced the last comparison's summary.md with it.
fn check_args(args: &MinimisersArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.n >= 1, "--n {} must be at least 1", args.n);
    anyhow::ensure!(
        args.seeds >= 1,
        "--seeds {} must be at least 1 (seeds 1..=S are compared)",
        args.seeds
    );
    anyhow::ensure!(
        args.f_tol > 0.0 && args.f_tol.is_finite(),
        "--f-tol {} must be a positive finite force, e.g. 1e-6",
        args.f_tol
    );
    anyhow::ensure!(
        args.max_evaluations >= 1,
        "--max-evaluations must be at least 1"
    );
    for s in &args.starts {
        anyhow::ensure!(
            STARTS.contains(&s.as_str()),
            "unknown start {s:?}: use {}",
            STARTS.join(", ")
        );
    }
    Ok(())
}

/// Run the comparison and write the summary.
pub fn run(args: &MinimisersArgs) -> anyhow::Result<()> {
    check_args(args)?;
    let root = crate::root();
    let out: PathBuf = args
        .out
        .clone()
        .unwrap_or_else(|| root.join(format!("target/minimisers/n{}", args.n)));
    std::fs::create_dir_all(&out)?;
    let methods: Vec<(String, Method)> = args
        .methods
        .iter()
        .map(|m| {
            Ok((
                m.clone(),
                method_by_name(m, args.f_tol, args.max_evaluations)?,
            ))
        })
        .collect::<anyhow::Result<_>>()?;
    let mut runs = Vec::new();
    for s in &args.starts {
        for seed in 1..=args.seeds {
            let cfg = start(&root, s, args.n, seed)?;
            for (name, m) in &methods {
                let t0 = Instant::now();
                let (converged, evaluations, energy, f_max, note) = run_one(&cfg, m)?;
                let seconds = t0.elapsed().as_secs_f64();
                eprintln!(
                    "minimisers: {s} seed {seed} {name}: {} {evaluations} evaluations, E = {energy:.9e}, F_max = {f_max:.2e}, {seconds:.1} s ({note})",
                    if converged {
                        "converged in"
                    } else {
                        "NOT converged after"
                    }
                );
                runs.push(Run {
                    start: s.clone(),
                    seed,
                    method: name.clone(),
                    converged,
                    evaluations,
                    energy,
                    f_max,
                    seconds,
                    note,
                });
                amorph_io::write_atomic(
                    &out.join("runs.json"),
                    serde_json::to_string_pretty(&runs)?.as_bytes(),
                )?;
            }
        }
    }
    let md = summary(args, &runs);
    amorph_io::write_atomic(&out.join("summary.md"), md.as_bytes())?;
    println!("{md}");
    eprintln!("minimisers: wrote {}", out.join("summary.md").display());
    Ok(())
}

/// The method the others are compared with: `fire` when it ran, else the first one named.
fn baseline(methods: &[String]) -> Option<&str> {
    methods
        .iter()
        .find(|m| m.as_str() == "fire")
        .or(methods.first())
        .map(String::as_str)
}

fn summary(args: &MinimisersArgs, runs: &[Run]) -> String {
    let base = baseline(&args.methods).unwrap_or("fire");
    let mut md = format!(
        "Force evaluations to F_max < {:.0e}, N = {}, seeds 1–{} (median, range over the seeds that converged; \
         per seed: the ratio to {base} on the same seed, median over the seeds both converged on; \
         wall time median, one process on a shared machine: an indication only).\n\n\
         | start | method | converged | evaluations: median | min–max | median / {base}'s | per-seed ratio to {base}: median (min–max) | wall s | same minimum as {base} |\n\
         |---|---|---|---|---|---|---|---|---|\n",
        args.f_tol, args.n, args.seeds
    );
    for s in &args.starts {
        let base_runs: BTreeMap<u64, &Run> = runs
            .iter()
            .filter(|r| &r.start == s && r.method == base && r.converged)
            .map(|r| (r.seed, r))
            .collect();
        let base_med = {
            let mut v: Vec<f64> = base_runs.values().map(|r| r.evaluations as f64).collect();
            (!v.is_empty()).then(|| median(&mut v))
        };
        for m in &args.methods {
            let mine: Vec<&Run> = runs
                .iter()
                .filter(|r| &r.start == s && &r.method == m)
                .collect();
            let ok: Vec<&Run> = mine.iter().copied().filter(|r| r.converged).collect();
            let mut ev: Vec<f64> = ok.iter().map(|r| r.evaluations as f64).collect();
            let mut secs: Vec<f64> = ok.iter().map(|r| r.seconds).collect();
            let (med, lo, hi) = if ev.is_empty() {
                (f64::NAN, f64::NAN, f64::NAN)
            } else {
                let med = median(&mut ev);
                (med, ev[0], ev[ev.len() - 1])
            };
            let paired: Vec<(&Run, &Run)> = ok
                .iter()
                .filter_map(|r| base_runs.get(&r.seed).map(|b| (*r, *b)))
                .collect();
            let same = paired
                .iter()
                .filter(|(r, b)| ((r.energy - b.energy) / b.energy).abs() < 1e-6)
                .count();
            let mut ratios: Vec<f64> = paired
                .iter()
                .map(|(r, b)| r.evaluations as f64 / b.evaluations as f64)
                .collect();
            let per_seed = if ratios.is_empty() {
                "–".to_string()
            } else {
                let mr = median(&mut ratios);
                format!("{mr:.2} ({:.2}–{:.2})", ratios[0], ratios[ratios.len() - 1])
            };
            md.push_str(&format!(
                "| {s} | {m} | {}/{} | {med:.0} | {lo:.0}–{hi:.0} | {} | {per_seed} | {} | {same}/{} |\n",
                ok.len(),
                mine.len(),
                base_med.map_or("–".into(), |f| format!("{:.2}", med / f)),
                if secs.is_empty() {
                    "–".into()
                } else {
                    format!("{:.1}", median(&mut secs))
                },
                paired.len(),
            ));
        }
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(clap::Parser)]
    struct Cli {
        #[command(flatten)]
        m: MinimisersArgs,
    }

    /// Without `fire`, the first method is the baseline: its median ratio, the per-seed
    /// ratios paired by seed and the same-minimum count are against it, and a seed it did
    /// not converge on is left out of the pairs.
    #[test]
    fn the_summary_compares_with_fire_or_else_the_first_method() {
        let run = |method: &str, seed, converged, evaluations, energy| Run {
            start: "inflate-5".into(),
            seed,
            method: method.into(),
            converged,
            evaluations,
            energy,
            f_max: 0.0,
            seconds: 1.0,
            note: String::new(),
        };
        let runs = vec![
            run("a", 1, true, 100, 9.0),
            run("b", 1, true, 50, 9.0),
            run("a", 2, true, 200, 8.0),
            run("b", 2, true, 400, 7.0),
            run("a", 3, false, 1000, 7.5),
            run("b", 3, true, 10, 7.5),
        ];
        let args = Cli::try_parse_from([
            "m",
            "--seeds",
            "3",
            "--starts",
            "inflate-5",
            "--methods",
            "a,b",
        ])
        .unwrap()
        .m;
        let md = summary(&args, &runs);
        assert!(md.contains("median / a's"), "{md}");
        // b: converged 3/3, median 50 of (10, 50, 400); a's median 150 of (100, 200);
        // pairs on seeds 1 and 2 only: ratios 0.5 and 2.0, one same minimum
        assert!(
            md.contains(
                "| inflate-5 | b | 3/3 | 50 | 10–400 | 0.33 | 1.25 (0.50–2.00) | 1.0 | 1/2 |"
            ),
            "{md}"
        );
        assert!(
            md.contains(
                "| inflate-5 | a | 2/3 | 150 | 100–200 | 1.00 | 1.00 (1.00–1.00) | 1.0 | 2/2 |"
            ),
            "{md}"
        );
        assert_eq!(baseline(&["x".into(), "fire".into()]), Some("fire"));
        assert_eq!(baseline(&[]), None);
    }

    fn parse(a: &[&str]) -> MinimisersArgs {
        Cli::try_parse_from([&["minimisers"][..], a].concat())
            .unwrap()
            .m
    }

    #[test]
    fn bad_arguments_are_refused_by_name_before_anything_is_written() {
        for (a, want) in [
            (&["--seeds", "0"][..], "--seeds 0"),
            (&["--n", "0"][..], "--n 0"),
            (&["--f-tol", "0"][..], "--f-tol 0"),
            (&["--f-tol", "NaN"][..], "--f-tol NaN"),
            (&["--max-evaluations", "0"][..], "--max-evaluations"),
            (
                &["--starts", "random,jammed"][..],
                "unknown start \"jammed\"",
            ),
        ] {
            let dir = std::env::temp_dir().join(format!(
                "amorph-minimisers-bad-{}-{}",
                std::process::id(),
                a.join("_")
            ));
            let mut m = parse(a);
            m.out = Some(dir.clone());
            let e = run(&m).unwrap_err().to_string();
            assert!(e.contains(want), "{a:?}: {e}");
            assert!(!dir.exists(), "{a:?} created {}", dir.display());
        }
        assert!(check_args(&parse(&[])).is_ok());
    }

    /// The suffixes -ndK and -rrK set N_delay and the restart regions on any FIRE
    /// method, in either order, and are refused on the others by name.
    #[test]
    fn fire_suffixes_set_their_parameter() {
        let fire = |name| match method_by_name(name, 1e-6, 100).unwrap() {
            Method::Fire(p) | Method::Jacobi(p, _) => p,
            _ => panic!("{name} is a FIRE method"),
        };
        let base = fire("fire-adapt");
        assert_eq!(base.restart_region, None);
        for name in ["fire-adapt-nd5-rr1024", "fire-adapt-rr1024-nd5"] {
            let p = fire(name);
            assert_eq!((p.n_delay, p.restart_region), (5, Some(1024)), "{name}");
            assert_eq!(p.adaptive_dt_max, base.adaptive_dt_max, "{name}");
        }
        assert_eq!(fire("fire-jacobi-0.2-rr64").restart_region, Some(64));
        let e = method_by_name("lbfgs-10-rr64", 1e-6, 100).err().unwrap();
        assert!(e.to_string().contains("-rrK"), "{e}");
    }
}
