//! Window distances against their definition: brute-force alignment, the
//! f32 tile path against f64, and candidates against an independent scan
//! of the full matrix.

use std::f64::consts::{PI, TAU};
use std::ops::Range;

use glam::{DMat3, DVec3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::tile::{self, Packed, Scratch};
use super::*;
use crate::control::Control;
use crate::graph::GroundPose;

/// Frames of `clips` clips, frame-major, plus weights and clip ranges.
struct Data {
    positions: Vec<DVec3>,
    joints: usize,
    weights: Vec<f64>,
    clips: Vec<Range<usize>>,
}

impl Data {
    fn windows(&self, window: usize) -> Windows<'_> {
        Windows::new(&self.positions, self.joints, &self.weights, window, &self.clips).unwrap()
    }
}

fn random_data(seed: u64, lengths: &[usize], joints: usize) -> Data {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let frames: usize = lengths.iter().sum();
    let positions = (0..frames * joints)
        .map(|_| {
            DVec3::new(
                rng.random_range(-3.0..3.0),
                rng.random_range(0.0..2.0),
                rng.random_range(-3.0..3.0),
            )
        })
        .collect();
    let weights = (0..joints).map(|_| rng.random_range(0.1..2.0)).collect();
    Data { positions, joints, weights, clips: ranges(lengths) }
}

fn ranges(lengths: &[usize]) -> Vec<Range<usize>> {
    let mut start = 0;
    lengths
        .iter()
        .map(|&n| {
            start += n;
            start - n..start
        })
        .collect()
}

/// A walker: the root travels along its heading, which turns at `turn`
/// rad/frame, while the joints swing periodically about body offsets.
fn walker_frames(frames: usize, joints: usize, turn: f64, phase: f64, out: &mut Vec<DVec3>) {
    let (mut root, mut heading) = (DVec3::new(1.0, 0.0, -2.0), 0.3);
    for f in 0..frames {
        let t = f as f64 / 30.0;
        let rot = DMat3::from_rotation_y(heading);
        for j in 0..joints {
            let k = j as f64;
            let offset = DVec3::new(
                0.2 * (k * 1.3).sin(),
                0.1 + 1.6 * k / joints as f64,
                0.2 * (k * 0.7).cos(),
            );
            let swing = 0.25 * (TAU * 1.1 * t + phase + 0.5 * k).sin();
            let local =
                offset + DVec3::new(swing, 0.05 * swing.abs(), 0.3 * swing * (k * 0.9).sin());
            out.push(root + rot * local);
        }
        // Walks along its local +x at 1.3 m/s.
        root += rot * DVec3::new(1.3 / 30.0, 0.0, 0.0);
        heading += turn;
    }
}

fn walker_data(lengths: &[usize], joints: usize) -> Data {
    let mut positions = Vec::new();
    for (c, &n) in lengths.iter().enumerate() {
        walker_frames(n, joints, 0.004 * (c as f64 - 1.0), 0.9 * c as f64, &mut positions);
    }
    let weights = (0..joints).map(|j| 1.0 + (j % 3) as f64).collect();
    Data { positions, joints, weights, clips: ranges(lengths) }
}

/// `Σ w ‖p_a − R_y(θ) p_b − t‖²` with the best `t` for this θ.
fn objective(set: &Windows<'_>, a: usize, b: usize, theta: f64, shift: (f64, f64)) -> f64 {
    let r = DMat3::from_rotation_y(theta);
    let pts: Vec<_> =
        set.points(a).zip(set.points(b)).map(|((w, p), (_, q))| (w, p, r * q)).collect();
    let total: f64 = pts.iter().map(|p| p.0).sum();
    let mean = pts.iter().fold(DVec3::ZERO, |m, (w, p, q)| m + *w * (*p - *q)) / total;
    let t = DVec3::new(mean.x + shift.0, 0.0, mean.z + shift.1);
    pts.iter().map(|(w, p, q)| w * (*p - *q - t).length_squared()).sum()
}

