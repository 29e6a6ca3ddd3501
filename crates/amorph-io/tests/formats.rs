//! Tests of the format features added with amorph-io: velocities, extended XYZ,
//! checksums, writing to FIFOs and standard output, plausibility checks, the CSV tables,
//! and the bad-input corpus as a whole.

use std::path::{Path, PathBuf};

use amorph_contact::Config;
use amorph_continuum::Profile;
use amorph_io::{self as io, ConfigFile, Format, IoError, Metadata, XyzColumn};
use glam::DVec2;
use serde::{Deserialize, Serialize};

fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("amorph-io-formats")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn small_config() -> Config {
    Config::new(
        vec![
            DVec2::new(1.5, 0.25),
            DVec2::new(-2.0, 1.0 / 3.0),
            DVec2::new(0.1 + 0.2, -3.0),
        ],
        vec![0.45, 0.65, 0.45],
        0.65,
        4.0,
    )
    .unwrap()
}

fn velocities() -> Vec<DVec2> {
    vec![
        DVec2::new(0.1, -0.2),
        DVec2::new(-0.0, 1e-300),
        DVec2::new(1.0 / 7.0, 3e5),
    ]
}

fn bits(v: &[DVec2]) -> Vec<(u64, u64)> {
    v.iter().map(|p| (p.x.to_bits(), p.y.to_bits())).collect()
}

// ---------------------------------------------------------------------------------------
// velocities

#[test]
fn velocities_round_trip_in_every_readable_format() {
    let d = scratch("velocities");
    let cfg = small_config();
    let v = velocities();
    for (name, format) in [("v.cbor", Format::Cbor), ("v.data", Format::Lammps)] {
        let p = d.join(name);
        io::write_any_with(&p, format, &cfg, &Metadata::new(), Some(&v)).unwrap();
        let l = io::read_any(&p, None).unwrap();
        assert_eq!(l.config, cfg, "{name}");
        assert_eq!(
            bits(l.velocities.as_deref().unwrap()),
            bits(&v),
            "{name}: velocities must read back bitwise"
        );
        // and without velocities, none come back
        io::write_any(&p, format, &cfg, &Metadata::new()).unwrap();
        assert_eq!(io::read_any(&p, None).unwrap().velocities, None, "{name}");
    }
    // the wrong number of velocities is refused before anything is written
    let p = d.join("short.cbor");
    let e =
        io::write_any_with(&p, Format::Cbor, &cfg, &Metadata::new(), Some(&v[..2])).unwrap_err();
    assert!(e.to_string().contains("2 velocities for 3"), "{e}");
    assert!(!p.exists());
}

#[test]
fn lammps_velocities_section_is_atom_style_sphere() {
    let text = io::format_lammps_data_with(&small_config(), Some(&velocities()));
    let at = text.lines().position(|l| l == "Velocities").unwrap();
    let rows: Vec<Vec<&str>> = text
        .lines()
        .skip(at + 1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| l.split_whitespace().collect())
        .collect();
    assert_eq!(
        rows.len(),
        4,
        "one line per atom, the central disk included"
    );
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(r.len(), 7, "id vx vy vz omegax omegay omegaz");
        assert_eq!(r[0], (k + 1).to_string());
        assert_eq!(&r[3..], ["0.0", "0.0", "0.0", "0.0"]);
    }
    assert_eq!(
        &rows[3][1..3],
        ["0.0", "0.0"],
        "the central disk is at rest"
    );
}

#[test]
fn old_config_files_without_velocities_or_checksum_still_read() {
    // a configuration file as written before velocities and checksums existed
    #[derive(Serialize)]
    struct V1<'a> {
        magic: &'a str,
        format_version: u32,
        config: &'a Config,
        meta: &'a Metadata,
    }
    let cfg = small_config();
    let bytes = io::to_cbor_bytes(&V1 {
        magic: "amorph-config",
        format_version: 1,
        config: &cfg,
        meta: &Metadata::new(),
    })
    .unwrap();
    let f = io::decode_config(&bytes, Path::new("old.cbor")).unwrap();
    assert_eq!(f.config, cfg);
    assert_eq!(f.velocities, None);
    // the same file with a field this build does not know is refused: a damaged
    // checksum key must not pass a file off as an old one
    #[derive(Serialize)]
    struct Odd<'a> {
        magic: &'a str,
        format_version: u32,
        config: &'a Config,
        meta: &'a Metadata,
        crc3z: u32,
    }
    let bytes = io::to_cbor_bytes(&Odd {
        magic: "amorph-config",
        format_version: 1,
        config: &cfg,
        meta: &Metadata::new(),
        crc3z: 7,
    })
    .unwrap();
    let e = io::decode_config(&bytes, Path::new("odd.cbor")).unwrap_err();
    assert!(matches!(e, IoError::Damaged { .. }), "{e}");
    assert!(e.to_string().contains("crc3z"), "{e}");
}

