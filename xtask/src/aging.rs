//! `cargo xtask aging`: many inflation–deflation cycles at one ε (`CycleParams::cycles`),
//! over seeds: the energy each cycle dissipates against the cycle number.
//!
//! Every seed is one `run_cycle` run with `cycles = M` under `target/aging/…/seed-S`
//! (resumable; a finished run with fewer cycles is extended). Per cycle c it reports, over
//! seeds, the mean ± standard error of the cycle's loss ΔE_c = 100 (E_start − E_f)/E_b, of
//! the rearranged fraction, and how many seeds have reached a reversible cycle (no disk
//! moved by more than 0.1 R1 and |ΔE_c| < 10⁻⁹ %). It then fits, to the mean loss of the
//! cycles c ≥ 2, both a power law ΔE_c = a c^(−α) and an exponential ΔE_c = a e^(−c/τ),
//! by least squares in log ΔE, and says which fits better: the literature reports a power
//! law; this measures it rather than assuming it. Writes `target/paper/aging-….{md,csv}`
//! and a figure.

use std::fmt::Write as _;

use amorph_cycle::{CycleParams, CycleRecord, CycleResults, run_cycle};
use amorph_packing::{PackParams, PressureSearch, Target};
use anyhow::Context;

use crate::plot::{Panel, Series, plot_panels};
use crate::protocol::mean_se;

/// Arguments of `cargo xtask aging`.
#[derive(clap::Args, Clone, Debug)]
pub struct AgingArgs {
    /// Larger systems (N = 10,000) instead of the reduced default (N = 3000).
    #[arg(long)]
    full: bool,
    /// Number of disks (overrides the default).
    #[arg(long)]
    n: Option<usize>,
    /// Seeds 1..=S.
    #[arg(long, default_value_t = 4)]
    seeds: u64,
    /// Cycles per seed.
    #[arg(long, default_value_t = 20)]
    cycles: usize,
    /// The inflation ε of every cycle.
    #[arg(long, default_value_t = 0.25)]
    inflation: f64,
    /// Target pressure of the preparation.
    #[arg(long, default_value_t = 0.41)]
    pressure: f64,
    /// Only tabulate the seeds that have finished (run nothing).
    #[arg(long)]
    report: bool,
}

/// A cycle is reversible when its loss is below this (percent of E_b) and nothing moved.
const REVERSIBLE_PERCENT: f64 = 1e-9;

/// Least-squares line y = c0 + c1 x, with the standard error of the slope and the RMS
/// residual.
fn line_fit(x: &[f64], y: &[f64]) -> Option<(f64, f64, f64, f64)> {
    let n = x.len();
    if n < 3 {
        return None;
    }
    let mx = x.iter().sum::<f64>() / n as f64;
    let my = y.iter().sum::<f64>() / n as f64;
    let sxx: f64 = x.iter().map(|v| (v - mx).powi(2)).sum();
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let c1 = sxy / sxx;
    let c0 = my - c1 * mx;
    let ss: f64 = x
        .iter()
        .zip(y)
        .map(|(a, b)| (b - c0 - c1 * a).powi(2))
        .sum();
    let se = (ss / (n - 2) as f64 / sxx).sqrt();
    Some((c0, c1, se, (ss / n as f64).sqrt()))
}