/// Minimises [`objective`] over θ on a grid, then by golden section.
fn brute_force(set: &Windows<'_>, a: usize, b: usize) -> (f64, f64) {
    let f = |th: f64| objective(set, a, b, th, (0.0, 0.0));
    let step = TAU / 3600.0;
    let best =
        (0..3600).map(|k| -PI + k as f64 * step).min_by(|x, y| f(*x).total_cmp(&f(*y))).unwrap();
    let (mut lo, mut hi) = (best - step, best + step);
    let g = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..200 {
        let (m1, m2) = (hi - g * (hi - lo), lo + g * (hi - lo));
        if f(m1) < f(m2) { hi = m2 } else { lo = m1 }
    }
    let th = (lo + hi) / 2.0;
    (f(th), th)
}

fn angle_gap(x: f64, y: f64) -> f64 {
    (x - y + PI).rem_euclid(TAU) - PI
}

#[test]
fn closed_form_matches_brute_force() {
    let data = random_data(1, &[40, 30], 6);
    let set = data.windows(5);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for _ in 0..25 {
        let (a, b) = (rng.random_range(0..set.len()), rng.random_range(0..set.len()));
        let al = set.pair(a, b);
        let (d, th) = brute_force(&set, a, b);
        assert!((al.distance - d).abs() <= 1e-9 * d + 1e-12, "{a},{b}: {} vs {d}", al.distance);
        if a != b {
            assert!(angle_gap(al.theta, th).abs() < 1e-5, "θ {} vs {th}", al.theta);
        }
        // The residual at the reported motion is the distance, and moving
        // the translation off it only makes things worse.
        let residual: f64 = set
            .points(a)
            .zip(set.points(b))
            .map(|((w, p), (_, q))| w * (p - al.apply(q)).length_squared())
            .sum();
        assert!((residual - al.distance).abs() <= 1e-9 * residual + 1e-12);
        for shift in [(1e-3, 0.0), (-1e-3, 0.0), (0.0, 1e-3), (0.0, -1e-3)] {
            assert!(objective(&set, a, b, al.theta, shift) > al.distance);
        }
    }
}

#[test]
fn rotated_copy_has_zero_distance_and_the_inverse_rotation() {
    let mut data = walker_data(&[60], 8);
    let (theta, shift) = (0.7, DVec3::new(3.0, 0.0, -2.0));
    let moved: Vec<DVec3> =
        data.positions.iter().map(|p| DMat3::from_rotation_y(theta) * *p + shift).collect();
    data.positions.extend(moved);
    data.clips = ranges(&[60, 60]);
    let set = data.windows(10);
    let per_clip = 51;
    for a in [0, 17, 50] {
        let al = set.pair(a, per_clip + a);
        assert!(al.distance < 1e-9 * set.moments[a], "D = {}", al.distance);
        // Window b is the copy turned by +0.7, so moving it back is −0.7.
        assert!(angle_gap(al.theta, -theta).abs() < 1e-9, "θ = {}", al.theta);
        for (_, q) in set.points(per_clip + a).take(8) {
            let back = al.apply(q);
            let original = DMat3::from_rotation_y(-theta) * (q - shift);
            assert!((back - original).length() < 1e-9);
        }
    }
}

#[test]
fn ground_pose_is_apply_on_the_ground() {
    let al = Alignment { distance: 0.0, theta: 0.4, translation: (1.5, -0.5) };
    let p = DVec3::new(2.0, 1.0, 3.0);
    let moved = al.apply(p);
    let g = al.ground_pose().compose(GroundPose::new(p.x, -p.z, 0.1));
    assert!((g.x - moved.x).abs() < 1e-12 && (g.y + moved.z).abs() < 1e-12);
    assert!((g.heading - 0.5).abs() < 1e-12);
    // Positive θ turns ground +x toward ground +y: a left turn.
    let turned = Alignment { translation: (0.0, 0.0), ..al }.apply(DVec3::X);
    assert!(-turned.z > 0.0);
}

