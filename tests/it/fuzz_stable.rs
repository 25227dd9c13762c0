//! The fuzz targets of `fuzz/` on stable, bounded: every file of `tests/corpus` and a few
//! thousand deterministic mutations of them through `motionwarp::fuzzing` (which panics on a
//! bug). cargo-fuzz explores far more on nightly; this keeps CI exercising the same paths.

use motionwarp::{fuzzing, osc};
use std::path::Path;

/// xorshift64*: deterministic, so a failure here fails the same way on every run.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

const BYTES: [u8; 12] = [
    0, 0xff, 0x7f, 0x80, b'[', b']', b'#', b'/', b',', b'\n', b' ', b'9',
];
const NUMBERS: [&str; 11] = [
    "0",
    "-1",
    "1e-45",
    "18446744073709551615",
    "1000000000000",
    "NaN",
    "inf",
    "1e39",
    "4294967296",
    "65536",
    "4611686018427387908",
];

/// One to four of: a bit flip, an interesting byte, an insertion, a deletion, a duplicated
/// range, a truncation, a number replaced by an extreme one, a splice of another seed.
fn mutate(rng: &mut Rng, seed: &[u8], other: &[u8]) -> Vec<u8> {
    let mut d = seed.to_vec();
    for _ in 0..1 + rng.below(4) {
        let len = d.len();
        match rng.below(8) {
            0 if len > 0 => {
                let i = rng.below(len);
                d[i] ^= 1 << rng.below(8);
            }
            1 if len > 0 => {
                let i = rng.below(len);
                d[i] = BYTES[rng.below(BYTES.len())];
            }
            2 => {
                let i = rng.below(len + 1);
                d.insert(i, BYTES[rng.below(BYTES.len())]);
            }
            3 if len > 0 => {
                let a = rng.below(len);
                let b = (a + 1 + rng.below(16)).min(len);
                d.drain(a..b);
            }
            4 if len > 0 => {
                let a = rng.below(len);
                let b = (a + 1 + rng.below(64)).min(len);
                let chunk = d[a..b].to_vec();
                let at = rng.below(len + 1);
                d.splice(at..at, chunk);
            }
            5 => d.truncate(rng.below(len + 1)),
            6 => {
                // Replace the digits at a random place with an extreme number.
                let starts: Vec<usize> = (0..len)
                    .filter(|&i| d[i].is_ascii_digit() && (i == 0 || !d[i - 1].is_ascii_digit()))
                    .collect();
                if !starts.is_empty() {
                    let a = starts[rng.below(starts.len())];
                    let b = (a..len).find(|&i| !d[i].is_ascii_digit()).unwrap_or(len);
                    let n = NUMBERS[rng.below(NUMBERS.len())].as_bytes().to_vec();
                    d.splice(a..b, n);
                }
            }
            _ => {
                let cut = rng.below(len + 1);
                let from = rng.below(other.len() + 1);
                d.truncate(cut);
                d.extend_from_slice(&other[from..]);
            }
        }
    }
    d
}

fn corpus(kind: &str) -> Vec<Vec<u8>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/corpus")
        .join(kind);
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    files.iter().map(|p| std::fs::read(p).unwrap()).collect()
}

fn run(target: fn(&[u8]), seeds: &[Vec<u8>], cases: usize, key: u64) {
    for s in seeds {
        target(s);
    }
    let mut rng = Rng(key);
    for _ in 0..cases {
        let a = rng.below(seeds.len());
        let b = rng.below(seeds.len());
        let d = mutate(&mut rng, &seeds[a], &seeds[b]);
        target(&d);
    }
}

fn osc_seeds() -> Vec<Vec<u8>> {
    let names: Vec<String> = (0..4).map(|i| format!("J{i}.Zrotation")).collect();
    let mut s = corpus("osc");
    s.push(osc::encode_frame("ana", 7, &[1.0, 2.0, 3.0, 4.0]));
    s.push(osc::encode_skeleton("ana", &names));
    s.push(osc::encode_bundle(&[
        osc::encode_skeleton("b", &names),
        osc::encode_bundle(&[osc::encode_frame("b", 1, &[0.5; 4])]),
    ]));
    s.push(osc::encode_wek_inputs(&[0.1, 0.2]));
    s.push(osc::encode_label("ana", "wave", 1, 9, -2.0));
    s
}

#[test]
fn the_valid_osc_seeds_decode_without_an_error() {
    // Seeds the fuzzers start from (tests/corpus/osc/valid-*): a frame of the corpus model's
    // width for the performer `fuzzing::daemon_datagram` declares, a skeleton, a nested bundle.
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/corpus/osc");
    let mut seen = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if !p
            .file_name()
            .unwrap()
            .to_string_lossy()
            .starts_with("valid-")
        {
            continue;
        }
        let out = osc::decode(&std::fs::read(&p).unwrap());
        assert!(
            !out.is_empty() && out.iter().all(|r| r.is_ok()),
            "{}: {out:?}",
            p.display()
        );
        seen += out.len();
    }
    // One frame, one skeleton, two frames in the bundle.
    assert_eq!(seen, 4);
}

#[test]
fn osc_decoder_survives_mutated_datagrams() {
    run(fuzzing::osc_decode, &osc_seeds(), 5000, 0x05c0_dec0_de01);
}

#[test]
fn daemon_datagram_path_survives_mutated_datagrams() {
    run(
        fuzzing::daemon_datagram,
        &osc_seeds(),
        1500,
        0xdae0_0a11_0002,
    );
}

#[test]
fn bvh_reader_survives_mutated_files() {
    run(fuzzing::bvh_read, &corpus("bvh"), 2000, 0xb0b0_0003);
}

#[test]
fn the_model_seeds_reach_the_default_spotting() {
    let seed = |name: &str| {
        let p = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/corpus/model")
            .join(name);
        fuzzing::model_load_spotted(&std::fs::read(p).unwrap())
    };
    // Prototypes of 8 frames: segments, and the movement between rests is classified.
    let (how, rounds) = seed("valid-one-cluster-8-frames.json").expect("a valid model");
    assert_eq!(how, "segments");
    assert!(rounds >= 1, "no segment classified");
    // Of 4 frames, too short to tell motion from rest: sliding windows.
    assert_eq!(seed("valid-one-cluster.json").map(|s| s.0), Some("windows"));
}

#[test]
fn model_loader_survives_mutated_files() {
    run(fuzzing::model_load, &corpus("model"), 300, 0x30de_1004);
}
