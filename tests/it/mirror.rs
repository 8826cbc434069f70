//! Mirrored capture (issue 22 B): a mirrored clip is the original
//! reflected, on real CMU ASF/AMC, on BVH with `Left`/`Right` names and on
//! synthetic rigs of every naming rule; it turns the other way; mirroring
//! twice gives the motion back; a rig that does not pair is refused,
//! naming its joints, in the library, the build and over gRPC; and a class
//! with mirrors has a map symmetric about the agent's heading.

use std::collections::HashMap;

use glam::DVec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::support::rig::{Export, amc_as_bvh, export};
use crate::support::server::{TestServer, build as build_class, field_of, upload_walk_bvh};
use crate::support::{sample, sample_clip, walker};
use motioncost::Control;
use motioncost::costmap::{
    Algorithm, CostMap, ExactParams, GridSpec, MapLimits, MapRequest, UnrollParams, compute_map,
};
use motioncost::graph::build::{BuildError, BuildParams, build, prepare};
use motioncost::graph::{MotionGraph, format};
use motioncost::mocap::mirror::{mirror_motion, pairs};
use motioncost::mocap::{
    Clip, ClipFormat, ClipHeader, LengthUnit, Limits, MirrorError, Motion, bvh, read_clip,
    wrap_angle,
};
use motioncost::service::pb;

/// How a rig spells its sides.
#[derive(Debug, Clone, Copy)]
enum Naming {
    /// `lfemur`, as CMU (the rigs' own names).
    Cmu,
    /// `LeftFemur`.
    LeftRight,
    /// `femur_L`.
    Underscore,
    /// `femur.L`.
    Dot,
}

const NAMINGS: [Naming; 4] = [Naming::Cmu, Naming::LeftRight, Naming::Underscore, Naming::Dot];

/// `motion` with its CMU-style `l…`/`r…` pairs renamed by `naming`.
fn renamed(motion: &Motion, naming: Naming) -> Motion {
    let mut out = motion.clone();
    let names: Vec<String> = motion.skeleton.joints.iter().map(|j| j.name.clone()).collect();
    for joint in &mut out.skeleton.joints {
        let name = &joint.name;
        let side = match name.chars().next() {
            Some('l') => Some(("Left", "L", 'r')),
            Some('r') => Some(("Right", "R", 'l')),
            _ => None,
        };
        let Some((word, letter, other)) = side else { continue };
        if !names.contains(&format!("{other}{}", &name[1..])) {
            continue;
        }
        let stem = &name[1..];
        joint.name = match naming {
            Naming::Cmu => name.clone(),
            Naming::LeftRight => format!("{word}{}{}", stem[..1].to_uppercase(), &stem[1..]),
            Naming::Underscore => format!("{stem}_{letter}"),
            Naming::Dot => format!("{stem}.{letter}"),
        };
    }
    out
}

/// `motion` written as BVH and read back as an upload would be.
fn bvh_clip(motion: &Motion, unit: LengthUnit) -> Clip {
    let mut bytes = Vec::new();
    bvh::write(motion, &mut bytes).expect("BVH writes");
    let header =
        ClipHeader { name: "rig.bvh".into(), unit, accept_implausible: true, ..Default::default() };
    read_clip(bytes.as_slice(), ClipFormat::Bvh, header, &Limits::default()).expect("BVH reads")
}

/// Reflection of mocap space in the mirror plane `z = 0`.
fn reflect(p: DVec3) -> DVec3 {
    DVec3::new(p.x, p.y, -p.z)
}