#[test]
fn distance_is_symmetric_and_the_motions_inverse() {
    let data = random_data(3, &[30, 25], 5);
    let set = data.windows(4);
    let m = set.distance_matrix_f64();
    let n = set.len();
    for a in 0..n {
        assert!(m[a * n + a] <= 1e-12 * set.moments[a]);
        for b in 0..n {
            assert_eq!(m[a * n + b].to_bits(), m[b * n + a].to_bits());
            assert_eq!(set.pair(a, b).distance.to_bits(), set.pair(b, a).distance.to_bits());
        }
    }
    let (ab, ba) = (set.pair(3, 40), set.pair(40, 3));
    let p = DVec3::new(0.3, 1.0, -0.8);
    assert!((ba.apply(ab.apply(p)) - p).length() < 1e-9);
}

/// Whatever the CPU, the exact sums are the portable code's to the bit,
/// with every remainder of points past the vector lanes.
#[test]
fn exact_sums_are_the_portable_ones_to_the_bit() {
    let bits = |(x, y, z): (f64, f64, f64)| [x.to_bits(), y.to_bits(), z.to_bits()];
    for (seed, joints, window) in [(1, 1, 1), (2, 2, 3), (3, 3, 4), (4, 5, 7), (5, 31, 10)] {
        let data = random_data(seed, &[40, 23], joints);
        let set = data.windows(window);
        for a in (0..set.len()).step_by(3) {
            for b in 0..set.len() {
                assert_eq!(bits(set.cross_sums(a, b)), bits(set.cross_sums_portable(a, b)));
            }
        }
    }
}

/// Checks the f32 tile values against `pair`, over several tiles.
fn check_tiles(data: &Data, window: usize, block: usize, relative: f64) {
    let set = data.windows(window);
    let packed = Packed::new(&set);
    let m = set.distance_matrix_f64();
    let n = set.len();
    let mut scratch = Scratch::default();
    let mut worst = 0.0f64;
    for r0 in (0..n).step_by(block) {
        for c0 in (0..n).step_by(block) {
            let (rows, cols) = (r0..(r0 + block).min(n), c0..(c0 + block + 3).min(n));
            tile::distances(&set, &packed, rows.clone(), cols.clone(), &mut scratch);
            for a in rows.clone() {
                for b in cols.clone() {
                    let d32 = f64::from(scratch.d[(a - rows.start) * cols.len() + b - cols.start]);
                    let d64 = m[a * n + b];
                    let err = (d32 - d64).abs();
                    let bound = f64::from(packed.slack[a] + packed.slack[b]);
                    assert!(err <= bound, "({a},{b}): {d32} vs {d64}, bound {bound}");
                    let scale = set.moments[a] + set.moments[b];
                    worst = worst.max(err / d64.max(1e-2 * scale));
                }
            }
        }
    }
    assert!(worst < relative, "worst relative error {worst}");
}

#[test]
fn tiles_match_pair_on_random_data() {
    check_tiles(&random_data(4, &[70, 9, 45], 7), 6, 32, 1e-3);
}

#[test]
fn tiles_match_pair_on_a_walker() {
    check_tiles(&walker_data(&[150, 90, 120], 12), 10, 64, 1e-3);
}

/// Candidates by definition, from the full f64 matrix.
fn brute_candidates(set: &Windows<'_>, threshold: f64) -> Vec<(usize, usize)> {
    let m = set.distance_matrix_f64();
    let n = set.len();
    let same = |x: usize, y: usize| set.clip_of()[x] == set.clip_of()[y];
    let near = |k: usize| {
        let lo = if k > 0 && same(k - 1, k) { k - 1 } else { k };
        let hi = if k + 1 < n && same(k + 1, k) { k + 1 } else { k };
        lo..=hi
    };
    let mut out = Vec::new();
    for a in 0..n {
        for b in a + 1..n {
            let d = m[a * n + b];
            let close = same(a, b) && set.starts()[b] - set.starts()[a] < set.window();
            let minimum = near(a).all(|x| near(b).all(|y| m[x * n + y] >= d));
            if !close && d <= threshold && minimum {
                out.push((a, b));
            }
        }
    }
    out
}

fn params(threshold: Threshold, block: usize) -> CandidateParams {
    CandidateParams { threshold, block, max_candidates: 1 << 20, index: true }
}

