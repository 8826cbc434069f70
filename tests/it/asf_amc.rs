//! ASF/AMC parsing and writing against real CMU capture, a hand-written
//! skeleton, and one test per class of bad input.

use std::path::PathBuf;

use glam::{DMat3, DVec3};
use motioncost::mocap::{
    AngleUnit, Axis, Channel, Limits, Motion, OffsetFrame, ParseError, ParseErrorKind, Skeleton,
    amc, asf,
};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

use Axis::{X, Y, Z};
use Channel::{Rotation as R, Translation as T};

/// CMU data: `MOTIONCOST_DATA`, else the full shared set beside the
/// checkout (`../shared/data`), else the bundled `samples/` subset.
fn data(path: &str) -> PathBuf {
    let manifest = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let root = match std::env::var_os("MOTIONCOST_DATA") {
        Some(dir) => PathBuf::from(dir),
        None if manifest.join("../shared/data/cmu-16").is_dir() => manifest.join("../shared/data"),
        None => manifest.join("samples"),
    };
    root.join(path)
}

fn read(path: &str) -> Vec<u8> {
    std::fs::read(data(path)).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn fixture(name: &str) -> Vec<u8> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/asf").join(name);
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn skeleton(bytes: &[u8]) -> Skeleton {
    asf::parse(bytes, &Limits::default()).expect("skeleton parses")
}

fn cmu16() -> Skeleton {
    skeleton(&read("cmu-16/16.asf"))
}

fn motion(bytes: &[u8], skeleton: &Skeleton) -> Result<Motion, ParseError> {
    amc::parse(bytes, skeleton, amc::CMU_FPS, &Limits::default())
}

fn joint<'s>(s: &'s Skeleton, name: &str) -> &'s motioncost::mocap::Joint {
    &s.joints[s.joint_index(name).unwrap_or_else(|| panic!("no joint {name}"))]
}

fn assert_mat_eq(a: DMat3, b: DMat3, tol: f64) {
    let d = (a - b).to_cols_array().iter().fold(0.0f64, |m, x| m.max(x.abs()));
    assert!(d < tol, "matrices differ by {d}:\n{a}\n{b}");
}

fn assert_vec_eq(a: DVec3, b: DVec3, tol: f64) {
    assert!((a - b).abs().max_element() < tol, "{a} != {b}");
}

/// Asserts an error's kind (by variant), line and column.
fn assert_err(e: ParseError, kind: fn(&ParseErrorKind) -> bool, line: usize, col: Option<usize>) {
    assert!(kind(&e.kind), "unexpected kind: {e}");
    assert_eq!((e.line, e.column), (line, col), "wrong place: {e}");
}

/// Line number (1-based) of the first line equal to `text` after trimming.
fn line_of(file: &str, text: &str) -> usize {
    file.lines().position(|l| l.trim() == text).expect("line present") + 1
}