/// The mirror's poses are the original's reflected with sides swapped (to
/// 1 mm), its ground path is `(x, −y, −heading)` of the original's, and
/// its net turn the negative.
fn assert_reflected(clip: &Clip, what: &str) {
    let mirrored = clip.mirrored().unwrap_or_else(|e| panic!("{what}: {e}"));
    let skeleton = &clip.motion.skeleton;
    let pair = pairs(skeleton).expect("pairs");
    let swapped = pair.iter().enumerate().filter(|(j, k)| j != *k).count();
    assert!(swapped >= 8, "{what}: only {swapped} joints swap sides");
    let (a, b) = (&clip.poses, &mirrored.poses);
    assert_eq!(a.joint_names, b.joint_names, "{what}");
    let index: HashMap<&str, usize> =
        a.joint_names.iter().enumerate().map(|(i, n)| (n.as_str(), i)).collect();
    let partner: Vec<usize> = a
        .joint_names
        .iter()
        .map(|n| {
            let j = skeleton.joint_index(n).expect("a joint of the skeleton");
            index[skeleton.joints[pair[j]].name.as_str()]
        })
        .collect();
    let mut worst = 0.0f64;
    for f in 0..a.frame_count() {
        let (pa, pb) = (a.frame(f), b.frame(f));
        for (j, &k) in partner.iter().enumerate() {
            worst = worst.max((pb[j] - reflect(pa[k])).length());
        }
    }
    assert!(worst < 1e-3, "{what}: a mirrored joint is {worst} m from its reflection");
    let (ta, tb) = (&a.trajectory.poses, &b.trajectory.poses);
    for (p, q) in ta.iter().zip(tb) {
        assert!((p.x - q.x).abs() < 1e-3 && (p.y + q.y).abs() < 1e-3, "{what}: {p:?} vs {q:?}");
        assert!(wrap_angle(p.heading + q.heading).abs() < 1e-6, "{what}: {p:?} vs {q:?}");
    }
    let (turn, mirrored_turn) = (a.trajectory.heading_change(), b.trajectory.heading_change());
    assert_close!(mirrored_turn, -turn, 1e-6);
    assert_eq!(mirrored.labels, clip.labels, "{what}: labels carry over");
}

#[test]
fn mirrored_cmu_clips_are_their_reflections_turning_the_other_way() {
    // 16_24 and 16_26 veer, 16_17 turns about 100° left, 16_35 runs.
    for name in ["16_24", "16_26", "16_17", "16_35"] {
        let clip = sample_clip(&format!("cmu-16/{name}.amc"));
        assert_reflected(&clip, name);
        if name == "16_17" {
            let turn = clip.poses.trajectory.heading_change().to_degrees();
            assert!(turn > 60.0, "16_17 turns left: {turn}°");
        }
    }
}

#[test]
fn mirrored_bvh_of_every_naming_rule_is_its_reflection() {
    let cmu = amc_as_bvh(&sample_clip("cmu-16/16_24.amc").motion);
    let studio = export(&cmu, 7, Export::Studio);
    let synthetic = walker(1.4, 3.0, 60.0, 70.0);
    for naming in NAMINGS {
        let what = format!("CMU as BVH, {naming:?}");
        assert_reflected(&bvh_clip(&renamed(&cmu, naming), LengthUnit::Cmu), &what);
        let what = format!("CMU as a studio joint-orient BVH, {naming:?}");
        assert_reflected(&bvh_clip(&renamed(&studio, naming), LengthUnit::Cmu), &what);
        let what = format!("synthetic walker, {naming:?}");
        let motion = renamed(&synthetic, naming);
        let clip = bvh_clip(&motion, LengthUnit::Meters);
        assert_reflected(&clip, &what);
        assert!(clip.poses.trajectory.heading_change().to_degrees() > 60.0, "{what}");
    }
}

/// A random motion on a random rig: a real take or the synthetic walker,
/// under a random naming, joint-orient layout and values.
fn random_motion(rng: &mut ChaCha8Rng) -> Motion {
    let base = match rng.random_range(0..3) {
        0 => sample_clip("cmu-16/16_15.amc").motion,
        1 => amc_as_bvh(&sample_clip("cmu-16/16_35.amc").motion),
        _ => walker(rng.random_range(0.5..4.0), 1.0, 30.0, rng.random_range(-180.0..180.0)),
    };
    let naming = NAMINGS[rng.random_range(0..NAMINGS.len())];
    let mut motion = renamed(&base, naming);
    if motion.skeleton.joints.iter().all(|j| j.axis == glam::DMat3::IDENTITY) && rng.random() {
        motion = export(&motion, rng.random(), Export::Summing);
    }
    for v in &mut motion.values {
        if rng.random_bool(0.3) {
            *v += rng.random_range(-90.0..90.0);
        }
    }
    motion
}

