//! BVH parser and writer: exact parses of hand-written clips, round trips,
//! one test per class of bad input (kind, line, column), limits, and a
//! mutation fuzz that must never panic.

use glam::{DMat3, DVec3};
use motioncost::mocap::bvh;
use motioncost::mocap::{
    AngleUnit, Axis, Channel, Joint, Limits, Motion, OffsetFrame, ParseError, ParseErrorKind,
};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

use Axis::{X, Y, Z};
use Channel::{Rotation as R, Translation as T};

const SMALL: &str = include_str!("../data/bvh/small.bvh");

/// 15 lines: MOTION goes on line 16, `Frames:` 17, `Frame Time:` 18, frames
/// from 19. Five channels.
const HEAD: &str = "HIERARCHY\nROOT Hips\n{\n\tOFFSET 0 0 0\n\t\
    CHANNELS 3 Xposition Yposition Zposition\n\tJOINT Chest\n\t{\n\t\t\
    OFFSET 0 1 0\n\t\tCHANNELS 2 Zrotation Xrotation\n\t\tEnd Site\n\t\t{\n\t\t\t\
    OFFSET 0 1 0\n\t\t}\n\t}\n}\n";

fn parse(text: &str) -> Result<Motion, ParseError> {
    bvh::parse(text.as_bytes(), &Limits::default())
}

/// HEAD plus a motion section of `frames` lines.
fn clip(frame_count: &str, frame_time: &str, frames: &[&str]) -> String {
    let mut s = format!("{HEAD}MOTION\nFrames: {frame_count}\nFrame Time: {frame_time}\n");
    for f in frames {
        s.push_str(f);
        s.push('\n');
    }
    s
}

#[track_caller]
fn assert_err(
    result: Result<Motion, ParseError>,
    kind: fn(&ParseErrorKind) -> bool,
    line: usize,
    column: Option<usize>,
) -> ParseError {
    let err = result.expect_err("parse should fail");
    assert!(kind(&err.kind), "wrong kind: {err}");
    assert_eq!((err.line, err.column), (line, column), "wrong place: {err}");
    err
}

fn write_string(motion: &Motion) -> String {
    let mut out = Vec::new();
    bvh::write(motion, &mut out).expect("write");
    String::from_utf8(out).expect("utf-8")
}

#[test]
fn small_file_parses_exactly() {
    let m = parse(SMALL).unwrap();
    let j = &m.skeleton.joints;
    let names: Vec<&str> = j.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, ["Hips", "Chest", "Chest_end", "LeftHip", "LeftKnee", "LeftKnee_end"]);
    let parents: Vec<Option<usize>> = j.iter().map(|j| j.parent).collect();
    assert_eq!(parents, [None, Some(0), Some(1), Some(0), Some(3), Some(4)]);
    let offsets: Vec<DVec3> = j.iter().map(|j| j.offset).collect();
    assert_eq!(
        offsets,
        [
            DVec3::new(0.0, 35.5, -1.25),
            DVec3::new(0.0, 5.2, 0.0),
            DVec3::new(0.0, 10.0, 0.0),
            DVec3::new(3.5, -1.0, 0.25),
            DVec3::new(0.0, -17.5, 0.0),
            DVec3::new(0.0, -16.0, 1.0),
        ]
    );
    assert_eq!(j[0].channels, [T(X), T(Y), T(Z), R(Z), R(X), R(Y)]);
    assert_eq!(j[0].rotation_order, [Z, X, Y]);
    assert_eq!(j[1].channels, [R(X), R(Y), R(Z)]);
    assert_eq!(j[1].rotation_order, [X, Y, Z]);
    assert_eq!(j[3].rotation_order, [Y, Z, X]);
    assert_eq!(j[4].channels, [R(X)]);
    for (i, joint) in j.iter().enumerate() {
        assert_eq!(joint.end_site, i == 2 || i == 5, "{}", joint.name);
        assert_eq!(joint.offset_frame, OffsetFrame::Parent);
        assert_eq!(joint.axis, DMat3::IDENTITY);
    }
    assert!(j[2].channels.is_empty() && j[5].rotation_order.is_empty());
    assert_eq!(m.skeleton.angle_unit, AngleUnit::Degrees);
    assert_eq!(m.skeleton.meters_per_unit, None);
    assert_eq!(m.fps, 1.0 / 0.0333333);
    assert_eq!(m.frame_count(), 3);
    assert_eq!(m.frame(1), [1.5, 35.25, -2.5, 10., -20., 30., 1., 2., 3., -4., -5., -6., 45.]);
    assert_eq!(m.values.len(), 39);
    assert_eq!(m.values[38], 90.0);
}

