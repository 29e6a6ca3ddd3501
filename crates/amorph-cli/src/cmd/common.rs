//! Helpers shared by the engine subcommands (`pack`, `relax`, `eval`, `convert`): loading
//! and writing configurations, contact and minimiser parameters, argument parsers and
//! progress output.

use std::io::IsTerminal;
use std::path::Path;
use std::time::{Duration, Instant};

use amorph_contact::{ContactParams, WallReff};
use amorph_fire::FireParams;
use amorph_io::{self as io, Format, Loaded, Metadata};
use amorph_packing::Progress;
use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};

/// `--wall-reff`: effective radius of disk–wall contacts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum WallReffArg {
    /// R_eff = R_i, the flat-wall limit (physics.md §1).
    Flat,
    /// LAMMPS's concave-cylinder value R_i·2r_out/(2r_out − R_i), to compare with LAMMPS.
    Lammps,
}

impl From<WallReffArg> for WallReff {
    fn from(w: WallReffArg) -> Self {
        match w {
            WallReffArg::Flat => WallReff::Flat,
            WallReffArg::Lammps => WallReff::Lammps,
        }
    }
}

/// `--to`: output file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum FormatArg {
    /// LAMMPS data file, atom_style sphere.
    Lammps,
    /// amorph's CBOR configuration file.
    Cbor,
    /// Extended XYZ for OVITO and other viewers (write-only).
    Xyz,
}

impl From<FormatArg> for Format {
    fn from(f: FormatArg) -> Self {
        match f {
            FormatArg::Lammps => Format::Lammps,
            FormatArg::Cbor => Format::Cbor,
            FormatArg::Xyz => Format::Xyz,
        }
    }
}

/// Parse a positive, finite number.
pub fn positive_f64(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("{s:?} is not a number"))?;
    if v > 0.0 && v.is_finite() {
        Ok(v)
    } else {
        Err(format!("must be a positive number, got {v}"))
    }
}

/// Parse a finite number ≥ 0.
pub fn non_negative_f64(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("{s:?} is not a number"))?;
    if v >= 0.0 && v.is_finite() {
        Ok(v)
    } else {
        Err(format!("must be a finite number ≥ 0, got {v}"))
    }
}

/// Parse a number strictly between 0 and 1.
pub fn unit_fraction(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("{s:?} is not a number"))?;
    if v > 0.0 && v < 1.0 {
        Ok(v)
    } else {
        Err(format!("must lie strictly between 0 and 1, got {v}"))
    }
}

/// Parse a count of at least 1, in digits or as a whole number in scientific notation
/// (`1e6`), so that `--n 1e12` reaches the size check instead of a parse error.
pub fn at_least_one(s: &str) -> Result<usize, String> {
    let v: usize = match s.parse() {
        Ok(v) => v,
        Err(_) => match s.parse::<f64>() {
            Ok(x) if x.is_finite() && x >= 0.0 && x.fract() == 0.0 => {
                if x >= usize::MAX as f64 {
                    return Err(format!(
                        "{s} is larger than the largest count, {}",
                        usize::MAX
                    ));
                }
                x as usize
            }
            _ => return Err(format!("{s:?} is not a non-negative integer")),
        },
    };
    if v >= 1 {
        Ok(v)
    } else {
        Err("must be at least 1".into())
    }
}

/// Read a configuration (amorph CBOR or LAMMPS data, detected by content); `r_out` is
/// `--r-out`.
pub fn load(path: &Path, r_out: Option<f64>) -> anyhow::Result<Loaded> {
    // IoError messages already name the file; the flag advice is added here
    io::read_any(path, r_out).map_err(|e| anyhow::anyhow!("{e}{}", io_advice(&e)))
}

/// Contact parameters: those stored in the file's metadata (if any), else the defaults;
/// `--wall-reff` overrides the wall convention.
pub fn contact_params(meta: Option<&Metadata>, wall: Option<WallReffArg>) -> ContactParams {
    let mut c = meta.and_then(|m| m.contact).unwrap_or_default();
    if let Some(w) = wall {
        c.wall_reff = w.into();
    }
    c
}

