//! `cargo xtask loss-profile RUN_DIR...`: where in the annulus each cycle of finished runs
//! lost its energy.
//!
//! For every inflation of every run directory (`amorph cycle -o DIR`, or a seed of
//! `cargo xtask protocol`, e.g. `target/protocol/…/research-dt5e-4/seed-1`), each disk's
//! share of the elastic energy is evaluated in the prepared packing and in the final one
//! (`configs/prepared.cbor`, `configs/eps-E-final.cbor`) and ΔE = E_b − E_f is binned at
//! the disks' prepared radii (`amorph_cycle::loss`), beside the prepared energy itself,
//! the energy the dampers removed (`dissipation/*.csv`, damped dynamics only) and the
//! disks that rearranged. The shares must add up to results.json's E_b and ΔE, which
//! checks that the files and the contact law are the run's own.
//!
//! A loss set by the perturbation at the central disk lies inside a radius that does not
//! grow with N; a system-spanning one follows the prepared energy's profile (E_b inside
//! r). Writes `target/paper/loss-profile.{md,png,svg}` and one CSV per run and ε under
//! `target/paper/loss-profile/`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use amorph_contact::ForceField;
use amorph_cycle::loss::{LossBin, LossProfile, loss_profile};
use amorph_cycle::{CycleResults, REARRANGED_RADII, rearranged_distance, stage_tag};
use amorph_plot::{Panel, Series, plot_panels};
use anyhow::Context;

/// Arguments of `cargo xtask loss-profile`.
#[derive(clap::Args, Debug)]
pub struct LossArgs {
    /// Finished run directories (each with results.json and configs/); a directory
    /// without results.json stands for its subdirectories that have one (a study's group).
    #[arg(required = true)]
    pub runs: Vec<PathBuf>,
    /// Equal-width radial bins from r_in to r_out.
    #[arg(long, default_value_t = 80)]
    pub bins: usize,
    /// Only these inflations ε (default: every inflation of each run).
    #[arg(long, value_delimiter = ',')]
    pub inflations: Vec<f64>,
    /// Also measure each run's bulk modulus K = −A dP/dA (two FIRE relaxations of its
    /// prepared packing, strained by ∓`--strain`, to F_max < 10⁻⁹) and give each cycle's
    /// freed area δA = A (P_b − P_f)/K in mean disk areas. Minutes per run at N = 80,000.
    #[arg(long)]
    pub bulk_modulus: bool,
    /// The relative change of r_out of `--bulk-modulus`'s strains.
    #[arg(long, default_value_t = 1e-5)]
    pub strain: f64,
    /// Radii at which the table gives the fraction of ΔE inside.
    #[arg(long, value_delimiter = ',', default_value = "5,10,20,40")]
    pub radii: Vec<f64>,
}

/// One cycle's profile with what the table needs.
struct Cycle {
    label: String,
    n: usize,
    pressure: f64,
    eps: f64,
    r_out: f64,
    delta_e: f64,
    delta_e_percent: f64,
    /// 100 (1 − (P_f/P_b)^{5/3}): ΔE % of a uniform decompression of Hertz contacts.
    uniform_percent: f64,
    /// The run's bulk modulus and this cycle's freed area in mean disk areas, if measured.
    freed: Option<(f64, f64)>,
    profile: LossProfile,
}

/// A per-disk tally column (`dissipated_normal + dissipated_viscous`) of a stage's
/// `dissipation/*.csv`, in disk order; `None` if the file is absent (FIRE runs).
fn read_dissipation(path: &Path, n: usize) -> anyhow::Result<Option<Vec<f64>>> {
    if !path.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(path)?;
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| {
        head.iter()
            .position(|h| *h == name)
            .with_context(|| format!("{}: no column {name}", path.display()))
    };
    let (id, dn, dv) = (
        col("id")?,
        col("dissipated_normal")?,
        col("dissipated_viscous")?,
    );
    let mut out = vec![f64::NAN; n];
    for (k, line) in lines.enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        let bad = || format!("{}: line {} is not a disk's row", path.display(), k + 2);
        let i: usize = f.get(id).with_context(bad)?.parse().with_context(bad)?;
        anyhow::ensure!(
            (1..=n).contains(&i),
            "{}: disk id {i} outside 1..={n}",
            path.display()
        );
        let a: f64 = f.get(dn).with_context(bad)?.parse().with_context(bad)?;
        let b: f64 = f.get(dv).with_context(bad)?.parse().with_context(bad)?;
        out[i - 1] = a + b;
    }
    anyhow::ensure!(
        out.iter().all(|x| !x.is_nan()),
        "{}: not every disk has a row",
        path.display()
    );
    Ok(Some(out))
}

