//! FIRE parameter exploration on a relaxation from random:
//! `cargo run --release -p amorph-packing --example fire_tune -- N DT_MAX CAP N_DELAY F_ALPHA ALPHA0 DT_START [SEED]`.
use amorph_contact::ContactParams;
use amorph_fire::FireParams;
use amorph_packing::{bidisperse_disk_area, random_placement, relax};
use std::time::Instant;

fn main() {
    let a: Vec<f64> = std::env::args()
        .skip(1)
        .map(|s| s.parse().unwrap())
        .collect();
    let n = a[0] as usize;
    // Φ = 0.85 with the central disk counted over π r_out² (the LAMMPS reference)
    let area = bidisperse_disk_area(n, (0.45, 0.65)) / std::f64::consts::PI + 0.65 * 0.65;
    let r_out = (area / 0.85).sqrt();
    let seed = a.get(7).map_or(1, |&s| s as u64);
    let mut cfg = random_placement(n, (0.45, 0.65), 0.65, r_out, seed).unwrap();
    let fire = FireParams {
        dt_max: a[1],
        max_displacement: if a[2] > 0.0 { Some(a[2]) } else { None },
        n_delay: a[3] as u32,
        f_alpha: a[4],
        alpha_start: a[5],
        dt_start: a[6],
        ..FireParams::default()
    };
    let t0 = Instant::now();
    let r = relax(&mut cfg, ContactParams::default(), &fire);
    match r {
        Ok(r) => println!(
            "{:?} steps {} uphill {} {:.2}s",
            a,
            r.steps(),
            r.fire.as_ref().map_or(0, |f| f.uphill_steps),
            t0.elapsed().as_secs_f64()
        ),
        Err(e) => println!("{:?} error {e}", a),
    }
}