#[test]
fn cmu16_skeleton_maps_bones_onto_joints() {
    let s = cmu16();
    assert_eq!(s.joints.len(), 31);
    assert_eq!(s.angle_unit, AngleUnit::Degrees);
    assert!((s.meters_per_unit.unwrap() - 0.0254 / 0.45).abs() < 1e-15);
    let root = &s.joints[0];
    assert_eq!((root.name.as_str(), root.parent), ("root", None));
    assert_eq!(root.channels, [T(X), T(Y), T(Z), R(X), R(Y), R(Z)]);
    assert_eq!(root.rotation_order, [Z, Y, X]);
    assert_eq!(root.axis, DMat3::IDENTITY);
    let parent = |name: &str| joint(&s, name).parent.map(|p| s.joints[p].name.as_str());
    assert_eq!(parent("lhipjoint"), Some("root"));
    assert_eq!(parent("lowerback"), Some("root"));
    assert_eq!(parent("lfemur"), Some("lhipjoint"));
    assert_eq!(parent("ltoes"), Some("lfoot"));
    assert_eq!(parent("rclavicle"), Some("thorax"));
    assert_eq!(parent("rthumb"), Some("rwrist"));
    for (i, j) in s.joints.iter().enumerate() {
        assert!(j.parent.is_none_or(|p| p < i), "{} before its parent", j.name);
        assert_eq!((j.offset_frame, j.end_site), (OffsetFrame::Own, false));
    }
    // Depth-first pre-order, which CMU's :bonedata order happens to be.
    let names: Vec<&str> = s.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(
        names[..7],
        ["root", "lhipjoint", "lfemur", "ltibia", "lfoot", "ltoes", "rhipjoint"]
    );
    let lfemur = joint(&s, "lfemur");
    let dir = DVec3::new(0.34202, -0.939693, 0.0).normalize();
    assert_vec_eq(lfemur.offset, dir * 7.03469, 1e-12);
    assert_mat_eq(lfemur.axis, DMat3::from_rotation_z(20f64.to_radians()), 1e-15);
    let lhip = DVec3::new(0.635348, -0.713158, 0.296208).normalize() * 2.47672;
    assert_vec_eq(joint(&s, "lhipjoint").offset, lhip, 1e-12);
    let lfoot = joint(&s, "lfoot");
    let c = DMat3::from_rotation_z(20f64.to_radians())
        * DMat3::from_rotation_y(7.62852e-016f64.to_radians())
        * DMat3::from_rotation_x(-90f64.to_radians());
    assert_mat_eq(lfoot.axis, c, 1e-15);
    assert_eq!(lfoot.channels, [R(X), R(Z)]);
    assert_eq!(lfoot.rotation_order, [Z, X]);
    assert_eq!(joint(&s, "ltibia").channels, [R(X)]);
    assert_eq!(joint(&s, "lclavicle").channels, [R(Y), R(Z)]);
    assert_eq!(joint(&s, "lwrist").channels, [R(Y)]);
    assert!(joint(&s, "lhipjoint").channels.is_empty());
    assert_eq!(s.channel_count(), 62);
}

#[test]
fn every_cmu16_clip_parses_with_the_readme_frame_counts() {
    let s = cmu16();
    let table = [
        (12, 441),
        (13, 444),
        (14, 476),
        (15, 471),
        (16, 510),
        (17, 518),
        (18, 520),
        (24, 297),
        (26, 269),
        (29, 282),
        (8, 239),
        (35, 162),
        (36, 189),
        (37, 184),
        (38, 168),
        (39, 147),
        (40, 194),
        (41, 160),
        (42, 206),
        (43, 210),
        (44, 216),
        (45, 135),
        (46, 136),
        (47, 416),
        (48, 128),
        (49, 127),
        (50, 130),
        (51, 178),
        (52, 173),
        (53, 143),
        (54, 138),
        (55, 181),
        (56, 169),
        (57, 268),
    ];
    let mut checked = 0;
    for (trial, frames) in table {
        let name = format!("cmu-16/16_{trial:02}.amc");
        // The bundled samples hold 18 of the 34 trials.
        if !data(&name).exists() {
            continue;
        }
        checked += 1;
        let m = motion(&read(&name), &s).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(m.frame_count(), frames, "{name}");
        assert_eq!(m.values.len(), frames * 62, "{name}");
        assert_eq!(m.fps, 120.0);
    }
    assert!(checked >= 18, "only {checked} CMU-16 clips found");
}

#[test]
fn first_frame_of_16_35_has_the_file_values() {
    let s = cmu16();
    let m = motion(&read("cmu-16/16_35.amc"), &s).unwrap();
    assert_eq!(m.frame(0)[..6], [0.948937, 18.0131, -32.5725, 6.12902, 1.80495, -4.05368]);
    let (columns, _) = s.channel_offsets();
    let at = |name: &str| &m.frame(0)[columns[s.joint_index(name).unwrap()]..];
    assert_eq!(at("lfemur")[..3], [-34.5412, -0.234509, -18.0331]);
    assert_eq!(at("rclavicle")[..2], [-6.55989e-015, -2.94201e-014]);
    assert_eq!(at("ltoes")[0], -12.8);
    assert_eq!(m.skeleton.angle_unit, AngleUnit::Degrees);
}

