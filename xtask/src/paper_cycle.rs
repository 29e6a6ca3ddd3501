//! `cargo xtask cycle | elastic | dissipation`: the paper's table and figures beside ours.
//!
//! Each runs `amorph_cycle::run_cycle` (resumable: a run directory under `target/paper/`
//! is reused with `--resume`), then writes Markdown and CSV tables and SVG/PNG figures
//! under `target/paper/`.

use std::fmt::Write as _;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::Instant;

use amorph_continuum::{Profile, ThetaBc};
use amorph_cycle::{CycleEvent, CycleParams, CycleResults, Row, run_cycle};
use amorph_io::FitCurves;
use amorph_packing::{Progress, Target};
use anyhow::Context;

use amorph_plot::{Panel, Series, plot_panels};

/// Options shared by the paper tasks.
#[derive(clap::Args, Clone, Debug)]
pub struct PaperArgs {
    /// Paper size (N = 80,000) instead of the reduced default.
    #[arg(long)]
    full: bool,
    /// Number of disks (overrides the default of the task).
    #[arg(long)]
    n: Option<usize>,
    /// Seed of the (first) packing.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Start afresh instead of resuming an existing run directory.
    #[arg(long)]
    fresh: bool,
    /// The fastest measured path: preparation by the enthalpy route, and FIRE with its
    /// dt_max from the contacts' stiffness (0.9 of the Gershgorin stable step) in the
    /// preparation and the cycle: about half the force evaluations, the same ΔE within
    /// the errors over seeds (docs/results.md, group fire-adapt), other minima. Its own
    /// run directory (`…-fast`).
    #[arg(long)]
    fast: bool,
}

impl PaperArgs {
    /// `params` with `--fast` applied, and the run directory's suffix.
    fn apply_fast(&self, params: &mut CycleParams) -> &'static str {
        if !self.fast {
            return "";
        }
        params.pack.pressure_search = amorph_packing::PressureSearch::Enthalpy;
        params.pack.fire.adaptive_dt_max = Some(amorph_fire::AdaptiveDtMax::with_fraction(
            amorph_contact::CURVATURE_BOUND_DT_FRACTION,
        ));
        "-fast"
    }
}

/// A wall time as `1h02m03s`, `2m03s` or `3s`.
pub(crate) fn elapsed(secs: u64) -> String {
    let (h, m, s) = (secs / 3600, secs / 60 % 60, secs % 60);
    match (h, m) {
        (0, 0) => format!("{s}s"),
        (0, _) => format!("{m}m{s:02}s"),
        _ => format!("{h}h{m:02}m{s:02}s"),
    }
}

fn out_dir() -> PathBuf {
    crate::root().join("target/paper")
}

/// Prints stages, notes (a resumed damped leg among them) and, at most every
/// `every_secs` seconds, a relaxation's progress with the wall time since the printer was
/// made (runs at paper size take hours: the log then says how long each part took).
pub(crate) fn progress_printer_every(
    every_secs: f64,
) -> impl FnMut(&CycleEvent) -> ControlFlow<()> {
    let start = Instant::now();
    let mut last = start;
    move |ev| {
        match ev {
            CycleEvent::Stage(s) => eprintln!("  stage {s} ..."),
            CycleEvent::Resumed(s) => eprintln!("  stage {s}: from checkpoint"),
            CycleEvent::Done(s, t) => eprintln!("  stage {s} done in {t:.1} s"),
            CycleEvent::Note(m) => eprintln!("  {m}"),
            CycleEvent::Relax(Progress {
                stage,
                step,
                energy,
                f_max,
            }) => {
                if last.elapsed().as_secs_f64() > every_secs {
                    eprintln!(
                        "    {stage}: step {step}, F_max {f_max:.2e}, E {energy:.6e} [{}]",
                        elapsed(start.elapsed().as_secs())
                    );
                    last = Instant::now();
                }
            }
        }
        ControlFlow::Continue(())
    }
}

