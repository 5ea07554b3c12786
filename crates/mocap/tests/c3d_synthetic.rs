//! Small C3D files written here for the cases the real fixtures do not cover: the MIPS
//! (big-endian) processor, the same content in all three processor types, more than 65535
//! frames through TRIAL:ACTUAL_START_FIELD / ACTUAL_END_FIELD, and LABELS2.

use mocap::c3d::read_c3d;

#[derive(Clone, Copy, PartialEq)]
enum Proc {
    Intel,
    Dec,
    Mips,
}

struct Writer {
    proc: Proc,
}

impl Writer {
    fn u16(&self, v: u16) -> [u8; 2] {
        match self.proc {
            Proc::Mips => v.to_be_bytes(),
            _ => v.to_le_bytes(),
        }
    }

    fn f32(&self, v: f32) -> [u8; 4] {
        match self.proc {
            Proc::Intel => v.to_le_bytes(),
            Proc::Mips => v.to_be_bytes(),
            // VAX F = IEEE(4v) with its two 16-bit words swapped.
            Proc::Dec => {
                let b = (4.0 * v).to_le_bytes();
                [b[2], b[3], b[0], b[1]]
            }
        }
    }

    fn group(&self, out: &mut Vec<u8>, id: i8, name: &str) {
        out.push(name.len() as u8);
        out.push((-id) as u8);
        out.extend_from_slice(name.as_bytes());
        out.extend_from_slice(&self.u16(3));
        out.push(0);
    }

    fn param(&self, out: &mut Vec<u8>, id: i8, name: &str, kind: i8, dims: &[u8], data: &[u8]) {
        out.push(name.len() as u8);
        out.push(id as u8);
        out.extend_from_slice(name.as_bytes());
        let next = 2 + 2 + dims.len() + data.len() + 1;
        out.extend_from_slice(&self.u16(next as u16));
        out.push(kind as u8);
        out.push(dims.len() as u8);
        out.extend_from_slice(dims);
        out.extend_from_slice(data);
        out.push(0);
    }
}

/// A float C3D with `labels.len()` points, `frames` frames at 50 Hz, point p at frame f =
/// (f, p, -f) mm, invalid (4th word -1) where f % 7 == p; labels beyond 2 go to LABELS2.
fn build(proc: Proc, labels: &[&str], frames: u32, first_frame: u32) -> Vec<u8> {
    let w = Writer { proc };
    let points = labels.len();
    let mut params = vec![0u8, 0x50, 0, 84 + proc as u8];
    w.group(&mut params, 1, "POINT");
    w.param(&mut params, 1, "USED", 2, &[], &w.u16(points as u16));
    w.param(&mut params, 1, "SCALE", 4, &[], &w.f32(-0.1));
    w.param(&mut params, 1, "RATE", 4, &[], &w.f32(50.0));
    w.param(&mut params, 1, "DATA_START", 2, &[], &w.u16(4));
    w.param(&mut params, 1, "UNITS", -1, &[2], b"mm");
    let text = |ls: &[&str]| {
        ls.iter()
            .flat_map(|l| format!("{l:<4}").into_bytes())
            .collect::<Vec<u8>>()
    };
    let first: Vec<&str> = labels.iter().take(2).copied().collect();
    w.param(
        &mut params,
        1,
        "LABELS",
        -1,
        &[4, first.len() as u8],
        &text(&first),
    );
    if points > 2 {
        let rest: Vec<&str> = labels[2..].to_vec();
        w.param(
            &mut params,
            1,
            "LABELS2",
            -1,
            &[4, rest.len() as u8],
            &text(&rest),
        );
    }
    w.group(&mut params, 2, "TRIAL");
    let split = |v: u32| [w.u16((v & 0xffff) as u16), w.u16((v >> 16) as u16)].concat();
    w.param(
        &mut params,
        2,
        "ACTUAL_START_FIELD",
        2,
        &[2],
        &split(first_frame),
    );
    w.param(
        &mut params,
        2,
        "ACTUAL_END_FIELD",
        2,
        &[2],
        &split(first_frame + frames - 1),
    );
    params.extend_from_slice(&[0, 0]);
    params[2] = 2;
    assert!(params.len() <= 1024);
    params.resize(1024, 0);

    let mut header = vec![2u8, 0x50];
    header.extend_from_slice(&w.u16(points as u16));
    header.extend_from_slice(&w.u16(0));
    header.extend_from_slice(&w.u16(first_frame.min(65535) as u16));
    header.extend_from_slice(&w.u16((first_frame + frames - 1).min(65535) as u16));
    header.extend_from_slice(&w.u16(0));
    header.extend_from_slice(&w.f32(-0.1));
    header.extend_from_slice(&w.u16(4));
    header.extend_from_slice(&w.u16(0));
    header.extend_from_slice(&w.f32(50.0));
    header.resize(512, 0);

    let mut out = header;
    out.extend_from_slice(&params);
    for f in 0..frames {
        for p in 0..points {
            let invalid = f % 7 == p as u32;
            for v in [
                f as f32,
                p as f32,
                -(f as f32),
                if invalid { -1.0 } else { 0.0 },
            ] {
                out.extend_from_slice(&w.f32(v));
            }
        }
    }
    out
}

#[test]
fn the_three_processor_types_read_the_same() {
    let labels = ["A", "B", "C"];
    let reads: Vec<_> = [Proc::Intel, Proc::Dec, Proc::Mips]
        .iter()
        .map(|&p| read_c3d(&build(p, &labels, 20, 3)).unwrap())
        .collect();
    for r in &reads {
        assert_eq!(r.labels(), labels);
        assert_eq!(r.rate_hz(), 50.0);
        assert_eq!(r.frame_count(), 20);
        assert_eq!(r.first_frame(), 3);
        assert_eq!(r.units_label(), "mm");
        assert_eq!(r.sample(5, 1), Some([5.0, 1.0, -5.0]));
        assert_eq!(r.sample(8, 1), None);
        assert_eq!(r.sample(7, 0), None);
        assert_eq!(r.samples(), reads[0].samples());
    }
}

#[test]
fn more_than_65535_frames_come_from_the_trial_fields() {
    let r = read_c3d(&build(Proc::Mips, &["A"], 70_000, 1)).unwrap();
    assert_eq!(r.frame_count(), 70_000);
    assert_eq!(r.sample(69_999, 0), Some([69_999.0, 0.0, -69_999.0]));
    assert_eq!(r.missing_per_marker(), vec![10_000]);
}

#[test]
fn labels_are_cut_to_point_used() {
    // Five labels for three used points: the data and the labels both stop at three.
    let mut bytes = build(Proc::Intel, &["A", "B", "C", "D", "E"], 4, 1);
    // Rewrite POINT:USED: after the 4-byte section header, the 10-byte POINT group record and
    // the 10 bytes of USED's name, offset, type and dimension count.
    let used_at = 512 + 4 + 10 + 10;
    assert_eq!(&bytes[used_at..used_at + 2], &5u16.to_le_bytes());
    bytes[used_at] = 3;
    let r = read_c3d(&bytes).unwrap();
    assert_eq!(r.labels(), ["A", "B", "C"]);
}
