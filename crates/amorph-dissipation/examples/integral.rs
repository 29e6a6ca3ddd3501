//! The dissipation integral I of two fields whose cross product is known in closed form:
//! `cargo run -p amorph-dissipation --example integral`.
use amorph_dissipation::{Annulus, Chirality, DissipationIntegral, predicted_delta_e_total};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let annulus = Annulus::new(0.65, 172.0)?;
    let mu = 2.0;
    let integral = DissipationIntegral::new(annulus, mu, Chirality::Positive)?;
    // d1 = (a/r, 0), d2 = (0, b r)  ⇒  I = s μ a b exactly
    let (a, b) = (0.1, 1e-3);
    let i = integral.continuous(|r| (a / r, 0.0), |r| (0.0, b * r))?;
    println!("I = {i:.6e} (exact {:.6e})", mu * a * b);
    println!(
        "predicted ΔE for κo = 0.14: {:.4e} over the area {:.1}",
        predicted_delta_e_total(0.14, i, &annulus),
        annulus.area()
    );
    Ok(())
}
