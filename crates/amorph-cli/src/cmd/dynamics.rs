//! The flags that choose and parameterise the relaxation dynamics (`relax`, `cycle`, `md`).

use amorph_packing::{DemParams, DemRelax, Dynamics, ForceMeasure, Handoff, LbfgsRelax};

/// Which relaxation.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum DynamicsKind {
    /// The FIRE 2.0 minimiser.
    Fire,
    /// Damped Newtonian dynamics as LAMMPS's DEM runs it (gran/hertz/history, nve/sphere,
    /// optional fix viscous).
    Dem,
    /// L-BFGS (argmin, More–Thuente line search; FIRE finishes if the line search gives
    /// up): a third of FIRE's force evaluations after an inflation, but other minima and no
    /// gain in wall time (docs/performance.md).
    Lbfgs,
}

/// Which F_max stops damped dynamics.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopOnArg {
    /// The elastic (Hertz) force: an equilibrium of the energy.
    Elastic,
    /// The total force, dampers included (LAMMPS's fmax).
    Total,
}

/// Parameters of the damped dynamics (flags shared by `relax`, `cycle` and `md`).
#[derive(clap::Args, Clone, Debug, Default)]
pub struct DemArgs {
    /// Time step of the damped dynamics [default: 5e-4].
    #[arg(long, value_name = "DT", allow_hyphen_values = true)]
    pub dt: Option<f64>,
    /// Normal contact damping γ_n (gran/hertz/history) [default: 50].
    #[arg(long, value_name = "G", allow_hyphen_values = true)]
    pub gamma_n: Option<f64>,
    /// Viscous damping γ_v: a force −γ_v v on every disk (fix viscous) [default: 0].
    #[arg(long, value_name = "G", allow_hyphen_values = true)]
    pub gamma_viscous: Option<f64>,
    /// Clip the total contact force at zero (LAMMPS limit_damping).
    #[arg(long)]
    pub limit_damping: bool,
}

impl DemArgs {
    /// `base` with the given flags applied (validated: bad values are refused by name).
    pub fn apply(&self, base: DemParams) -> anyhow::Result<DemParams> {
        let p = DemParams {
            dt: self.dt.unwrap_or(base.dt),
            gamma_n: self.gamma_n.unwrap_or(base.gamma_n),
            gamma_viscous: self.gamma_viscous.unwrap_or(base.gamma_viscous),
            limit_damping: self.limit_damping || base.limit_damping,
        };
        p.validate()
            .map_err(|e| anyhow::anyhow!("{e} (flags --dt, --gamma-n, --gamma-viscous)"))?;
        Ok(p)
    }

    fn any(&self) -> bool {
        self.dt.is_some()
            || self.gamma_n.is_some()
            || self.gamma_viscous.is_some()
            || self.limit_damping
    }
}

/// The relaxation dynamics and its parameters.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct DynamicsArgs {
    /// Relaxation dynamics [default: fire, or the run file's].
    #[arg(long, value_enum)]
    pub dynamics: Option<DynamicsKind>,
    #[command(flatten)]
    pub dem: DemArgs,
    /// Which F_max stops damped dynamics [default: elastic].
    #[arg(long, value_enum)]
    pub stop_on: Option<StopOnArg>,
    /// Damped dynamics hands off to FIRE once F_max < --handoff-f-max and the kinetic
    /// energy per disk < --handoff-ke (or after --handoff-after steps).
    #[arg(long)]
    pub handoff: bool,
    /// F_max of the hand-off [default: 1e-3].
    #[arg(
        long,
        value_name = "F",
        requires = "handoff",
        allow_negative_numbers = true
    )]
    pub handoff_f_max: Option<f64>,
    /// Kinetic energy per disk of the hand-off [default: 1e-8].
    #[arg(
        long,
        value_name = "K",
        requires = "handoff",
        allow_negative_numbers = true
    )]
    pub handoff_ke: Option<f64>,
    /// Hand off after this many damped steps at the latest [default: never].
    #[arg(
        long,
        value_name = "STEPS",
        requires = "handoff",
        allow_negative_numbers = true
    )]
    pub handoff_after: Option<u64>,
    /// Step budget of the damped dynamics [default: 2e7].
    #[arg(long, value_name = "STEPS", value_parser = clap::value_parser!(u64).range(1..), allow_negative_numbers = true)]
    pub dem_max_steps: Option<u64>,
}