#[test]
fn mirroring_twice_is_the_identity() {
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    for case in 0..24 {
        let motion = random_motion(&mut rng);
        let once = mirror_motion(&motion).unwrap_or_else(|e| panic!("case {case}: {e}"));
        assert_ne!(once.values, motion.values, "case {case}: a mirror changes the motion");
        let twice = mirror_motion(&once).expect("a mirror mirrors");
        assert_eq!(twice, motion, "case {case}: mirrored twice");
    }
}

/// The joints at and below `j`.
fn subtree(motion: &Motion, j: usize) -> Vec<String> {
    let joints = &motion.skeleton.joints;
    let mut inside = vec![false; joints.len()];
    inside[j] = true;
    for (k, joint) in joints.iter().enumerate() {
        if let Some(p) = joint.parent {
            inside[k] |= inside[p];
        }
    }
    joints.iter().zip(inside).filter(|(_, i)| *i).map(|(j, _)| j.name.clone()).collect()
}

#[test]
fn a_rig_that_does_not_pair_is_refused_naming_its_joints() {
    let mut rng = ChaCha8Rng::seed_from_u64(2204);
    for case in 0..32 {
        let mut motion = random_motion(&mut rng);
        let pair = pairs(&motion.skeleton).expect("the rig pairs");
        let sided: Vec<usize> = (0..pair.len())
            .filter(|&j| pair[j] != j && !motion.skeleton.joints[j].end_site)
            .collect();
        let j = sided[rng.random_range(0..sided.len())];
        let partner = pair[j];
        let original = motion.skeleton.joints[j].name.clone();
        let renamed = format!("{original}x");
        motion.skeleton.joints[j].name = renamed.clone();
        let Err(MirrorError::Unpaired { joints }) = mirror_motion(&motion) else {
            panic!("case {case}: {renamed} (was {original}) mirrored");
        };
        let partner_name = &motion.skeleton.joints[partner].name;
        assert!(
            joints.contains(&renamed) || joints.contains(partner_name),
            "case {case}: {joints:?} names neither {renamed} nor {partner_name}"
        );
        // Their limbs, and beside them a midline limb they now look like.
        let skeleton = &motion.skeleton;
        let parents = [skeleton.joints[j].parent, skeleton.joints[partner].parent];
        let siblings = skeleton.joints.iter().filter(|s| parents.contains(&s.parent));
        let allowed: Vec<String> = [subtree(&motion, j), subtree(&motion, partner)]
            .concat()
            .into_iter()
            .chain(siblings.map(|s| s.name.clone()))
            .collect();
        assert!(
            joints.iter().all(|n| allowed.contains(n)),
            "case {case}: {joints:?} names joints beyond {renamed} and {partner_name}"
        );
    }
}

#[test]
fn a_build_with_mirror_refuses_an_unpairable_rig_by_clip() {
    let mut motion = walker(1.4, 3.0, 30.0, 0.0);
    motion.skeleton.joints[5].name = "rthigh".into(); // was rhip
    let clip = bvh_clip(&motion, LengthUnit::Meters);
    let params = BuildParams { mirror: true, ..BuildParams::default() }.validate().unwrap();
    let err = prepare(&[(clip.clone(), vec!["walk".into()])], &params).unwrap_err();
    let BuildError::Mirror { clip: name, error: MirrorError::Unpaired { joints } } = &err else {
        panic!("{err}");
    };
    assert_eq!(name, "rig.bvh");
    assert!(joints.contains(&"rthigh".to_string()) || joints.contains(&"lhip".to_string()));
    let err = motioncost::Error::from(err);
    assert_eq!((err.kind(), err.field()), (motioncost::ErrorKind::InvalidArgument, Some("mirror")));
    // Without mirror the same clip builds as ever.
    let plain = BuildParams::default().validate().unwrap();
    assert!(prepare(&[(clip, vec!["walk".into()])], &plain).is_ok());
}

