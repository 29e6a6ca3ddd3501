//! `cargo xtask dissipation`: the paper's Fig. 5, ⟨ΔE/(A I)⟩ against ⟨κo⟩ over its five
//! geometries (`data/paper/geometries.csv`) and several realisations each, at P = 0.41
//! and ε = 15 %, with the prediction ΔE/A = κo² I.
//!
//! The study is an `amorph ensemble` (`target/dissipation/n{N}-eps0.15`): one member per
//! geometry and seed, each a resumable `amorph cycle` run. The members run locally
//! (`--jobs`), or `--slurm` writes the job array instead; rerunning the task after the
//! array has finished tabulates it.
//!
//! **Geometries.** N is chosen so that Φ matches the (0.65, 172) packing
//! (docs/physics.md §10, item 5): N_g = N (r_out,g² s² − r_in,g²)/(172² s² − 0.65²), with
//! N = 80,000 at paper size (`--full`) and s = √(N/80,000) the scale of the reduced
//! study's walls (r_in is not scaled). The pressure search sets each r_out.

use std::fmt::Write as _;

use amorph_cycle::CycleResults;
use amorph_ensemble::{gather, write_summary};

use crate::protocol::mean_se;
use amorph_plot::{Panel, Series};

/// Arguments of `cargo xtask dissipation`.
#[derive(clap::Args, Clone, Debug)]
pub struct DissipationArgs {
    /// Paper size: N = 80,000 in (0.65, 172) and its Φ in the other four geometries.
    #[arg(long)]
    full: bool,
    /// N of the (0.65, 172) geometry (overrides the default 1500, or 80,000 with --full).
    #[arg(long)]
    n: Option<usize>,
    /// Realisations (seeds) per geometry.
    #[arg(long, default_value_t = 4)]
    realisations: u64,
    /// First seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Local, Slurm or report only.
    #[command(flatten)]
    how: crate::study::StudyRun,
}

/// (N, r_in) of each paper geometry, for N disks in (0.65, 172) (scaled as the module
/// documentation says).
pub fn geometries(n_ref: usize, paper: &[(f64, f64)]) -> Vec<(usize, f64)> {
    let s2 = n_ref as f64 / 80_000.0;
    let area = |ri: f64, ro: f64| ro * ro * s2 - ri * ri;
    paper
        .iter()
        .map(|&(ri, ro)| {
            (
                (n_ref as f64 * area(ri, ro) / area(0.65, 172.0)).round() as usize,
                ri,
            )
        })
        .collect()
}

fn spec_text(n_ref: usize, geoms: &[(usize, f64)], args: &DissipationArgs) -> String {
    let g: Vec<String> = geoms
        .iter()
        .map(|(n, r)| format!("{{ n = {n}, r_in = {r:?} }}"))
        .collect();
    format!(
        "# written by `cargo xtask dissipation`\nname = \"dissipation-n{n_ref}\"\ngeometries = [{}]\npressures = [0.41]\ninflations = [0.15]\nseeds = {{ start = {}, count = {} }}\ndynamics = [\"fire\"]\n",
        g.join(", "),
        args.seed,
        args.realisations
    )
}