// ---------------------------------------------------------------------------------------
// checksums

fn assert_every_flip_is_refused(good: &[u8], decode: impl Fn(&[u8]) -> Result<(), IoError>) {
    decode(good).expect("the undamaged bytes read");
    let mut damaged_msgs = 0;
    for i in 0..good.len() {
        for mask in [0x01u8, 0x10, 0x80, 0xFF] {
            let mut b = good.to_vec();
            b[i] ^= mask;
            match decode(&b) {
                Ok(()) => panic!("byte {i} ^ {mask:#04x} of {} was accepted", good.len()),
                Err(IoError::Damaged { .. }) => damaged_msgs += 1,
                Err(_) => {}
            }
        }
    }
    // the checksum, checked first, names almost every flip as damage
    assert!(
        damaged_msgs >= 4 * (good.len() - 11),
        "{damaged_msgs} of {} flips reported as damage",
        4 * good.len()
    );
}

#[test]
fn every_flipped_byte_of_a_config_file_is_refused() {
    let file = ConfigFile::new(small_config(), Metadata::new()).with_velocities(Some(velocities()));
    let good = io::encode_config(&file).unwrap();
    assert_every_flip_is_refused(&good, |b| {
        io::decode_config(b, Path::new("x.cbor")).map(|f| assert_eq!(f, file))
    });
    // the message says what happened and what to do
    let mut b = good.clone();
    b[40] ^= 4;
    let m = io::decode_config(&b, Path::new("runs/x.cbor"))
        .unwrap_err()
        .to_string();
    assert!(
        m.contains("runs/x.cbor is damaged") && m.contains("Delete it"),
        "{m}"
    );
}

#[derive(Debug, PartialEq, Serialize, Deserialize)]
struct Checkpoint {
    magic: String,
    format_version: u32,
    stage: String,
    config: Config,
    work: f64,
}

#[test]
fn every_flipped_byte_of_a_checkpoint_is_refused() {
    let d = scratch("checkpoint");
    let cp = Checkpoint {
        magic: "amorph-checkpoint".into(),
        format_version: 1,
        stage: "eps-0.2500-inflate".into(),
        config: small_config(),
        work: 1.0 / 3.0,
    };
    let p = d.join("cp.cbor");
    io::write_cbor_atomic(&p, &cp).unwrap();
    let good = std::fs::read(&p).unwrap();
    assert_eq!(good, io::encode_cbor_checked(&cp).unwrap());
    assert_every_flip_is_refused(&good, |b| {
        io::decode_cbor_versioned::<Checkpoint>(b, &p, "amorph-checkpoint", 1)
            .map(|c| assert_eq!(c, cp))
    });
    // truncations are refused too
    for n in 0..good.len() {
        assert!(
            io::decode_cbor_versioned::<Checkpoint>(&good[..n], &p, "amorph-checkpoint", 1)
                .is_err(),
            "truncated to {n} bytes"
        );
    }
    // read_cbor verifies as well
    let mut b = good.clone();
    b[good.len() / 2] ^= 1;
    std::fs::write(&p, &b).unwrap();
    let e = io::read_cbor::<Checkpoint>(&p).unwrap_err();
    assert!(matches!(e, IoError::Damaged { .. }), "{e}");
}

#[test]
fn checksum_is_the_last_entry_and_deterministic() {
    let file = ConfigFile::new(small_config(), Metadata::new());
    let a = io::encode_config(&file).unwrap();
    assert_eq!(a, io::encode_config(&file).unwrap());
    let n = a.len();
    assert_eq!(&a[n - 11..n - 4], b"\x65crc32\x44");
    assert_eq!(
        u32::from_be_bytes(a[n - 4..].try_into().unwrap()),
        crc32fast::hash(&a[..n - 4])
    );
    // a value that is not a map cannot carry one
    assert!(io::encode_cbor_checked(&vec![1.0, 2.0]).is_err());
}