/// A graph of subject 16's `names`, labelled by their sidecars.
fn graph(names: &[&str], mirror: bool) -> MotionGraph {
    let clips: Vec<_> =
        names.iter().map(|n| (sample_clip(&format!("cmu-16/{n}.amc")), Vec::new())).collect();
    let params = BuildParams { mirror, ..BuildParams::default() }.validate().unwrap();
    let (prepared, behaviors) = prepare(&clips, &params).expect("clips prepare");
    build(&prepared, behaviors, &params, &Control::new()).expect("graph builds").0
}

fn exact_map(graph: &MotionGraph, grid: GridSpec) -> CostMap {
    let request = MapRequest {
        behavior: "walk".into(),
        grid,
        params: UnrollParams::default(),
        algorithm: Algorithm::Exact(ExactParams::default()),
        environment: None,
        motion: None,
    };
    let valid = request.validate(graph, graph.digest(), &MapLimits::default()).expect("valid");
    compute_map(graph, &valid, &Control::new()).expect("map").map
}

/// Over the mirrored pairs of cells `(col, o + d)` (left) and `(col, o −
/// d)` (right): the pairs, the pairs one side reaches and not the other,
/// the mean |left − right| and the mean (left − right), in seconds.
fn asymmetry(map: &CostMap) -> (usize, usize, f64, f64) {
    let (grid, o) = (map.grid, map.grid.origin[1]);
    let (mut pairs, mut one_sided, mut abs, mut signed) = (0, 0, 0.0, 0.0);
    for d in 1..=o.min(grid.cells_y - 1 - o) {
        for col in 0..grid.cells_x {
            match (map.seconds(col, o + d), map.seconds(col, o - d)) {
                (Some(l), Some(r)) => {
                    pairs += 1;
                    abs += (l - r).abs();
                    signed += l - r;
                }
                (None, None) => {}
                _ => one_sided += 1,
            }
        }
    }
    (pairs, one_sided, abs / pairs.max(1) as f64, signed / pairs.max(1) as f64)
}

#[test]
fn a_mirrored_class_map_is_symmetric_about_the_heading() {
    // The two walks turn left: without mirrors the left is far cheaper.
    let clips = ["16_17", "16_18"];
    let grid = GridSpec::square(15.24, 10);
    let (plain, mirrored) = (graph(&clips, false), graph(&clips, true));
    assert!(!plain.mirror && mirrored.mirror);
    assert_eq!(mirrored.clips.len(), 2 * plain.clips.len());
    let bytes = format::to_bytes(&mirrored);
    assert_eq!(format::from_bytes(&bytes).unwrap(), mirrored, "mirror travels with the graph");
    assert_ne!(plain.digest(), mirrored.digest());
    let (p, m) = (exact_map(&plain, grid), exact_map(&mirrored, grid));
    let (pairs, one_sided, abs, signed) = asymmetry(&m);
    let (_, _, plain_abs, plain_signed) = asymmetry(&p);
    eprintln!(
        "mirrored: {pairs} pairs, {one_sided} one-sided, mean |l − r| {abs:.3} s, mean l − r \
         {signed:.3} s; plain: mean |l − r| {plain_abs:.3} s, mean l − r {plain_signed:.3} s"
    );
    assert!(pairs >= 30, "only {pairs} pairs reached");
    assert_eq!(one_sided, 0, "a cell is reached on one side only");
    // The discretization (heading bins, search lattice) is not itself
    // mirror-symmetric: a frame or two either way, never a side.
    let frame = 1.0 / mirrored.fps;
    assert!(abs <= 2.0 * frame, "mean |left − right| {abs} s");
    assert!(signed.abs() <= frame, "mean left − right {signed} s");
    assert!(plain_signed < -10.0 * frame, "the plain graph favours the left: {plain_signed} s");
}