#[test]
fn crlf_subjects_06_and_17_parse() {
    for (asf_path, amc_path, frames) in [
        ("cmu-06-dribble/06.asf", "cmu-06-dribble/06_02.amc", 721),
        ("cmu-17-sneak/17.asf", "cmu-17-sneak/17_03.amc", 450),
    ] {
        let s = skeleton(&read(asf_path));
        assert_eq!(s.joints.len(), 31, "{asf_path}");
        let m = motion(&read(amc_path), &s).unwrap_or_else(|e| panic!("{amc_path}: {e}"));
        assert_eq!(m.frame_count(), frames, "{amc_path}");
    }
}

#[test]
fn handmade_skeleton_in_radians_with_odd_orders_and_keys() {
    let s = skeleton(&fixture("handmade.asf"));
    assert_eq!(s.angle_unit, AngleUnit::Radians);
    assert_eq!(s.meters_per_unit, Some(0.0254), "default length is one inch");
    let names: Vec<&str> = s.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, ["root", "hips", "spine", "head", "tail"]);
    let parents: Vec<Option<usize>> = s.joints.iter().map(|j| j.parent).collect();
    assert_eq!(parents, [None, Some(0), Some(1), Some(2), Some(1)]);
    let root = &s.joints[0];
    assert_eq!(root.offset, DVec3::new(1.0, 2.0, 3.0));
    assert_eq!(root.channels, [R(Z), R(Y), R(X), T(X), T(Y), T(Z)]);
    assert_eq!(root.rotation_order, [X, Y, Z]);
    let c = DMat3::from_rotation_y(0.2) * DMat3::from_rotation_x(0.1) * DMat3::from_rotation_z(0.3);
    assert_mat_eq(root.axis, c, 1e-15);
    let hips = &s.joints[1];
    assert_eq!(hips.channels, [R(Z), R(X)]);
    assert_eq!(hips.rotation_order, [X, Z]);
    let c = DMat3::from_rotation_x(0.1) * DMat3::from_rotation_y(0.2) * DMat3::from_rotation_z(0.3);
    assert_mat_eq(hips.axis, c, 1e-15);
    assert_vec_eq(hips.offset, DVec3::new(1.2, 0.0, 1.6), 1e-15);
    assert!(s.joints[2].channels.is_empty());
    assert_vec_eq(s.joints[2].offset, DVec3::new(0.0, 1.0, -5.5e-7).normalize(), 1e-15);
    let head = &s.joints[3];
    assert_eq!(head.channels, [R(Y)]);
    let c = DMat3::from_rotation_z(0.35)
        * DMat3::from_rotation_y(7.62852e-16)
        * DMat3::from_rotation_x(-std::f64::consts::FRAC_PI_2);
    assert_mat_eq(head.axis, c, 1e-15);
    assert_eq!(s.joints[4].channels, [T(X), T(Y), T(Z)]);
    assert!(s.joints[4].rotation_order.is_empty());
    assert_eq!(s.channel_count(), 12);

    let m = amc::parse(&fixture("handmade.amc")[..], &s, 30.0, &Limits::default()).unwrap();
    assert_eq!(m.frame_count(), 2);
    assert_eq!(m.skeleton.angle_unit, AngleUnit::Radians);
    // Columns follow joint order, whatever order the file lists bones in.
    let frame1 = [1.0, 2.0, 3.0, 0.1, -0.2, 0.3, 0.5, -0.5, 0.25, 1e-3, -25.0, 0.0];
    assert_eq!(m.frame(0), frame1);
    assert_eq!(m.frame(1)[8], -7.62852e-16);
}

#[test]
fn amc_unit_keyword_sets_the_motion_unit_without_converting() {
    let s = cmu16();
    let text = String::from_utf8(read("cmu-16/16_35.amc")).unwrap().replace(":DEGREES", ":RADIANS");
    let m = motion(text.as_bytes(), &s).unwrap();
    assert_eq!(m.skeleton.angle_unit, AngleUnit::Radians);
    assert_eq!(m.frame(0)[3], 6.12902);
    assert_eq!(s.angle_unit, AngleUnit::Degrees);
}