/// `--adaptive-dt-max[=FRACTION]`, shared by `pack`, `relax` and `cycle`.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct AdaptiveDtArg {
    /// FIRE's upper time step from the contacts' stiffness: every 100 steps dt_max is set
    /// to FRACTION (`--adaptive-dt-max=F`; 0.9 if given bare) of the stable step 2/√λ of a
    /// Gershgorin bound λ on the stiffest curvature, about 3× the true one (never below
    /// the fixed 3·10⁻³, at most 3·10⁻²); with `cycle`, in the preparation and the
    /// cycle's relaxations. Fewer steps near jamming, where the contacts are soft; another
    /// trajectory, so other minima [default: off, or a run file's `[pack.fire]`].
    // "0.9" is amorph_contact::CURVATURE_BOUND_DT_FRACTION (an attribute takes a literal;
    // tests/prep_cli.rs checks that a bare flag gives it)
    #[arg(long, value_name = "FRACTION", num_args = 0..=1, require_equals = true, default_missing_value = "0.9", allow_negative_numbers = true, value_parser = unit_fraction)]
    pub adaptive_dt_max: Option<f64>,
}

impl AdaptiveDtArg {
    /// The FIRE setting the flag asks for, if it was given.
    pub fn get(&self) -> Option<amorph_fire::AdaptiveDtMax> {
        self.adaptive_dt_max
            .map(amorph_fire::AdaptiveDtMax::with_fraction)
    }
}

/// Minimiser parameters: defaults with `f_tol` and, if given, `max_steps` and
/// `--adaptive-dt-max`.
pub fn fire_params(f_tol: f64, max_steps: Option<u64>, adaptive: &AdaptiveDtArg) -> FireParams {
    let mut f = FireParams {
        f_tol,
        ..FireParams::default()
    };
    if let Some(m) = max_steps {
        f.max_steps = m;
    }
    f.adaptive_dt_max = adaptive.get();
    f
}

/// Output format: `--to` if given, else from the extension (.cbor, .data, .lmp, .xyz), else,
/// for a name without an extension, CBOR. An extension amorph does not write is refused:
/// `-o relaxed.txt` would otherwise get binary CBOR under a text file's name.
pub fn output_format(path: &Path, to: Option<FormatArg>) -> anyhow::Result<Format> {
    if let Some(f) = to {
        return Ok(Format::from(f));
    }
    if path.extension().is_none() {
        return Ok(Format::Cbor);
    }
    Format::from_extension(path).ok_or_else(|| {
        anyhow::anyhow!(
            "cannot tell the output format of {}: use the extension .cbor, .data, .lmp or .xyz, or --to lammps|cbor|xyz (nothing was computed)",
            path.display()
        )
    })
}

/// Name of a format for messages and JSON.
pub fn format_name(f: Format) -> &'static str {
    match f {
        Format::Cbor => "cbor",
        Format::Lammps => "lammps",
        Format::Xyz => "xyz",
    }
}

/// Name of a wall convention for messages and JSON.
pub fn wall_name(w: WallReff) -> &'static str {
    match w {
        WallReff::Flat => "flat",
        WallReff::Lammps => "lammps",
    }
}

/// Advice appended to a failed packing's or relaxation's message, in terms of the CLI's
/// flags (the libraries name their parameters by field name and know no flags).
pub fn relax_advice(e: &amorph_packing::PackingError) -> &'static str {
    match e {
        amorph_packing::PackingError::Relax { .. } => {
            " (with the CLI: raise --max-steps, or loosen --f-tol)"
        }
        amorph_packing::PackingError::PressureSearch { .. } => {
            " (with the CLI: a larger --pressure-tol, or another --seed)"
        }
        _ => "",
    }
}

