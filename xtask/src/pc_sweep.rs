//! `cargo xtask pc-sweep`: the transition at P_c. ΔE/E_b, ΔP/P_b, κe and κo of one cycle
//! at ε = 15 % against the preparation pressure, over seeds, as an `amorph ensemble`.
//!
//! The study is an ensemble directory (`target/pc-sweep/n{N}-eps{ε}`, see
//! amorph-ensemble): `spec.toml` is written from the flags, then the members run locally
//! (`--jobs`), or `--slurm` writes the job array instead and prints the `sbatch` line;
//! rerunning the task after the array has finished tabulates it. Either way each member
//! is a resumable `amorph cycle` run.
//!
//! **P_c.** With y(P) = log10 ⟨ΔE/E_b⟩, P_c is where y first falls below the midpoint of
//! its values at the lowest and the highest pressure, interpolated linearly in log10 P
//! between the two grid points around it. The width of the transition is the span of
//! log10 P over which y falls from 25 % to 75 % of the way. The uncertainty of both comes
//! from a bootstrap over seeds (each pressure's seeds resampled with replacement, 2000
//! times, a fixed generator): the median and the 16–84 % range. A transition narrower
//! than the grid spacing is reported as "sharp at this resolution". A mean ΔE/E_b that
//! is not positive (reversible cycles, round-off) is floored at 10⁻¹⁴ before the log.

use std::fmt::Write as _;

use amorph_ensemble::{Ensemble, gather, member_values, write_summary};

use amorph_plot::{Panel, Series};

/// Arguments of `cargo xtask pc-sweep`.
#[derive(clap::Args, Clone, Debug)]
pub struct PcSweepArgs {
    /// Larger systems (N = 40,000) instead of the reduced default (N = 10,000).
    #[arg(long)]
    full: bool,
    /// Number of disks (overrides the default).
    #[arg(long)]
    n: Option<usize>,
    /// Seeds 1..=S per pressure.
    #[arg(long, default_value_t = 6)]
    seeds: u64,
    /// Preparation pressures.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0.1,0.2,0.41,0.8,1.5,3,5,10,18,30"
    )]
    pressures: Vec<f64>,
    /// The inflation ε.
    #[arg(long, default_value_t = 0.15)]
    inflation: f64,
    /// Local, Slurm or report only.
    #[command(flatten)]
    how: crate::study::StudyRun,
}

fn spec_text(n: usize, args: &PcSweepArgs) -> String {
    let ps: Vec<String> = args.pressures.iter().map(|p| format!("{p:?}")).collect();
    format!(
        "# written by `cargo xtask pc-sweep`\nname = \"pc-sweep-n{n}\"\nn = [{n}]\npressures = [{}]\ninflations = [{:?}]\nseeds = {{ start = 1, count = {} }}\ndynamics = [\"fire\"]\n",
        ps.join(", "),
        args.inflation,
        args.seeds
    )
}

/// A small deterministic generator for the bootstrap (SplitMix64).
struct SplitMix(u64);

impl SplitMix {
    fn below(&mut self, n: usize) -> usize {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z % n as u64) as usize
    }
}

const FLOOR: f64 = 1e-14;

/// P_c and the width (in decades) of the fall of y = log10 ⟨ΔE/E_b⟩ against x = log10 P,
/// as the module documentation defines them; `None` if y does not fall.
pub fn transition(x: &[f64], y: &[f64]) -> Option<(f64, f64)> {
    let n = x.len();
    if n < 3 {
        return None;
    }
    let (lo, hi) = (y[0], y[n - 1]);
    if hi >= lo {
        return None;
    }
    let cross = |frac: f64| -> Option<f64> {
        let level = lo - frac * (lo - hi);
        (1..n).find_map(|k| {
            (y[k] <= level && y[k - 1] > level)
                .then(|| x[k - 1] + (x[k] - x[k - 1]) * (y[k - 1] - level) / (y[k - 1] - y[k]))
        })
    };
    let mid = cross(0.5)?;
    let width = cross(0.75)? - cross(0.25)?;
    Some((10f64.powf(mid), width))
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let k = ((v.len() - 1) as f64 * q).round() as usize;
    v[k]
}