fn label_of(dir: &Path) -> String {
    let s = dir.to_string_lossy().trim_end_matches('/').to_string();
    match s.find("target/protocol/") {
        Some(k) => s[k + "target/protocol/".len()..].to_string(),
        None => s,
    }
}

/// The run directories: each given one that holds a results.json, and for one that does
/// not (a study's group directory), its subdirectories that do, in name order.
fn expand(dirs: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for d in dirs {
        if d.join("results.json").exists() {
            out.push(d.clone());
            continue;
        }
        let mut sub: Vec<PathBuf> = std::fs::read_dir(d)
            .with_context(|| format!("{}: no such run directory", d.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.join("results.json").exists())
            .collect();
        anyhow::ensure!(
            !sub.is_empty(),
            "{}: not a finished run (no results.json), and none of its subdirectories is one; give run directories (e.g. target/protocol/<study>/<group>/seed-1)",
            d.display()
        );
        sub.sort();
        out.append(&mut sub);
    }
    Ok(out)
}

/// The profiles of every inflation of one run directory.
fn run_dir(dir: &Path, bins: usize, strain: Option<f64>) -> anyhow::Result<Vec<Cycle>> {
    let res_path = dir.join("results.json");
    let res: CycleResults = serde_json::from_slice(
        &std::fs::read(&res_path)
            .with_context(|| format!("{}: not a finished run (no results.json)", dir.display()))?,
    )
    .with_context(|| format!("{}: not a cycle's results", res_path.display()))?;
    anyhow::ensure!(
        res.params.cycles == 1,
        "{}: a run of {} cycles; its final configuration is the last cycle's, and only one-cycle runs are profiled",
        dir.display(),
        res.params.cycles
    );
    let read = |stage: &str| -> anyhow::Result<amorph_contact::Config> {
        let p = dir.join("configs").join(format!("{stage}.cbor"));
        Ok(amorph_cycle::io::read_config(&p)
            .with_context(|| format!("{}: cannot read {}", dir.display(), p.display()))?
            .config)
    };
    let contact = res.params.pack.contact;
    let prepared = read("prepared")?;
    let n = prepared.n();
    let e_b = ForceField::new(&prepared, contact)?.disk_energies(&prepared.pos);
    let sum_b: f64 = e_b.iter().sum();
    let label = label_of(dir);
    let k = match strain {
        Some(s) => {
            let fire = amorph_packing::FireParams {
                f_tol: 1e-9,
                max_steps: 3_000_000,
                ..res.params.pack.fire.clone()
            };
            let b = amorph_cycle::loss::bulk_modulus(&prepared, contact, s, &fire)
                .with_context(|| format!("{}: the bulk modulus", dir.display()))?;
            eprintln!(
                "{label}: K = {:.2} (affine {:.2}; P = {:.6} and {:.6} at r_out × (1 ∓ {s}), {} and {} FIRE steps)",
                b.k, b.k_affine, b.p[0], b.p[1], b.steps[0], b.steps[1]
            );
            Some(b.k)
        }
        None => None,
    };
    let disk_area = prepared.disk_area() / n as f64;
    let mut out = Vec::new();
    for row in &res.rows {
        let tag = stage_tag(row.inflation);
        let fin = read(&format!("{tag}-final"))?;
        anyhow::ensure!(
            fin.n() == n && fin.radius == prepared.radius,
            "{}: {tag}-final holds other disks than the prepared packing",
            dir.display()
        );
        let e_f = ForceField::new(&fin, contact)?.disk_energies(&fin.pos);
        let de: f64 = sum_b - e_f.iter().sum::<f64>();
        // the shares are the run's energies: same files, same contact law
        let tol = 1e-9 * row.e_b.abs();
        anyhow::ensure!(
            (sum_b - row.e_b).abs() <= tol && (de - row.delta_e).abs() <= tol,
            "{}: at ε = {}, the disks' energy shares give E_b = {sum_b}, ΔE = {de}, but results.json has {} and {}; the configs are not this run's",
            dir.display(),
            row.inflation,
            row.e_b,
            row.delta_e
        );
        let d_in = read_dissipation(&dir.join(format!("dissipation/{tag}-inflated.csv")), n)?;
        let d_out = read_dissipation(&dir.join(format!("dissipation/{tag}-final.csv")), n)?;
        let diss = match (&d_in, &d_out) {
            (Some(a), Some(b)) => Some([&a[..], &b[..]]),
            _ => None,
        };
        let profile = loss_profile(
            &prepared.pos,
            &fin.pos,
            &e_b,
            &e_f,
            diss,
            rearranged_distance(&prepared),
            (prepared.r_in, prepared.r_out),
            bins,
        );
        out.push(Cycle {
            label: label.clone(),
            n,
            pressure: res.prepared.pressure,
            eps: row.inflation,
            r_out: prepared.r_out,
            delta_e: row.delta_e,
            delta_e_percent: row.delta_e_percent,
            uniform_percent: 100.0 * (1.0 - (row.p_f / row.p_b).powf(5.0 / 3.0)),
            freed: k.map(|k| (k, prepared.area() * (row.p_b - row.p_f) / k / disk_area)),
            profile,
        });
    }
    Ok(out)
}

fn csv(c: &Cycle) -> String {
    let p = &c.profile;
    let (de, eb) = (p.inside(|b| b.delta_e), p.inside(|b| b.e_b));
    let dd = p.inside(|b| b.dissipated[0] + b.dissipated[1]);
    let mut s = String::from(
        "r_lo,r_hi,disks,e_b,delta_e,abs_delta_e,dissipated_inflation,dissipated_deflation,rearranged,delta_e_inside,e_b_inside,dissipated_inside\n",
    );
    for (k, b) in p.bins.iter().enumerate() {
        let _ = writeln!(
            s,
            "{:?},{:?},{},{:?},{:?},{:?},{:?},{:?},{},{:?},{:?},{:?}",
            b.r_lo,
            b.r_hi,
            b.disks,
            b.e_b,
            b.delta_e,
            b.abs_delta_e,
            b.dissipated[0],
            b.dissipated[1],
            b.rearranged,
            de[k],
            eb[k],
            dd[k]
        );
    }
    s
}

fn fmt_frac(x: f64) -> String {
    if x.is_nan() {
        "–".into()
    } else {
        format!("{x:.2}")
    }
}

fn fmt_r(r: Option<f64>) -> String {
    r.map_or("–".into(), |r| format!("{r:.0}"))
}

/// The markdown table: per cycle, ΔE, the fraction of it (and of the stored energy)
/// inside the given radii, and the radii that hold half and 90 % of it.
fn table(cycles: &[Cycle], radii: &[f64]) -> String {
    let mut s = String::new();
    let rs: Vec<String> = radii.iter().map(|r| format!("r < {r}")).collect();
    let _ = writeln!(
        s,
        "| run | N | P_b | ε | ΔE % | 1 − (P_f/P_b)^5/3 | ΔE | K | freed area (disks) | ΔE / Σ\\|ΔE_i\\| | ΔE inside {} | \\|ΔE_i\\| inside | E_b inside | r holding 50 % / 90 % of ΔE | same of E_b | rearranged inside {} | dissipated inside {} |",
        rs.join(", "),
        rs[rs.len() / 2],
        rs[rs.len() / 2],
    );
    let _ = writeln!(s, "|{}", "---|".repeat(17));
    let f = |b: &LossBin| b.delta_e;
    let g = |b: &LossBin| b.e_b;
    let a = |b: &LossBin| b.abs_delta_e;
    let mid = radii[radii.len() / 2];
    for c in cycles {
        let p = &c.profile;
        let inside = |h: &dyn Fn(&LossBin) -> f64| -> String {
            radii
                .iter()
                .map(|&r| fmt_frac(p.inside_radius(h, r)))
                .collect::<Vec<_>>()
                .join(" ")
        };
        let _ = writeln!(
            s,
            "| {} | {} | {:.2} | {:.0} % | {:.2} | {:.2} | {:.3} | {} | {} | {} | {} | {} | {} | {} / {} | {} / {} | {} | {} |",
            c.label,
            c.n,
            c.pressure,
            100.0 * c.eps,
            c.delta_e_percent,
            c.uniform_percent,
            c.delta_e,
            c.freed.map_or("–".into(), |f| format!("{:.0}", f.0)),
            c.freed.map_or("–".into(), |f| format!("{:.3}", f.1)),
            fmt_frac(p.total(f) / p.total(a)),
            inside(&f),
            inside(&a),
            inside(&g),
            fmt_r(p.radius_holding(f, 0.5)),
            fmt_r(p.radius_holding(f, 0.9)),
            fmt_r(p.radius_holding(g, 0.5)),
            fmt_r(p.radius_holding(g, 0.9)),
            fmt_frac(p.inside_radius(|b| b.rearranged as f64, mid)),
            fmt_frac(p.inside_radius(|b| b.dissipated[0] + b.dissipated[1], mid)),
        );
    }
    s
}

/// Run it.
pub fn run(args: &LossArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.bins >= 2, "give at least 2 bins (--bins)");
    anyhow::ensure!(
        !args.radii.is_empty() && args.radii.iter().all(|r| *r > 0.0),
        "--radii needs positive radii"
    );
    let mut cycles = Vec::new();
    for dir in &expand(&args.runs)? {
        cycles.extend(
            run_dir(dir, args.bins, args.bulk_modulus.then_some(args.strain))?
                .into_iter()
                .filter(|c| args.inflations.is_empty() || args.inflations.contains(&c.eps)),
        );
    }
    anyhow::ensure!(
        !cycles.is_empty(),
        "none of the runs has an inflation among --inflations {:?}",
        args.inflations
    );
    let out = crate::root().join("target/paper");
    let csv_dir = out.join("loss-profile");
    std::fs::create_dir_all(&csv_dir)?;
    for c in &cycles {
        let name = format!(
            "{}-{}.csv",
            c.label.replace(['/', '\\'], "_"),
            stage_tag(c.eps)
        );
        amorph_cycle::io::write_atomic(&csv_dir.join(name), csv(c).as_bytes())?;
    }
    let md = format!(
        "# Where each cycle lost its energy (`cargo xtask loss-profile`)\n\nΔE = E_b − E_f split into the disks' shares, binned at their prepared radius ({} bins from r_in to r_out). The column 1 − (P_f/P_b)^5/3 is the ΔE % of a uniform decompression (Hertz contacts at fixed geometry). \"Inside r < R\": the fraction of the total inside R (a loss that spans the packing follows E_b's column; one set at the central disk stays inside a fixed radius). ΔE / Σ|ΔE_i| near 1: the disks lost energy nearly everywhere; much below 1: ΔE is a small difference of gains and losses, and the fractions of it inside r can leave [0, 1]. |ΔE_i| says where the energy changed either way. K and the freed area (with `--bulk-modulus`): the packing's bulk modulus −A dP/dA and δA = A (P_b − P_f)/K, the area by which the prepared packing would have to grow to lose the cycle's pressure drop, in mean disk areas. Rearranged: moved by more than {REARRANGED_RADII} R1 over the cycle. Dissipated: energy the dampers removed over both legs (damped dynamics only).\n\n{}",
        args.bins,
        table(&cycles, &args.radii)
    );
    amorph_cycle::io::write_atomic(&out.join("loss-profile.md"), md.as_bytes())?;
    println!("{md}");
    // one row of panels per ε: ΔE inside r against r, and against r/r_out
    let mut eps: Vec<f64> = cycles.iter().map(|c| c.eps).collect();
    eps.sort_by(f64::total_cmp);
    eps.dedup();
    let mut panels = Vec::new();
    for &e in &eps {
        let mut abs = Panel {
            title: format!("ε = {:.0} %: ΔE inside r", 100.0 * e),
            x_label: "r".into(),
            y_label: "fraction of ΔE inside r".into(),
            ..Panel::default()
        };
        let mut rel = Panel {
            title: format!("ε = {:.0} %: against r / r_out", 100.0 * e),
            x_label: "r / r_out".into(),
            y_label: "fraction inside".into(),
            ..Panel::default()
        };
        for c in cycles.iter().filter(|c| c.eps == e) {
            let q = c.profile.inside(|b| b.delta_e);
            let r: Vec<f64> = c.profile.bins.iter().map(|b| b.r_hi).collect();
            let tail: Vec<&str> = c.label.rsplit('/').take(2).collect();
            let name = format!(
                "N = {}, P = {:.2}, {}",
                c.n,
                c.pressure,
                tail.iter().rev().copied().collect::<Vec<_>>().join(" ")
            );
            abs.points
                .push(Series::new(name.clone(), r.clone(), q.clone()));
            rel.points.push(Series::new(
                name,
                r.iter().map(|x| x / c.r_out).collect(),
                q,
            ));
        }
        if let Some(c) = cycles.iter().find(|c| c.eps == e) {
            let r: Vec<f64> = c.profile.bins.iter().map(|b| b.r_hi / c.r_out).collect();
            rel.lines.push(Series::new(
                "E_b inside r (a uniform drop)",
                r,
                c.profile.inside(|b| b.e_b),
            ));
        }
        panels.push(abs);
        panels.push(rel);
    }
    plot_panels(&out.join("loss-profile"), &panels, 2).map_err(|e| anyhow::anyhow!("{}", e.0))?;
    println!(
        "wrote {} and its .png/.svg, and {} CSVs under {}",
        out.join("loss-profile.md").display(),
        cycles.len(),
        csv_dir.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use amorph_cycle::{CycleParams, run_cycle};
    use amorph_packing::{DemParams, DemRelax, Dynamics, PackParams};

    /// A damped cycle's profile adds up to its results.json: the disks, E_b, ΔE and both
    /// legs' dissipated energy; a run whose files are not its own is refused.
    #[test]
    fn a_damped_cycles_profile_adds_up_to_its_results() {
        let tmp = std::env::temp_dir().join(format!("amorph-loss-profile-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&tmp);
        let params = CycleParams {
            pack: PackParams {
                n: 200,
                seed: 2,
                target: amorph_packing::Target::Pressure {
                    p: 30.0,
                    rel_tol: 0.02,
                },
                ..Default::default()
            },
            inflations: vec![0.15],
            dynamics: Dynamics::Dem(DemRelax {
                params: DemParams {
                    dt: 5e-4,
                    gamma_n: 300.0,
                    gamma_viscous: 2.0,
                    limit_damping: false,
                },
                ..DemRelax::default()
            }),
            ..CycleParams::default()
        };
        let mut quiet = |_: &amorph_cycle::CycleEvent| std::ops::ControlFlow::Continue(());
        let dir = tmp.join("run");
        let res = run_cycle(&params, &dir, false, &mut quiet).unwrap();
        let row = &res.rows[0];
        let c = run_dir(&dir, 12, None).unwrap();
        // the parent stands for its finished runs; a directory without any is refused
        assert_eq!(
            expand(std::slice::from_ref(&tmp)).unwrap(),
            vec![dir.clone()]
        );
        let err = expand(&[dir.join("configs")]).unwrap_err().to_string();
        assert!(err.contains("not a finished run"), "{err}");
        assert_eq!(c.len(), 1);
        let p = &c[0].profile;
        assert_eq!(p.bins.len(), 12);
        assert_eq!(p.bins.iter().map(|b| b.disks).sum::<usize>(), 200);
        let close = |a: f64, b: f64, what: &str| {
            assert!(
                (a - b).abs() <= 1e-9 * b.abs().max(1e-12),
                "{what}: {a} against {b}"
            )
        };
        close(p.total(|b| b.e_b), row.e_b, "E_b");
        close(p.total(|b| b.delta_e), row.delta_e, "ΔE");
        for leg in 0..2 {
            close(
                p.total(|b| b.dissipated[leg]),
                row.dissipated_normal[leg] + row.dissipated_viscous[leg],
                "dissipated",
            );
        }
        let cfg = |s: &str| {
            amorph_cycle::io::read_config(&dir.join(format!("configs/{s}.cbor")))
                .unwrap()
                .config
        };
        let moved =
            amorph_cycle::rearranged_fraction(&cfg("prepared"), &cfg("eps-0.1500-final")) * 200.0;
        close(
            p.total(|b| b.rearranged as f64),
            moved.round(),
            "rearranged",
        );
        assert!(csv(&c[0]).lines().count() == 13);
        // the same files read with another contact law do not give the run's energies
        let mut other: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("results.json")).unwrap()).unwrap();
        other["rows"][0]["e_b"] = serde_json::json!(row.e_b * 1.01);
        std::fs::write(dir.join("results.json"), other.to_string()).unwrap();
        let err = run_dir(&dir, 12, None).err().unwrap().to_string();
        assert!(err.contains("not this run's"), "{err}");
        std::fs::remove_dir_all(&tmp).unwrap();
    }
}
