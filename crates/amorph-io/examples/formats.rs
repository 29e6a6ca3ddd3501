//! One configuration in the formats amorph reads and writes (LAMMPS data, extended XYZ),
//! and read back: `cargo run -p amorph-io --example formats`.
use std::path::Path;

use amorph_io::{Config, DVec2, format_lammps_data, parse_lammps_data};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let cfg = Config::new(
        vec![DVec2::new(2.0, 0.0), DVec2::new(-1.5, 1.0)],
        vec![0.45, 0.65],
        0.65,
        5.0,
    )?;
    let text = format_lammps_data(&cfg);
    println!("{text}");
    // the wall radius is not part of a LAMMPS data file: the reader takes it from the caller
    let back = parse_lammps_data(&text, Path::new("<memory>"), Some(cfg.r_out))?;
    assert_eq!(back.config, cfg);
    println!(
        "read back {} disks, r_in = {}, central disk id {}",
        back.config.n(),
        back.config.r_in,
        back.central_id
    );
    Ok(())
}