#[test]
fn candidates_are_exactly_the_thresholded_local_minima() {
    let data = walker_data(&[120, 80, 100], 10);
    let set = data.windows(10);
    let threshold = 20.0;
    let found = set.candidates(&params(Threshold::Absolute(threshold), 37)).unwrap();
    let expected = brute_candidates(&set, threshold);
    assert!(expected.len() > 10, "too few to mean anything: {}", expected.len());
    let got: Vec<_> = found.pairs.iter().map(|c| (c.a, c.b)).collect();
    assert_eq!(got, expected);
    for c in &found.pairs {
        assert_eq!(c.alignment, set.pair(c.a, c.b));
        assert!(c.alignment.distance <= threshold);
    }
    assert_eq!(found.pairs_evaluated, set.allowed_pairs());
    assert_eq!(found.threshold, threshold);
}

#[test]
fn no_candidate_within_a_window_of_its_own_clip() {
    let data = walker_data(&[200], 6);
    let set = data.windows(10);
    let found = set.candidates(&params(Threshold::Absolute(1e9), 50)).unwrap();
    assert!(!found.pairs.is_empty());
    for c in &found.pairs {
        assert!(c.a < c.b && set.starts()[c.b] - set.starts()[c.a] >= 10, "{c:?}");
    }
}

/// Every allowed pair's exact distance, ascending.
fn sorted_pair_values(set: &Windows<'_>) -> Vec<f64> {
    let m = set.distance_matrix_f64();
    let n = set.len();
    let mut values: Vec<f64> = (0..n)
        .flat_map(|a| (a + 1..n).map(move |b| (a, b)))
        .filter(|&(a, b)| set.allowed(a, b))
        .map(|(a, b)| m[a * n + b])
        .collect();
    values.sort_by(f64::total_cmp);
    values
}

#[test]
fn percentile_is_exact_on_small_sets() {
    let data = walker_data(&[90, 70], 8);
    let set = data.windows(8);
    let values = sorted_pair_values(&set);
    for p in [0.0, 3.0, 50.0, 100.0] {
        let found = set.candidates(&params(Threshold::Percentile(p), 29)).unwrap();
        let rank = ((p / 100.0 * values.len() as f64).ceil() as usize).clamp(1, values.len());
        assert_eq!(found.threshold, values[rank - 1], "p = {p}");
        let got: Vec<_> = found.pairs.iter().map(|c| (c.a, c.b)).collect();
        assert_eq!(got, brute_candidates(&set, found.threshold));
    }
}

#[test]
fn block_size_and_cap_behave() {
    let data = random_data(5, &[60, 50], 4);
    let set = data.windows(3);
    let all = set.candidates(&params(Threshold::Absolute(1e9), 1000)).unwrap();
    for block in [1, 7, 16] {
        assert_eq!(
            set.candidates(&params(Threshold::Absolute(1e9), block)).unwrap().pairs,
            all.pairs
        );
    }
    let cap = 5;
    let capped = set
        .candidates(&CandidateParams {
            max_candidates: cap,
            ..params(Threshold::Absolute(1e9), 16)
        })
        .unwrap();
    let mut lowest: Vec<_> = all.pairs.iter().map(|c| c.alignment.distance).collect();
    lowest.sort_by(f64::total_cmp);
    let mut got: Vec<_> = capped.pairs.iter().map(|c| c.alignment.distance).collect();
    got.sort_by(f64::total_cmp);
    assert_eq!(got, lowest[..cap]);
}