fn run(params: &CycleParams, dir: &Path, fresh: bool) -> anyhow::Result<(CycleResults, f64)> {
    if fresh && dir.exists() {
        std::fs::remove_dir_all(dir).with_context(|| format!("removing {}", dir.display()))?;
    }
    let resume = dir.join("checkpoints").exists();
    let t0 = Instant::now();
    let mut printer = progress_printer_every(10.0);
    let res = run_cycle(params, dir, resume, &mut printer).or_else(|e| match e {
        e @ amorph_cycle::CycleError::ParamsMismatch { .. } => {
            eprintln!("  {e}: starting afresh");
            std::fs::remove_dir_all(dir)?;
            run_cycle(params, dir, false, &mut printer).map_err(anyhow::Error::from)
        }
        e => Err(e.into()),
    })?;
    Ok((res, t0.elapsed().as_secs_f64()))
}

/// A run's profile CSV, through amorph-io (the format's one owner).
fn read_profile(path: &Path) -> anyhow::Result<Profile> {
    Ok(amorph_io::read_profile_csv(path)?)
}

/// A run's fit-curve CSV, through amorph-io.
fn read_fit(path: &Path) -> anyhow::Result<FitCurves> {
    Ok(amorph_io::read_fit_curves_csv(path)?)
}

/// The bins of a profile holding more than one disk.
fn well_filled(p: &Profile) -> Profile {
    let keep: Vec<usize> = (0..p.len()).filter(|&k| p.count[k] > 1).collect();
    let pick = |v: &[f64]| keep.iter().map(|&k| v[k]).collect::<Vec<f64>>();
    Profile {
        r: pick(&p.r),
        d_r: pick(&p.d_r),
        d_theta: pick(&p.d_theta),
        err_r: pick(&p.err_r),
        err_theta: pick(&p.err_theta),
        count: keep.iter().map(|&k| p.count[k]).collect(),
    }
}

/// d_r and d_θ panels for one inflation: measured legs and fitted curves (paper Figs 2–4).
fn profile_panels(dir: &Path, row: &Row) -> anyhow::Result<Vec<Panel>> {
    let tag = format!("eps-{:.4}", row.inflation);
    let p1 = read_profile(&dir.join("profiles").join(format!("{tag}-inflation.csv")))?;
    let p2 = read_profile(&dir.join("profiles").join(format!("{tag}-deflation.csv")))?;
    let fit = read_fit(&dir.join("profiles").join(format!("{tag}-fit.csv")))?;
    let (p1, p2) = (well_filled(&p1), well_filled(&p2));
    let neg = |v: &[f64]| v.iter().map(|x| -x).collect::<Vec<f64>>();
    let title = format!(
        "ε = {:.0} %: κe = {:.3}, κo = {:.3}, s = {}",
        100.0 * row.inflation,
        row.kappa_e,
        row.kappa_o,
        row.chirality
    );
    let dr = Panel {
        title: format!("(a) {title}"),
        x_label: "r".into(),
        y_label: "d_r".into(),
        points: vec![
            Series::with_err(
                "inflation d1",
                p1.r.clone(),
                p1.d_r.clone(),
                p1.err_r.clone(),
            ),
            Series::with_err(
                "deflation −d2",
                p2.r.clone(),
                neg(&p2.d_r),
                p2.err_r.clone(),
            ),
        ],
        lines: vec![
            Series::new("screened fit", fit.r.clone(), fit.d1_r.clone()),
            Series::new("elastic, Eq. 2", fit.r.clone(), fit.d_r_elastic.clone()),
        ],
    };
    let dt = Panel {
        title: format!("(b) {title}"),
        x_label: "r".into(),
        y_label: "d_θ".into(),
        points: vec![
            Series::with_err(
                "inflation d1",
                p1.r.clone(),
                p1.d_theta.clone(),
                p1.err_theta.clone(),
            ),
            Series::with_err(
                "deflation −d2",
                p2.r.clone(),
                neg(&p2.d_theta),
                p2.err_theta.clone(),
            ),
        ],
        lines: vec![Series::new(
            "screened fit",
            fit.r.clone(),
            fit.d1_theta.clone(),
        )],
    };
    Ok(vec![dr, dt])
}