impl DynamicsArgs {
    /// `base` (the run file's or the default) with the flags applied. Damped-dynamics
    /// flags with `--dynamics fire` are an error, not silently ignored.
    pub fn apply(&self, base: Dynamics) -> anyhow::Result<Dynamics> {
        let kind = self.dynamics.unwrap_or(match base {
            Dynamics::Fire => DynamicsKind::Fire,
            Dynamics::Dem(_) => DynamicsKind::Dem,
            Dynamics::Lbfgs(_) => DynamicsKind::Lbfgs,
        });
        let dem_flags = self.dem.any()
            || self.stop_on.is_some()
            || self.handoff
            || self.dem_max_steps.is_some();
        if kind != DynamicsKind::Dem {
            if dem_flags {
                anyhow::bail!(
                    "--dt, --gamma-n, --gamma-viscous, --limit-damping, --stop-on, --handoff and --dem-max-steps set the damped dynamics: add --dynamics dem"
                );
            }
            return Ok(match (kind, base) {
                (DynamicsKind::Lbfgs, Dynamics::Lbfgs(l)) => Dynamics::Lbfgs(l),
                (DynamicsKind::Lbfgs, _) => Dynamics::Lbfgs(LbfgsRelax::default()),
                _ => Dynamics::Fire,
            });
        }
        let mut d = match base {
            Dynamics::Dem(d) => d,
            Dynamics::Fire | Dynamics::Lbfgs(_) => DemRelax::default(),
        };
        d.params = self.dem.apply(d.params)?;
        if let Some(s) = self.stop_on {
            d.stop_on = match s {
                StopOnArg::Elastic => ForceMeasure::Elastic,
                StopOnArg::Total => ForceMeasure::Total,
            };
        }
        if self.handoff {
            let mut h = d.handoff.unwrap_or_default();
            if let Some(f) = self.handoff_f_max {
                h.f_max = f;
            }
            if let Some(k) = self.handoff_ke {
                h.kinetic_per_disk = k;
            }
            if let Some(s) = self.handoff_after {
                h.after_steps = s;
            }
            check_handoff(&h)?;
            d.handoff = Some(h);
        }
        if let Some(s) = self.dem_max_steps {
            d.max_steps = s;
        }
        Ok(Dynamics::Dem(d))
    }
}

fn check_handoff(h: &Handoff) -> anyhow::Result<()> {
    if !(h.f_max > 0.0 && h.f_max.is_finite()) {
        anyhow::bail!("--handoff-f-max {} must be positive and finite", h.f_max);
    }
    if h.kinetic_per_disk.is_nan() || h.kinetic_per_disk <= 0.0 {
        anyhow::bail!("--handoff-ke {} must be positive", h.kinetic_per_disk);
    }
    Ok(())
}

/// A short description of a dynamics, for summaries.
pub fn describe(d: &Dynamics) -> String {
    match d {
        Dynamics::Fire => "FIRE".into(),
        Dynamics::Lbfgs(l) => format!("L-BFGS (memory {}) + FIRE if it stalls", l.memory),
        Dynamics::Dem(d) => format!(
            "damped dynamics (dt {:e}, γ_n {}, γ_v {}{}){}",
            d.params.dt,
            d.params.gamma_n,
            d.params.gamma_viscous,
            if d.params.limit_damping {
                ", limit_damping"
            } else {
                ""
            },
            if d.handoff.is_some() { " + FIRE" } else { "" }
        ),
    }
}