#[test]
fn rejects_bad_input() {
    let p = vec![DVec3::ONE; 12];
    let w = [1.0, 1.0, 1.0];
    let ok = ranges(&[4]);
    assert_eq!(Windows::new(&p, 0, &w, 2, &ok).unwrap_err(), DistanceError::NoJoints);
    assert!(matches!(Windows::new(&p, 5, &w, 2, &ok), Err(DistanceError::Shape { .. })));
    assert!(matches!(Windows::new(&p, 3, &w[..2], 2, &ok), Err(DistanceError::WeightCount { .. })));
    assert!(matches!(
        Windows::new(&p, 3, &[1.0, -1.0, 1.0], 2, &ok),
        Err(DistanceError::BadWeight { joint: 1, .. })
    ));
    assert!(matches!(
        Windows::new(&p, 3, &[1.0, f64::NAN, 1.0], 2, &ok),
        Err(DistanceError::BadWeight { .. })
    ));
    assert_eq!(Windows::new(&p, 3, &[0.0; 3], 2, &ok).unwrap_err(), DistanceError::ZeroWeights);
    assert_eq!(Windows::new(&p, 3, &w, 0, &ok).unwrap_err(), DistanceError::ZeroWindow);
    assert!(matches!(
        Windows::new(&p, 3, &w, 2, &ranges(&[5])),
        Err(DistanceError::ClipRange { clip: 0, .. })
    ));
    let mut bad = p.clone();
    bad[7] = DVec3::new(0.0, f64::INFINITY, 0.0);
    assert_eq!(
        Windows::new(&bad, 3, &w, 2, &ok).unwrap_err(),
        DistanceError::NotFinite { frame: 2, joint: 1 }
    );
    let set = Windows::new(&p, 3, &w, 2, &ok).unwrap();
    for t in [Threshold::Absolute(f64::NAN), Threshold::Percentile(101.0)] {
        assert!(matches!(set.candidates(&params(t, 8)), Err(DistanceError::Params(_))));
    }
    assert!(matches!(
        set.candidates(&params(Threshold::Absolute(1.0), 0)),
        Err(DistanceError::Params(_))
    ));
    // A clip shorter than the window has no windows, and that is fine.
    let short = Windows::new(&p, 3, &w, 5, &ok).unwrap();
    assert!(short.is_empty());
    assert!(short.candidates(&params(Threshold::Percentile(10.0), 8)).unwrap().pairs.is_empty());
}

#[test]
fn sampled_percentile_is_close_to_the_exact_one() {
    // Over PERCENTILE_SAMPLE pairs, so the threshold comes from a sample.
    let data = random_data(6, &[1500, 700], 2);
    let set = data.windows(2);
    assert!(set.allowed_pairs() > candidates::PERCENTILE_SAMPLE);
    let values = sorted_pair_values(&set);
    let found = set.candidates(&params(Threshold::Percentile(10.0), 256)).unwrap();
    let rank = values.partition_point(|&v| v <= found.threshold);
    let share = rank as f64 / values.len() as f64;
    assert!((share - 0.10).abs() < 0.005, "threshold sits at {share}");
    assert_eq!(found.pairs_evaluated, values.len() as u64);
}

#[test]
fn moment_bound_is_below_every_distance() {
    let data = walker_data(&[80, 60], 7);
    let set = data.windows(6);
    let n = set.len();
    for a in (0..n).step_by(7) {
        for b in (0..n).step_by(5) {
            let dims = 2 * set.joints();
            let (na, nb) = (&set.norms[a * dims..][..dims], &set.norms[b * dims..][..dims]);
            let bound: f64 = na.iter().zip(nb).map(|(x, y)| (x - y).powi(2)).sum();
            let d = set.pair(a, b).distance;
            assert!(
                bound <= d + 1e-12 * (set.moments[a] + set.moments[b]),
                "({a},{b}): {bound} > {d}"
            );
            let (one_a, one_b) = (set.span_of(a..a + 1), set.span_of(b..b + 1));
            assert!(one_a.may_reach(&one_b, d));
            if bound > 1e-6 {
                assert!(!one_a.may_reach(&one_b, 0.5 * bound));
            }
        }
    }
}