/// The checksummed encoding writes the value straight to bytes and rewrites the map's
/// head; building it as a `ciborium::Value` tree (the way it was written before, kept as
/// `encode_cbor_checked_via_value`) must give the same bytes, so that files and their
/// checksums do not change. Maps of 23 → 24 and 255 → 256 entries change the head's
/// length when the checksum entry is counted.
#[test]
fn direct_encoding_is_the_value_trees() {
    use std::collections::BTreeMap;
    fn same<T: Serialize + ?Sized>(v: &T, what: &str) {
        let direct = io::encode_cbor_checked(v).unwrap();
        assert_eq!(
            direct,
            io::encode_cbor_checked_via_value(v).unwrap(),
            "{what}"
        );
    }
    let mut meta = Metadata::new();
    meta.seed = Some(7);
    meta.f_tol = Some(1e-6);
    meta.provenance
        .insert("command".into(), "amorph pack --n 3 ≥ é".into());
    let file = ConfigFile::new(small_config(), meta).with_velocities(Some(velocities()));
    same(&file, "a configuration file with velocities");
    same(
        &ConfigFile::new(small_config(), Metadata::default()),
        "one without",
    );
    same(
        &Checkpoint {
            magic: "amorph-checkpoint".into(),
            format_version: 1,
            stage: "eps-0.2500-inflate".into(),
            config: small_config(),
            work: f64::NAN,
        },
        "a checkpoint",
    );
    for n in [0usize, 1, 22, 23, 24, 254, 255, 256, 65_535, 65_536] {
        let m: BTreeMap<String, f64> = (0..n)
            .map(|i| (format!("k{i:06}"), i as f64 / 3.0))
            .collect();
        same(&m, &format!("a map of {n} entries"));
        // read back (checksum verified) with the checksum entry as one more entry
        let d = scratch(&format!("map-{n}"));
        let p = d.join("m.cbor");
        io::write_cbor_atomic(&p, &m).unwrap();
        let mut back: BTreeMap<String, ciborium::Value> = io::read_cbor(&p).unwrap();
        assert!(back.remove("crc32").is_some());
        assert_eq!(back.len(), n);
    }
    // a map of unknown length (serde's flatten) takes the tree's path
    #[derive(Serialize)]
    struct Inner {
        a: f64,
    }
    #[derive(Serialize)]
    struct Outer {
        #[serde(flatten)]
        inner: Inner,
        b: Vec<u8>,
    }
    same(
        &Outer {
            inner: Inner { a: 0.5 },
            b: vec![1, 2],
        },
        "flatten",
    );
    // a value with its own checksum field is refused on both paths
    let m: BTreeMap<String, u8> = [("crc32".to_string(), 1)].into();
    assert!(io::encode_cbor_checked(&m).is_err());
    assert!(io::encode_cbor_checked_via_value(&m).is_err());
}

/// A file of the right kind whose value has the wrong shape names the field: r_out
/// written as a string (checksum recomputed, so only the shape is wrong).
#[test]
fn a_malformed_field_is_named() {
    let good = io::encode_config(&ConfigFile::new(small_config(), Metadata::new())).unwrap();
    let key = b"\x65r_out";
    let at = good.windows(key.len()).position(|w| w == key).unwrap() + key.len();
    // the float as written: half, single or double precision, whichever is exact
    let len = match good[at] {
        0xf9 => 3,
        0xfa => 5,
        0xfb => 9,
        h => panic!("r_out is not a float (head {h:#x})"),
    };
    let mut bad = good[..at].to_vec();
    bad.push(0x68);
    bad.extend_from_slice(b"abcdefgh");
    bad.extend_from_slice(&good[at + len..]);
    let n = bad.len();
    let crc = crc32fast::hash(&bad[..n - 4]);
    bad[n - 4..].copy_from_slice(&crc.to_be_bytes());
    let e = io::decode_config(&bad, Path::new("bad.cbor")).unwrap_err();
    match &e {
        IoError::Malformed { detail, .. } => {
            assert!(detail.starts_with("config.r_out: invalid type"), "{detail}")
        }
        other => panic!("expected Malformed, got {other}"),
    }
    // and the next decode on the thread does not inherit the path
    assert!(io::decode_config(&good, Path::new("good.cbor")).is_ok());
}