fn round_trip(s: &Skeleton, m: Option<&Motion>) {
    let mut out = Vec::new();
    asf::write(s, &mut out).unwrap();
    let back = skeleton(&out);
    assert_eq!(back.joints.len(), s.joints.len());
    assert_eq!(back.angle_unit, s.angle_unit);
    let (a, b) = (back.meters_per_unit.unwrap(), s.meters_per_unit.unwrap());
    assert!((a - b).abs() < 1e-15 * b);
    for (j, k) in back.joints.iter().zip(&s.joints) {
        assert_eq!((&j.name, j.parent, &j.channels), (&k.name, k.parent, &k.channels));
        assert_eq!(j.rotation_order, k.rotation_order);
        assert_vec_eq(j.offset, k.offset, 1e-12);
        assert_mat_eq(j.axis, k.axis, 1e-12);
    }
    if let Some(m) = m {
        let mut out = Vec::new();
        amc::write(m, &mut out).unwrap();
        let again = amc::parse(&out[..], &back, m.fps, &Limits::default()).unwrap();
        assert_eq!(again.values, m.values, "values come back bit for bit");
        assert_eq!(again.skeleton.angle_unit, m.skeleton.angle_unit);
    }
}

#[test]
fn write_then_parse_gives_back_the_data() {
    let s = cmu16();
    round_trip(&s, Some(&motion(&read("cmu-16/16_17.amc"), &s).unwrap()));
    let hand = skeleton(&fixture("handmade.asf"));
    let m = amc::parse(&fixture("handmade.amc")[..], &hand, 30.0, &Limits::default()).unwrap();
    round_trip(&hand, Some(&m));
    // A synthetic skeleton, as a test writing one take as BVH and ASF would
    // build it: axes near gimbal lock, translation dofs, meters unknown.
    let mut synthetic = hand.clone();
    synthetic.meters_per_unit = None;
    synthetic.joints[2].axis = DMat3::from_rotation_y(std::f64::consts::FRAC_PI_2);
    synthetic.joints[3].axis =
        DMat3::from_rotation_z(-3.0) * DMat3::from_rotation_y(3e-8 - std::f64::consts::FRAC_PI_2);
    let mut out = Vec::new();
    asf::write(&synthetic, &mut out).unwrap();
    assert_eq!(skeleton(&out).meters_per_unit, Some(0.0254));
    synthetic.meters_per_unit = Some(0.0254);
    round_trip(&synthetic, None);
}

/// Found by the `asf` fuzz target: a bone longer than 1e154 units was
/// written as `length inf` (its squared length overflowed), which the
/// parser rightly refuses.
#[test]
fn bones_too_long_to_square_still_read_back() {
    let mut s = cmu16();
    s.joints[1].offset = DVec3::new(3e300, -4e300, 0.0);
    let mut out = Vec::new();
    asf::write(&s, &mut out).unwrap();
    let back = skeleton(&out).joints[1].offset;
    assert!((back - s.joints[1].offset).abs().max_element() < 1e-12 * 5e300, "{back}");
}

#[test]
fn writers_refuse_what_would_not_read_back() {
    let s = cmu16();
    let invalid = |s: &Skeleton| asf::write(s, Vec::new()).unwrap_err().kind();
    let mut swapped = s.clone();
    swapped.joints.swap(2, 3); // lfemur after its child ltibia
    assert_eq!(invalid(&swapped), std::io::ErrorKind::InvalidInput);
    let mut spaced = s.clone();
    spaced.joints[5].name = "left toes".into();
    assert_eq!(invalid(&spaced), std::io::ErrorKind::InvalidInput);
    let mut bvh_like = s.clone();
    bvh_like.joints[4].offset_frame = OffsetFrame::Parent;
    assert_eq!(invalid(&bvh_like), std::io::ErrorKind::InvalidInput);
    let m = Motion { skeleton: s, fps: 120.0, values: vec![f64::NAN; 62] };
    assert_eq!(amc::write(&m, Vec::new()).unwrap_err().kind(), std::io::ErrorKind::InvalidInput);
}

// ---- bad input: one test per class, each pinning kind and place ----