#[tokio::test]
async fn mirror_over_grpc_travels_with_the_class_and_refuses_an_unpairable_rig() {
    use pb::graph_service_client::GraphServiceClient;
    let server = TestServer::start().await;
    let channel = server.channel().await;
    let left = upload_walk_bvh(&channel, &walker(1.4, 4.0, 60.0, 90.0), "left.bvh").await;
    let straight = upload_walk_bvh(&channel, &walker(1.4, 4.0, 60.0, 0.0), "straight.bvh").await;
    let mut graphs = GraphServiceClient::new(channel.clone());
    let mut class = crate::support::server::class("walker", &[left.clone(), straight], vec![]);
    class.build = Some(pb::BuildSettings { mirror: Some(true), ..Default::default() });
    let put = graphs.put_class(pb::PutClassRequest { class: Some(class.clone()) }).await;
    let stored = put.expect("class stored").into_inner();
    assert_eq!(stored.build.and_then(|b| b.mirror), Some(true));
    let (_, graph) = build_class(&channel, "walker").await;
    let clips = graph.report.as_ref().map_or(0, |r| r.clips.len());
    assert_eq!(clips, 4, "two clips and their mirrors: {graph:?}");
    assert!(graph.graphs.iter().all(|g| g.mirror && g.clips == 4), "{graph:?}");
    // The same class without mirror is a new version.
    class.build = None;
    let plain = graphs.put_class(pb::PutClassRequest { class: Some(class) }).await.unwrap();
    assert_eq!(plain.into_inner().version, stored.version + 1);

    let mut odd = walker(1.4, 4.0, 60.0, 0.0);
    odd.skeleton.joints[1].name = "lthigh".into(); // was lhip
    let odd = upload_walk_bvh(&channel, &odd, "odd.bvh").await;
    let mut class = crate::support::server::class("odd", &[odd], vec![]);
    class.build = Some(pb::BuildSettings { mirror: Some(true), ..Default::default() });
    graphs.put_class(pb::PutClassRequest { class: Some(class) }).await.expect("class stored");
    let status = match graphs
        .build_graph(pb::BuildGraphRequest { class_name: "odd".into(), full: false })
        .await
    {
        Err(status) => status,
        Ok(events) => {
            let mut events = events.into_inner();
            loop {
                match events.message().await {
                    Ok(Some(_)) => {}
                    Ok(None) => panic!("an unpairable rig built with mirror"),
                    Err(status) => break status,
                }
            }
        }
    };
    assert_eq!(status.code(), tonic::Code::InvalidArgument, "{status:?}");
    assert!(status.message().contains("lthigh") || status.message().contains("rhip"), "{status:?}");
    assert_eq!(field_of(&status).as_deref(), Some("mirror"));
    server.stop().await;
}

#[tokio::test]
async fn the_command_line_builds_shows_and_puts_mirror() {
    use crate::client::{client, json, s};
    let dir = tempfile::tempdir().expect("temporary directory");
    let clips = [sample("cmu-16/16_17.amc"), sample("cmu-16/16_29.amc")];
    for (flag, mirror, count) in [(None, false, 2), (Some("--mirror"), true, 4)] {
        let out = dir.path().join(format!("walk-{mirror}.mcgraph"));
        let mut args = vec!["graph".to_string(), "build".into(), "--class".into(), "w".into()];
        args.extend(clips.iter().map(|c| s(c)));
        args.extend(["--out".into(), s(&out), "--json".into()]);
        args.extend(flag.map(String::from));
        let built = json(&args).await;
        let shown = json(&["graph".into(), "show".into(), s(&out), "--json".into()]).await;
        for summary in [&built, &shown] {
            assert_eq!(
                (summary["mirror"].as_bool(), summary["clips"].as_u64()),
                (Some(mirror), Some(count))
            );
        }
    }

    let server = TestServer::start().await;
    let channel = server.channel().await;
    let ids = crate::support::server::upload_amcs(&channel, &sample("cmu-16/16.asf"), &clips).await;
    let mut put: Vec<String> = client(&server, &["class", "put", "walkers"]);
    put.extend(ids.iter().cloned());
    put.extend(["--mirror".into(), "--json".into()]);
    let class = json(&put).await;
    assert_eq!(class["build"]["mirror"].as_bool(), Some(true), "{class}");
    let built = json(&client(&server, &["build", "walkers", "--json"])).await;
    let shown = json(&client(&server, &["graph", "walkers", "--json"])).await;
    assert_eq!(shown["mirror"].as_bool(), Some(true), "{shown} after {built}");
    server.stop().await;
}
