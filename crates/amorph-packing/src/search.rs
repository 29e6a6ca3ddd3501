//! Random placement and the search for a target pressure.

use amorph_contact::{Config, ContactParams, ForceField, Observables, observe};
use amorph_fire::FireParams;
use glam::DVec2;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::PackingError;
use crate::dynamics::{Dynamics, relax_dynamics};
use crate::relax::{Progress, RelaxReport, relax_field};

/// What the packing is relaxed to.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Target {
    /// A fixed wall radius.
    ROut(f64),
    /// A fixed packing fraction Φ (mobile disks over the annulus).
    Phi(f64),
    /// A virial pressure P, reached to |P − p| ≤ rel_tol·p by adjusting r_out.
    Pressure {
        /// Target virial pressure.
        p: f64,
        /// Relative tolerance (physics.md §3: 1 % by default).
        rel_tol: f64,
    },
}

/// Parameters of a packing.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PackParams {
    /// Number of mobile disks.
    pub n: usize,
    /// Seed of the random placement.
    pub seed: u64,
    /// Central disk radius (default R2 = 0.65).
    pub r_in: f64,
    /// Small and large radii (default 0.45, 0.65).
    pub radii: (f64, f64),
    /// Target state (default P = 0.41 within 1 %).
    pub target: Target,
    /// Packing fraction of the first placement when the target is a pressure
    /// (default 0.86, above jamming, so the first relaxation has P > 0).
    pub phi_start: f64,
    /// Most relaxations the pressure search may do (default 60).
    pub max_search_iters: usize,
    /// Contact-law parameters.
    pub contact: ContactParams,
    /// Minimiser parameters (f_tol = 1e-6 by default; also the tolerance of damped
    /// dynamics).
    pub fire: FireParams,
    /// How the random placement is relaxed (default FIRE). Damped dynamics is the
    /// paper's route at a fixed r_out; the pressure search always uses FIRE.
    pub dynamics: Dynamics,
}

impl Default for PackParams {
    fn default() -> Self {
        PackParams {
            n: 2000,
            seed: 1,
            r_in: 0.65,
            radii: (0.45, 0.65),
            target: Target::Pressure {
                p: 0.41,
                rel_tol: 0.01,
            },
            phi_start: 0.86,
            max_search_iters: 60,
            contact: ContactParams::default(),
            fire: FireParams::default(),
            dynamics: Dynamics::Fire,
        }
    }
}

/// One relaxation of the pressure search.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PressureStep {
    /// Wall radius.
    pub r_out: f64,
    /// Packing fraction.
    pub phi: f64,
    /// Virial pressure after relaxation.
    pub pressure: f64,
    /// FIRE steps of this relaxation.
    pub fire_steps: u64,
}

/// A relaxed packing and how it was made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Packing {
    /// The relaxed configuration.
    pub config: Config,
    /// Its observables.
    pub observables: Observables,
    /// Every relaxation performed, in order (initial, then search steps).
    pub relaxations: Vec<RelaxReport>,
    /// The pressure search's steps (empty unless the target is a pressure).
    pub search: Vec<PressureStep>,
}

/// Wall radius at which N disks of total area `disk_area` have packing fraction `phi`.
pub fn r_out_for_phi(disk_area: f64, r_in: f64, phi: f64) -> f64 {
    (disk_area / (std::f64::consts::PI * phi) + r_in * r_in).sqrt()
}

/// Seeded uniform random placement (physics.md §3.1): centres uniform in area, within
/// r_out − R_i of the origin and outside r_in + R_i; half small, half large disks
/// (one more small for odd N); disks then ordered along a Morton curve.
pub fn random_placement(
    n: usize,
    radii: (f64, f64),
    r_in: f64,
    r_out: f64,
    seed: u64,
) -> Result<Config, PackingError> {
    let (r1, r2) = radii;
    if !(r1 > 0.0 && r2 > 0.0) {
        return Err(PackingError::BadParameter(format!(
            "radii must be positive, got {r1}, {r2}"
        )));
    }
    if !(r_in > 0.0 && r_out > r_in + 2.0 * r1.max(r2)) {
        return Err(PackingError::BadParameter(format!(
            "the annulus r_in = {r_in}, r_out = {r_out} has no room for a disk of radius {}",
            r1.max(r2)
        )));
    }
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let n_small = n.div_ceil(2);
    let mut pos = Vec::with_capacity(n);
    let mut radius = Vec::with_capacity(n);
    for i in 0..n {
        let r = if i < n_small { r1 } else { r2 };
        let (a, b) = ((r_in + r).powi(2), (r_out - r).powi(2));
        let rho = rng.random_range(a..b).sqrt();
        let th = rng.random_range(0.0..std::f64::consts::TAU);
        pos.push(DVec2::new(rho * th.cos(), rho * th.sin()));
        radius.push(r);
    }
    let mut cfg = Config::new(pos, radius, r_in, r_out)?;
    cfg.sort_spatially(2.0 * r2);
    Ok(cfg)
}