#[test]
fn tiles_the_moment_bound_rules_out_are_skipped_and_nothing_is_lost() {
    // A walker and the same walker three times as large: no pair across
    // the two is anywhere near a small threshold.
    let mut data = walker_data(&[120, 100], 8);
    let big: Vec<DVec3> = data.positions.iter().map(|p| 3.0 * *p).collect();
    data.positions.extend(big);
    data.clips = ranges(&[120, 100, 120, 100]);
    let set = data.windows(8);
    let threshold = 5.0;
    let found = set.candidates(&params(Threshold::Absolute(threshold), 32)).unwrap();
    assert!(found.pairs_skipped > 0, "no tile was skipped");
    assert_eq!(found.pairs_evaluated, set.allowed_pairs());
    let got: Vec<_> = found.pairs.iter().map(|c| (c.a, c.b)).collect();
    assert_eq!(got, brute_candidates(&set, threshold));
    let region = Region::rectangle(0..set.len() / 2, set.len() / 2..set.len());
    let across =
        set.candidates_in(&region, &params(Threshold::Absolute(threshold), 32), &Control::new());
    let across = across.unwrap();
    assert_eq!(across.pairs_skipped, across.pairs_evaluated, "every cross tile is ruled out");
    assert!(across.pairs.is_empty());
}

/// The walker, and the same walker on a platform half a meter up: the
/// moment bound cannot tell them apart (heights are centred on the mean of
/// both, so each sits a quarter meter off it, with equal norms), the
/// profile bound sees every height differ.
fn walker_and_raised(lengths: &[usize], joints: usize) -> Data {
    let mut data = walker_data(lengths, joints);
    let raised: Vec<DVec3> =
        data.positions.iter().map(|p| *p + DVec3::new(0.0, 0.5, 0.0)).collect();
    data.positions.extend(raised);
    let both: Vec<usize> = lengths.iter().chain(lengths).copied().collect();
    data.clips = ranges(&both);
    data
}

#[test]
fn profile_bound_is_below_every_distance_and_at_least_the_moment_bound() {
    for data in [walker_and_raised(&[80, 60], 7), random_data(9, &[50, 40], 5)] {
        let set = data.windows(6);
        let n = set.len();
        let projection = set.projection(std::slice::from_ref(&(0..n)));
        let points = set.project(&projection, 0..n);
        let (mut profile, mut buf) = (Vec::new(), Vec::new());
        for k in 0..n {
            set.profile_into(k, &mut buf);
            profile.push(buf.clone());
        }
        for a in (0..n).step_by(3) {
            for b in (0..n).step_by(4) {
                let d = set.pair(a, b).distance;
                let slack = 1e-12 * (set.moments[a] + set.moments[b]);
                let full: f64 =
                    profile[a].iter().zip(&profile[b]).map(|(x, y)| (x - y).powi(2)).sum();
                let projected: f64 =
                    points[a].iter().zip(&points[b]).map(|(x, y)| (x - y).powi(2)).sum();
                assert!(full <= d + slack, "({a},{b}): profile {full} > {d}");
                assert!(projected <= full + slack, "({a},{b}): projection {projected} > {full}");
                let dims = 2 * set.joints();
                let (na, nb) = (&set.norms[a * dims..][..dims], &set.norms[b * dims..][..dims]);
                let norms: f64 = na.iter().zip(nb).map(|(x, y)| (x - y).powi(2)).sum();
                assert!(norms <= full + slack, "({a},{b}): norms {norms} > profile {full}");
            }
        }
        // ‖F‖² is the moment.
        for k in (0..n).step_by(5) {
            let s: f64 = profile[k].iter().map(|x| x * x).sum();
            assert!(
                (s - set.moments[k]).abs() <= 1e-9 * set.moments[k],
                "{s} vs {}",
                set.moments[k]
            );
        }
    }
}

#[test]
fn the_index_skips_what_the_moment_bound_cannot_and_loses_nothing() {
    let data = walker_and_raised(&[120, 100], 8);
    let set = data.windows(8);
    let threshold = 5.0;
    let indexed = set.candidates(&params(Threshold::Absolute(threshold), 32)).unwrap();
    let every = set
        .candidates(&CandidateParams { index: false, ..params(Threshold::Absolute(threshold), 32) })
        .unwrap();
    let got: Vec<_> = indexed.pairs.iter().map(|c| (c.a, c.b)).collect();
    assert!(got.len() > 10, "too few to mean anything: {}", got.len());
    assert_eq!(got, brute_candidates(&set, threshold));
    assert_eq!(indexed.pairs, every.pairs);
    assert_eq!(indexed.pairs_evaluated, set.allowed_pairs());
    assert_eq!(every.pairs_evaluated, set.allowed_pairs());
    assert!(indexed.pairs_skipped > every.pairs_skipped, "{indexed:?} vs {every:?}");
    // Across the two heights the moment bound skips nothing, the index all.
    let region = Region::rectangle(0..set.len() / 2, set.len() / 2..set.len());
    let across = |index: bool| {
        let p = CandidateParams { index, ..params(Threshold::Absolute(threshold), 32) };
        set.candidates_in(&region, &p, &Control::new()).unwrap()
    };
    let (with, without) = (across(true), across(false));
    assert_eq!(without.pairs_skipped, 0);
    assert_eq!(with.pairs_skipped, with.pairs_evaluated, "every cross tile is ruled out");
    assert!(with.pairs.is_empty() && without.pairs.is_empty());
}

