//! The analysis of one cycle (physics.md §4, §6–§8): from the three relaxed states to the
//! fields, their profiles, the fits of both legs, μ, I and the results row. No I/O: the run
//! ([`crate::run_cycle`]) writes what this returns.

use amorph_contact::{Config, Observables};
use amorph_continuum::{
    Chirality, FitOptions, FitResult, Geometry, Profile, Solution, ThetaBc, elastic_d_r, fit,
};
use amorph_dissipation::{CycleEnergies, DissipationIntegral, SampledProfiles};
use amorph_io::FitCurves;
use amorph_packing::RelaxReport;
use serde::{Deserialize, Serialize};

use crate::CycleError;
use crate::fields::{Fields, polar_profile, rattler_mask};

/// The fit of one leg.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LegFit {
    /// Geometry used (r_in, r_out, imposed d0).
    pub geometry: Geometry,
    /// The fit, or why it failed.
    pub fit: Option<FitResult>,
    /// Error message if the fit failed.
    pub error: Option<String>,
}

/// The first keys of every `results.json` row, in order: a stable interface for scripts
/// (tests hold every run's rows to it).
pub const STABLE_ROW_KEYS: [&str; 16] = [
    "inflation",
    "e_b",
    "p_b",
    "e_1",
    "p_1",
    "e_f",
    "p_f",
    "delta_e",
    "delta_e_percent",
    "kappa_e",
    "kappa_o",
    "chirality",
    "lambda",
    "mu",
    "dissipation_integral",
    "chi2_dof",
];

