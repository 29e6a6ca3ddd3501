//! Writing and reading a checksummed CBOR configuration of 100,000 disks, the way the
//! checkpoints and configurations are written (`encode_cbor_checked`) against the way
//! they were until 2026-12-25 (through a `ciborium::Value` tree of the whole file), and
//! reading one back (`decode_config`, a syntax pass and a direct decode) against
//! decoding the tree and deserialising it. Peak memory is not measured here (see
//! docs/performance.md); the tree costs about seven times the numbers it holds.

use std::path::Path;

use amorph_contact::Config;
use amorph_io::{self as io, ConfigFile, Metadata};
use glam::DVec2;

const N: usize = 100_000;

fn main() {
    divan::main();
}

fn file() -> ConfigFile {
    let r_out = (N as f64).sqrt();
    let mut pos = Vec::with_capacity(N);
    let mut radius = Vec::with_capacity(N);
    let mut k = 0usize;
    // disks on a square lattice inside the annulus, in a deterministic order
    let side = (N as f64).sqrt().ceil() as i64 * 2;
    'fill: for i in -side..side {
        for j in -side..side {
            let p = DVec2::new(i as f64 * 0.75 + 0.1, j as f64 * 0.75 + 0.2);
            if p.length() > 1.5 && p.length() < r_out - 1.0 {
                pos.push(p);
                radius.push(if k % 2 == 0 { 0.45 } else { 0.65 } * 0.5);
                k += 1;
                if k == N {
                    break 'fill;
                }
            }
        }
    }
    let config = Config::new(pos, radius, 0.65, r_out).expect("a valid configuration");
    ConfigFile::new(config, Metadata::new())
}

#[divan::bench(sample_count = 20)]
fn encode_direct(b: divan::Bencher) {
    let f = file();
    b.bench(|| io::encode_cbor_checked(divan::black_box(&f)).unwrap().len());
}

#[divan::bench(sample_count = 20)]
fn encode_via_value_tree(b: divan::Bencher) {
    let f = file();
    b.bench(|| {
        io::encode_cbor_checked_via_value(divan::black_box(&f))
            .unwrap()
            .len()
    });
}

#[divan::bench(sample_count = 20)]
fn decode_direct(b: divan::Bencher) {
    let bytes = io::encode_config(&file()).unwrap();
    b.bench(|| {
        let f: ConfigFile = io::decode_cbor_versioned(
            divan::black_box(&bytes),
            Path::new("bench"),
            io::CONFIG_MAGIC,
            io::CONFIG_FORMAT_VERSION,
        )
        .unwrap();
        f.config.n()
    });
}

/// What `decode_cbor_versioned` did before: the checksum over the raw bytes, the tree,
/// then the value from the tree (its header and key checks, on the tree, are left out).
#[divan::bench(sample_count = 20)]
fn decode_via_value_tree(b: divan::Bencher) {
    let bytes = io::encode_config(&file()).unwrap();
    b.bench(|| {
        let bytes = divan::black_box(&bytes[..]);
        let n = bytes.len();
        assert_eq!(
            crc32fast::hash(&bytes[..n - 4]).to_be_bytes(),
            bytes[n - 4..]
        );
        let v: ciborium::Value = ciborium::from_reader(bytes).unwrap();
        let f: ConfigFile = v.deserialized().unwrap();
        f.config.n()
    });
}