/// `cargo xtask cycle`: the paper's table at P = 0.41.
pub fn cycle(args: &PaperArgs) -> anyhow::Result<()> {
    let n = args.n.unwrap_or(if args.full { 80_000 } else { 3000 });
    let mut params = CycleParams::default();
    params.pack.n = n;
    params.pack.seed = args.seed;
    params.pack.target = Target::Pressure {
        p: 0.41,
        rel_tol: 0.01,
    };
    // as its recorded runs were prepared (and their checkpoints resume)
    params.pack.pressure_search = amorph_packing::PressureSearch::Bracket;
    let fast = args.apply_fast(&mut params);
    let dir = out_dir().join(format!("cycle-n{n}-seed{}{fast}", args.seed));
    eprintln!(
        "xtask cycle: N = {n}, P = 0.41, ε = 5, 10, 15, 25 % → {}",
        dir.display()
    );
    let (res, secs) = run(&params, &dir, args.fresh)?;
    let paper = crate::paper::paper_table(&crate::root())?;
    let mut md = String::new();
    writeln!(md, "# The paper's table beside ours\n")?;
    writeln!(
        md,
        "Ours: N = {n}, seed {}, P_b = {:.4} (target 0.41), r_out = {:.3}, Φ = {:.5}, wall time {secs:.0} s; \
         relaxation after each radius change: {} (chosen from the protocol study, docs/results.md). \
         Paper: N = 80,000. κ^Th: the paper's numbers only (its selection principle is not implemented, physics.md §6). \
         ΔP % = 100 (P_b − P_f)/P_b (the paper's P_b = 0.41): the paper's E tracks its P, so ΔP % is the like-for-like comparison.\n",
        args.seed,
        res.prepared.pressure,
        res.prepared.r_out,
        res.prepared.phi,
        match &res.params.dynamics {
            amorph_packing::Dynamics::Fire if res.params.cycle_fire().adaptive_dt_max.is_some() =>
                "FIRE with dt_max from the contacts' stiffness (--fast)".to_string(),
            amorph_packing::Dynamics::Fire => "FIRE".to_string(),
            amorph_packing::Dynamics::Lbfgs(l) =>
                format!("L-BFGS (memory {}), FIRE if it stalls", l.memory),
            amorph_packing::Dynamics::Dem(d) => format!(
                "damped dynamics (γ_n = {}, γ_v = {}, dt = {:e}){}",
                d.params.gamma_n,
                d.params.gamma_viscous,
                d.params.dt,
                if d.handoff.is_some() {
                    ", then FIRE"
                } else {
                    ""
                }
            ),
        }
    )?;
    writeln!(
        md,
        "| ε % | E_b paper (derived) | E_b ours | ΔE paper | ΔE ours | E_f paper | E_f ours | P_f paper | P_f ours | κe paper | κe ours | κo paper | κo ours | κe^Th paper | κo^Th paper | ΔE % paper | ΔE % ours | ΔP % paper | ΔP % ours |"
    )?;
    writeln!(
        md,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    )?;
    let mut csv = String::from(
        "inflation_percent,e_b,p_b,e_f,p_f,kappa_e,kappa_o,chirality,lambda,chi2_dof,elastic_chi2_dof,delta_e_percent,mu,dissipation_integral,kappa_o2_i,delta_e_per_area,ratio,paper_e_f,paper_p_f,paper_kappa_e,paper_kappa_o,paper_delta_e_percent\n",
    );
    for row in &res.rows {
        let pr = paper
            .iter()
            .find(|p| (p.epsilon() - row.inflation).abs() < 1e-9);
        let f = |x: Option<f64>| x.map_or("—".to_string(), |v| format!("{v}"));
        writeln!(
            md,
            "| {:.0} | {} | {:.3} | {} | {:.3} | {} | {:.3} | {} | {:.4} | {} | {:.3} | {} | {:.3} | {} | {} | {} | {:.2} | {} | {:.2} |",
            100.0 * row.inflation,
            f(pr.map(|p| (p.e_b() * 100.0).round() / 100.0)),
            row.e_b,
            f(pr.map(|p| (p.delta_e() * 100.0).round() / 100.0)),
            row.delta_e,
            f(pr.map(|p| p.e_f)),
            row.e_f,
            f(pr.map(|p| p.p_f)),
            row.p_f,
            f(pr.map(|p| p.kappa_e)),
            row.kappa_e,
            f(pr.map(|p| p.kappa_o)),
            row.kappa_o,
            f(pr.map(|p| p.kappa_e_th)),
            f(pr.map(|p| p.kappa_o_th)),
            f(pr.map(|p| p.delta_e_percent)),
            row.delta_e_percent,
            f(pr.map(|p| (1000.0 * (0.41 - p.p_f) / 0.41).round() / 10.0)),
            row.delta_p_percent
        )?;
        writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            100.0 * row.inflation,
            row.e_b,
            row.p_b,
            row.e_f,
            row.p_f,
            row.kappa_e,
            row.kappa_o,
            row.chirality,
            row.lambda,
            row.chi2_dof,
            row.elastic_chi2_dof,
            row.delta_e_percent,
            row.mu,
            row.dissipation_integral,
            row.kappa_o2_i,
            row.delta_e_per_area,
            row.ratio,
            f(pr.map(|p| p.e_f)),
            f(pr.map(|p| p.p_f)),
            f(pr.map(|p| p.kappa_e)),
            f(pr.map(|p| p.kappa_o)),
            f(pr.map(|p| p.delta_e_percent)),
        )?;
    }
    writeln!(md, "\n## Ours in full\n")?;
    writeln!(
        md,
        "| ε % | E_b | P_b | E_f | P_f | λ̃ | s | χ²/dof | elastic χ²/dof | BC (in/out) | μ | I | κo² I | ΔE/A | (ΔE/A)/(κo² I) |"
    )?;
    writeln!(
        md,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    )?;
    for row in &res.rows {
        writeln!(
            md,
            "| {:.0} | {:.3} | {:.4} | {:.3} | {:.4} | {:.3} | {} | {:.3} | {:.3} | {}/{} | {:.4} | {:.4e} | {:.4e} | {:.4e} | {:.3} |",
            100.0 * row.inflation,
            row.e_b,
            row.p_b,
            row.e_f,
            row.p_f,
            row.lambda,
            row.chirality,
            row.chi2_dof,
            row.elastic_chi2_dof,
            row.bc_theta_in.map_or("", ThetaBc::name),
            row.bc_theta_out.map_or("", ThetaBc::name),
            row.mu,
            row.dissipation_integral,
            row.kappa_o2_i,
            row.delta_e_per_area,
            row.ratio
        )?;
    }
    let out = out_dir();
    std::fs::create_dir_all(&out)?;
    // a --fast run does not overwrite the main job's table
    std::fs::write(out.join(format!("table{fast}.md")), &md)?;
    std::fs::write(out.join(format!("table{fast}.csv")), &csv)?;
    let mut panels = Vec::new();
    for row in &res.rows {
        panels.extend(profile_panels(&dir, row)?);
    }
    plot_panels(&out.join(format!("fig-profiles-p0.41{fast}")), &panels, 2)?;
    println!("{md}");
    println!(
        "wrote {0}/table{fast}.md, table{fast}.csv, fig-profiles-p0.41{fast}.{{svg,png}}",
        out.display()
    );
    Ok(())
}