/// One inflation's results; the first keys ([`STABLE_ROW_KEYS`]) are a stable interface
/// for scripts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// ε.
    #[serde(deserialize_with = "f64_or_nan")]
    pub inflation: f64,
    /// Energy and virial pressure before inflation.
    #[serde(deserialize_with = "f64_or_nan")]
    pub e_b: f64,
    /// P_b.
    #[serde(deserialize_with = "f64_or_nan")]
    pub p_b: f64,
    /// Relaxed, inflated.
    #[serde(deserialize_with = "f64_or_nan")]
    pub e_1: f64,
    /// P_1.
    #[serde(deserialize_with = "f64_or_nan")]
    pub p_1: f64,
    /// Relaxed, deflated (final).
    #[serde(deserialize_with = "f64_or_nan")]
    pub e_f: f64,
    /// P_f.
    #[serde(deserialize_with = "f64_or_nan")]
    pub p_f: f64,
    /// ΔE = E_b − E_f.
    #[serde(deserialize_with = "f64_or_nan")]
    pub delta_e: f64,
    /// 100 ΔE / E_b.
    #[serde(deserialize_with = "f64_or_nan")]
    pub delta_e_percent: f64,
    /// Inflation-leg fit: κe.
    #[serde(deserialize_with = "f64_or_nan")]
    pub kappa_e: f64,
    /// κo.
    #[serde(deserialize_with = "f64_or_nan")]
    pub kappa_o: f64,
    /// Chirality of the inflation-leg fit, written ±1 (`1` when the fit failed).
    pub chirality: Chirality,
    /// λ̃.
    #[serde(deserialize_with = "f64_or_nan")]
    pub lambda: f64,
    /// Shear modulus from the central-disk force (physics.md §8); NaN if not obtainable.
    #[serde(deserialize_with = "f64_or_nan")]
    pub mu: f64,
    /// I from the measured profiles (physics.md §7), with μ and the fitted chirality.
    #[serde(deserialize_with = "f64_or_nan")]
    pub dissipation_integral: f64,
    /// χ²/dof of the inflation-leg fit.
    #[serde(deserialize_with = "f64_or_nan")]
    pub chi2_dof: f64,
    /// I from the fitted solutions of both legs.
    #[serde(deserialize_with = "f64_or_nan")]
    pub dissipation_integral_fit: f64,
    /// I/μ from the measured profiles (independent of the μ estimate).
    #[serde(deserialize_with = "f64_or_nan")]
    pub dissipation_integral_per_mu: f64,
    /// ΔE / A.
    #[serde(deserialize_with = "f64_or_nan")]
    pub delta_e_per_area: f64,
    /// κo² I (the prediction of ΔE/A).
    #[serde(deserialize_with = "f64_or_nan")]
    pub kappa_o2_i: f64,
    /// (ΔE/A) / (κo² I).
    #[serde(deserialize_with = "f64_or_nan")]
    pub ratio: f64,
    /// χ²/dof of the elastic (κ = 0) solution for the inflation leg.
    #[serde(deserialize_with = "f64_or_nan")]
    pub elastic_chi2_dof: f64,
    /// Tangential boundary conditions chosen by the inflation fit (`None` when it failed),
    /// written `"free"`, `"dirichlet"` or `""`.
    #[serde(with = "bc_or_empty")]
    pub bc_theta_in: Option<ThetaBc>,
    /// At the outer wall.
    #[serde(with = "bc_or_empty")]
    pub bc_theta_out: Option<ThetaBc>,
    /// Central-disk pressure before and after inflation.
    #[serde(deserialize_with = "f64_or_nan")]
    pub p_in_b: f64,
    /// P_in of the inflated state.
    #[serde(deserialize_with = "f64_or_nan")]
    pub p_in_1: f64,
    /// Wall pressures of the three states.
    #[serde(deserialize_with = "f64_or_nan")]
    pub p_wall_b: f64,
    /// P_wall of the inflated state.
    #[serde(deserialize_with = "f64_or_nan")]
    pub p_wall_1: f64,
    /// P_wall of the final state.
    #[serde(deserialize_with = "f64_or_nan")]
    pub p_wall_f: f64,
    /// Energy bookkeeping (work at the instantaneous changes, releases in relaxations).
    pub energies: CycleEnergies,
    /// Disks kept in the field statistics (non-rattlers in all three states).
    pub disks_used: usize,
    /// RMS of the residual field X_f − X_b over the kept disks.
    #[serde(deserialize_with = "f64_or_nan")]
    pub residual_rms: f64,
    /// 100 (P_b − P_f) / P_b.
    #[serde(deserialize_with = "f64_or_nan")]
    pub delta_p_percent: f64,
    /// FIRE steps of the inflation and deflation relaxations.
    pub fire_steps: [u64; 2],
    /// Damped-dynamics steps of the inflation and deflation relaxations (0 with FIRE).
    #[serde(default)]
    pub dem_steps: [u64; 2],
    /// L-BFGS force evaluations of the inflation and deflation relaxations (0 unless the
    /// cycle relaxes with `Dynamics::Lbfgs`; FIRE steps that finished a stalled L-BFGS
    /// are in `fire_steps`).
    #[serde(default)]
    pub lbfgs_evaluations: [u64; 2],
    /// Energy removed by the contact dashpots in the inflation and deflation relaxations
    /// (NaN, written `null`, where the engine did not tally it: a cycle LAMMPS ran).
    #[serde(default, deserialize_with = "pair_or_nan")]
    pub dissipated_normal: [f64; 2],
    /// Energy removed by viscous damping in the inflation and deflation relaxations (NaN
    /// where not tallied).
    #[serde(default, deserialize_with = "pair_or_nan")]
    pub dissipated_viscous: [f64; 2],
    /// Kinetic energy when the damped dynamics stopped (or handed off), per leg.
    #[serde(default)]
    pub kinetic_at_stop: [f64; 2],
    /// The inflation-leg fit in full.
    pub inflation_fit: LegFit,
    /// The deflation-leg fit in full (d0 = −ε r_in on the same annulus).
    pub deflation_fit: LegFit,
}

/// Reads an `f64` that serde_json wrote as `null` because it was NaN (JSON has no NaN;
/// `mu`, the fit results and what depends on them are NaN by design when not obtainable),
/// so that a results.json reads back into [`CycleResults`].
fn f64_or_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// A pair of `f64` of which either may have been written `null` (NaN: a quantity the
/// engine did not measure, e.g. the dissipation by channel of a cycle LAMMPS ran).
fn pair_or_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[f64; 2], D::Error> {
    let [a, b] = <[Option<f64>; 2]>::deserialize(d)?;
    Ok([a.unwrap_or(f64::NAN), b.unwrap_or(f64::NAN)])
}