// ---------------------------------------------------------------------------------------
// extended XYZ

/// A minimal extended-XYZ reader: the Properties columns and the rows, split by them.
struct Xyz {
    header: String,
    columns: Vec<(String, char, usize)>,
    rows: Vec<Vec<String>>,
}

fn parse_xyz(text: &str) -> Xyz {
    let mut lines = text.lines();
    let n: usize = lines.next().unwrap().trim().parse().unwrap();
    let header = lines.next().unwrap().to_string();
    let props = header
        .split_whitespace()
        .find_map(|kv| kv.strip_prefix("Properties="))
        .expect("a Properties= key");
    let parts: Vec<&str> = props.split(':').collect();
    assert_eq!(parts.len() % 3, 0, "name:type:count triples");
    let columns: Vec<(String, char, usize)> = parts
        .chunks(3)
        .map(|c| {
            (
                c[0].to_string(),
                c[1].chars().next().unwrap(),
                c[2].parse().unwrap(),
            )
        })
        .collect();
    let width: usize = columns.iter().map(|c| c.2).sum();
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split_whitespace().map(str::to_string).collect())
        .collect();
    assert_eq!(rows.len(), n, "the count line");
    for r in &rows {
        assert_eq!(r.len(), width, "row {r:?}");
        for ((_, ty, count), at) in columns.iter().zip(
            columns
                .iter()
                .scan(0, |s, c| {
                    let a = *s;
                    *s += c.2;
                    Some(a)
                })
                .collect::<Vec<_>>(),
        ) {
            for f in &r[at..at + count] {
                match ty {
                    'R' => assert!(f.parse::<f64>().is_ok(), "{f}"),
                    'I' => assert!(f.parse::<i64>().is_ok(), "{f}"),
                    'S' => {}
                    t => panic!("type {t}"),
                }
            }
        }
    }
    Xyz {
        header,
        columns,
        rows,
    }
}

impl Xyz {
    fn col(&self, name: &str) -> Vec<Vec<f64>> {
        let mut at = 0;
        for (n, _, c) in &self.columns {
            if n == name {
                return self
                    .rows
                    .iter()
                    .map(|r| r[at..at + c].iter().map(|f| f.parse().unwrap()).collect())
                    .collect();
            }
            at += c;
        }
        panic!("no column {name}")
    }
}

#[test]
fn xyz_has_the_extxyz_header_and_named_columns() {
    let cfg = small_config();
    let d1 = vec![
        DVec2::new(0.1, 0.2),
        DVec2::new(-0.3, 0.0),
        DVec2::new(1e-9, 2.0),
    ];
    let e = vec![0.5, 1.0 / 3.0, 0.0];
    let z = vec![3, 0, 5];
    let text = io::format_xyz(
        &cfg,
        &[
            XyzColumn::vector("d1", &d1),
            XyzColumn::scalar("dissipated", &e),
            XyzColumn::int("contacts", &z),
        ],
        "test \"quoted\"",
    )
    .unwrap();
    let x = parse_xyz(&text);
    let names: Vec<(&str, char, usize)> = x
        .columns
        .iter()
        .map(|(n, t, c)| (n.as_str(), *t, *c))
        .collect();
    assert_eq!(
        names,
        [
            ("species", 'S', 1),
            ("pos", 'R', 3),
            ("radius", 'R', 1),
            ("d1", 'R', 3),
            ("dissipated", 'R', 1),
            ("contacts", 'I', 1)
        ]
    );
    assert!(
        x.header
            .contains("Lattice=\"8.0 0.0 0.0 0.0 8.0 0.0 0.0 0.0 1.0\""),
        "{}",
        x.header
    );
    assert!(x.header.contains("Origin=\"-4.0 -4.0 -0.5\""));
    assert!(x.header.contains("pbc=\"F F F\""));
    assert_eq!(x.header.matches('"').count() % 2, 0, "quotes balanced");
    let species: Vec<&str> = x.rows.iter().map(|r| r[0].as_str()).collect();
    assert_eq!(species, ["1", "1", "1", "2"]);
    let pos = x.col("pos");
    for i in 0..3 {
        assert_eq!(pos[i], [cfg.pos[i].x, cfg.pos[i].y, 0.0]);
        assert_eq!(x.col("radius")[i], [cfg.radius[i]]);
        assert_eq!(x.col("d1")[i], [d1[i].x, d1[i].y, 0.0]);
        assert_eq!(x.col("dissipated")[i], [e[i]]);
        assert_eq!(x.col("contacts")[i], [z[i] as f64]);
    }
    assert_eq!(pos[3], [0.0, 0.0, 0.0]);
    assert_eq!(x.col("radius")[3], [0.65]);
    assert_eq!(x.col("d1")[3], [0.0, 0.0, 0.0]);
}

