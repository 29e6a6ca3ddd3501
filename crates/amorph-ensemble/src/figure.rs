//! The summary's figure: each quantity of [`QUANTITIES`] against the parameter the study
//! sweeps, mean ± standard error per group (`summary.svg`, `summary.png`).
//!
//! The abscissa is the group parameter with the most distinct values (pressure, inflation,
//! N, r_in, then cycles; ties in that order). Pressure is drawn as log10 P when it spans
//! more than a decade, as in the paper's P_c figure. The groups that differ in anything
//! else (the dynamics, or a second swept parameter) are separate series, labelled by what
//! sets them apart.

use std::path::Path;

use amorph_plot::{Panel, Series, plot_panels};

use crate::EnsembleError;
use crate::gather::{Group, QUANTITIES, Summary};

/// Axis labels of [`QUANTITIES`], in order.
const LABELS: [&str; 6] = ["ΔE %", "ΔP %", "κe", "κo", "χ²/dof", "(ΔE/A)/(κo² I)"];

/// The parameters a group is set by, as (name for labels, value).
fn params(g: &Group) -> [(&'static str, f64); 5] {
    [
        ("P", g.pressure),
        ("ε", g.inflation),
        ("N", g.n as f64),
        ("r_in", g.r_in),
        ("cycles", g.cycles as f64),
    ]
}

fn distinct(xs: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut v: Vec<f64> = xs.collect();
    v.sort_by(f64::total_cmp);
    v.dedup();
    v
}

/// The figure's panels: one per quantity, one series per set of groups that share every
/// parameter but the abscissa (none for a summary without groups).
pub fn summary_panels(s: &Summary) -> Vec<Panel> {
    let gs = &s.groups;
    if gs.is_empty() {
        return Vec::new();
    }
    // the abscissa: the parameter with the most distinct values
    let counts: Vec<usize> = (0..5)
        .map(|k| distinct(gs.iter().map(|g| params(g)[k].1)).len())
        .collect();
    let axis = (0..5).fold(0, |best, k| if counts[k] > counts[best] { k } else { best });
    let xs = distinct(gs.iter().map(|g| params(g)[axis].1));
    let log_p = axis == 0
        && xs.first().is_some_and(|&lo| lo > 0.0)
        && xs
            .last()
            .zip(xs.first())
            .is_some_and(|(hi, lo)| hi / lo > 10.0);
    let x_of = |g: &Group| {
        let x = params(g)[axis].1;
        if log_p { x.log10() } else { x }
    };
    let x_label = if log_p {
        "log10 P".to_string()
    } else {
        params(&gs[0])[axis].0.to_string()
    };
    // the series: groups alike in every other parameter and the dynamics, in plan order
    let key = |g: &Group| {
        let mut k: Vec<String> = (0..5)
            .filter(|&j| j != axis && counts[j] > 1)
            .map(|j| {
                let (name, v) = params(g)[j];
                format!("{name} = {v}")
            })
            .collect();
        if gs.iter().any(|h| h.dynamics != gs[0].dynamics) {
            k.push(g.dynamics.clone());
        }
        k.join(", ")
    };
    let mut series: Vec<(String, Vec<&Group>)> = Vec::new();
    for g in gs {
        let k = key(g);
        match series.iter_mut().find(|(name, _)| *name == k) {
            Some((_, members)) => members.push(g),
            None => series.push((k, vec![g])),
        }
    }
    (0..QUANTITIES.len())
        .map(|q| Panel {
            title: format!("{}: {}", s.name, LABELS[q]),
            x_label: x_label.clone(),
            y_label: LABELS[q].to_string(),
            points: series
                .iter()
                .map(|(label, members)| {
                    let stat = |g: &&Group| g.stat(q);
                    Series::with_err(
                        label.clone(),
                        members.iter().map(|g| x_of(g)).collect(),
                        members
                            .iter()
                            .map(|g| stat(g).mean.unwrap_or(f64::NAN))
                            .collect(),
                        members.iter().map(|g| stat(g).se.unwrap_or(0.0)).collect(),
                    )
                })
                .collect(),
            lines: Vec::new(),
        })
        .collect()
}

/// Write `summary.svg` and `summary.png` into `dir`: drawn under temporary names, then
/// renamed, so a reader never sees half a figure.
pub fn write_figure(dir: &Path, s: &Summary) -> Result<(), EnsembleError> {
    let panels = summary_panels(s);
    if panels.is_empty() {
        return Ok(());
    }
    let tmp = dir.join(".summary-figure.tmp");
    plot_panels(&tmp, &panels, 3)
        .map_err(|e| EnsembleError::Io(format!("cannot draw the summary figure: {e}")))?;
    for ext in ["svg", "png"] {
        let (from, to) = (
            dir.join(format!(".summary-figure.tmp.{ext}")),
            dir.join(format!("summary.{ext}")),
        );
        std::fs::rename(&from, &to).map_err(|e| {
            EnsembleError::Io(format!(
                "cannot move {} to {}: {e}",
                from.display(),
                to.display()
            ))
        })?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn group(pressure: f64, inflation: f64, de: f64) -> Group {
        Group {
            n: 1000,
            r_in: 0.65,
            pressure,
            inflation,
            dynamics: "fire".into(),
            cycles: 1,
            members: 2,
            members_planned: 2,
            seeds: vec![1, 2],
            delta_e_percent_mean: Some(de),
            delta_e_percent_se: Some(0.1 * de),
            delta_e_percent_n: 2,
            delta_p_percent_mean: None,
            delta_p_percent_se: None,
            delta_p_percent_n: 0,
            kappa_e_mean: Some(0.1),
            kappa_e_se: None,
            kappa_e_n: 1,
            kappa_o_mean: Some(0.05),
            kappa_o_se: Some(0.01),
            kappa_o_n: 2,
            chi2_dof_mean: Some(3.0),
            chi2_dof_se: Some(0.5),
            chi2_dof_n: 2,
            dissipation_ratio_mean: Some(1.0),
            dissipation_ratio_se: Some(0.2),
            dissipation_ratio_n: 2,
        }
    }

    fn summary(groups: Vec<Group>) -> Summary {
        Summary {
            format: "amorph-ensemble-summary".into(),
            version: 1,
            name: "t".into(),
            partial: false,
            members_planned: 2 * groups.len(),
            members_done: 2 * groups.len(),
            missing: Vec::new(),
            failed: Vec::new(),
            groups,
        }
    }

    /// A P sweep over three decades at two ε: the abscissa is log10 P, one series per ε,
    /// each point the group's mean with its standard error; nulls become gaps (NaN) and
    /// missing errors zero-length bars.
    #[test]
    fn a_pressure_sweep_is_drawn_against_log_p_one_series_per_inflation() {
        let mut gs = Vec::new();
        for (k, p) in [0.1, 1.0, 10.0, 30.0].into_iter().enumerate() {
            gs.push(group(p, 0.05, 1.0 + k as f64));
            gs.push(group(p, 0.25, 10.0 + k as f64));
        }
        let panels = summary_panels(&summary(gs));
        assert_eq!(panels.len(), QUANTITIES.len());
        let de = &panels[0];
        assert_eq!(de.x_label, "log10 P");
        assert_eq!(de.points.len(), 2);
        assert_eq!(de.points[0].label, "ε = 0.05");
        assert_eq!(de.points[1].label, "ε = 0.25");
        let x = &de.points[1].x;
        assert!((x[0] + 1.0).abs() < 1e-15 && x[1] == 0.0 && (x[2] - 1.0).abs() < 1e-15);
        assert_eq!(de.points[1].y, vec![10.0, 11.0, 12.0, 13.0]);
        assert_eq!(de.points[1].err.as_ref().unwrap()[3], 1.3);
        assert!(panels[1].points[0].y.iter().all(|y| y.is_nan()));
        assert_eq!(panels[2].points[0].err.as_ref().unwrap(), &vec![0.0; 4]);
    }

    /// An inflation sweep at one pressure is drawn against ε on a linear axis, one series
    /// per dynamics when the study compares dynamics; the files appear under their names.
    #[test]
    fn an_inflation_sweep_by_dynamics_is_drawn_against_epsilon_and_written() {
        let mut gs = Vec::new();
        for dyn_name in ["fire", "visc"] {
            for eps in [0.05, 0.15, 0.25] {
                let mut g = group(0.41, eps, eps * 100.0);
                g.dynamics = dyn_name.into();
                gs.push(g);
            }
        }
        let s = summary(gs);
        let panels = summary_panels(&s);
        assert_eq!(panels[0].x_label, "ε");
        assert_eq!(panels[0].points.len(), 2);
        assert_eq!(panels[0].points[1].label, "visc");
        assert_eq!(panels[0].points[0].x, vec![0.05, 0.15, 0.25]);
        let dir = std::env::temp_dir().join(format!("amorph-figure-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        write_figure(&dir, &s).unwrap();
        let svg = std::fs::read_to_string(dir.join("summary.svg")).unwrap();
        assert!(svg.contains("κo"), "the panel titles are in the SVG");
        assert!(std::fs::metadata(dir.join("summary.png")).unwrap().len() > 1000);
        assert!(!dir.join(".summary-figure.tmp.svg").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