/// Frames 1..=`frames` of 16_35 (29 lines each after a 3-line header).
fn amc_head(frames: usize) -> String {
    let text = String::from_utf8(read("cmu-16/16_35.amc")).unwrap();
    let lines: Vec<&str> = text.lines().take(3 + 30 * frames).collect();
    lines.join("\n") + "\n"
}

#[test]
fn truncated_amc_names_the_cut_frame() {
    let s = cmu16();
    let text = amc_head(2);
    // Cut frame 2 (line 34) after its "rtibia" line.
    let rtibia = 34 + text.lines().skip(34).position(|l| l.starts_with("rtibia")).unwrap();
    let cut: String = text.lines().take(rtibia + 1).map(|l| format!("{l}\n")).collect();
    let e = motion(cut.as_bytes(), &s).unwrap_err();
    assert_err(e, |k| matches!(k, ParseErrorKind::Truncated(m) if m.contains("lfemur")), 34, None);
    // Cut in the middle of a line: that line has too few values.
    let mid = &text[..text.find("lfemur -34.5412").unwrap() + "lfemur -34.5412".len()];
    let e = motion(mid.as_bytes(), &s).unwrap_err();
    assert_err(e, |k| matches!(k, ParseErrorKind::ChannelCount(_)), 30, Some(1));
}

#[test]
fn wrong_value_count_points_at_the_extra_value() {
    let text = amc_head(2).replace("ltibia 28.1479\n", "ltibia 28.1479 1.0\n");
    let e = motion(text.as_bytes(), &cmu16()).unwrap_err();
    assert_err(e, |k| matches!(k, ParseErrorKind::ChannelCount(_)), 31, Some(16));
    // A bone that has no line in a frame, noticed when the next one starts.
    let text = amc_head(2).replace("ltibia 28.1479\n", "");
    let e = motion(text.as_bytes(), &cmu16()).unwrap_err();
    assert_err(
        e,
        |k| matches!(k, ParseErrorKind::ChannelCount(m) if m.contains("ltibia")),
        4,
        None,
    );
    // The same bone twice in one frame.
    let text = amc_head(2).replace("ltibia 28.1479\n", "ltibia 28.1479\nltibia 28.1479\n");
    let e = motion(text.as_bytes(), &cmu16()).unwrap_err();
    assert_err(e, |k| matches!(k, ParseErrorKind::Invalid(_)), 32, Some(1));
}

#[test]
fn nan_and_infinite_values_are_rejected_where_they_are() {
    for bad in ["NaN", "1e999", "-inf"] {
        let text = amc_head(1).replace("rtibia 46.459", &format!("rtibia {bad}"));
        let e = motion(text.as_bytes(), &cmu16()).unwrap_err();
        let line = line_of(&text, &format!("rtibia {bad}"));
        assert_err(e, |k| matches!(k, ParseErrorKind::NotFinite(_)), line, Some(8));
    }
}

#[test]
fn unknown_bone_in_amc_has_line_and_column() {
    let text = amc_head(1).replace("lradius 103.166", "lradiux 103.166");
    let e = motion(text.as_bytes(), &cmu16()).unwrap_err();
    let line = line_of(&text, "lradiux 103.166");
    assert_err(e, |k| *k == ParseErrorKind::UnknownBone("lradiux".into()), line, Some(1));
}

#[test]
fn frame_numbers_must_count_up_from_one() {
    let text = amc_head(2).replacen("\n2\n", "\n3\n", 1);
    let e = motion(text.as_bytes(), &cmu16()).unwrap_err();
    assert_err(
        e,
        |k| matches!(k, ParseErrorKind::Syntax(m) if m.contains("expected frame 2")),
        34,
        Some(1),
    );
}

#[test]
fn missing_skeleton_data_is_reported() {
    let empty = Skeleton { joints: vec![], angle_unit: AngleUnit::Degrees, meters_per_unit: None };
    let e = motion(amc_head(1).as_bytes(), &empty).unwrap_err();
    assert_err(e, |k| matches!(k, ParseErrorKind::MissingSkeleton(_)), 0, None);
    let text =
        ":units\n  angle deg\n:root\n  order TX TY TZ\n:bonedata\n:hierarchy\n  begin\n  end\n";
    let e = asf::parse(text.as_bytes(), &Limits::default()).unwrap_err();
    assert_err(e, |k| matches!(k, ParseErrorKind::MissingSkeleton(_)), 5, None);
    let e = asf::parse(&b":name x\n:units\n  angle deg\n"[..], &Limits::default()).unwrap_err();
    assert_err(e, |k| matches!(k, ParseErrorKind::MissingSkeleton(_)), 0, None);
}