#[test]
fn xyz_columns_are_checked() {
    let cfg = small_config();
    let short = vec![1.0, 2.0];
    let three = vec![1.0, 2.0, 3.0];
    for (col, what) in [
        (XyzColumn::scalar("e", &short), "2 values for 3"),
        (XyzColumn::scalar("pos", &three), "built-in"),
        (XyzColumn::scalar("a:b", &three), "letters"),
        (XyzColumn::scalar("", &three), "letters"),
        (XyzColumn::scalar("1x", &three), "digit"),
    ] {
        let e = io::format_xyz(&cfg, &[col], "").unwrap_err();
        assert!(e.to_string().contains(what), "{e}");
    }
    let e = io::format_xyz(
        &cfg,
        &[
            XyzColumn::scalar("e", &three),
            XyzColumn::scalar("E", &three),
        ],
        "",
    )
    .unwrap_err();
    assert!(e.to_string().contains("twice"), "{e}");
}

#[test]
fn xyz_is_written_not_read() {
    let d = scratch("xyz");
    let p = d.join("c.xyz");
    let v = velocities();
    io::write_any_with(&p, Format::Xyz, &small_config(), &Metadata::new(), Some(&v)).unwrap();
    let x = parse_xyz(&std::fs::read_to_string(&p).unwrap());
    assert_eq!(x.col("velo")[2], [v[2].x, v[2].y, 0.0]);
    let e = io::read_any(&p, None).unwrap_err();
    assert!(e.to_string().contains("does not read it"), "{e}");
}

// ---------------------------------------------------------------------------------------
// outputs: FIFOs, special files, symbolic links

#[cfg(unix)]
#[test]
fn a_fifo_is_written_through_not_replaced() {
    use std::os::unix::fs::FileTypeExt;
    let d = scratch("fifo");
    let fifo = d.join("pipe");
    let st = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .expect("mkfifo");
    assert!(st.success());
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read(&fifo).unwrap())
    };
    let cfg = small_config();
    io::write_lammps_data(&fifo, &cfg).unwrap();
    let got = reader.join().unwrap();
    assert_eq!(got, io::format_lammps_data(&cfg).into_bytes());
    assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
    // nothing else was left in the directory (no temporary file)
    assert_eq!(std::fs::read_dir(&d).unwrap().count(), 1);
}

#[test]
fn a_directory_is_never_replaced() {
    let d = scratch("dir");
    let target = d.join("out.data");
    std::fs::create_dir(&target).unwrap();
    let e = io::write_lammps_data(&target, &small_config()).unwrap_err();
    assert!(matches!(e, IoError::NotWritable { .. }), "{e}");
    assert!(target.is_dir());
}

#[cfg(unix)]
#[test]
fn a_symbolic_link_stays_a_link() {
    let d = scratch("symlink");
    let real = d.join("real.cbor");
    let link = d.join("link.cbor");
    std::fs::write(&real, b"old").unwrap();
    std::os::unix::fs::symlink(&real, &link).unwrap();
    let file = ConfigFile::new(small_config(), Metadata::new());
    io::write_config(&link, &file).unwrap();
    assert!(
        std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink()
    );
    assert_eq!(io::read_config(&real).unwrap(), file);
}

// ---------------------------------------------------------------------------------------
// plausibility of LAMMPS data files

const HEAD: &str = "title; r_out = 3\n\n3 atoms\n2 atom types\n-3 3 xlo xhi\n-3 3 ylo yhi\n-0.5 0.5 zlo zhi\n\nAtoms # sphere\n\n";

fn lammps_err(atoms: &str) -> String {
    io::parse_lammps_data(&format!("{HEAD}{atoms}"), Path::new("mem.data"), None)
        .unwrap_err()
        .to_string()
}