/// `Option<ThetaBc>` as results.json has always written it: the name, or `""` for none.
mod bc_or_empty {
    use amorph_continuum::ThetaBc;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(bc: &Option<ThetaBc>, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(bc.map_or("", ThetaBc::name))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<ThetaBc>, D::Error> {
        let s = std::borrow::Cow::<str>::deserialize(d)?;
        if s.is_empty() {
            return Ok(None);
        }
        s.parse().map(Some).map_err(serde::de::Error::custom)
    }
}

/// One relaxed state of the cycle: the configuration, its observables and per-disk contact
/// counts (as [`amorph_contact::observe`] returns them).
#[derive(Clone, Copy, Debug)]
pub struct RelaxedState<'a> {
    /// The configuration.
    pub config: &'a Config,
    /// Its observables.
    pub observables: &'a Observables,
    /// Contacts per mobile disk.
    pub counts: &'a [u32],
}

/// How one leg (inflation or deflation) was relaxed.
#[derive(Clone, Copy, Debug)]
pub struct LegRelaxation<'a> {
    /// The relaxation reports of the leg's sub-steps.
    pub reports: &'a [RelaxReport],
    /// Work of the leg's radius changes, Σ (energy just after a change − just before).
    pub work: f64,
}

/// What the analysis of one cycle gives: the results row and the data files' contents.
#[derive(Clone, Debug)]
pub struct CycleAnalysis {
    /// The row of `results.json`.
    pub row: Row,
    /// The inflation leg's profile (d1 at the prepared positions).
    pub inflation_profile: Profile,
    /// The deflation leg's profile (d2 at the inflated positions).
    pub deflation_profile: Profile,
    /// The fitted and elastic curves of both legs on 201 radii.
    pub fit_curves: FitCurves,
}

impl CycleAnalysis {
    /// Write the profiles of both legs and the fit curves under `dir/profiles/` as
    /// `TAG-inflation.csv`, `TAG-deflation.csv` and `TAG-fit.csv` (the run directory's
    /// layout, shared by `amorph cycle` and `amorph analyze`).
    pub fn write_profiles(&self, dir: &std::path::Path, tag: &str) -> Result<(), CycleError> {
        let profiles = dir.join("profiles");
        crate::io::write_profile_csv(
            &profiles.join(format!("{tag}-inflation.csv")),
            &self.inflation_profile,
        )?;
        crate::io::write_profile_csv(
            &profiles.join(format!("{tag}-deflation.csv")),
            &self.deflation_profile,
        )?;
        crate::io::write_fit_curves_csv(
            &profiles.join(format!("{tag}-fit.csv")),
            &self.fit_curves,
        )?;
        Ok(())
    }
}