/// Make a relaxed packing as `params` asks (physics.md §3, steps 1–2).
pub fn pack(
    params: &PackParams,
    progress: &mut dyn FnMut(&Progress),
) -> Result<Packing, PackingError> {
    if params.n == 0 {
        return Err(PackingError::BadParameter("n must be at least 1".into()));
    }
    let (r1, r2) = params.radii;
    let disk_area = std::f64::consts::PI
        * (params.n.div_ceil(2) as f64 * r1 * r1 + (params.n / 2) as f64 * r2 * r2);
    let r_out0 = match params.target {
        Target::ROut(r) => r,
        Target::Phi(phi) => {
            if !(phi > 0.0 && phi < 1.0) {
                return Err(PackingError::BadParameter(format!(
                    "Φ = {phi} must lie in (0, 1)"
                )));
            }
            r_out_for_phi(disk_area, params.r_in, phi)
        }
        Target::Pressure { p, rel_tol } => {
            if !(p > 0.0 && p.is_finite()) {
                return Err(PackingError::BadParameter(format!(
                    "target pressure {p} must be positive"
                )));
            }
            if !(rel_tol > 0.0 && rel_tol < 1.0) {
                return Err(PackingError::BadParameter(format!(
                    "pressure tolerance {rel_tol} must lie in (0, 1)"
                )));
            }
            r_out_for_phi(disk_area, params.r_in, params.phi_start)
        }
    };
    if matches!(params.target, Target::Pressure { .. }) && params.dynamics != Dynamics::Fire {
        return Err(PackingError::BadParameter(
            "the pressure search relaxes with FIRE; damped-dynamics preparation (the paper's route) needs a fixed wall radius or Φ".into(),
        ));
    }
    let mut cfg = random_placement(params.n, params.radii, params.r_in, r_out0, params.seed)?;
    let mut relaxations = vec![
        relax_dynamics(
            &mut cfg,
            params.contact,
            &params.fire,
            &params.dynamics,
            "initial",
            progress,
        )?
        .0,
    ];
    // the random start moved every disk far: restore cache order once (identities are
    // fixed from here on)
    cfg.sort_spatially(2.0 * r1.max(r2));
    let mut ff = ForceField::new(&cfg, params.contact)?;
    let mut search = Vec::new();
    if let Target::Pressure { p, rel_tol } = params.target {
        pressure_search(
            &mut cfg,
            &mut ff,
            params,
            p,
            rel_tol,
            &mut relaxations,
            &mut search,
            progress,
        )?;
    }
    let (observables, _) = observe(&cfg, params.contact)?;
    Ok(Packing {
        config: cfg,
        observables,
        relaxations,
        search,
    })
}

fn virial_pressure(cfg: &Config, contact: ContactParams) -> Result<f64, PackingError> {
    Ok(observe(cfg, contact)?.0.pressure)
}

