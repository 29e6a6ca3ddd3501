//! Damped Newtonian dynamics as LAMMPS runs it: two overlapping disks fly apart and come
//! to rest, and the books say where the energy went:
//! `cargo run -p amorph-dynamics --example damped`.
use amorph_dynamics::{Config, ContactParams, DVec2, Dem, DemParams, Stop};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut cfg = Config::new(
        vec![DVec2::new(10.0, 0.0), DVec2::new(11.29, 0.0)],
        vec![0.65, 0.65],
        0.65,
        30.0,
    )?;
    let params = DemParams {
        dt: 1e-3,
        gamma_n: 50.0,
        gamma_viscous: 2.0,
        ..DemParams::default()
    };
    let mut dem = Dem::new(&cfg, ContactParams::default(), params)?;
    let rep = dem.relax(&mut cfg, &Stop::default(), &mut |_| {})?;
    println!(
        "{} steps, F_max = {:.2e}; dissipated: {:.3e} by the dashpots, {:.3e} by viscous damping",
        rep.steps, rep.f_max, rep.dissipated_normal, rep.dissipated_viscous
    );
    Ok(())
}