#[test]
fn binary_garbage_and_empty_files_are_rejected() {
    let garbage = b"\x7fELF\x02\x01\x01\x00\x00\x00";
    let e = asf::parse(&garbage[..], &Limits::default()).unwrap_err();
    assert_err(e, |k| matches!(k, ParseErrorKind::Binary(_)), 1, Some(5));
    let e = motion(&garbage[..], &cmu16()).unwrap_err();
    assert_err(e, |k| matches!(k, ParseErrorKind::Binary(_)), 1, Some(5));
    for empty in [&b""[..], b"\n  \r\n"] {
        let e = asf::parse(empty, &Limits::default()).unwrap_err();
        assert_err(e, |k| *k == ParseErrorKind::Empty, 0, None);
        let e = motion(empty, &cmu16()).unwrap_err();
        assert_err(e, |k| *k == ParseErrorKind::Empty, 0, None);
    }
}

/// An ASF with a chain of `n` bones `b0 … b{n-1}` below root.
fn chain_asf(n: usize) -> String {
    let mut text = String::from(":root\n  order TX TY TZ RX RY RZ\n:bonedata\n");
    for i in 0..n {
        text += &format!("  begin\n    name b{i}\n    direction 0 1 0\n    length 1\n  end\n");
    }
    text += ":hierarchy\n  begin\n    root b0\n";
    for i in 1..n {
        text += &format!("    b{} b{i}\n", i - 1);
    }
    text + "  end\n"
}

#[test]
fn a_hierarchy_10000_deep_hits_a_limit_not_the_stack() {
    let text = chain_asf(10_000);
    let e = asf::parse(text.as_bytes(), &Limits::default()).unwrap_err();
    // Root plus 1023 bones fill max_joints 1024; the next `begin` is over.
    assert_err(e, |k| matches!(k, ParseErrorKind::Limit(_)), 4 + 5 * 1023, Some(3));
    let many = Limits { max_joints: 20_000, ..Limits::default() };
    let e = asf::parse(text.as_bytes(), &many).unwrap_err();
    // Root is depth 1, so b127 is the first bone deeper than 128.
    assert_err(e, |k| matches!(k, ParseErrorKind::Limit(_)), line_of(&text, "b126 b127"), Some(10));
    let deep = Limits { max_joints: 20_000, max_depth: 20_000, ..Limits::default() };
    assert_eq!(asf::parse(text.as_bytes(), &deep).unwrap().joints.len(), 10_001);
}

#[test]
fn frame_count_over_max_frames_is_a_limit() {
    let small = Limits { max_frames: 100, ..Limits::default() };
    let e = amc::parse(&read("cmu-16/16_35.amc")[..], &cmu16(), 120.0, &small).unwrap_err();
    assert_err(e, |k| matches!(k, ParseErrorKind::Limit(_)), 3 + 30 * 100 + 1, Some(1));
}

#[test]
fn cycles_and_second_parents_in_hierarchy_are_errors() {
    let text = chain_asf(3).replace("    b0 b1\n    b1 b2\n", "    b1 b2\n    b2 b1\n");
    let e = asf::parse(text.as_bytes(), &Limits::default()).unwrap_err();
    assert_err(
        e,
        |k| matches!(k, ParseErrorKind::Invalid(m) if m.contains("b1")),
        line_of(&text, "b2 b1"),
        Some(8),
    );
    let text = chain_asf(3).replace("    root b0\n", "    root b0 b2\n");
    let e = asf::parse(text.as_bytes(), &Limits::default()).unwrap_err();
    assert_err(e, |k| matches!(k, ParseErrorKind::Invalid(_)), line_of(&text, "b1 b2"), Some(8));
    let text = chain_asf(3).replace("    b1 b2\n", "    b1 b1\n");
    let e = asf::parse(text.as_bytes(), &Limits::default()).unwrap_err();
    assert_err(e, |k| matches!(k, ParseErrorKind::Invalid(_)), line_of(&text, "b1 b1"), Some(8));
    let text = chain_asf(3).replace("    b1 b2\n", "    b1 b3\n");
    let e = asf::parse(text.as_bytes(), &Limits::default()).unwrap_err();
    assert_err(
        e,
        |k| *k == ParseErrorKind::UnknownBone("b3".into()),
        line_of(&text, "b1 b3"),
        Some(8),
    );
}