/// Bracketing secant search on g(Φ) = P^{2/3}, which is close to linear in Φ above
/// jamming (Hertz: P ∝ (Φ − Φ_J)^{3/2}), with bisection whenever the secant step leaves
/// the bracket or the bracket stops shrinking.
#[allow(clippy::too_many_arguments)]
fn pressure_search(
    cfg: &mut Config,
    ff: &mut ForceField,
    params: &PackParams,
    target: f64,
    rel_tol: f64,
    relaxations: &mut Vec<RelaxReport>,
    search: &mut Vec<PressureStep>,
    progress: &mut dyn FnMut(&Progress),
) -> Result<(), PackingError> {
    let disk_area = cfg.disk_area();
    let g = |p: f64| p.max(0.0).powf(2.0 / 3.0);
    let gt = g(target);
    let mut phi = cfg.phi();
    let mut p = virial_pressure(cfg, params.contact)?;
    search.push(PressureStep {
        r_out: cfg.r_out,
        phi,
        pressure: p,
        fire_steps: relaxations[0].steps(),
    });
    // bracket: lo has P < target, hi has P > target
    let mut lo: Option<(f64, f64)> = None;
    let mut hi: Option<(f64, f64)> = None;
    let mut last_width = f64::INFINITY;
    let mut stalls = 0;
    for iter in 1..=params.max_search_iters {
        if (p - target).abs() <= rel_tol * target {
            return Ok(());
        }
        if p < target {
            lo = Some(lo.map_or((phi, p), |l| if phi > l.0 { (phi, p) } else { l }));
        } else {
            hi = Some(hi.map_or((phi, p), |h| if phi < h.0 { (phi, p) } else { h }));
        }
        // secant on the two most recent jammed points
        let jammed: Vec<&PressureStep> = search
            .iter()
            .rev()
            .filter(|s| s.pressure > 0.0)
            .take(2)
            .collect();
        let mut next = if jammed.len() == 2 && (jammed[0].phi - jammed[1].phi).abs() > 1e-12 {
            let slope =
                (g(jammed[0].pressure) - g(jammed[1].pressure)) / (jammed[0].phi - jammed[1].phi);
            if slope > 0.0 {
                jammed[0].phi + (gt - g(jammed[0].pressure)) / slope
            } else {
                f64::NAN
            }
        } else if p > 0.0 {
            // one jammed point: a typical prefactor, P ≈ C (Φ − Φ_J)^{3/2}, C ≈ 8e4 k_n/2e5
            let c = 8e4 * params.contact.kn / 2e5;
            phi - (p / c).powf(2.0 / 3.0) + (target / c).powf(2.0 / 3.0)
        } else {
            f64::NAN
        };
        match (lo, hi) {
            (Some(l), Some(h)) => {
                let width = h.0 - l.0;
                if width < 1e-13 {
                    return Err(PackingError::PressureSearch {
                        iterations: iter,
                        reason: "the bracket in Φ collapsed (P jumps across the target: hysteresis near jamming)".into(),
                        last_p: p,
                        last_r_out: cfg.r_out,
                        target,
                    });
                }
                if width > 0.6 * last_width {
                    stalls += 1;
                } else {
                    stalls = 0;
                }
                last_width = width;
                let inside =
                    next.is_finite() && next > l.0 + 0.02 * width && next < h.0 - 0.02 * width;
                if !inside || stalls >= 3 {
                    next = 0.5 * (l.0 + h.0);
                    stalls = 0;
                }
            }
            (Some(l), None) => {
                // below target only: step up, at least a little, at most 0.02 in Φ
                let step = if next.is_finite() {
                    (next - l.0).clamp(1e-4, 0.02)
                } else {
                    2e-3
                };
                next = l.0 + step;
            }
            (None, Some(h)) => {
                let step = if next.is_finite() {
                    (h.0 - next).clamp(1e-5, 0.02)
                } else {
                    2e-3
                };
                next = h.0 - step;
            }
            (None, None) => unreachable!("the current point is in one side of the bracket"),
        }
        phi = next;
        cfg.rescale_to(r_out_for_phi(disk_area, cfg.r_in, phi));
        ff.set_r_out(cfg.r_out);
        let stage = format!("P search {iter}");
        let rep = relax_field(ff, cfg, &params.fire, &stage, progress)?;
        p = virial_pressure(cfg, params.contact)?;
        search.push(PressureStep {
            r_out: cfg.r_out,
            phi,
            pressure: p,
            fire_steps: rep.steps(),
        });
        relaxations.push(rep);
    }
    if (p - target).abs() <= rel_tol * target {
        return Ok(());
    }
    Err(PackingError::PressureSearch {
        iterations: params.max_search_iters,
        reason: "no convergence within the iteration budget".into(),
        last_p: p,
        last_r_out: cfg.r_out,
        target,
    })
}