#[test]
fn three_channel_root_and_orders() {
    let text = "HIERARCHY\nROOT r\n{\nOFFSET 1 2 3\nCHANNELS 3 Zrotation Xrotation Yrotation\n\
        JOINT a\n{\nOFFSET 0 1 0\nCHANNELS 4 Yrotation xposition Zrotation XROTATION\n}\n}\n\
        MOTION\nFrames: 1\nFrame Time: 0.5\n1 2 3 4 5 6 7\n";
    let m = parse(text).unwrap();
    let j = &m.skeleton.joints;
    assert_eq!(j[0].channels, [R(Z), R(X), R(Y)]);
    assert_eq!(j[0].rotation_order, [Z, X, Y]);
    assert_eq!(j[1].channels, [R(Y), T(X), R(Z), R(X)]);
    assert_eq!(j[1].rotation_order, [Y, Z, X]);
    assert_eq!(m.fps, 2.0);
    assert_eq!(m.values, [1., 2., 3., 4., 5., 6., 7.]);
}

#[test]
fn tokens_split_oddly_and_names_with_spaces() {
    let text = "hierarchy\nROOT Hips {\n OFFSET 0\n 0 0 CHANNELS\n 3 Xposition\nYposition \
        Zposition\nJOINT Left Arm\n\n{ OFFSET 1 2 3 CHANNELS 1 Zrotation End\nSite { OFFSET 0 0 \
        1 } } }\nmotion\nFRAMES:\n2\nframe time:\t0.01\n1 2 3 4\n\n5 6 7 8\n";
    let m = parse(text).unwrap();
    let names: Vec<&str> = m.skeleton.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, ["Hips", "Left Arm", "Left Arm_end"]);
    assert_eq!(m.skeleton.joints[1].offset, DVec3::new(1.0, 2.0, 3.0));
    assert_eq!(m.skeleton.joints[2].offset, DVec3::Z);
    assert_eq!(m.values, [1., 2., 3., 4., 5., 6., 7., 8.]);
}

#[test]
fn end_site_names_avoid_real_names() {
    let text = "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\nEnd Site\n{\nOFFSET 0 1 0\n}\n\
        End Site\n{\nOFFSET 0 2 0\n}\nJOINT a_end\n{\nOFFSET 0 3 0\n}\n}\nMOTION\nFrames: 0\n\
        Frame Time: 1\n";
    let m = parse(text).unwrap();
    let names: Vec<&str> = m.skeleton.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, ["a", "a_end2", "a_end3", "a_end"]);
    assert_eq!(m.frame_count(), 0);
}

#[test]
fn crlf_and_byte_order_mark_equal_lf() {
    let crlf = SMALL.replace('\n', "\r\n");
    assert_ne!(crlf, SMALL);
    assert_eq!(parse(&crlf).unwrap(), parse(SMALL).unwrap());
    let bom = format!("\u{feff}{crlf}");
    assert_eq!(parse(&bom).unwrap(), parse(SMALL).unwrap());
}

#[test]
fn float_forms() {
    let m = parse(&clip("1", "+8.33333e-003", &["1 -.5 1e-07 7.6e-016 +3."])).unwrap();
    assert_eq!(m.values, [1.0, -0.5, 1e-7, 7.6e-16, 3.0]);
    assert_eq!(m.fps, 1.0 / 8.33333e-3);
}

#[test]
fn write_then_parse_is_identity() {
    let m = parse(SMALL).unwrap();
    let text = write_string(&m);
    let back = parse(&text).unwrap();
    assert_eq!(back, m);
    assert_eq!(write_string(&back), text);
}

#[test]
fn write_round_trips_awkward_numbers() {
    let mut rng = StdRng::seed_from_u64(7);
    let mut m = parse(SMALL).unwrap();
    m.fps = 120.0;
    m.values = (0..13 * 50)
        .map(|i| match i % 4 {
            0 => rng.random_range(-1e-12..1e-12),
            1 => rng.random_range(-1e12..1e12),
            2 => -0.0,
            _ => rng.random_range(-180.0..180.0),
        })
        .collect();
    m.skeleton.joints[0].offset = DVec3::new(1.0 / 3.0, -2e-300, 5e300);
    assert_eq!(parse(&write_string(&m)).unwrap(), m);
}