/// `cargo xtask elastic`: the P = 30, ε = 25 % check (paper Fig. 1).
pub fn elastic(args: &PaperArgs) -> anyhow::Result<()> {
    let n = args.n.unwrap_or(if args.full { 80_000 } else { 3000 });
    let mut params = CycleParams::default();
    params.pack.n = n;
    params.pack.seed = args.seed;
    params.pack.target = Target::Pressure {
        p: 30.0,
        rel_tol: 0.01,
    };
    // as its recorded runs were prepared (and their checkpoints resume)
    params.pack.pressure_search = amorph_packing::PressureSearch::Bracket;
    params.inflations = vec![0.25];
    let fast = args.apply_fast(&mut params);
    let dir = out_dir().join(format!("elastic-n{n}-seed{}{fast}", args.seed));
    eprintln!(
        "xtask elastic: N = {n}, P = 30, ε = 25 % → {}",
        dir.display()
    );
    let (res, secs) = run(&params, &dir, args.fresh)?;
    let row = &res.rows[0];
    let p1 = well_filled(&read_profile(
        &dir.join("profiles/eps-0.2500-inflation.csv"),
    )?);
    let fit = read_fit(&dir.join("profiles/eps-0.2500-fit.csv"))?;
    // deviation of the measured d_r from Eq. 2 at the bins' radii, relative to d0
    let d0 = 0.25 * res.prepared.r_in;
    let geom = amorph_continuum::Geometry {
        r_in: res.prepared.r_in,
        r_out: res.prepared.r_out,
        d0,
    };
    let rms = ((0..p1.len())
        .map(|k| (p1.d_r[k] - amorph_continuum::elastic_d_r(&geom, p1.r[k])).powi(2))
        .sum::<f64>()
        / p1.len() as f64)
        .sqrt();
    let mut md = String::new();
    writeln!(md, "# Elastic check: P = 30, ε = 25 % (paper Fig. 1)\n")?;
    writeln!(
        md,
        "N = {n}, P_b = {:.3}, r_out = {:.3}, wall time {secs:.0} s\n",
        res.prepared.pressure, res.prepared.r_out
    )?;
    writeln!(
        md,
        "| quantity | ours | paper (N = 80,000) |\n|---|---|---|"
    )?;
    writeln!(md, "| ΔE/E_b | {:.3e} | ~1e-5 |", row.delta_e / row.e_b)?;
    writeln!(
        md,
        "| RMS(d_r − Eq. 2)/d0 over bins | {:.3e} | \"excellent agreement\" |",
        rms / d0
    )?;
    writeln!(
        md,
        "| RMS residual field X_f − X_b / d0 | {:.3e} | \"almost zero\" |",
        row.residual_rms / d0
    )?;
    writeln!(
        md,
        "| fit: κe, κo, χ²/dof (elastic χ²/dof) | {:.4}, {:.4}, {:.3} ({:.3}) | κ = 0 |",
        row.kappa_e, row.kappa_o, row.chi2_dof, row.elastic_chi2_dof
    )?;
    let out = out_dir();
    std::fs::create_dir_all(&out)?;
    std::fs::write(out.join(format!("elastic{fast}.md")), &md)?;
    let mut panels = profile_panels(&dir, row)?;
    panels[0].lines.truncate(2);
    let _ = fit;
    plot_panels(&out.join(format!("fig-elastic-p30{fast}")), &panels, 2)?;
    println!("{md}");
    println!(
        "wrote {0}/elastic{fast}.md, fig-elastic-p30{fast}.{{svg,png}}",
        out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::elapsed;

    #[test]
    fn wall_times_read_as_hours_minutes_and_seconds() {
        assert_eq!(elapsed(0), "0s");
        assert_eq!(elapsed(59), "59s");
        assert_eq!(elapsed(60), "1m00s");
        assert_eq!(elapsed(3599), "59m59s");
        assert_eq!(elapsed(3600 + 2 * 60 + 3), "1h02m03s");
        assert_eq!(elapsed(30 * 3600), "30h00m00s");
    }
}