/// Advice appended to a file-format error's message, in terms of the CLI's flags
/// (amorph-io says what is wrong in its own terms: the reader's `r_out`, a text format).
pub fn io_advice(e: &io::IoError) -> &'static str {
    use io::IoError as E;
    match e {
        E::MissingROut { .. } => " (with the CLI: give it with --r-out R)",
        E::ImplausibleROut { .. } => " (with the CLI: r_out is the value of --r-out)",
        E::BinaryToTerminal => " (with the CLI: --to lammps or --to xyz)",
        E::Damaged { .. } => " (with the CLI: resume a run with `amorph cycle --resume`)",
        _ => "",
    }
}

/// Advice appended to a failed cycle's message, in terms of `amorph cycle`'s flags.
pub fn cycle_advice(e: &amorph_cycle::CycleError) -> &'static str {
    use amorph_cycle::CycleError as E;
    match e {
        E::Packing { error, .. } => relax_advice(error),
        E::Io(error) => io_advice(error),
        E::Directory(_) | E::ParamsMismatch { .. } => {
            " (with the CLI: --out chooses the run directory, --resume continues the run in it)"
        }
        E::Interrupted(_) => " (with the CLI: rerun with --resume)",
        _ => "",
    }
}

/// The command line, for provenance.
pub fn command_line() -> String {
    std::env::args().collect::<Vec<_>>().join(" ")
}

/// Check, before any computation, that `path` can be written: `-` (standard output), an
/// existing FIFO or device (written through), or a regular file (new or not) in an
/// existing directory where a file can be created (probed with a temporary file, removed
/// at once).
pub fn check_output(path: &Path) -> anyhow::Result<()> {
    if io::is_stdout(path) {
        return Ok(());
    }
    if let Ok(m) = std::fs::metadata(path) {
        if m.is_dir() {
            anyhow::bail!(
                "cannot write {}: it is a directory; give a file name",
                path.display()
            );
        }
        if !m.is_file() {
            return Ok(()); // a FIFO or a device: written through
        }
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        anyhow::bail!(
            "cannot write {}: the directory {} does not exist (nothing was computed)",
            path.display(),
            dir.display()
        );
    }
    let probe = dir.join(format!(".amorph-probe.{}.tmp", std::process::id()));
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
    {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => anyhow::bail!(
            "cannot write {}: cannot create a file in {}: {e} (nothing was computed)",
            path.display(),
            dir.display()
        ),
    }
}

/// Memory this machine has for a new job, in bytes: `MemAvailable` + free swap from
/// `/proc/meminfo` (None where it cannot be read).
pub fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let field = |key: &str| -> Option<u64> {
        text.lines()
            .find_map(|l| l.strip_prefix(key))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
            .map(|kb| kb * 1024)
    };
    Some(field("MemAvailable:")? + field("SwapFree:").unwrap_or(0))
}

/// Refuse a job whose estimated memory exceeds what the machine has (or, where that is
/// unknown, 1 TiB), before anything is allocated: `what` says which size it is.
pub fn check_memory(what: &str, bytes: f64) -> anyhow::Result<()> {
    let (limit, whose) = match available_memory() {
        Some(m) => (m as f64, "this machine has"),
        None => (2f64.powi(40), "the limit where free memory is unknown is"),
    };
    if bytes > limit {
        anyhow::bail!(
            "{what} would need about {} of memory; {whose} {} available",
            human_bytes(bytes),
            human_bytes(limit)
        );
    }
    Ok(())
}

/// `1.5 GB`, `320 TB`, … (decimal units).
pub fn human_bytes(b: f64) -> String {
    let units = ["B", "kB", "MB", "GB", "TB", "PB", "EB", "ZB"];
    let mut v = b;
    let mut u = 0;
    while v >= 1000.0 && u + 1 < units.len() {
        v /= 1000.0;
        u += 1;
    }
    format!("{v:.1} {}", units[u])
}

/// Write a configuration in `format`, atomically (`-`: standard output), with context on
/// error.
pub fn write(
    path: &Path,
    format: Format,
    cfg: &amorph_contact::Config,
    meta: &Metadata,
) -> anyhow::Result<()> {
    write_with(path, format, cfg, meta, None)
}