#[test]
fn write_rejects_non_bvh_skeletons() {
    let base = parse(SMALL).unwrap();
    let breaks: [fn(&mut Motion); 6] = [
        |m| m.skeleton.joints[1].offset_frame = OffsetFrame::Own,
        |m| m.skeleton.joints[1].axis = DMat3::from_rotation_x(0.1),
        |m| m.skeleton.joints[1].rotation_order.reverse(),
        |m| m.skeleton.joints[2].channels.push(R(X)),
        |m| m.values.push(1.0),
        |m| m.skeleton.joints[3].name = "Left\nHip".into(),
    ];
    for (i, break_it) in breaks.iter().enumerate() {
        let mut m = base.clone();
        break_it(&mut m);
        let mut out = Vec::new();
        let err = bvh::write(&m, &mut out).expect_err("write should refuse");
        assert_eq!(err.kind(), std::io::ErrorKind::InvalidInput, "case {i}");
        assert!(out.is_empty(), "case {i} wrote something");
    }
    // Parents must precede their subtrees contiguously (pre-order).
    let mut m = base;
    let knee = Joint { name: "Late".into(), parent: Some(1), ..m.skeleton.joints[1].clone() };
    m.skeleton.joints.push(knee);
    assert!(bvh::write(&m, &mut Vec::new()).is_err());
}

#[test]
fn empty_file() {
    for text in ["", "\n\r\n  \n"] {
        assert_err(parse(text), |k| *k == ParseErrorKind::Empty, 0, None);
    }
}

#[test]
fn truncated_inside_hierarchy() {
    let cut: String = HEAD.lines().take(10).map(|l| format!("{l}\n")).collect();
    assert_err(parse(&cut), |k| matches!(k, ParseErrorKind::Truncated(_)), 10, None);
    let no_motion =
        assert_err(parse(HEAD), |k| matches!(k, ParseErrorKind::Truncated(_)), 15, None);
    assert!(no_motion.to_string().contains("MOTION"), "{no_motion}");
}

#[test]
fn truncated_frames() {
    let text = clip("3", "0.1", &["1 2 3 4 5", "1 2 3 4 5"]);
    let err = assert_err(parse(&text), |k| matches!(k, ParseErrorKind::Truncated(_)), 20, None);
    assert!(err.to_string().contains("only 2"), "{err}");
}

#[test]
fn wrong_value_count() {
    let few = clip("2", "0.1", &["1 2 3 4 5", "1 2 3 4"]);
    let err = assert_err(parse(&few), |k| matches!(k, ParseErrorKind::ChannelCount(_)), 20, None);
    assert!(err.to_string().contains("expected 5 values, found 4"), "{err}");
    let many = clip("1", "0.1", &["1 2 3 4 5 66 7"]);
    let err =
        assert_err(parse(&many), |k| matches!(k, ParseErrorKind::ChannelCount(_)), 19, Some(11));
    assert!(err.to_string().contains("expected 5 values, found 7"), "{err}");
}

#[test]
fn not_finite_values() {
    for bad in ["nan", "inf", "-Infinity", "1e999"] {
        let text = clip("1", "0.1", &[&format!("1 2 {bad} 4 5")]);
        assert_err(parse(&text), |k| matches!(k, ParseErrorKind::NotFinite(_)), 19, Some(5));
    }
    let offset = HEAD.replace("OFFSET 0 1 0\n\t\tCHANNELS", "OFFSET 0 NaN 0\n\t\tCHANNELS");
    assert_err(parse(&offset), |k| matches!(k, ParseErrorKind::NotFinite(_)), 8, Some(12));
}

#[test]
fn bad_numbers() {
    let text = clip("1", "0.1", &["1 2 3 4,5 5"]);
    assert_err(parse(&text), |k| matches!(k, ParseErrorKind::BadNumber(_)), 19, Some(7));
    let count = clip("many", "0.1", &[]);
    assert_err(parse(&count), |k| matches!(k, ParseErrorKind::BadNumber(_)), 17, Some(9));
    let time = clip("1", "0.1s", &[]);
    assert_err(parse(&time), |k| matches!(k, ParseErrorKind::BadNumber(_)), 18, Some(13));
}

#[test]
fn binary_garbage() {
    let mut bytes = b"HIERARCHY\nROOT a\n{ OFF".to_vec();
    bytes.extend_from_slice(&[0x00, 0x9f, 0x92, 0x96]);
    let result = bvh::parse(&bytes[..], &Limits::default());
    assert_err(result, |k| matches!(k, ParseErrorKind::Binary(_)), 3, Some(6));
    let utf8 = [b"HIERARCHY\n".as_slice(), &[0xff, 0xfe, b'\n']].concat();
    let result = bvh::parse(&utf8[..], &Limits::default());
    assert_err(result, |k| matches!(k, ParseErrorKind::Binary(_)), 2, Some(1));
}

