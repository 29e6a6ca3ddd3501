//! Robustness of the readers against mutated files (property tests): bit flips, byte
//! changes, truncations, duplicated and dropped lines, absurd counts. The readers must
//! never panic, never allocate from a count the file claims (a header promising 10^11
//! atoms in a 1 kB file would abort the process if it were pre-allocated), and either
//! refuse the file or return a configuration that passes the plausibility checks.

use std::path::Path;

use amorph_contact::Config;
use amorph_io::{self as io, ConfigFile, DiskNames, Loaded, Metadata};
use glam::DVec2;
use proptest::prelude::*;

fn config() -> Config {
    let mut pos = Vec::new();
    let mut radius = Vec::new();
    for k in 0..12 {
        let th = k as f64 * 0.5;
        let rho = 1.5 + 0.3 * k as f64;
        pos.push(DVec2::new(rho * th.cos(), rho * th.sin()));
        radius.push(if k % 2 == 0 { 0.45 } else { 0.65 });
    }
    Config::new(pos, radius, 0.65, 6.0).unwrap()
}

fn velocities() -> Vec<DVec2> {
    (0..12)
        .map(|k| DVec2::new(0.01 * k as f64, -0.02))
        .collect()
}

fn lammps_text() -> String {
    io::format_lammps_data_with(&config(), Some(&velocities()))
}

fn cbor_bytes() -> Vec<u8> {
    io::encode_config(
        &ConfigFile::new(config(), Metadata::new()).with_velocities(Some(velocities())),
    )
    .unwrap()
}

/// Whatever a reader returned must make sense.
fn assert_sane(l: &Loaded) {
    l.config.validate().unwrap();
    io::check_config(&l.config, &DiskNames::Index).unwrap();
    if let Some(v) = &l.velocities {
        io::check_velocities(v, l.config.n(), &DiskNames::Index).unwrap();
    }
}

fn read_bytes(bytes: &[u8]) -> Result<Loaded, io::IoError> {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("amorph-io-robust");
    std::fs::create_dir_all(&d).unwrap();
    // one file per thread of the test harness
    let p = d.join(format!("{:?}.bin", std::thread::current().id()));
    std::fs::write(&p, bytes).unwrap();
    io::read_any(&p, None)
}

#[derive(Clone, Debug)]
enum LineEdit {
    Duplicate(usize),
    Drop(usize),
    Swap(usize, usize),
    HugeCount(usize, u64),
    Replace(usize, String),
}

fn line_edit() -> impl Strategy<Value = LineEdit> {
    prop_oneof![
        any::<usize>().prop_map(LineEdit::Duplicate),
        any::<usize>().prop_map(LineEdit::Drop),
        (any::<usize>(), any::<usize>()).prop_map(|(a, b)| LineEdit::Swap(a, b)),
        (
            any::<usize>(),
            prop_oneof![Just(100_000_000_000u64), Just(u64::MAX), any::<u64>()]
        )
            .prop_map(|(a, n)| LineEdit::HugeCount(a, n)),
        (any::<usize>(), "[ -~]{0,40}").prop_map(|(a, s)| LineEdit::Replace(a, s)),
    ]
}

fn apply(text: &str, edits: &[LineEdit]) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    for e in edits {
        if lines.is_empty() {
            break;
        }
        let n = lines.len();
        match e {
            LineEdit::Duplicate(i) => {
                let l = lines[i % n].clone();
                lines.insert(i % n, l);
            }
            LineEdit::Drop(i) => {
                lines.remove(i % n);
            }
            LineEdit::Swap(a, b) => lines.swap(a % n, b % n),
            LineEdit::HugeCount(i, c) => {
                // replace the first number of a line by a huge count
                let l = &mut lines[i % n];
                let rest: String = l
                    .trim_start()
                    .trim_start_matches(|ch: char| ch.is_ascii_digit() || ch == '.' || ch == '-')
                    .to_string();
                *l = format!("{c}{rest}");
            }
            LineEdit::Replace(i, s) => lines[i % n] = s.clone(),
        }
    }
    let mut out = lines.join("\n");
    out.push('\n');
    out
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn mutated_lammps_files_are_refused_or_sane(edits in prop::collection::vec(line_edit(), 1..4)) {
        let text = apply(&lammps_text(), &edits);
        if let Ok(l) = read_bytes(text.as_bytes()) {
            assert_sane(&l);
        }
    }

    #[test]
    fn byte_damaged_lammps_files_are_refused_or_sane(
        changes in prop::collection::vec((any::<usize>(), any::<u8>()), 1..6),
        cut in any::<Option<usize>>(),
    ) {
        let mut b = lammps_text().into_bytes();
        for (i, v) in changes {
            let n = b.len();
            b[i % n] = v;
        }
        if let Some(c) = cut {
            b.truncate(c % (b.len() + 1));
        }
        if let Ok(l) = read_bytes(&b) {
            assert_sane(&l);
        }
    }

    #[test]
    fn damaged_cbor_files_are_always_refused(
        flips in prop::collection::vec((any::<usize>(), 1u8..), 1..5),
        cut in any::<Option<usize>>(),
    ) {
        let good = cbor_bytes();
        let mut b = good.clone();
        for (i, m) in flips {
            let n = b.len();
            b[i % n] ^= m;
        }
        if let Some(c) = cut {
            b.truncate(c % (b.len() + 1));
        }
        // damage always changes the bytes here (a non-zero mask, or a cut)
        if b != good {
            let r = read_bytes(&b);
            prop_assert!(r.is_err(), "damaged file accepted");
        }
    }

    #[test]
    fn random_cbor_values_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..300)) {
        // anything that starts like a map is taken for CBOR
        let mut b = vec![0xA5u8];
        b.extend(bytes);
        if let Ok(l) = read_bytes(&b) {
            assert_sane(&l);
        }
    }
}

#[test]
fn absurd_counts_allocate_nothing_up_front() {
    // LAMMPS: a header count far beyond the file
    let text = lammps_text().replace("13 atoms", "100000000000 atoms");
    let e = read_bytes(text.as_bytes()).unwrap_err();
    assert!(e.to_string().contains("100000000000 atoms"), "{e}");
    let text = lammps_text().replace("13 atoms", "18446744073709551615 atoms");
    assert!(read_bytes(text.as_bytes()).is_err());
    // CBOR: a map, an array, a text and a byte string claiming 2^62 entries or bytes
    for head in [
        &[0xBBu8, 0x40, 0, 0, 0, 0, 0, 0, 0][..],
        &[
            0xA2, 0x63, b'p', b'o', b's', 0x9B, 0x40, 0, 0, 0, 0, 0, 0, 0,
        ],
        &[0xA1, 0x7B, 0x40, 0, 0, 0, 0, 0, 0, 0],
        &[0xA1, 0x5B, 0x40, 0, 0, 0, 0, 0, 0, 0],
    ] {
        let e = read_bytes(head).unwrap_err();
        assert!(
            matches!(
                e,
                io::IoError::Corrupt { .. } | io::IoError::NotAmorph { .. }
            ),
            "{e}"
        );
    }
}
