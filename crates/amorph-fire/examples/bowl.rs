//! FIRE 2.0 on an anisotropic quadratic bowl, E = ½ Σ k_i x_i²:
//! `cargo run -p amorph-fire --example bowl`.
use amorph_fire::{FireParams, Objective, minimize};

/// E = ½ Σ k_i x_i².
struct Bowl(Vec<f64>);

impl Objective for Bowl {
    fn evaluate(&mut self, x: &[f64], forces: &mut [f64]) -> f64 {
        let mut e = 0.0;
        for ((f, &xi), &k) in forces.iter_mut().zip(x).zip(&self.0) {
            *f = -k * xi;
            e += 0.5 * k * xi * xi;
        }
        e
    }
}

fn main() -> Result<(), amorph_fire::FireError> {
    let mut x = vec![1.0; 4];
    let params = FireParams {
        dt_start: 0.01,
        dt_max: 0.1,
        max_displacement: None,
        ..FireParams::default()
    };
    let report = minimize(&mut Bowl(vec![1.0, 10.0, 100.0, 1000.0]), &mut x, &params)?;
    println!(
        "converged: {} after {} steps, F_max = {:.2e}, x = {x:?}",
        report.converged, report.steps, report.f_max
    );
    Ok(())
}
