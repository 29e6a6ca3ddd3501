//! FIRE parameters of the preparation (the enthalpy route, adaptive dt_max 0.9, as
//! `amorph pack --adaptive-dt-max=0.9`): force evaluations and uphill restarts per
//! minimisation, for one seed and a list of `key=value` overrides of `FireParams`:
//! `cargo run --release -p amorph-packing --example prep_tune -- N SEED [f_alpha=0.995 alpha_start=0.1 restart_region=1024 ...]`.
use amorph_fire::{AdaptiveDtMax, FireParams};
use amorph_packing::{PackParams, Target, pack};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n: usize = args[0].parse().unwrap();
    let seed: u64 = args[1].parse().unwrap();
    let mut fire = FireParams {
        adaptive_dt_max: Some(AdaptiveDtMax::with_fraction(0.9)),
        ..FireParams::default()
    };
    for kv in &args[2..] {
        let (k, v) = kv.split_once('=').expect("key=value");
        let x: f64 = v.parse().unwrap();
        match k {
            "f_alpha" => fire.f_alpha = x,
            "alpha_start" => fire.alpha_start = x,
            "f_dec" => fire.f_dec = x,
            "f_inc" => fire.f_inc = x,
            "n_delay" => fire.n_delay = x as u32,
            "restart_region" => fire.restart_region = Some(x as u32),
            "dt_max" => fire.dt_max = x,
            "fraction" => fire.adaptive_dt_max = Some(AdaptiveDtMax::with_fraction(x)),
            "uphill_correction" => fire.uphill_correction = x != 0.0,
            "cap" => fire.max_displacement = if x > 0.0 { Some(x) } else { None },
            _ => panic!("unknown key {k}"),
        }
    }
    let params = PackParams {
        n,
        seed,
        target: Target::Pressure {
            p: 0.41,
            rel_tol: 0.01,
        },
        fire,
        ..PackParams::default()
    };
    let t0 = Instant::now();
    let pk = pack(&params, &mut |_| {}).unwrap();
    let mut total = 0;
    let mut line = String::new();
    for r in &pk.relaxations {
        if let Some(f) = &r.fire {
            total += f.evaluations;
            line += &format!(" [{} ev, {} up]", f.evaluations, f.uphill_steps);
        }
    }
    println!(
        "N {n} seed {seed} {:?} total {total}{line} P {:.5} E {:.6e} {:.1}s",
        &args[2..],
        pk.observables.pressure,
        pk.observables.energy,
        t0.elapsed().as_secs_f64()
    );
}