/// Run (or read) the study, write the table, the CSV and the figure.
pub fn run(args: &AgingArgs) -> anyhow::Result<()> {
    let n = args.n.unwrap_or(if args.full { 10_000 } else { 3000 });
    anyhow::ensure!(args.cycles >= 2, "--cycles must be at least 2");
    let name = format!("aging-n{n}-p{}-eps{}", args.pressure, args.inflation);
    let base = crate::root().join("target/aging").join(&name);
    let out = crate::root().join("target/paper");
    std::fs::create_dir_all(&out)?;
    eprintln!(
        "xtask aging: N = {n}, P = {}, ε = {}, {} cycles, seeds 1..={} → {}",
        args.pressure,
        args.inflation,
        args.cycles,
        args.seeds,
        base.display()
    );
    let mut per_seed: Vec<(u64, Vec<CycleRecord>, f64)> = Vec::new();
    for seed in 1..=args.seeds {
        let params = CycleParams {
            pack: PackParams {
                n,
                seed,
                target: Target::Pressure {
                    p: args.pressure,
                    rel_tol: 0.01,
                },
                // the study's recorded runs and checkpoints were made by the bracket
                pressure_search: PressureSearch::Bracket,
                ..PackParams::default()
            },
            inflations: vec![args.inflation],
            cycles: args.cycles,
            ..CycleParams::default()
        };
        let dir = base.join(format!("seed-{seed}"));
        let done = dir.join("results.json");
        let res: CycleResults = if args.report {
            match std::fs::read(&done) {
                Ok(b) => serde_json::from_slice(&b)?,
                Err(_) => continue,
            }
        } else {
            let t0 = std::time::Instant::now();
            let resume = dir.join("checkpoints").exists();
            let mut last = std::time::Instant::now();
            let res = run_cycle(&params, &dir, resume, &mut |ev| {
                if let amorph_cycle::CycleEvent::Done(s, secs) = ev {
                    if last.elapsed().as_secs_f64() > 5.0 || s.ends_with("final") {
                        eprintln!("  seed {seed}: {s} in {secs:.1} s");
                        last = std::time::Instant::now();
                    }
                }
                std::ops::ControlFlow::Continue(())
            })
            .with_context(|| format!("aging seed {seed}"))?;
            eprintln!(
                "  seed {seed}: {} cycles in {:.0} s",
                res.per_cycle.len(),
                t0.elapsed().as_secs_f64()
            );
            res
        };
        let recs: Vec<CycleRecord> = res
            .per_cycle
            .into_iter()
            .filter(|r| r.cycle <= args.cycles)
            .collect();
        per_seed.push((seed, recs, res.prepared.pressure));
    }
    anyhow::ensure!(!per_seed.is_empty(), "no finished seed to tabulate");
    let m = per_seed.iter().map(|s| s.1.len()).min().unwrap_or(0);
    anyhow::ensure!(m >= 2, "the seeds have fewer than 2 cycles each");

    // per cycle, over seeds
    let mut csv = String::from(
        "seed,cycle,e_start,e_f,delta_e_percent_of_e_b,cumulative_delta_e_percent,delta_p_percent,rearranged_fraction,kappa_o,fire_steps\n",
    );
    for (seed, recs, _) in &per_seed {
        for r in recs.iter().take(m) {
            let _ = writeln!(
                csv,
                "{seed},{},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{}",
                r.cycle,
                r.e_start,
                r.row.e_f,
                r.delta_e_percent_of_e_b,
                r.cumulative_delta_e_percent,
                r.row.delta_p_percent,
                r.rearranged_fraction,
                r.row.kappa_o,
                r.row.fire_steps.iter().sum::<u64>()
            );
        }
    }
    let s = per_seed.len();
    let mut md = format!(
        "# Aging: {m} cycles at ε = {} (N = {n}, P = {}, FIRE), {s} seeds\n\n\
         ΔE_c = 100 (E_start − E_f)/E_b is the energy cycle c dissipates, as a percentage of the \
         prepared packing's E_b; mean ± standard error over seeds. A cycle is reversible when \
         |ΔE_c| < {REVERSIBLE_PERCENT:e} % and no disk moved by more than 0.1 R1.\n\n\
         | cycle | ΔE_c % | cumulative ΔE % | ΔP_c % | rearranged fraction | reversible |\n|---|---|---|---|---|---|\n",
        args.inflation, args.pressure
    );
    let (mut cs, mut means, mut ses) = (Vec::new(), Vec::new(), Vec::new());
    let mut rev_frac = Vec::new();
    for c in 0..m {
        let col = |f: &dyn Fn(&CycleRecord) -> f64| -> Vec<f64> {
            per_seed.iter().map(|(_, r, _)| f(&r[c])).collect()
        };
        let de = col(&|r| r.delta_e_percent_of_e_b);
        let cum = col(&|r| r.cumulative_delta_e_percent);
        let dp = col(&|r| r.row.delta_p_percent);
        let rf = col(&|r| r.rearranged_fraction);
        let reversible = per_seed
            .iter()
            .filter(|(_, r, _)| {
                r[c].delta_e_percent_of_e_b.abs() < REVERSIBLE_PERCENT
                    && r[c].rearranged_fraction == 0.0
            })
            .count();
        let f = |v: &[f64], p: usize| {
            let (mm, se, _) = mean_se(v);
            format!("{mm:.p$} ± {se:.p$}")
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {reversible}/{s} |",
            c + 1,
            f(&de, 4),
            f(&cum, 3),
            f(&dp, 4),
            f(&rf, 4)
        );
        let (mm, se, _) = mean_se(&de);
        cs.push((c + 1) as f64);
        means.push(mm);
        ses.push(se);
        rev_frac.push(reversible as f64 / s as f64);
    }

    // fits to the mean loss of cycles ≥ 2 where it is positive
    let pts: Vec<(f64, f64)> = cs
        .iter()
        .zip(&means)
        .skip(1)
        .filter(|(_, m)| **m > 0.0)
        .map(|(c, m)| (*c, *m))
        .collect();
    let ly: Vec<f64> = pts.iter().map(|p| p.1.ln()).collect();
    let lc: Vec<f64> = pts.iter().map(|p| p.0.ln()).collect();
    let cc: Vec<f64> = pts.iter().map(|p| p.0).collect();
    let power = line_fit(&lc, &ly);
    let expo = line_fit(&cc, &ly);
    md.push_str("\n**Fits to the mean ΔE_c of cycles 2…M** (least squares in ln ΔE_c):\n\n");
    match (power, expo) {
        (Some((a0, a1, se, rms_p)), Some((b0, b1, bse, rms_e))) => {
            let _ = writeln!(
                md,
                "- power law ΔE_c = {:.3e} c^(−α), α = {:.2} ± {:.2}; RMS residual in ln ΔE_c {rms_p:.3}",
                a0.exp(),
                -a1,
                se
            );
            let _ = writeln!(
                md,
                "- exponential ΔE_c = {:.3e} e^(−c/τ), τ = {:.2} (1/τ = {:.3} ± {:.3}); RMS residual {rms_e:.3}",
                b0.exp(),
                -1.0 / b1,
                -b1,
                bse
            );
            let _ = writeln!(
                md,
                "- the {} fits better ({} points); with {s} seeds, a difference in RMS residual below ~30 % does not decide it",
                if rms_p < rms_e { "power law" } else { "exponential" },
                pts.len()
            );
        }
        _ => md.push_str(
            "- too few cycles with a positive mean loss to fit (the seeds have become reversible)\n",
        ),
    }
    let stem = out.join(&name);
    std::fs::write(stem.with_extension("md"), &md)?;
    std::fs::write(out.join(format!("{name}-runs.csv")), &csv)?;

    let (lx, lyv, le): (Vec<f64>, Vec<f64>, Vec<f64>) = {
        let mut a = (Vec::new(), Vec::new(), Vec::new());
        for ((c, mm), se) in cs.iter().zip(&means).zip(&ses) {
            if *mm > 0.0 {
                a.0.push(c.log10());
                a.1.push(mm.log10());
                // the error bar of log10 of the mean, to first order
                a.2.push(if se.is_finite() {
                    se / (mm * std::f64::consts::LN_10)
                } else {
                    0.0
                });
            }
        }
        a
    };
    let mut lines = Vec::new();
    if let Some((a0, a1, _, _)) = power {
        lines.push(Series::new(
            format!("power law, α = {:.2}", -a1),
            lx.clone(),
            lx.iter()
                .map(|x| (a0 + a1 * x * std::f64::consts::LN_10) / std::f64::consts::LN_10)
                .collect(),
        ));
    }
    if let Some((b0, b1, _, _)) = expo {
        lines.push(Series::new(
            format!("exponential, τ = {:.1}", -1.0 / b1),
            lx.clone(),
            lx.iter()
                .map(|x| (b0 + b1 * 10f64.powf(*x)) / std::f64::consts::LN_10)
                .collect(),
        ));
    }
    let panels = vec![
        Panel {
            title: format!(
                "ΔE per cycle, N = {n}, P = {}, ε = {}",
                args.pressure, args.inflation
            ),
            x_label: "log10 cycle".into(),
            y_label: "log10 ⟨ΔE_c⟩ (% of E_b)".into(),
            points: vec![Series::with_err(format!("{s} seeds"), lx, lyv, le)],
            lines,
        },
        Panel {
            title: "seeds in a reversible cycle".into(),
            x_label: "cycle".into(),
            y_label: "fraction of seeds".into(),
            points: vec![Series::new("reversible", cs.clone(), rev_frac)],
            lines: vec![],
        },
    ];
    plot_panels(&stem, &panels, 2)?;
    println!("{md}");
    println!(
        "wrote {0}.md, {0}-runs.csv, {0}.{{svg,png}}",
        stem.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::line_fit;

    #[test]
    fn line_fit_recovers_a_power_law_exponent() {
        let c: Vec<f64> = (2..=20).map(|c| c as f64).collect();
        let y: Vec<f64> = c.iter().map(|c| (3.0 * c.powf(-0.7)).ln()).collect();
        let x: Vec<f64> = c.iter().map(|c| c.ln()).collect();
        let (a0, a1, se, rms) = line_fit(&x, &y).unwrap();
        assert!((a1 + 0.7).abs() < 1e-12 && (a0.exp() - 3.0).abs() < 1e-12);
        assert!(se < 1e-10 && rms < 1e-12);
        assert!(line_fit(&x[..2], &y[..2]).is_none());
    }
}