#[test]
fn implausible_lammps_configurations_name_the_atom() {
    let good = "1 1 0.9 1 1.0 0 0\n7 1 0.9 1 -1.5 0 0\n3 2 1.3 1 0 0 0\n";
    io::parse_lammps_data(&format!("{HEAD}{good}"), Path::new("mem.data"), None).unwrap();
    for (atoms, words) in [
        // outside the wall
        (
            "1 1 0.9 1 1.0 0 0\n7 1 0.9 1 -3.5 0 0\n3 2 1.3 1 0 0 0\n",
            &["atom 7", "outside the wall"][..],
        ),
        // inside the central disk
        (
            "1 1 0.9 1 0.5 0 0\n7 1 0.9 1 -1.5 0 0\n3 2 1.3 1 0 0 0\n",
            &["atom 1", "inside the central disk"][..],
        ),
        // diameter wider than the annulus (r_out − r_in = 2.35)
        (
            "1 1 0.9 1 1.0 0 0\n7 1 2.5 1 -1.5 0 0\n3 2 1.3 1 0 0 0\n",
            &["atom 7", "annulus width"][..],
        ),
        // zero, negative, NaN diameters
        (
            "1 1 0.9 1 1.0 0 0\n7 1 0 1 -1.5 0 0\n3 2 1.3 1 0 0 0\n",
            &["atom 7", "positive diameter"][..],
        ),
        (
            "1 1 -0.9 1 1.0 0 0\n7 1 0.9 1 -1.5 0 0\n3 2 1.3 1 0 0 0\n",
            &["atom 1", "positive diameter"][..],
        ),
        (
            "1 1 0.9 1 1.0 0 0\n7 1 NaN 1 -1.5 0 0\n3 2 1.3 1 0 0 0\n",
            &["diameter", "atom 7", "not a finite number"][..],
        ),
        // unknown atom type
        (
            "1 1 0.9 1 1.0 0 0\n7 3 0.9 1 -1.5 0 0\n3 2 1.3 1 0 0 0\n",
            &["atom 7", "type \"3\""][..],
        ),
        // a second central disk (type 2), and a central disk off the origin
        (
            "1 2 0.9 1 0 0 0\n7 1 0.9 1 -1.5 0 0\n3 2 1.3 1 0 0 0\n",
            &["atom 3", "second central disk", "atom 1"][..],
        ),
        (
            "1 1 0.9 1 1.0 0 0\n7 2 0.9 1 -1.5 0 0\n3 1 1.3 1 0 0 0\n",
            &["atom 7", "not at the origin"][..],
        ),
    ] {
        let m = lammps_err(atoms);
        for w in words {
            assert!(m.contains(w), "{atoms:?}: {m:?} lacks {w:?}");
        }
    }
}

#[test]
fn implausible_cbor_configurations_are_refused() {
    // Config::new accepts a disk outside the wall; reading it back does not
    let cfg = Config::new(vec![DVec2::new(5.0, 0.0)], vec![0.45], 0.65, 4.0).unwrap();
    let bytes = io::encode_config(&ConfigFile::new(cfg, Metadata::new())).unwrap();
    let e = io::decode_config(&bytes, Path::new("x.cbor")).unwrap_err();
    assert!(matches!(e, IoError::Implausible { .. }), "{e}");
    assert!(e.to_string().contains("disk 0 (0-based)"), "{e}");
    // and an r_out given to the reader that shrinks the wall onto the disks is refused too,
    // in the library's terms (the CLI adds its flag)
    let d = scratch("cbor_r_out");
    let p = d.join("c.cbor");
    io::write_config(&p, &ConfigFile::new(small_config(), Metadata::new())).unwrap();
    let e = io::read_any(&p, Some(2.5)).unwrap_err();
    assert!(
        matches!(e, IoError::ImplausibleROut { r_out: 2.5, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("r_out = 2.5"), "{e}");
    assert!(
        !e.to_string().contains("--"),
        "a library error names no flag: {e}"
    );
}

// ---------------------------------------------------------------------------------------
// the bad-input corpus as a whole

#[test]
fn every_file_of_the_bad_corpus_is_refused_with_its_name() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/bad");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let p = entry.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        let e = match io::read_any(&p, None) {
            Ok(l) => panic!("data/bad/{name} was read: {} disks", l.config.n()),
            Err(e) => e,
        };
        assert!(e.to_string().contains(&name), "{name}: {e}");
        n += 1;
    }
    assert!(n >= 15, "only {n} files in data/bad");
}