/// Run (or read) the sweep and write its table and figure.
pub fn run(args: &PcSweepArgs) -> anyhow::Result<()> {
    let n = args.n.unwrap_or(if args.full { 40_000 } else { 10_000 });
    anyhow::ensure!(
        args.pressures.len() >= 3,
        "give at least three pressures to locate a transition"
    );
    anyhow::ensure!(
        args.pressures.windows(2).all(|w| w[0] < w[1]),
        "give the pressures in increasing order"
    );
    let name = format!("n{n}-eps{}", args.inflation);
    let dir = crate::root().join("target/pc-sweep").join(&name);
    eprintln!(
        "xtask pc-sweep: N = {n}, ε = {}, {} pressures × {} seeds → {}",
        args.inflation,
        args.pressures.len(),
        args.seeds,
        dir.display()
    );
    let Some(ens) = crate::study::run_study(
        "pc-sweep",
        &spec_text(n, args),
        &dir,
        &args.how,
        "4:00:00",
        "2G",
    )?
    else {
        return Ok(());
    };
    tabulate(&ens, n, args)
}

fn tabulate(ens: &Ensemble, n: usize, args: &PcSweepArgs) -> anyhow::Result<()> {
    let summary = gather(ens, true).map_err(|e| anyhow::anyhow!("{e}"))?;
    write_summary(ens, &summary).map_err(|e| anyhow::anyhow!("{e}"))?;
    // per pressure: each done member's ΔE/E_b, ΔP/P_b, κe, κo
    let mut per_p: Vec<(f64, Vec<[f64; 4]>)> =
        args.pressures.iter().map(|&p| (p, Vec::new())).collect();
    let mut csv = String::from("pressure,seed,delta_e_over_e_b,delta_p_over_p_b,kappa_e,kappa_o\n");
    for m in &ens.plan.members {
        if !amorph_ensemble::is_done(ens, m) {
            continue;
        }
        let v = member_values(ens, m).map_err(|e| anyhow::anyhow!("{e}"))?;
        let q = [v[0] / 100.0, v[1] / 100.0, v[2], v[3]];
        let _ = writeln!(
            csv,
            "{:?},{},{:?},{:?},{:?},{:?}",
            m.pressure, m.seed, q[0], q[1], q[2], q[3]
        );
        if let Some(e) = per_p.iter_mut().find(|e| e.0 == m.pressure) {
            e.1.push(q);
        }
    }
    per_p.retain(|e| !e.1.is_empty());
    anyhow::ensure!(
        per_p.len() >= 3,
        "fewer than three pressures have a finished member"
    );
    let stats = |v: &[[f64; 4]], k: usize| {
        crate::protocol::mean_se(&v.iter().map(|q| q[k]).collect::<Vec<_>>())
    };

    let xs: Vec<f64> = per_p.iter().map(|e| e.0.log10()).collect();
    let ylog = |v: &[[f64; 4]]| stats(v, 0).0.max(FLOOR).log10();
    let ys: Vec<f64> = per_p.iter().map(|e| ylog(&e.1)).collect();
    let central = transition(&xs, &ys);
    let mut rng = SplitMix(20261217);
    let (mut pcs, mut widths) = (Vec::new(), Vec::new());
    let mut falls = 0;
    const B: usize = 2000;
    for _ in 0..B {
        let yb: Vec<f64> = per_p
            .iter()
            .map(|e| {
                let s: Vec<[f64; 4]> = (0..e.1.len()).map(|_| e.1[rng.below(e.1.len())]).collect();
                ylog(&s)
            })
            .collect();
        if let Some((pc, w)) = transition(&xs, &yb) {
            pcs.push(pc);
            widths.push(w);
            falls += 1;
        }
    }
    let spacing = xs.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);

    let seeds_min = per_p.iter().map(|e| e.1.len()).min().unwrap_or(0);
    let seeds_max = per_p.iter().map(|e| e.1.len()).max().unwrap_or(0);
    let mut md = format!(
        "# The P_c sweep: N = {n}, ε = {}, FIRE, {seeds_min}–{seeds_max} seeds per pressure\n\n\
         Mean ± standard error over seeds; ΔE/E_b and ΔP/P_b as fractions.\n\n\
         | P | seeds | ΔE/E_b | ΔP/P_b | κe | κo |\n|---|---|---|---|---|---|\n",
        args.inflation
    );
    for (p, v) in &per_p {
        let f = |k: usize, e: bool| {
            let (m, se, _) = stats(v, k);
            if e {
                format!("{m:.2e} ± {se:.1e}")
            } else {
                format!("{m:.4} ± {se:.4}")
            }
        };
        let _ = writeln!(
            md,
            "| {p} | {} | {} | {} | {} | {} |",
            v.len(),
            f(0, true),
            f(1, true),
            f(2, false),
            f(3, false)
        );
    }
    md.push('\n');
    match central {
        Some((pc, w)) if !pcs.is_empty() => {
            let (lo, med, hi) = (
                percentile(&mut pcs, 0.16),
                percentile(&mut pcs, 0.5),
                percentile(&mut pcs, 0.84),
            );
            let (wl, wm, wh) = (
                percentile(&mut widths, 0.16),
                percentile(&mut widths, 0.5),
                percentile(&mut widths, 0.84),
            );
            let _ = writeln!(
                md,
                "**P_c = {pc:.3}** (bootstrap median {med:.3}, 16–84 %: {lo:.3}–{hi:.3}; {falls} of {B} resamples fall). \
                 Width of the fall (25 % → 75 % of the drop in log10 ΔE/E_b): {w:.2} decades \
                 (bootstrap {wm:.2}, {wl:.2}–{wh:.2}); the widest grid step is {spacing:.2} decades, so the transition is {}.",
                if wh < spacing {
                    "sharp at this resolution"
                } else {
                    "not shown to be sharp (the width's 84th percentile exceeds the widest grid step)"
                }
            );
        }
        _ => md.push_str(
            "ΔE/E_b does not fall from the lowest to the highest pressure: no transition to locate.\n",
        ),
    }

    let series = |k: usize, log: bool| {
        let mut y = Vec::new();
        let mut e = Vec::new();
        for (_, v) in &per_p {
            let (m, se, _) = stats(v, k);
            if log {
                let mm = m.max(FLOOR);
                y.push(mm.log10());
                e.push(if se.is_finite() {
                    (se / (mm * std::f64::consts::LN_10)).min(2.0)
                } else {
                    0.0
                });
            } else {
                y.push(m);
                e.push(if se.is_finite() { se } else { 0.0 });
            }
        }
        Series::with_err(format!("N = {n}"), xs.clone(), y, e)
    };
    let panel = |title: &str, y: &str, s: Series| Panel {
        title: title.into(),
        x_label: "log10 P".into(),
        y_label: y.into(),
        points: vec![s],
        lines: vec![],
    };
    let mut p0 = panel("ΔE/E_b", "log10 ⟨ΔE/E_b⟩", series(0, true));
    if let Some((pc, _)) = central {
        let (lo, hi) = ys.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, y| {
            (a.0.min(*y), a.1.max(*y))
        });
        p0.lines.push(Series::new(
            format!("P_c = {pc:.2}"),
            vec![pc.log10(), pc.log10()],
            vec![lo, hi],
        ));
    }
    let name = format!(
        "pc-sweep-{}",
        ens.dir.file_name().unwrap().to_string_lossy()
    );
    crate::study::write_report(
        &name,
        &md,
        &csv,
        &[
            p0,
            panel("ΔP/P_b", "log10 ⟨ΔP/P_b⟩", series(1, true)),
            panel("κe", "κe", series(2, false)),
            panel("κo", "κo", series(3, false)),
        ],
        2,
        ens,
    )
}

#[cfg(test)]
mod tests {
    use super::transition;

    #[test]
    fn transition_of_a_step_and_of_a_ramp() {
        let x: Vec<f64> = (0..10).map(|k| -1.0 + 0.25 * k as f64).collect();
        // a step between x[4] and x[5]: the midpoint is halfway, the width under a step
        let step: Vec<f64> = x
            .iter()
            .map(|&v| if v < 0.1 { -1.0 } else { -5.0 })
            .collect();
        let (pc, w) = transition(&x, &step).unwrap();
        assert!((pc.log10() - (x[4] + x[5]) / 2.0).abs() < 1e-12, "{pc}");
        assert!(w < 0.25 && w > 0.0);
        // a straight ramp over the whole grid: midpoint in the middle, width half the span
        let ramp: Vec<f64> = x.iter().map(|&v| -2.0 * v).collect();
        let (pc, w) = transition(&x, &ramp).unwrap();
        assert!((pc.log10() - (x[0] + x[9]) / 2.0).abs() < 1e-12);
        assert!((w - (x[9] - x[0]) / 2.0).abs() < 1e-12);
        // no fall, no transition
        let up: Vec<f64> = x.to_vec();
        assert!(transition(&x, &up).is_none());
    }
}