#[test]
fn the_index_keeps_every_candidate_on_random_sets_and_any_block() {
    let data = random_data(11, &[70, 40, 55], 3);
    let set = data.windows(3);
    let m = set.distance_matrix_f64();
    let mut values: Vec<f64> = m.iter().copied().filter(|&d| d > 0.0).collect();
    values.sort_by(f64::total_cmp);
    // A low threshold, where the index has something to skip.
    let threshold = values[values.len() / 50];
    let expected = brute_candidates(&set, threshold);
    assert!(!expected.is_empty());
    for block in [1, 5, 16, 64] {
        let found = set.candidates(&params(Threshold::Absolute(threshold), block)).unwrap();
        let got: Vec<_> = found.pairs.iter().map(|c| (c.a, c.b)).collect();
        assert_eq!(got, expected, "block {block}");
    }
}

#[test]
fn the_exact_stage_leaves_out_only_tiles_whose_pairs_are_all_over() {
    // Walkers at two tempi (one at 1.6 times the other's rate) and a low
    // threshold: the projection alone lets tiles through that the exact
    // stage then leaves out.
    let mut data = walker_data(&[150, 120], 6);
    let mut fast = Vec::new();
    walker_frames(200, 6, 0.002, 0.4, &mut fast);
    let fast: Vec<DVec3> = fast.chunks_exact(6).step_by(2).flatten().copied().collect();
    data.positions.extend(fast);
    data.clips = ranges(&[150, 120, 100]);
    let set = data.windows(6);
    let n = set.len();
    let m = set.distance_matrix_f64();
    let mut values: Vec<f64> = m.iter().copied().filter(|&d| d > 0.0).collect();
    values.sort_by(f64::total_cmp);
    let threshold = values[values.len() / 20];
    let packed = Packed::new(&set);
    let block = 16;
    let region = Region::triangle(0..n);
    let reach = super::sparse::Reach::new(&set, &region, block, threshold);
    let far = |a: usize, b: usize| {
        let slack = 2.0 * f64::from(packed.slack[a] + packed.slack[b]);
        !set.allowed(a, b) || set.distance(a, b) > threshold + slack
    };
    let (mut scratch, mut with, mut without) = (Vec::new(), 0, 0);
    for row in 0..n.div_ceil(block) {
        let exact = reach.cols(row, &mut scratch, &far);
        let projected = reach.cols(row, &mut scratch, &|_, _| false);
        assert!(exact.iter().all(|c| projected.contains(c)), "row {row}");
        (with, without) = (with + exact.len(), without + projected.len());
        for col in (row..n.div_ceil(block)).filter(|c| !exact.contains(c)) {
            for a in row * block..((row + 1) * block).min(n) {
                for b in (col * block..((col + 1) * block).min(n)).filter(|&b| b > a) {
                    assert!(
                        !set.allowed(a, b) || m[a * n + b] > threshold,
                        "({a}, {b}) is under the threshold in a tile left out"
                    );
                }
            }
        }
    }
    assert!(with < without, "the exact stage left out nothing ({with} of {without})");
    let found = set.candidates(&params(Threshold::Absolute(threshold), block)).unwrap();
    let got: Vec<_> = found.pairs.iter().map(|c| (c.a, c.b)).collect();
    assert_eq!(got, brute_candidates(&set, threshold));
}