/// [`write`] with optional velocities (one per mobile disk).
pub fn write_with(
    path: &Path,
    format: Format,
    cfg: &amorph_contact::Config,
    meta: &Metadata,
    velocities: Option<&[amorph_contact::DVec2]>,
) -> anyhow::Result<()> {
    io::write_any_with(path, format, cfg, meta, velocities)
        .map_err(|e| anyhow::anyhow!("{e}{}", io_advice(&e)))
        .with_context(|| format!("writing {}", path.display()))
}

/// Progress of long relaxations on stderr: an indicatif spinner on a terminal, a plain
/// line per stage (and at most every 10 s) otherwise, nothing with `--quiet`.
pub struct ProgressSink {
    bar: Option<ProgressBar>,
    plain: bool,
    last_stage: String,
    last_print: Instant,
}

impl ProgressSink {
    /// A sink; `quiet` silences it.
    pub fn new(quiet: bool) -> Self {
        let tty = std::io::stderr().is_terminal();
        let bar = (!quiet && tty).then(|| {
            let b = ProgressBar::new_spinner();
            b.set_style(
                ProgressStyle::with_template("{spinner} [{elapsed_precise}] {msg}")
                    .unwrap_or_else(|_| ProgressStyle::default_spinner()),
            );
            b.enable_steady_tick(Duration::from_millis(200));
            b
        });
        ProgressSink {
            bar,
            plain: !quiet && !tty,
            last_stage: String::new(),
            last_print: Instant::now(),
        }
    }

    /// Report one progress sample.
    pub fn update(&mut self, p: &Progress) {
        let msg = format!(
            "{}: step {}, F_max = {:.3e}, E = {:.6e}",
            p.stage, p.step, p.f_max, p.energy
        );
        if let Some(b) = &self.bar {
            b.set_message(msg);
        } else if self.plain
            && (p.stage != self.last_stage || self.last_print.elapsed() >= Duration::from_secs(10))
        {
            eprintln!("  {msg}");
            self.last_stage = p.stage.to_string();
            self.last_print = Instant::now();
        }
    }

    /// Remove the spinner.
    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

impl Drop for ProgressSink {
    fn drop(&mut self) {
        self.finish();
    }
}

/// `--r-in`, `--r-out`, `--d0`: the annulus of a continuum solution and its inflation
/// (shared by `amorph profile` and `amorph fit`).
#[derive(clap::Args, Debug, Clone, Copy)]
pub struct GeometryArgs {
    /// Inner radius.
    #[arg(long)]
    pub r_in: f64,
    /// Outer radius.
    #[arg(long)]
    pub r_out: f64,
    /// Imposed radial displacement at r_in.
    #[arg(long, allow_hyphen_values = true)]
    pub d0: f64,
}

impl GeometryArgs {
    /// The geometry, checked (the solver's own check names what is wrong with the annulus);
    /// `--d0 0` is refused: it imposes no displacement, so the solution is zero everywhere
    /// and a fit has nothing to explain.
    pub fn geometry(&self) -> anyhow::Result<amorph_continuum::Geometry> {
        let g = amorph_continuum::Geometry {
            r_in: self.r_in,
            r_out: self.r_out,
            d0: self.d0,
        };
        g.validate()
            .map_err(|e| anyhow::anyhow!("--r-in, --r-out, --d0: {e}"))?;
        if g.d0 == 0.0 {
            anyhow::bail!(
                "--d0 0 imposes no displacement at r_in, so the solution is zero everywhere (and a fit has nothing to explain); give the imposed inflation, d0 = ε·r_in (e.g. 0.0975 for ε = 15 % of r_in = 0.65)"
            );
        }
        if g.d0.abs() >= g.r_out - g.r_in {
            anyhow::bail!(
                "--d0 {} is as large as the annulus is wide ({}): the central disk would reach the wall",
                g.d0,
                g.r_out - g.r_in
            );
        }
        Ok(g)
    }
}
