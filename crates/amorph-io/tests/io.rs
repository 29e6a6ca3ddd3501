//! Contract tests of amorph-io:
//! - a configuration file round-trips to the same bytes (write → read → write);
//! - a LAMMPS data file written by amorph reads back to a bitwise-identical configuration;
//! - every file of the bad-input corpus (`data/bad/`) gives its own specific error;
//! - the hand-checkable fixture (`data/fixtures/annulus3.data`) reads as documented;
//! - atomic writes leave no temporary file and never a half-written target.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use amorph_contact::{Config, ContactError, ContactParams, WallReff, observe};
use amorph_io::{self as io, ConfigFile, Format, IoError, Metadata};
use amorph_packing::Target;
use glam::DVec2;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data")
}

fn bad(name: &str) -> PathBuf {
    data_dir().join("bad").join(name)
}

/// A fresh, empty scratch directory for one test.
fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("amorph-io")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn dir_entries(d: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// A configuration with awkward floats: random mantissas, tiny and large magnitudes, −0.
fn awkward_config(n: usize, seed: u64) -> Config {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let r_out = 40.0 + rng.random::<f64>();
    let mut pos = Vec::new();
    let mut radius = Vec::new();
    for i in 0..n {
        let p = match i {
            0 => DVec2::new(-0.0, 3.0),
            1 => DVec2::new(1e-7 + 1e-23, -2.0 + 1e-15),
            2 => DVec2::new((0.1 + 0.2) * 5.0, 1.0 / 3.0),
            _ => {
                let rho = 1.0 + rng.random::<f64>() * 38.0;
                let th = rng.random::<f64>() * std::f64::consts::TAU;
                DVec2::new(rho * th.cos(), rho * th.sin())
            }
        };
        pos.push(p);
        radius.push(if i % 2 == 0 {
            0.45
        } else {
            0.65 * (1.0 + 1e-3 * rng.random::<f64>())
        });
    }
    Config::new(pos, radius, 0.65 * 1.15, r_out).unwrap()
}

fn full_meta() -> Metadata {
    let mut provenance = BTreeMap::new();
    provenance.insert("command".to_string(), "amorph pack --n 7".to_string());
    provenance.insert("note".to_string(), "ünïcode ✓".to_string());
    Metadata {
        seed: Some(u64::MAX - 3),
        n: Some(7),
        target: Some(Target::Pressure {
            p: 0.41,
            rel_tol: 0.01,
        }),
        contact: Some(ContactParams {
            kn: 2e5,
            wall_reff: WallReff::Lammps,
            skin: 0.3,
            wall_kn_factor: 5.0,
        }),
        f_tol: Some(1e-6),
        provenance,
        ..Metadata::new()
    }
}

fn assert_bitwise_eq(a: &Config, b: &Config) {
    assert_eq!(a.n(), b.n());
    assert_eq!(a.r_in.to_bits(), b.r_in.to_bits());
    assert_eq!(a.r_out.to_bits(), b.r_out.to_bits());
    for i in 0..a.n() {
        assert_eq!(a.pos[i].x.to_bits(), b.pos[i].x.to_bits(), "x of disk {i}");
        assert_eq!(a.pos[i].y.to_bits(), b.pos[i].y.to_bits(), "y of disk {i}");
        assert_eq!(
            a.radius[i].to_bits(),
            b.radius[i].to_bits(),
            "R of disk {i}"
        );
    }
}

// ---------------------------------------------------------------------------------------
// CBOR

#[test]
fn config_file_round_trips_to_identical_bytes() {
    let d = scratch("cbor_round_trip");
    let file = ConfigFile::new(awkward_config(57, 3), full_meta());
    let p1 = d.join("a.cbor");
    io::write_config(&p1, &file).unwrap();
    let back = io::read_config(&p1).unwrap();
    assert_eq!(back, file);
    assert_bitwise_eq(&back.config, &file.config);
    let p2 = d.join("b.cbor");
    io::write_config(&p2, &back).unwrap();
    let (b1, b2) = (std::fs::read(&p1).unwrap(), std::fs::read(&p2).unwrap());
    assert_eq!(b1, b2, "write → read → write must give the same bytes");
    assert_eq!(b1, io::encode_config(&file).unwrap());
    assert_eq!(back.magic, "amorph-config");
    assert_eq!(back.format_version, 1);
    assert_eq!(
        back.meta.created_by.as_deref(),
        Some(concat!("amorph ", env!("CARGO_PKG_VERSION")))
    );
}

#[test]
fn config_file_without_metadata_round_trips() {
    let d = scratch("cbor_no_meta");
    let file = ConfigFile::new(awkward_config(4, 9), Metadata::default());
    let p = d.join("c.cbor");
    io::write_config(&p, &file).unwrap();
    assert_eq!(io::read_config(&p).unwrap(), file);
}

#[derive(Debug, PartialEq, Serialize, Deserialize)]
struct Checkpoint {
    magic: String,
    format_version: u32,
    step: u64,
    energies: Vec<f64>,
}

#[test]
fn generic_cbor_helpers_round_trip_and_check_headers() {
    let d = scratch("cbor_generic");
    let cp = Checkpoint {
        magic: "amorph-checkpoint".into(),
        format_version: 3,
        step: 42,
        energies: vec![1.5, -0.0, f64::MIN_POSITIVE, 1e300],
    };
    let p = d.join("cp.cbor");
    io::write_cbor_atomic(&p, &cp).unwrap();
    let back: Checkpoint = io::read_cbor(&p).unwrap();
    assert_eq!(back, cp);
    let back: Checkpoint = io::read_cbor_versioned(&p, "amorph-checkpoint", 3).unwrap();
    assert_eq!(back, cp);
    // the same file is not a configuration, nor a checkpoint of another version
    let e = io::read_config(&p).unwrap_err();
    assert!(
        matches!(&e, IoError::NotAmorph { found, .. } if found.contains("amorph-checkpoint")),
        "{e}"
    );
    let e = io::read_cbor_versioned::<Checkpoint>(&p, "amorph-checkpoint", 4).unwrap_err();
    assert!(
        matches!(
            e,
            IoError::UnsupportedVersion {
                found: 3,
                supported: 4,
                ..
            }
        ),
        "{e}"
    );
    // right header, wrong shape
    let e = io::read_cbor::<ConfigFile>(&p).unwrap_err();
    assert!(matches!(e, IoError::Malformed { .. }), "{e}");
}

#[test]
fn trailing_bytes_are_corruption() {
    let d = scratch("cbor_trailing");
    let mut bytes =
        io::encode_config(&ConfigFile::new(awkward_config(3, 1), Metadata::new())).unwrap();
    bytes.push(0);
    let p = d.join("t.cbor");
    std::fs::write(&p, &bytes).unwrap();
    let e = io::read_config(&p).unwrap_err();
    assert!(
        matches!(&e, IoError::Corrupt { detail, .. } if detail.contains("after the end")),
        "{e}"
    );
}

// ---------------------------------------------------------------------------------------
// LAMMPS

#[test]
fn lammps_write_read_is_bitwise_identical() {
    let d = scratch("lammps_round_trip");
    let cfg = awkward_config(101, 5);
    let p = d.join("x.data");
    io::write_lammps_data(&p, &cfg).unwrap();
    // r_out from the title note
    let back = io::read_lammps_data(&p, None).unwrap();
    assert_bitwise_eq(&back.config, &cfg);
    assert_eq!(back.ids, (1..=101).collect::<Vec<u64>>());
    assert_eq!(back.central_id, 102);
    // an explicit r_out wins over the note
    let back = io::read_lammps_data(&p, Some(50.0)).unwrap();
    assert_eq!(back.config.r_out, 50.0);
    assert_eq!(back.config.pos, cfg.pos);
}

#[test]
fn lammps_writer_layout_is_what_read_data_expects() {
    let cfg = Config::new(
        vec![DVec2::new(1.5, 0.25), DVec2::new(-2.0, 1.0)],
        vec![0.45, 0.65],
        0.65,
        4.0,
    )
    .unwrap();
    let text = io::format_lammps_data(&cfg);
    let lines: Vec<&str> = text.lines().collect();
    assert!(lines.contains(&"3 atoms"));
    assert!(lines.contains(&"2 atom types"));
    assert!(lines.contains(&"-4.0 4.0 xlo xhi"));
    assert!(lines.contains(&"-4.0 4.0 ylo yhi"));
    assert!(lines.contains(&"-0.5 0.5 zlo zhi"));
    let at = lines.iter().position(|l| *l == "Atoms # sphere").unwrap();
    let atoms: Vec<Vec<&str>> = lines[at + 1..]
        .iter()
        .filter(|l| !l.trim().is_empty())
        .map(|l| l.split_whitespace().collect())
        .collect();
    assert_eq!(atoms.len(), 3);
    for (k, a) in atoms.iter().enumerate() {
        assert_eq!(a.len(), 10);
        assert_eq!(a[0], (k + 1).to_string());
        assert_eq!(
            a[1],
            if k < 2 { "1" } else { "2" },
            "type of atom {}",
            k + 1
        );
        // LAMMPS: mass = density · (4/3)π (d/2)³ must be 1
        let dia: f64 = a[2].parse().unwrap();
        let rho: f64 = a[3].parse().unwrap();
        let m = rho * 4.0 / 3.0 * std::f64::consts::PI * (dia / 2.0).powi(3);
        assert!((m - 1.0).abs() < 1e-14, "mass of atom {} is {m}", k + 1);
        assert_eq!(a[6], "0.0");
        assert_eq!(&a[7..], ["0", "0", "0"]);
    }
    assert_eq!(
        &atoms[2][4..6],
        ["0.0", "0.0"],
        "central disk at the origin"
    );
    assert_eq!(atoms[2][2], "1.3");
}

#[test]
fn fixture_reads_as_documented() {
    let p = data_dir().join("fixtures/annulus3.data");
    let d = io::read_lammps_data(&p, Some(3.0)).unwrap();
    let c = &d.config;
    assert_eq!(d.ids, vec![1, 2, 3]);
    assert_eq!(d.central_id, 4);
    assert_eq!((c.r_in, c.r_out), (0.65, 3.0));
    assert_eq!(c.radius, vec![0.45, 0.65, 0.45]);
    assert_eq!(
        c.pos,
        vec![
            DVec2::new(1.0, 0.0),
            DVec2::new(0.0, -2.0),
            DVec2::new(-2.6, 0.0)
        ]
    );
    // the documented energy: one central-disk contact (δ = 0.1), one wall contact (δ = 0.05)
    let (obs, counts) = observe(c, ContactParams::default()).unwrap();
    let kn = 2e5;
    let e = 0.4
        * kn
        * ((0.65f64 * 0.45 / 1.1).sqrt() * 0.1f64.powf(2.5) + 0.45f64.sqrt() * 0.05f64.powf(2.5));
    assert!((obs.energy - e).abs() <= 1e-12 * e, "{} vs {e}", obs.energy);
    assert_eq!(counts, vec![1, 0, 1]);
    // the same through read_any (content detection)
    let l = io::read_any(&p, Some(3.0)).unwrap();
    assert_eq!(l.format, Format::Lammps);
    assert_eq!(&l.config, c);
    assert!(l.meta.is_none());
}

#[test]
fn lammps_reader_is_robust_to_order_comments_and_sections() {
    let cfg = awkward_config(20, 11);
    let text = io::format_lammps_data(&cfg);
    // reverse the atom lines, sprinkle comments, add header keywords and sections
    let mut out = String::new();
    let mut atom_lines = Vec::new();
    let mut in_atoms = false;
    for l in text.lines() {
        if l.starts_with("Atoms") {
            in_atoms = true;
            out.push_str("Masses\n\n1 1.0\n2 1.0\n\n# the atoms follow\n");
            out.push_str("Atoms    #   sphere  \n\n");
            continue;
        }
        if in_atoms && !l.trim().is_empty() {
            atom_lines.push(l.to_string());
            continue;
        }
        out.push_str(l);
        if l.ends_with("atom types") {
            out.push_str("   # a comment after a keyword\n0 bonds\n0.0 0.0 0.0 xy xz yz");
        }
        out.push('\n');
    }
    for l in atom_lines.iter().rev() {
        out.push_str(l);
        out.push_str("   # trailing comment\n\n");
    }
    // a Velocities section (one line per atom, in reverse id order, central disk included)
    out.push_str("\nVelocities # with a comment\n\n");
    for id in (1..=21u64).rev() {
        out.push_str(&format!("{id} {}.5 -{id}e-3 0 0.1 0.2 0.3\n", id));
    }
    out.push_str("\nBonds\n\n");
    let d = io::parse_lammps_data(&out, Path::new("mem.data"), None).unwrap();
    assert_bitwise_eq(&d.config, &cfg);
    let v = d.velocities.expect("the Velocities section");
    assert_eq!(v.len(), 20, "the central disk's velocity is not kept");
    for (k, vk) in v.iter().enumerate() {
        let vy: f64 = format!("-{}e-3", k + 1).parse().unwrap();
        assert_eq!(
            *vk,
            DVec2::new(k as f64 + 1.5, vy),
            "velocity of atom {}",
            k + 1
        );
    }
}

fn parse_err(text: &str, r_out: Option<f64>) -> IoError {
    io::parse_lammps_data(text, Path::new("mem.data"), r_out).unwrap_err()
}

const HEAD: &str = "title\n\n3 atoms\n2 atom types\n-3 3 xlo xhi\n-3 3 ylo yhi\n-0.5 0.5 zlo zhi\n\nAtoms # sphere\n\n";

#[test]
fn lammps_reader_names_each_problem() {
    // duplicate id
    let e = parse_err(
        &format!("{HEAD}1 1 0.9 1 1.0 0 0\n1 1 0.9 1 -1.5 0 0\n3 2 1.3 1 0 0 0\n"),
        Some(3.0),
    );
    assert!(
        matches!(&e, IoError::Lammps { line: 12, msg, .. } if msg.contains("appears twice")),
        "{e}"
    );
    // two atoms at the origin
    let e = parse_err(
        &format!("{HEAD}1 1 0.9 1 0 0 0\n2 1 0.9 1 -1.5 0 0\n3 2 1.3 1 0 0 0\n"),
        Some(3.0),
    );
    assert!(e.to_string().contains("both at the origin"), "{e}");
    // 3D position
    let e = parse_err(
        &format!("{HEAD}1 1 0.9 1 1.0 0 0.5\n2 1 0.9 1 -1.5 0 0\n3 2 1.3 1 0 0 0\n"),
        Some(3.0),
    );
    assert!(
        matches!(&e, IoError::Lammps { line: 11, msg, .. } if msg.contains("z = 0.5")),
        "{e}"
    );
    // non-zero image flag
    let e = parse_err(
        &format!("{HEAD}1 1 0.9 1 1.0 0 0 0 1 0\n2 1 0.9 1 -1.5 0 0\n3 2 1.3 1 0 0 0\n"),
        Some(3.0),
    );
    assert!(e.to_string().contains("image flag 1"), "{e}");
    // wrong column count
    let e = parse_err(
        &format!("{HEAD}1 1 0.9 1 1.0 0\n2 1 0.9 1 -1.5 0 0\n3 2 1.3 1 0 0 0\n"),
        Some(3.0),
    );
    assert!(e.to_string().contains("7 or 10 columns"), "{e}");
    // zero diameter (a point particle)
    let e = parse_err(
        &format!("{HEAD}1 1 0 1 1.0 0 0\n2 1 0.9 1 -1.5 0 0\n3 2 1.3 1 0 0 0\n"),
        Some(3.0),
    );
    assert!(e.to_string().contains("positive diameter"), "{e}");
    // an unknown line between sections
    let e = parse_err(
        &format!("{HEAD}1 1 0.9 1 1.0 0 0\nfoo bar\n3 2 1.3 1 0 0 0\n"),
        Some(3.0),
    );
    assert!(matches!(&e, IoError::Lammps { line: 12, .. }), "{e}");
    // no Atoms section at all
    let e = parse_err("title\n\n3 atoms\n", Some(3.0));
    assert!(e.to_string().contains("no Atoms section"), "{e}");
    // a disk outside the wall is an invalid configuration, passed through from the engine
    let e = parse_err(
        &format!("{HEAD}1 1 0.9 1 1.0 0 0\n2 1 0.9 1 -1.5 0 0\n3 2 1.3 1 0 0 0\n"),
        Some(0.5),
    );
    assert!(
        matches!(
            &e,
            IoError::InvalidConfig {
                error: ContactError::BadGeometry { .. },
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("need 0 < r_in < r_out"), "{e}");
    // and the good version of the same text reads
    let ok = io::parse_lammps_data(
        &format!("{HEAD}1 1 0.9 1 1.0 0 0\n2 1 0.9 1 -1.5 0 0\n3 2 1.3 1 0 0 0\n"),
        Path::new("mem.data"),
        Some(3.0),
    )
    .unwrap();
    assert_eq!(ok.config.n(), 2);
}

// ---------------------------------------------------------------------------------------
// the bad-input corpus

#[test]
fn bad_corpus_truncated_cbor() {
    let e = io::read_any(&bad("truncated.cbor"), None).unwrap_err();
    assert!(
        matches!(&e, IoError::Corrupt { detail, .. } if detail.contains("truncated")),
        "{e}"
    );
    let m = e.to_string();
    assert!(
        m.contains("truncated or corrupt CBOR") && m.contains("re-generate"),
        "{m}"
    );
}

#[test]
fn bad_corpus_wrong_magic() {
    let e = io::read_any(&bad("wrong_magic.cbor"), None).unwrap_err();
    assert!(
        matches!(&e, IoError::NotAmorph { expected, .. } if expected == "amorph-config"),
        "{e}"
    );
    assert!(e.to_string().contains("\"not-amorph\""), "{e}");
}

#[test]
fn bad_corpus_wrong_version() {
    let e = io::read_any(&bad("wrong_version.cbor"), None).unwrap_err();
    assert!(
        matches!(
            e,
            IoError::UnsupportedVersion {
                found: 99,
                supported: 1,
                ..
            }
        ),
        "{e}"
    );
    let m = e.to_string();
    assert!(
        m.contains("version 99") && m.contains("reads version 1"),
        "{m}"
    );
}

#[test]
fn bad_corpus_invalid_config() {
    let e = io::read_any(&bad("invalid_config.cbor"), None).unwrap_err();
    assert!(
        matches!(
            &e,
            IoError::InvalidConfig {
                error: ContactError::BadRadius { index: 1, .. },
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("radii must be positive"), "{e}");
}

#[test]
fn bad_corpus_no_central_disk() {
    let e = io::read_any(&bad("no_central.data"), Some(3.0)).unwrap_err();
    assert!(matches!(e, IoError::NoCentralDisk { .. }), "{e}");
    assert!(e.to_string().contains("origin"), "{e}");
}

#[test]
fn bad_corpus_malformed_atoms_line() {
    let e = io::read_any(&bad("malformed_atoms.data"), Some(3.0)).unwrap_err();
    assert!(
        matches!(&e, IoError::Lammps { line: 10, msg, .. } if msg.contains("\"zero\"")),
        "{e}"
    );
    assert!(e.to_string().contains("malformed_atoms.data:10:"), "{e}");
}

#[test]
fn bad_corpus_missing_r_out() {
    let p = bad("missing_r_out.data");
    let e = io::read_any(&p, None).unwrap_err();
    assert!(matches!(e, IoError::MissingROut { .. }), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("r_out") && msg.contains("pass it to the reader"),
        "{msg}"
    );
    assert!(!msg.contains("--"), "a library error names no flag: {msg}");
    // given r_out, the same file is fine
    let l = io::read_any(&p, Some(3.0)).unwrap();
    assert_eq!(l.config.n(), 1);
}

#[test]
fn bad_corpus_wrong_atom_style() {
    let e = io::read_any(&bad("wrong_atom_style.data"), None).unwrap_err();
    assert!(e.to_string().contains("atom_style \"atomic\""), "{e}");
}

#[test]
fn bad_corpus_count_mismatch() {
    let e = io::read_any(&bad("count_mismatch.data"), None).unwrap_err();
    assert!(
        matches!(&e, IoError::Lammps { line: 3, msg, .. } if msg.contains("3 atoms")),
        "{e}"
    );
}

#[test]
fn empty_file_is_named() {
    let d = scratch("empty");
    let p = d.join("empty.cbor");
    std::fs::write(&p, b"").unwrap();
    assert!(matches!(
        io::read_any(&p, None).unwrap_err(),
        IoError::Empty { .. }
    ));
    let e = io::read_any(&d.join("does-not-exist"), None).unwrap_err();
    assert!(matches!(&e, IoError::Io { action: "read", .. }), "{e}");
}

/// The CBOR part of the corpus as committed; `cargo test -p amorph-io --test io --
/// --ignored regenerate_bad_cbor` rewrites it (the bytes depend only on this code).
fn bad_cbor_files() -> Vec<(&'static str, Vec<u8>)> {
    #[derive(Serialize)]
    struct Header<'a> {
        magic: &'a str,
        format_version: u32,
        config: &'a Config,
    }
    let cfg = Config::new(
        vec![DVec2::new(1.5, 0.0), DVec2::new(-2.0, 0.5)],
        vec![0.45, 0.65],
        0.65,
        4.0,
    )
    .unwrap();
    let good = io::encode_config(&ConfigFile::new(cfg.clone(), Metadata::default())).unwrap();
    assert_eq!(
        io::decode_config(&good, Path::new("good")).unwrap().config,
        cfg
    );
    let truncated = good[..good.len() / 2].to_vec();
    let wrong_magic = io::to_cbor_bytes(&Header {
        magic: "not-amorph",
        format_version: 1,
        config: &cfg,
    })
    .unwrap();
    let wrong_version = io::to_cbor_bytes(&Header {
        magic: "amorph-config",
        format_version: 99,
        config: &cfg,
    })
    .unwrap();
    let mut bad_cfg = cfg.clone();
    bad_cfg.radius[1] = -0.65;
    let invalid = io::encode_config(&ConfigFile::new(bad_cfg, Metadata::default())).unwrap();
    // one bit flipped in a float of the positions: still valid CBOR of the right shape,
    // only the checksum tells
    let mut damaged = good.clone();
    let at = damaged.len() / 2;
    damaged[at] ^= 0x01;
    vec![
        ("damaged.cbor", damaged),
        ("truncated.cbor", truncated),
        ("wrong_magic.cbor", wrong_magic),
        ("wrong_version.cbor", wrong_version),
        ("invalid_config.cbor", invalid),
    ]
}

#[test]
#[ignore = "rewrites data/bad/*.cbor"]
fn regenerate_bad_cbor() {
    for (name, bytes) in bad_cbor_files() {
        std::fs::write(bad(name), bytes).unwrap();
    }
}

#[test]
fn bad_cbor_corpus_is_current() {
    for (name, bytes) in bad_cbor_files() {
        assert_eq!(
            std::fs::read(bad(name)).unwrap(),
            bytes,
            "data/bad/{name} is stale: run the ignored test regenerate_bad_cbor"
        );
    }
}

// ---------------------------------------------------------------------------------------
// either format

#[test]
fn read_any_detects_both_formats() {
    let d = scratch("read_any");
    let cfg = awkward_config(30, 2);
    let (pc, pl) = (d.join("x.cbor"), d.join("x.data"));
    io::write_any(&pc, Format::Cbor, &cfg, &full_meta()).unwrap();
    io::write_any(&pl, Format::Lammps, &cfg, &full_meta()).unwrap();
    // content, not the extension, decides
    let (qc, ql) = (d.join("x_cbor.bin"), d.join("x_lammps.bin"));
    std::fs::rename(&pc, &qc).unwrap();
    std::fs::rename(&pl, &ql).unwrap();
    let a = io::read_any(&qc, None).unwrap();
    let b = io::read_any(&ql, None).unwrap();
    assert_eq!((a.format, b.format), (Format::Cbor, Format::Lammps));
    assert_eq!(a.meta, Some(full_meta()));
    assert_bitwise_eq(&a.config, &cfg);
    assert_bitwise_eq(&b.config, &cfg);
    // --r-out on a CBOR file replaces the wall radius, positions untouched
    let c = io::read_any(&qc, Some(45.0)).unwrap();
    assert_eq!(c.config.r_out, 45.0);
    assert_eq!(c.config.pos, cfg.pos);
}

// ---------------------------------------------------------------------------------------
// atomic writes

#[test]
fn atomic_write_leaves_no_temporary_file() {
    let d = scratch("atomic_clean");
    let p = d.join("out.cbor");
    io::write_atomic(&p, b"first").unwrap();
    io::write_atomic(&p, b"second, longer").unwrap();
    assert_eq!(std::fs::read(&p).unwrap(), b"second, longer");
    assert_eq!(dir_entries(&d), vec!["out.cbor"]);
    // a target in a missing directory fails cleanly
    let e = io::write_atomic(&d.join("missing/out.cbor"), b"x").unwrap_err();
    assert!(matches!(e, IoError::Io { .. }), "{e}");
    assert_eq!(dir_entries(&d), vec!["out.cbor"]);
}

/// Serialises a few fields, then fails: a writer that streamed into the target would
/// leave it half-written.
struct FailsHalfway;
impl Serialize for FailsHalfway {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::{Error, SerializeStruct};
        let mut st = s.serialize_struct("FailsHalfway", 3)?;
        st.serialize_field("magic", "amorph-config")?;
        st.serialize_field("format_version", &1u32)?;
        let _ = st;
        Err(S::Error::custom("deliberate failure halfway"))
    }
}

#[test]
fn failed_write_never_touches_the_target() {
    let d = scratch("atomic_fail");
    let p = d.join("out.cbor");
    let good = ConfigFile::new(awkward_config(5, 4), Metadata::new());
    io::write_config(&p, &good).unwrap();
    let before = std::fs::read(&p).unwrap();
    let e = io::write_cbor_atomic(&p, &FailsHalfway).unwrap_err();
    assert!(e.to_string().contains("deliberate failure"), "{e}");
    assert_eq!(std::fs::read(&p).unwrap(), before);
    assert_eq!(dir_entries(&d), vec!["out.cbor"]);
    assert_eq!(io::read_config(&p).unwrap(), good);
}

#[test]
fn concurrent_reader_never_sees_a_partial_file() {
    let d = scratch("atomic_concurrent");
    let p = d.join("big.bin");
    let a = vec![b'a'; 1 << 18];
    let b = vec![b'b'; (1 << 18) + 4096];
    io::write_atomic(&p, &a).unwrap();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let reader = {
        let (p, stop) = (p.clone(), stop.clone());
        let (a, b) = (a.clone(), b.clone());
        std::thread::spawn(move || {
            let mut reads = 0;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let got = std::fs::read(&p).unwrap();
                assert!(got == a || got == b, "partial file of {} bytes", got.len());
                reads += 1;
            }
            reads
        })
    };
    for k in 0..100 {
        io::write_atomic(&p, if k % 2 == 0 { &b } else { &a }).unwrap();
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let reads = reader.join().unwrap();
    assert!(reads > 0);
    assert_eq!(dir_entries(&d), vec!["big.bin"]);
}

/// Library errors say what is wrong in the library's terms and name no command-line flag
/// (the binary adds its flags when it prints them): every file of the bad corpus.
#[test]
fn bad_corpus_messages_name_no_flag() {
    let mut entries: Vec<_> = std::fs::read_dir(data_dir().join("bad"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    assert!(entries.len() >= 10);
    for p in entries {
        if let Err(e) = io::read_any(&p, None) {
            let msg = e.to_string();
            assert!(!msg.contains("--"), "{}: {msg}", p.display());
        }
    }
}
