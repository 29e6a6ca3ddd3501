//! Forces and observables of a few disks between the central disk and the wall:
//! `cargo run -p amorph-contact --example forces`.
use amorph_contact::{Config, ContactParams, DVec2, ForceField, observe};

fn main() -> Result<(), amorph_contact::ContactError> {
    // a ring of 6 disks of radius 0.65 at distance 1.28 from the centre: each overlaps the
    // central disk (r_in = 0.65), its two neighbours and the wall (r_out = 1.91) by 0.02
    let n = 6;
    let pos: Vec<DVec2> = (0..n)
        .map(|k| DVec2::from_angle(std::f64::consts::TAU * k as f64 / n as f64) * 1.28)
        .collect();
    let cfg = Config::new(pos, vec![0.65; n], 0.65, 1.91)?;
    let mut ff = ForceField::new(&cfg, ContactParams::default())?;
    let mut forces = vec![DVec2::ZERO; n];
    let totals = ff.compute(&cfg.pos, &mut forces);
    println!("E = {:.6}, virial = {:.6}", totals.energy, totals.virial);
    let (obs, counts) = observe(&cfg, ContactParams::default())?;
    println!(
        "P = {:.4}, P_wall = {:.4}, P_in = {:.4}, contacts = {}, rattlers = {}, Φ = {:.3}",
        obs.pressure, obs.p_wall, obs.p_in, obs.contacts, obs.rattlers, obs.phi
    );
    println!("contacts per disk: {counts:?}");
    Ok(())
}