/// Run (or read) the study and write its table and figure.
pub fn run(args: &DissipationArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.realisations >= 1, "give at least one realisation");
    let n_ref = args.n.unwrap_or(if args.full { 80_000 } else { 1500 });
    let paper: Vec<(f64, f64)> = crate::paper::paper_geometries(&crate::root())?
        .iter()
        .map(|g| (g.r_in, g.r_out))
        .collect();
    let geoms = geometries(n_ref, &paper);
    let dir = crate::root()
        .join("target/dissipation")
        .join(format!("n{n_ref}-eps0.15"));
    eprintln!(
        "xtask dissipation: {} geometries × {} realisations, N = {:?} → {}",
        geoms.len(),
        args.realisations,
        geoms.iter().map(|g| g.0).collect::<Vec<_>>(),
        dir.display()
    );
    let Some(ens) = crate::study::run_study(
        "dissipation",
        &spec_text(n_ref, &geoms, args),
        &dir,
        &args.how,
        if n_ref > 20_000 {
            "12:00:00"
        } else {
            "1:00:00"
        },
        if n_ref > 20_000 { "4G" } else { "1G" },
    )?
    else {
        return Ok(());
    };
    let summary = gather(&ens, true).map_err(|e| anyhow::anyhow!("{e}"))?;
    write_summary(&ens, &summary).map_err(|e| anyhow::anyhow!("{e}"))?;

    // per geometry: each done member's κo, ΔE/(A I), (ΔE/A)/(κo² I), ΔE %
    type Runs = Vec<[f64; 4]>;
    let mut per_g: Vec<((usize, f64), Runs)> = geoms.iter().map(|&g| (g, Vec::new())).collect();
    let mut csv = String::from(
        "n,r_in,r_out,seed,p_b,kappa_o,chirality,delta_e,delta_e_percent,dissipation_integral,delta_e_over_a_i,ratio\n",
    );
    for m in &ens.plan.members {
        if !amorph_ensemble::is_done(&ens, m) {
            continue;
        }
        let res: CycleResults =
            serde_json::from_slice(&std::fs::read(ens.run_dir(m).join("results.json"))?)?;
        let row = &res.rows[0];
        let over_ai = row.delta_e_per_area / row.dissipation_integral;
        let _ = writeln!(
            csv,
            "{},{:?},{:?},{},{:?},{:?},{},{:?},{:?},{:?},{:?},{:?}",
            m.n,
            m.r_in,
            res.prepared.r_out,
            m.seed,
            res.prepared.pressure,
            row.kappa_o,
            row.chirality,
            row.delta_e,
            row.delta_e_percent,
            row.dissipation_integral,
            over_ai,
            row.ratio
        );
        if let Some(e) = per_g.iter_mut().find(|e| e.0 == (m.n, m.r_in)) {
            e.1.push([row.kappa_o, over_ai, row.ratio, row.delta_e_percent]);
        }
    }
    per_g.retain(|e| !e.1.is_empty());
    anyhow::ensure!(!per_g.is_empty(), "no member has finished yet");
    let stats = |v: &[[f64; 4]], k: usize| mean_se(&v.iter().map(|q| q[k]).collect::<Vec<_>>());
    let fmt = |(m, se, _): (f64, f64, usize)| format!("{m:.4} ± {se:.4}");
    let fmte = |(m, se, _): (f64, f64, usize)| format!("{m:.3e} ± {se:.1e}");
    let mut md = format!(
        "# Dissipation against odd screening (the paper's Fig. 5): P = 0.41, ε = 15 %, FIRE\n\n\
         N = {n_ref} in (0.65, 172·s), the other geometries at the same Φ; mean ± standard \
         error over the realisations of each geometry (every run in the CSV beside this file).\n\n\
         | r_in | N | runs | κo | κo² | ΔE/(A I) | (ΔE/A)/(κo² I) | ΔE % |\n|---|---|---|---|---|---|---|---|\n"
    );
    for ((n, r_in), v) in &per_g {
        let k = stats(v, 0);
        let _ = writeln!(
            md,
            "| {r_in} | {n} | {} | {} | {:.4} | {} | {} | {} |",
            v.len(),
            fmt(k),
            k.0 * k.0,
            fmte(stats(v, 1)),
            fmte(stats(v, 2)),
            fmt(stats(v, 3))
        );
    }
    let all: Vec<[f64; 4]> = per_g.iter().flat_map(|e| e.1.iter().copied()).collect();
    let _ = writeln!(
        md,
        "\nAll {} runs: (ΔE/A)/(κo² I) = {} (1 if ΔE = κo² I holds); ΔE/(A I) is positive in {} of them.",
        all.len(),
        fmte(stats(&all, 2)),
        all.iter().filter(|q| q[1] > 0.0).count()
    );
    let pick = |k: usize| -> (Vec<f64>, Vec<f64>) {
        per_g
            .iter()
            .map(|e| {
                let (m, se, _) = stats(&e.1, k);
                (m, if se.is_finite() { se } else { 0.0 })
            })
            .unzip()
    };
    let (kx, _) = pick(0);
    let (ry, re) = pick(1);
    let runs_x: Vec<f64> = all.iter().map(|q| q[0]).collect();
    let kmax = kx
        .iter()
        .chain(&runs_x)
        .copied()
        .filter(|k| k.is_finite())
        .fold(0.2, f64::max);
    let xs: Vec<f64> = (0..=50).map(|i| kmax * i as f64 / 50.0).collect();
    let runs_y: Vec<f64> = all.iter().map(|q| q[1]).collect();
    let panel = Panel {
        title: format!("⟨ΔE/(A I)⟩ vs ⟨κo⟩, N = {n_ref}, P = 0.41, ε = 15 %"),
        x_label: "κo".into(),
        y_label: "ΔE/(A I)".into(),
        points: vec![
            Series::with_err("mean ± SE per geometry", kx, ry, re),
            Series::new("each run", runs_x, runs_y),
        ],
        lines: vec![Series::new(
            "prediction κo²",
            xs.clone(),
            xs.iter().map(|k| k * k).collect(),
        )],
    };
    crate::study::write_report(
        &format!("dissipation-n{n_ref}"),
        &md,
        &csv,
        &[panel],
        1,
        &ens,
    )
}

#[cfg(test)]
mod tests {
    use super::geometries;

    #[test]
    fn geometries_keep_the_packing_fraction_of_the_first() {
        let paper = [(0.65, 172.0), (0.75, 202.51)];
        let g = geometries(80_000, &paper);
        assert_eq!(g[0], (80_000, 0.65));
        // the decision's N ≈ 110,900 for (0.75, 202.51) (data/paper/README.md)
        assert!((g[1].0 as f64 - 110_900.0).abs() < 100.0, "{:?}", g[1]);
        // reduced: the first geometry holds the N asked for
        assert_eq!(geometries(1500, &paper)[0].0, 1500);
    }
}