#[test]
fn extra_frame_lines_are_invalid() {
    let text = clip("1", "0.1", &["1 2 3 4 5", "", "  6 7 8 9 10"]);
    assert_err(parse(&text), |k| matches!(k, ParseErrorKind::Invalid(_)), 21, Some(3));
}

#[test]
fn unknown_keywords() {
    let text = HEAD.replace("\t\tOFFSET 0 1 0\n\t\tCHANNELS", "\t\tOFSET 0 1 0\n\t\tCHANNELS");
    assert_err(parse(&text), |k| matches!(k, ParseErrorKind::Syntax(_)), 8, Some(3));
    let channel = HEAD.replace("Zrotation Xrotation", "Zrotation Wrotation");
    assert_err(parse(&channel), |k| matches!(k, ParseErrorKind::Syntax(_)), 9, Some(24));
    let motion = format!("{HEAD}MOTOIN\n");
    assert_err(parse(&motion), |k| matches!(k, ParseErrorKind::Syntax(_)), 16, Some(1));
    let time = clip("1", "0.1 0.2", &["1 2 3 4 5"]);
    assert_err(parse(&time), |k| matches!(k, ParseErrorKind::Syntax(_)), 18, Some(17));
    let site_channels = HEAD.replace("\t\t\tOFFSET 0 1 0", "\t\t\tCHANNELS 1 Xrotation");
    let err =
        assert_err(parse(&site_channels), |k| matches!(k, ParseErrorKind::Syntax(_)), 12, Some(4));
    assert!(err.to_string().contains("End Site of \"Chest\""), "{err}");
}

#[test]
fn invalid_structure() {
    let is_invalid = |k: &ParseErrorKind| matches!(k, ParseErrorKind::Invalid(_));
    let no_channels = "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\n}\nMOTION\nFrames: 0\nFrame Time: 1\n";
    assert_err(parse(no_channels), is_invalid, 6, Some(1));
    let two_roots = format!("{HEAD}ROOT b\n{{\nOFFSET 0 0 0\n}}\nMOTION\n");
    let err = assert_err(parse(&two_roots), is_invalid, 16, Some(1));
    assert!(err.to_string().contains("one ROOT"), "{err}");
    let twice = HEAD.replace("Zrotation Xrotation", "Zrotation zrotation");
    assert_err(parse(&twice), is_invalid, 9, Some(24));
    let seven = "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 7 Xrotation\n";
    assert_err(parse(seven), is_invalid, 5, Some(10));
    let same_name = HEAD.replace("JOINT Chest", "JOINT Hips");
    assert_err(parse(&same_name), is_invalid, 6, Some(2));
    for time in ["0", "-0.1"] {
        assert_err(parse(&clip("1", time, &["1 2 3 4 5"])), is_invalid, 18, Some(13));
    }
}

#[test]
fn hierarchy_ten_thousand_deep_is_a_limit() {
    let mut text = String::from("HIERARCHY\nROOT j0 { OFFSET 0 0 0 CHANNELS 1 Xrotation\n");
    for k in 1..10_000 {
        text.push_str(&format!("JOINT j{k} {{ OFFSET 0 1 0 CHANNELS 1 Xrotation\n"));
    }
    text.push_str(&"}".repeat(10_000));
    let limits = Limits::default();
    // The root is depth 1 on line 2, so depth max_depth + 1 opens on line max_depth + 2.
    let err = assert_err(
        parse(&text),
        |k| matches!(k, ParseErrorKind::Limit(_)),
        limits.max_depth + 2,
        Some(1),
    );
    assert!(err.to_string().contains("max_depth = 128"), "{err}");
}

#[test]
fn joint_count_limit() {
    let limits = Limits { max_joints: 2, ..Limits::default() };
    let result = bvh::parse(clip("0", "1", &[]).as_bytes(), &limits);
    assert_err(result, |k| matches!(k, ParseErrorKind::Limit(_)), 10, Some(3));
}

#[test]
fn huge_frame_count_fails_fast() {
    let start = std::time::Instant::now();
    let text = clip("1000000000000", "0.1", &["1 2 3 4 5"]);
    let err = assert_err(parse(&text), |k| matches!(k, ParseErrorKind::Limit(_)), 17, Some(9));
    assert!(err.to_string().contains("1000000000000"), "{err}");
    assert!(start.elapsed().as_secs() < 5, "took {:?}", start.elapsed());
    // At the limit itself a lying count only reports truncation.
    let limits = Limits { max_frames: 10_000_000, max_samples: usize::MAX, ..Limits::default() };
    let text = clip("10000000", "0.1", &["1 2 3 4 5"]);
    let result = bvh::parse(text.as_bytes(), &limits);
    assert_err(result, |k| matches!(k, ParseErrorKind::Truncated(_)), 19, None);
}