/// Analyse one cycle of inflation `eps`: the prepared (X_b), inflated (X_1) and final
/// (X_f) relaxed states, the two legs' relaxations, profiles in bins of `bin_width`, fits
/// with `fit_options`. Fit failures are recorded in the row ([`LegFit::error`]) with NaN
/// in what depends on them; only an inconsistent energy bookkeeping is an error.
pub fn analyse_cycle(
    eps: f64,
    [b, one, f]: [RelaxedState<'_>; 3],
    [inflation, deflation]: [LegRelaxation<'_>; 2],
    bin_width: f64,
    fit_options: &FitOptions,
) -> Result<CycleAnalysis, CycleError> {
    let (x_b, x_1, x_f) = (b.config, one.config, f.config);
    let (obs_b, obs_1, obs_f) = (b.observables, one.observables, f.observables);
    let (rep1, rep2) = (inflation.reports, deflation.reports);
    let annulus = x_b.annulus()?;
    let (r_in, r_out, area) = (annulus.r_in(), annulus.r_out(), annulus.area());
    // with K > 1 sub-steps, "E_b⁺" and "E_1⁺" are effective: E + the summed jumps
    let energies = CycleEnergies::new(
        obs_b.energy,
        obs_b.energy + inflation.work,
        obs_1.energy,
        obs_1.energy + deflation.work,
        obs_f.energy,
    )
    .map_err(|e| CycleError::BadParameter(format!("energy bookkeeping: {e}")))?;

    // fields and profiles
    let fields = Fields::new(&x_b.pos, &x_1.pos, &x_f.pos);
    let mask = rattler_mask(&[b.counts, one.counts, f.counts]);
    let n_bins = (((r_out - r_in) / bin_width).floor() as usize).max(1);
    let prof1 = polar_profile(&x_b.pos, &fields.d1, &mask, r_in, r_out, n_bins);
    let prof2 = polar_profile(&x_1.pos, &fields.d2, &mask, r_in, r_out, n_bins);
    let d0 = eps * r_in;
    let geom1 = Geometry::new(annulus, d0);
    let geom2 = Geometry::new(annulus, -d0);
    let fit1 = fit_leg(&prof1, geom1, fit_options);
    let fit2 = fit_leg(&prof2, geom2, fit_options);

    // μ from the central-disk force: ΔP_in = −μ σ̂_rr(r_in)
    let p_in_b = obs_b.p_in;
    // the inflated state's central-disk force per unit length of the *original* r_in
    let p_in_1 = obs_1.p_in * obs_1.r_in / r_in;
    let sol1 = fit1
        .fit
        .as_ref()
        .and_then(|f| Solution::new(&f.params(), &geom1, f.bc()).ok());
    let sol2 = fit2
        .fit
        .as_ref()
        .and_then(|f| Solution::new(&f.params(), &geom2, f.bc()).ok());
    let mu = sol1
        .as_ref()
        .map(|s| {
            let srr = s.eval(r_in).sigma_rr;
            (p_in_1 - p_in_b) / (-srr)
        })
        .filter(|m| m.is_finite() && *m > 0.0)
        .unwrap_or(f64::NAN);
    let (kappa_e, kappa_o, lambda, chi2_dof, elastic_chi2_dof) = match &fit1.fit {
        Some(f) => (
            f.kappa_e,
            f.kappa_o,
            f.lambda,
            f.chi2_dof,
            f.elastic_chi2_dof,
        ),
        None => (f64::NAN, f64::NAN, f64::NAN, f64::NAN, f64::NAN),
    };
    let chirality = fit1
        .fit
        .as_ref()
        .map_or(Chirality::Positive, |f| f.chirality);
    // For I both legs are projected on the polar frame of the same positions (X_b), so
    // that an exactly reversible cycle (d2 = −d1 disk by disk) gives I = 0 exactly; the
    // fitted profiles above use each leg's own reference positions (physics.md §4).
    let prof2_b = polar_profile(&x_b.pos, &fields.d2, &mask, r_in, r_out, n_bins);
    let used: Vec<usize> = (0..n_bins).filter(|&b| prof1.count[b] > 0).collect();
    let pick = |v: &[f64]| used.iter().map(|&b| v[b]).collect::<Vec<f64>>();
    let (rr, a, b, c, d) = (
        pick(&prof1.r),
        pick(&prof1.d_r),
        pick(&prof1.d_theta),
        pick(&prof2_b.d_r),
        pick(&prof2_b.d_theta),
    );
    let sampled = SampledProfiles {
        r: &rr,
        d1_r: &a,
        d1_theta: &b,
        d2_r: &c,
        d2_theta: &d,
    };
    let i_per_mu = DissipationIntegral::new(annulus, 1.0, chirality)
        .and_then(|di| di.sampled(&sampled))
        .unwrap_or(f64::NAN);
    let i_meas = i_per_mu * mu;
    let i_fit = match (&sol1, &sol2) {
        (Some(s1), Some(s2)) if mu.is_finite() => DissipationIntegral::new(annulus, mu, chirality)
            .and_then(|di| di.continuous(|r| s1.displacement(r), |r| s2.displacement(r)))
            .unwrap_or(f64::NAN),
        _ => f64::NAN,
    };
    let kappa_o2_i = kappa_o * kappa_o * i_meas;
    let delta_e = energies.delta_e();
    let residual = fields.residual();
    let kept: Vec<usize> = (0..mask.len()).filter(|&i| mask[i]).collect();
    let residual_rms = if kept.is_empty() {
        0.0
    } else {
        (kept
            .iter()
            .map(|&i| residual[i].length_squared())
            .sum::<f64>()
            / kept.len() as f64)
            .sqrt()
    };
    let fit_curves = fit_curves(&geom1, sol1.as_ref(), sol2.as_ref());
    let (bc_theta_in, bc_theta_out) = match &fit1.fit {
        Some(f) => (Some(f.bc_theta_in), Some(f.bc_theta_out)),
        None => (None, None),
    };
    let row = Row {
        inflation: eps,
        e_b: obs_b.energy,
        p_b: obs_b.pressure,
        e_1: obs_1.energy,
        p_1: obs_1.pressure,
        e_f: obs_f.energy,
        p_f: obs_f.pressure,
        delta_e,
        delta_e_percent: energies.delta_e_percent(),
        kappa_e,
        kappa_o,
        chirality,
        lambda,
        mu,
        dissipation_integral: i_meas,
        chi2_dof,
        dissipation_integral_fit: i_fit,
        dissipation_integral_per_mu: i_per_mu,
        delta_e_per_area: delta_e / area,
        kappa_o2_i,
        ratio: (delta_e / area) / kappa_o2_i,
        elastic_chi2_dof,
        bc_theta_in,
        bc_theta_out,
        p_in_b,
        p_in_1: obs_1.p_in,
        p_wall_b: obs_b.p_wall,
        p_wall_1: obs_1.p_wall,
        p_wall_f: obs_f.p_wall,
        energies,
        disks_used: kept.len(),
        residual_rms,
        delta_p_percent: 100.0 * (obs_b.pressure - obs_f.pressure) / obs_b.pressure,
        fire_steps: [fire_steps(rep1), fire_steps(rep2)],
        dem_steps: [dem_sum(rep1, |d| d.steps), dem_sum(rep2, |d| d.steps)],
        lbfgs_evaluations: [lbfgs_evaluations(rep1), lbfgs_evaluations(rep2)],
        dissipated_normal: [
            dem_sum(rep1, |d| d.dissipated_normal),
            dem_sum(rep2, |d| d.dissipated_normal),
        ],
        dissipated_viscous: [
            dem_sum(rep1, |d| d.dissipated_viscous),
            dem_sum(rep2, |d| d.dissipated_viscous),
        ],
        kinetic_at_stop: [
            dem_sum(rep1, |d| d.kinetic_energy),
            dem_sum(rep2, |d| d.kinetic_energy),
        ],
        inflation_fit: fit1,
        deflation_fit: fit2,
    };
    Ok(CycleAnalysis {
        row,
        inflation_profile: prof1,
        deflation_profile: prof2,
        fit_curves,
    })
}

fn fit_leg(profile: &Profile, geometry: Geometry, opts: &FitOptions) -> LegFit {
    match fit(profile, &geometry, opts) {
        Ok(f) => LegFit {
            geometry,
            fit: Some(f),
            error: None,
        },
        Err(e) => LegFit {
            geometry,
            fit: None,
            error: Some(e.to_string()),
        },
    }
}

fn fire_steps(reps: &[RelaxReport]) -> u64 {
    reps.iter()
        .map(|r| r.fire.as_ref().map_or(0, |f| f.steps))
        .sum()
}

fn lbfgs_evaluations(reps: &[RelaxReport]) -> u64 {
    reps.iter()
        .map(|r| r.lbfgs.as_ref().map_or(0, |l| l.evaluations))
        .sum()
}

/// Σ over a stage's damped relaxations of one report quantity (zero with FIRE).
fn dem_sum<T: std::iter::Sum<T> + Default>(
    reps: &[RelaxReport],
    q: impl Fn(&amorph_dynamics::DemReport) -> T,
) -> T {
    reps.iter().filter_map(|r| r.dem.as_ref()).map(q).sum()
}

/// Both legs' fitted curves (NaN where a fit failed) and the elastic d_r on 201 radii.
fn fit_curves(geom: &Geometry, s1: Option<&Solution>, s2: Option<&Solution>) -> FitCurves {
    let mut c = FitCurves::default();
    let n = 200;
    for k in 0..=n {
        let r = geom.r_in + (geom.r_out - geom.r_in) * k as f64 / n as f64;
        let (a, b) = s1.map_or((f64::NAN, f64::NAN), |s| s.displacement(r));
        let (d, e) = s2.map_or((f64::NAN, f64::NAN), |s| s.displacement(r));
        c.r.push(r);
        c.d1_r.push(a);
        c.d1_theta.push(b);
        c.d2_r.push(d);
        c.d2_theta.push(e);
        c.d_r_elastic.push(elastic_d_r(geom, r));
    }
    c
}
