//! The screened-elasticity solution in an annulus beside the elastic one, and how far
//! apart they are in χ² for a profile sampled from the screened one:
//! `cargo run -p amorph-continuum --example solve`.
use amorph_continuum::{
    Annulus, Bc, Chirality, Geometry, Params, Profile, Solution, ThetaBc, elastic_chi2, elastic_d_r,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let params = Params {
        kappa_e: 0.07,
        kappa_o: 0.14,
        chirality: Chirality::Positive,
        lambda: 1.0,
    };
    // the central disk (r_in = 0.65) pushed out by d0 = 0.1, the wall at r_out = 30
    let geom = Geometry::new(Annulus::new(0.65, 30.0)?, 0.1);
    let sol = Solution::new(&params, &geom, Bc::both(ThetaBc::Free))?;
    println!("    r      d_r     d_θ   d_r elastic");
    let mut profile = Profile::default();
    for k in 0..10 {
        let r = 1.0 + 28.0 * (k as f64 + 0.5) / 10.0;
        let p = sol.eval(r);
        println!(
            "{r:6.2} {:8.5} {:8.5} {:8.5}",
            p.d_r,
            p.d_theta,
            elastic_d_r(&geom, r)
        );
        profile.r.push(r);
        profile.d_r.push(p.d_r);
        profile.d_theta.push(p.d_theta);
        profile.err_r.push(1e-3);
        profile.err_theta.push(1e-3);
        profile.count.push(100);
    }
    println!(
        "χ² of the elastic solution against this profile (errors 1e-3): {:.3e}",
        elastic_chi2(&profile, &geom)?
    );
    Ok(())
}