#[test]
fn frames_times_joints_is_bounded_before_any_frame_is_read() {
    // Each factor is within its own limit; the product is not.
    let limits = Limits { max_samples: 1000, ..Limits::default() };
    let text = clip("500", "0.1", &["1 2 3 4 5"]);
    let err = assert_err(
        bvh::parse(text.as_bytes(), &limits),
        |k| matches!(k, ParseErrorKind::Limit(_)),
        17,
        Some(9),
    );
    assert!(err.to_string().contains("max_samples = 1000"), "{err}");
}

#[test]
fn frame_rates_outside_1_to_1000_hz_are_limits() {
    for (time, limit) in [("10000000", "min_fps = 1"), ("0.0001", "max_fps = 1000")] {
        let text = clip("1", time, &["1 2 3 4 5"]);
        let err = assert_err(parse(&text), |k| matches!(k, ParseErrorKind::Limit(_)), 18, Some(13));
        assert!(err.to_string().contains(limit), "{err}");
    }
    for time in ["0", "-1"] {
        let text = clip("1", time, &["1 2 3 4 5"]);
        assert_err(parse(&text), |k| matches!(k, ParseErrorKind::Invalid(_)), 18, Some(13));
    }
}

#[test]
fn file_over_max_bytes() {
    let limits = Limits { max_bytes: SMALL.len() as u64 - 1, ..Limits::default() };
    let err = bvh::parse(SMALL.as_bytes(), &limits).expect_err("too big");
    assert!(matches!(err.kind, ParseErrorKind::Limit(_)), "{err}");
    assert_eq!(err.line, SMALL.lines().count());
    let exact = Limits { max_bytes: SMALL.len() as u64, ..Limits::default() };
    assert!(bvh::parse(SMALL.as_bytes(), &exact).is_ok());
}

/// A handful of edits that keep a file almost valid, where parsers break.
fn mutate(rng: &mut StdRng, bytes: &mut Vec<u8>) {
    const PIECES: [&[u8]; 12] = [
        b"{",
        b"}",
        b"JOINT x ",
        b"End Site",
        b"\n",
        b"\r\n",
        b"nan",
        b"1e999",
        b"\0",
        b"\xff",
        b"CHANNELS 9 ",
        b"-",
    ];
    let at = rng.random_range(0..=bytes.len());
    match rng.random_range(0..5) {
        0 if at < bytes.len() => bytes[at] = rng.random(),
        1 => {
            let end = (at + rng.random_range(0..40)).min(bytes.len());
            bytes.drain(at..end);
        }
        2 => {
            let piece = PIECES[rng.random_range(0..PIECES.len())];
            bytes.splice(at..at, piece.iter().copied());
        }
        3 => bytes.truncate(at),
        _ => {
            let end = (at + rng.random_range(0..80)).min(bytes.len());
            let copy = bytes[at..end].to_vec();
            bytes.splice(at..at, copy);
        }
    }
}

#[test]
fn mutations_never_panic_and_successes_round_trip() {
    let mut rng = StdRng::seed_from_u64(2004);
    let limits = Limits::default();
    let mut parsed = 0;
    for _ in 0..2000 {
        let mut bytes = SMALL.as_bytes().to_vec();
        for _ in 0..rng.random_range(1..4) {
            mutate(&mut rng, &mut bytes);
        }
        if let Ok(m) = bvh::parse(&bytes[..], &limits) {
            parsed += 1;
            let again = bvh::parse(write_string(&m).as_bytes(), &limits).unwrap();
            assert_eq!(again, m, "from {:?}", String::from_utf8_lossy(&bytes));
        }
    }
    // Both outcomes must be exercised for the test to mean anything.
    assert!((20..1980).contains(&parsed), "{parsed} of 2000 parsed");
}

#[test]
fn skeleton_helpers_agree_with_parse() {
    let m = parse(SMALL).unwrap();
    let (offsets, total) = m.skeleton.channel_offsets();
    assert_eq!(offsets, [0, 6, 9, 9, 12, 13]);
    assert_eq!(total, 13);
    assert_eq!(m.skeleton.joint_index("LeftKnee"), Some(4));
}