#[test]
fn asf_bone_blocks_are_checked() {
    let parse = |text: String| asf::parse(text.as_bytes(), &Limits::default()).unwrap_err();
    let dof = "    dof rx ry\n    limits (-1 1)\n";
    let e = parse(chain_asf(2).replacen("    length 1\n", &format!("    length 1\n{dof}"), 1));
    assert_err(
        e,
        |k| matches!(k, ParseErrorKind::Invalid(m) if m.contains("2 dofs but 1")),
        9,
        None,
    );
    let e = parse(chain_asf(2).replacen("    length 1\n", "    length 1\n    dof rx l\n", 1));
    assert_err(e, |k| matches!(k, ParseErrorKind::Syntax(m) if m.contains("`l`")), 8, Some(12));
    let e = parse(chain_asf(2).replacen("    length 1\n", "", 1));
    assert_err(e, |k| matches!(k, ParseErrorKind::Syntax(m) if m.contains("length")), 7, Some(3));
    let e = parse(chain_asf(2).replacen("direction 0 1 0", "direction 0 1", 1));
    assert_err(e, |k| matches!(k, ParseErrorKind::Syntax(_)), 6, Some(5));
    let e = parse(chain_asf(2).replacen("name b1", "name b0", 1));
    assert_err(e, |k| matches!(k, ParseErrorKind::Invalid(_)), 10, Some(10));
    let e = parse(chain_asf(2).replacen("  end\n", "", 1));
    assert_err(e, |k| matches!(k, ParseErrorKind::Syntax(_)), 8, Some(3));
}

// ---- robustness ----

fn mutate(rng: &mut StdRng, input: &[u8]) -> Vec<u8> {
    const PIECES: [&[u8]; 10] =
        [b"nan", b"1e999", b"(", b")", b"\n", b":bonedata\n", b"begin\n", b"end\n", b"-", b"root"];
    let mut out = input.to_vec();
    for _ in 0..rng.random_range(1..4) {
        let at = rng.random_range(0..=out.len());
        match rng.random_range(0..5) {
            0 => out.truncate(at),
            1 if at < out.len() => out[at] = rng.random(),
            2 => {
                let end = (at + rng.random_range(0..200)).min(out.len());
                out.drain(at..end);
            }
            3 => {
                let end = (at + rng.random_range(0..200)).min(out.len());
                let copy = out[at..end].to_vec();
                out.splice(at..at, copy);
            }
            _ => {
                drop(out.splice(at..at, PIECES[rng.random_range(0..PIECES.len())].iter().copied()))
            }
        }
    }
    out
}

#[test]
fn random_mutations_never_panic() {
    let asf_bytes = read("cmu-16/16.asf");
    let amc_bytes = amc_head(4).into_bytes();
    let s = cmu16();
    let mut rng = StdRng::seed_from_u64(16);
    let (mut ok, mut failed) = (0, 0);
    let start = std::time::Instant::now();
    for i in 0..2000 {
        let result = if i % 2 == 0 {
            asf::parse(&mutate(&mut rng, &asf_bytes)[..], &Limits::default()).map(drop)
        } else {
            motion(&mutate(&mut rng, &amc_bytes), &s).map(drop)
        };
        if result.is_ok() { ok += 1 } else { failed += 1 }
    }
    assert_eq!(ok + failed, 2000);
    assert!(failed > 500, "mutations should mostly break the files ({ok} parsed)");
    assert!(start.elapsed().as_secs() < 20, "took {:?}", start.elapsed());
}
