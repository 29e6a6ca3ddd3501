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

use crate::protocol::mean_se;
use amorph_plot::{Panel, Series, plot_panels};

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

/// Two relaxed energies are the same state's when they differ by less than this fraction
/// of E_b: FIRE stops at F_max < 10⁻⁶, which leaves each minimum's energy uncertain by
/// about N f_tol²/k_eff, of order 10⁻⁷ E_b at N = 3000 near jamming.
const SAME_ENERGY: f64 = 1e-6;

/// One cycle as the limit-cycle test sees it: E_start, E_f, the rearranged fraction.
type CycleStates = (f64, f64, f64);

/// The cycle from which a seed's cycles repeat with period 1 (E_f = E_start, nothing
/// moved by more than 0.1 R1) or 2 (E_f of cycle c = E_start of cycle c − 1, i.e. E_f of
/// cycle c − 2) to the end of the run, energies compared to [`SAME_ENERGY`] E_b:
/// `(period, first cycle)`, for a repetition over at least three cycles.
fn limit_cycle(cycles: &[CycleStates], e_b: f64) -> Option<(usize, usize)> {
    let tol = SAME_ENERGY * e_b.abs();
    let same = |a: f64, b: f64| (a - b).abs() < tol;
    let p1 = |k: usize| same(cycles[k].1, cycles[k].0) && cycles[k].2 == 0.0;
    let p2 = |k: usize| k >= 1 && same(cycles[k].1, cycles[k - 1].0);
    let m = cycles.len();
    for (period, holds) in [
        (1, &p1 as &dyn Fn(usize) -> bool),
        (2, &p2 as &dyn Fn(usize) -> bool),
    ] {
        // the earliest k from which every later cycle satisfies it
        let mut first = None;
        for k in (0..m).rev() {
            if holds(k) {
                first = Some(k);
            } else {
                break;
            }
        }
        if let Some(k) = first.filter(|k| m - k >= 3) {
            return Some((period, k + 1));
        }
    }
    None
}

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
    anyhow::ensure!(
        args.seeds >= 1,
        "--seeds {} selects no seed: seeds 1..=S are run (e.g. --seeds 4)",
        args.seeds
    );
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
    let limits: Vec<Option<(usize, usize)>> = per_seed
        .iter()
        .map(|(_, r, _)| {
            let states: Vec<CycleStates> = r[..m]
                .iter()
                .map(|c| (c.e_start, c.row.e_f, c.rearranged_fraction))
                .collect();
            limit_cycle(&states, r[0].row.e_b)
        })
        .collect();
    let mut md = format!(
        "# Aging: {m} cycles at ε = {} (N = {n}, P = {}, FIRE), {s} seeds\n\n\
         ΔE_c = 100 (E_start − E_f)/E_b is the energy cycle c dissipates, as a percentage of the \
         prepared packing's E_b; mean ± standard error over seeds. A seed is in a *limit cycle* \
         from the cycle where its states start to repeat until the end of the run (at least three cycles): period 1 \
         (E_f = E_start and no disk moved by more than 0.1 R1) or period 2 (E_f of cycle c equals \
         E_f of cycle c − 2), energies equal to {SAME_ENERGY:e} E_b (the minimiser's precision).\n\n\
         | cycle | ΔE_c % | cumulative ΔE % | ΔP_c % | rearranged fraction | seeds in a limit cycle |\n|---|---|---|---|---|---|\n",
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
        let reversible = limits
            .iter()
            .filter(|l| l.is_some_and(|(_, from)| c + 1 >= from))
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

    // per seed: its limit cycle
    md.push_str("\nPer seed: ");
    let words: Vec<String> = per_seed
        .iter()
        .zip(&limits)
        .map(|((seed, r, _), l)| {
            let cum = r[m - 1].cumulative_delta_e_percent;
            match l {
                Some((p, from)) => {
                    format!("seed {seed} period {p} from cycle {from} (cumulative ΔE {cum:.2} %)")
                }
                None => format!("seed {seed} no limit cycle within {m} (cumulative ΔE {cum:.2} %)"),
            }
        })
        .collect();
    md.push_str(&words.join("; "));
    md.push_str(".\n");

    // the decay: cycles 2… up to the last one before the mean loss is first ≤ 0; the
    // plateau: every seed's ΔE_c after it, pooled
    let end = (1..m).find(|&k| means[k] <= 0.0).unwrap_or(m);
    let pts: Vec<(f64, f64)> = (1..end).map(|k| (cs[k], means[k])).collect();
    if end < m {
        let tail: Vec<f64> = per_seed
            .iter()
            .flat_map(|(_, r, _)| r[end..m].iter().map(|x| x.delta_e_percent_of_e_b))
            .collect();
        let (tm, tse, tn) = mean_se(&tail);
        let rms = (tail.iter().map(|x| x * x).sum::<f64>() / tail.len() as f64).sqrt();
        let _ = writeln!(
            md,
            "\n**Plateau** (cycles {}–{m}, every seed): mean ΔE_c = {tm:.2e} ± {tse:.1e} % ({tn} values), RMS {rms:.2e} %: the loss per cycle has stopped decaying and fluctuates {}.",
            end + 1,
            if tm.abs() < 2.0 * tse {
                "about zero (within 2 standard errors)"
            } else {
                "about a value more than 2 standard errors from zero"
            }
        );
    }
    let ly: Vec<f64> = pts.iter().map(|p| p.1.ln()).collect();
    let lc: Vec<f64> = pts.iter().map(|p| p.0.ln()).collect();
    let cc: Vec<f64> = pts.iter().map(|p| p.0).collect();
    let power = line_fit(&lc, &ly);
    let expo = line_fit(&cc, &ly);
    let _ = writeln!(
        md,
        "\n**Fits to the mean ΔE_c of cycles 2–{end}** (the decay, before the mean first falls to zero or below; least squares in ln ΔE_c):\n"
    );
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
            "- fewer than three cycles in the decay: nothing to fit (the loss per cycle reaches its plateau at once)\n",
        ),
    }
    let stem = out.join(&name);
    // not with_extension: the name holds ε with a decimal point
    std::fs::write(out.join(format!("{name}.md")), &md)?;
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
    // the fits are drawn over the decay they were fitted to
    let fx: Vec<f64> = pts.iter().map(|p| p.0.log10()).collect();
    let mut lines = Vec::new();
    if let Some((a0, a1, _, _)) = power {
        lines.push(Series::new(
            format!("power law, α = {:.2}", -a1),
            fx.clone(),
            fx.iter()
                .map(|x| (a0 + a1 * x * std::f64::consts::LN_10) / std::f64::consts::LN_10)
                .collect(),
        ));
    }
    if let Some((b0, b1, _, _)) = expo {
        lines.push(Series::new(
            format!("exponential, τ = {:.1}", -1.0 / b1),
            fx.clone(),
            fx.iter()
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
            title: "ΔE per cycle (linear: the plateau's sign)".into(),
            x_label: "cycle".into(),
            y_label: "⟨ΔE_c⟩ (% of E_b)".into(),
            points: vec![Series::with_err(
                format!("{s} seeds"),
                cs.clone(),
                means.clone(),
                ses.iter()
                    .map(|e| if e.is_finite() { *e } else { 0.0 })
                    .collect(),
            )],
            lines: vec![],
        },
        Panel {
            title: "seeds in a limit cycle".into(),
            x_label: "cycle".into(),
            y_label: "fraction of seeds".into(),
            points: vec![Series::new("period 1 or 2", cs.clone(), rev_frac)],
            lines: vec![],
        },
    ];
    plot_panels(&stem, &panels, 3)?;
    println!("{md}");
    println!(
        "wrote {0}.md, {0}-runs.csv, {0}.{{svg,png}}",
        stem.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{CycleStates, limit_cycle, line_fit};

    fn recs(e: &[f64], moved: &[f64]) -> Vec<CycleStates> {
        (0..e.len() - 1)
            .map(|k| (e[k], e[k + 1], moved[k]))
            .collect()
    }

    #[test]
    fn limit_cycles_of_period_one_and_two_are_found_where_they_start() {
        // decays, then repeats exactly (within the minimiser's precision)
        let e = [1.0, 0.9, 0.85, 0.84, 0.84 + 1e-8, 0.84, 0.84];
        assert_eq!(
            limit_cycle(&recs(&e, &[0.1, 0.05, 0.01, 0.0, 0.0, 0.0]), 1.0),
            Some((1, 4))
        );
        // a disk that moved breaks period 1
        let e1 = [1.0, 0.9, 0.85, 0.84, 0.84, 0.84, 0.84];
        assert_eq!(
            limit_cycle(&recs(&e1, &[0.1, 0.05, 0.01, 0.0, 0.0, 0.2]), 1.0),
            None
        );
        assert_eq!(
            limit_cycle(&recs(&e1, &[0.1, 0.05, 0.01, 0.0, 0.0, 0.0]), 1.0),
            Some((1, 4))
        );
        // two repeating cycles at the end are not yet a limit cycle
        assert_eq!(
            limit_cycle(&recs(&e1[..6], &[0.1, 0.05, 0.01, 0.0, 0.0]), 1.0),
            None
        );
        // alternates between two states: the return is first seen in cycle 4
        let e2 = [1.0, 0.9, 0.8, 0.81, 0.8, 0.81, 0.8];
        assert_eq!(limit_cycle(&recs(&e2, &[0.0; 6]), 1.0), Some((2, 4)));
        // still decaying at the end: none
        let e3 = [1.0, 0.9, 0.8, 0.7, 0.6];
        assert_eq!(limit_cycle(&recs(&e3, &[0.0; 4]), 1.0), None);
    }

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

#[cfg(test)]
mod args_tests {
    use clap::Parser;

    #[derive(clap::Parser)]
    struct Cli {
        #[command(flatten)]
        a: super::AgingArgs,
    }

    #[test]
    fn no_seed_is_refused_by_name() {
        // `--seeds 0` said "no finished seed to tabulate", as if runs had failed
        let a = Cli::try_parse_from(["aging", "--seeds", "0", "--n", "50"])
            .unwrap()
            .a;
        let e = super::run(&a).unwrap_err().to_string();
        assert!(e.contains("--seeds 0 selects no seed"), "{e}");
    }
}
