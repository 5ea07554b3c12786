//! Property tests: the C3D and CSV readers never panic on random bytes or mutated real files.
//!
//! `MOCAP_FUZZ_CASES` sets the number of cases per property (default 2000).

mod common;

use common::{fixture, FIXTURES};
use mocap::c3d::read_c3d;
use mocap::csv::read_csv;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};

fn cases() -> u32 {
    std::env::var("MOCAP_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000)
}

fn runner() -> TestRunner {
    TestRunner::new(Config {
        cases: cases(),
        failure_persistence: None,
        ..Config::default()
    })
}

/// A mutation of a file: byte flips, overwritten words, a cut.
#[derive(Debug, Clone)]
struct Mutation {
    flips: Vec<(usize, u8)>,
    words: Vec<(usize, [u8; 2])>,
    cut: Option<usize>,
    /// Focus the edits on the first `focus` bytes (header and parameters) when set.
    focus: Option<usize>,
}

fn mutation() -> impl Strategy<Value = Mutation> {
    (
        prop::collection::vec((any::<usize>(), 1u8..=255), 0..8),
        prop::collection::vec((any::<usize>(), any::<[u8; 2]>()), 0..4),
        prop::option::of(any::<usize>()),
        prop::option::of(prop_oneof![Just(512usize), Just(4096), Just(16384)]),
    )
        .prop_map(|(flips, words, cut, focus)| Mutation {
            flips,
            words,
            cut,
            focus,
        })
}

fn apply(m: &Mutation, original: &[u8]) -> Vec<u8> {
    let mut b = original.to_vec();
    let span = m.focus.unwrap_or(b.len()).min(b.len()).max(1);
    for &(at, x) in &m.flips {
        let i = at % span;
        if i < b.len() {
            b[i] ^= x;
        }
    }
    for &(at, w) in &m.words {
        let i = at % span;
        if i + 1 < b.len() {
            b[i] = w[0];
            b[i + 1] = w[1];
        }
    }
    if let Some(c) = m.cut {
        b.truncate(c % (b.len() + 1));
    }
    b
}

#[test]
fn c3d_reader_never_panics_on_mutated_real_files() {
    let files: Vec<Vec<u8>> = FIXTURES
        .iter()
        .map(|f| std::fs::read(fixture(f)).unwrap())
        .collect();
    let mut runner = runner();
    runner
        .run(&(0..files.len(), mutation()), |(k, m)| {
            let bytes = apply(&m, &files[k]);
            let _ = read_c3d(&bytes);
            Ok(())
        })
        .unwrap();
}

#[test]
fn c3d_reader_never_panics_on_random_bytes() {
    let mut runner = runner();
    let strategy = (
        prop::collection::vec(any::<u8>(), 0..4096),
        1u8..8,
        84u8..=86,
    );
    runner
        .run(&strategy, |(mut bytes, block, processor)| {
            let _ = read_c3d(&bytes);
            // Also with a plausible header key and processor byte, to get past the first checks.
            if bytes.len() > 4 {
                bytes[0] = block;
                bytes[1] = 0x50;
                let at = (block as usize - 1) * 512 + 3;
                if at < bytes.len() {
                    bytes[at] = processor;
                }
                let _ = read_c3d(&bytes);
            }
            Ok(())
        })
        .unwrap();
}

const MOTIVE: &str =
    "Format Version,1.23,Take Name,T,Export Frame Rate,120.000000,Length Units,Millimeters\n\
\n\
,Type,Marker,Marker,Marker,Marker,Marker,Marker\n\
,Name,S:A,S:A,S:A,S:B,S:B,S:B\n\
,ID,1,1,1,2,2,2\n\
,,Position,Position,Position,Position,Position,Position\n\
Frame,Time (Seconds),X,Y,Z,X,Y,Z\n\
0,0.000000,1,2,3,4,5,6\n\
1,0.008333,1,2,3,,,\n\
2,0.016667,1,2,3,4,5,6\n";

const PLAIN: &str =
    "# units: mm\ntime,a_x,a_y,a_z,b_x,b_y,b_z\n0,1,2,3,4,5,6\n0.01,1,2,3,,,\n0.02,1,2,3,4,5,6\n";

#[test]
fn csv_readers_never_panic_on_mutated_exports() {
    let texts = [MOTIVE.as_bytes(), PLAIN.as_bytes()];
    let tokens = prop_oneof![
        Just(",".to_string()),
        Just("\n".to_string()),
        Just("\"".to_string()),
        Just("NaN".to_string()),
        Just("Frame,Time".to_string()),
        Just("Position".to_string()),
        Just("_x".to_string()),
        Just("é".to_string()),
        "[0-9.eE+-]{1,6}".prop_map(|s| s),
    ];
    let strategy = (
        0..texts.len(),
        mutation(),
        prop::collection::vec((any::<usize>(), tokens), 0..6),
    );
    let mut runner = runner();
    runner
        .run(&strategy, |(k, m, inserts)| {
            let bytes = apply(&m, texts[k]);
            let mut text = String::from_utf8_lossy(&bytes).into_owned();
            for (at, tok) in inserts {
                let mut i = at % (text.len() + 1);
                while !text.is_char_boundary(i) {
                    i -= 1;
                }
                text.insert_str(i, &tok);
            }
            let _ = read_csv(&text);
            Ok(())
        })
        .unwrap();
}

#[test]
fn csv_readers_never_panic_on_random_text() {
    let mut runner = runner();
    runner
        .run(&"(?s).{0,400}", |text| {
            let _ = read_csv(&text);
            let _ = read_csv(&format!("Format Version,{text}"));
            Ok(())
        })
        .unwrap();
}