// ---------------------------------------------------------------------------------------
// CSV tables

fn profile() -> Profile {
    Profile {
        r: vec![1.0, 2.5, 1.0 / 3.0],
        d_r: vec![0.1, -0.0, 1e-300],
        d_theta: vec![f64::NAN, 0.2, -3.0],
        err_r: vec![1e-3, 2e-3, 0.0],
        err_theta: vec![1e-4, 0.0, 5.0],
        count: vec![10, 0, u64::MAX],
    }
}

fn profile_bits(p: &Profile) -> Vec<Vec<u64>> {
    [&p.r, &p.d_r, &p.d_theta, &p.err_r, &p.err_theta]
        .iter()
        .map(|v| v.iter().map(|x| x.to_bits()).collect())
        .chain(std::iter::once(p.count.clone()))
        .collect()
}

#[test]
fn profile_csv_round_trips_bitwise_and_reads_by_name() {
    let d = scratch("profile");
    let p = profile();
    let path = d.join("p.csv");
    io::write_profile_csv(&path, &p).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.starts_with("r,d_r,d_theta,err_r,err_theta,count\n"));
    assert_eq!(
        profile_bits(&io::read_profile_csv(&path).unwrap()),
        profile_bits(&p)
    );
    // columns in another order, an extra column, spaces: the same profile
    let mut shuffled = String::from("count, extra ,err_theta,d_theta,err_r,d_r,r\n");
    for k in 0..3 {
        shuffled.push_str(&format!(
            "{}, x ,{:?},{:?},{:?},{:?},{:?}\n",
            p.count[k], p.err_theta[k], p.d_theta[k], p.err_r[k], p.d_r[k], p.r[k]
        ));
    }
    let q = io::parse_profile_csv(shuffled.as_bytes(), Path::new("s.csv")).unwrap();
    assert_eq!(profile_bits(&q), profile_bits(&p));
    // errors name the file, the line and the column
    let e = io::parse_profile_csv(
        b"r,d_r,d_theta,err_r,err_theta,count\n1,2,3,4,5,6\n1,2,x,4,5,6\n",
        Path::new("bad.csv"),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("bad.csv:3:") && e.contains("data row 2") && e.contains("d_theta"),
        "{e}"
    );
    let e = io::parse_profile_csv(b"r,d_r,count\n", Path::new("h.csv"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("\"d_theta\" missing"), "{e}");
    // a binary file (a CBOR configuration where a profile belongs) is named as binary,
    // not as a CSV parse error about UTF-8
    let e = io::parse_profile_csv(&[0xa5, 0x61, 0xff, 0x00, 0x10], Path::new("p.cbor"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("p.cbor") && e.contains("binary") && e.contains("r,d_r,d_theta"),
        "{e}"
    );
    let e = io::parse_profile_csv(
        b"r,d_r,d_theta,err_r,err_theta,count\n1,2,3,4,5,-6\n",
        Path::new("c.csv"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("count"), "{e}");
}

#[test]
fn fit_curves_csv_round_trips_bitwise() {
    let d = scratch("fit");
    let c = io::FitCurves {
        r: vec![0.65, 1.0],
        d1_r: vec![0.1, f64::NAN],
        d1_theta: vec![-0.0, 1.0 / 3.0],
        d2_r: vec![f64::NAN, f64::NAN],
        d2_theta: vec![2.0, 3.0],
        d_r_elastic: vec![0.1625, 0.1],
    };
    let p = d.join("f.csv");
    io::write_fit_curves_csv(&p, &c).unwrap();
    let back = io::read_fit_curves_csv(&p).unwrap();
    let b = |c: &io::FitCurves| -> Vec<u64> {
        [
            &c.r,
            &c.d1_r,
            &c.d1_theta,
            &c.d2_r,
            &c.d2_theta,
            &c.d_r_elastic,
        ]
        .iter()
        .flat_map(|v| v.iter().map(|x| x.to_bits()))
        .collect()
    };
    assert_eq!(b(&back), b(&c));
    assert!(
        std::fs::read_to_string(&p)
            .unwrap()
            .starts_with("r,d1_r_fit,d1_theta_fit,d2_r_fit,d2_theta_fit,d_r_elastic\n")
    );
}
