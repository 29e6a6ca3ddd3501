//! One inflation–deflation cycle of a small packing, in a temporary run directory:
//! `cargo run -p amorph-cycle --example small_cycle`.
use std::ops::ControlFlow;

use amorph_cycle::{CycleParams, PackParams, Target, run_cycle};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let params = CycleParams {
        pack: PackParams {
            n: 150,
            target: Target::Phi(0.86),
            ..PackParams::default()
        },
        inflations: vec![0.1],
        ..CycleParams::default()
    };
    let dir = std::env::temp_dir().join(format!("amorph-small-cycle-{}", std::process::id()));
    let results = run_cycle(&params, &dir, false, &mut |_| ControlFlow::Continue(()))?;
    for row in &results.rows {
        println!(
            "ε = {}: E_b = {:.4}, E_f = {:.4}, ΔE = {:.2} %, κe = {:.3}, κo = {:.3}, s = {}",
            row.inflation,
            row.e_b,
            row.e_f,
            row.delta_e_percent,
            row.kappa_e,
            row.kappa_o,
            row.chirality
        );
    }
    println!("wrote {}", dir.join("results.json").display());
    std::fs::remove_dir_all(&dir)?;
    Ok(())
}
