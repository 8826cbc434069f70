//! Speed and turn-rate envelopes: how slow, how typical and how fast a
//! behavior moves and turns in the frames its maps can use. Per-frame
//! differences of mocap roots jitter (a pelvis sways and yaws within each
//! step), so each frame's rate is measured over a centred window of
//! [`WINDOW_S`], about one step: the max is then a rate the performer
//! held, not one noisy frame.

use crate::graph::{EdgeKind, GroundPose, MotionGraph};
use crate::mocap::wrap_angle;

pub use crate::graph::motion::{WINDOW_S, window_half_frames};

/// The spread of one rate over a behavior's frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Envelope {
    pub min: f64,
    pub median: f64,
    pub max: f64,
}

impl Envelope {
    /// The envelope of `samples`; `None` when there are none (NaNs are
    /// never produced by [`envelopes`], and sort last here).
    #[must_use]
    pub fn of(samples: Vec<f64>) -> Option<Self> {
        let min = samples.iter().copied().reduce(f64::min)?;
        let max = samples.iter().copied().reduce(f64::max)?;
        Some(Self { min, median: crate::stats::median(samples)?, max })
    }
}

/// A behavior's speed and turn-rate envelopes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionEnvelopes {
    /// Root ground speed, m/s.
    pub speed_mps: Envelope,
    /// Heading rate, rad/s, signed: counter-clockwise (left) positive, so
    /// `min` is the fastest right turn and `max` the fastest left one.
    pub turn_rate_rad_per_s: Envelope,
    /// Windows measured (one per frame, or one per run of frames shorter
    /// than a window).
    pub samples: usize,
}

/// The envelopes of the clip edges of `graph` (e.g. one behavior's
/// subgraph, [`restrict_to_behavior`](crate::graph::prune::restrict_to_behavior)):
/// frames as captured, each once, blends left out. Consecutive clip edges
/// of a clip are joined into runs first, so a window spans edge cuts.
/// `None` when the graph has no clip edges.
///
/// # Complexity
/// `O(F · W)` for `F` frames and a window of `W` frames.
#[must_use]
pub fn envelopes(graph: &MotionGraph) -> Option<MotionEnvelopes> {
    let half = window_half_frames(graph.fps);
    let (mut speeds, mut turns) = (Vec::new(), Vec::new());
    for run in clip_runs(graph) {
        let last = run.len() - 1;
        let windows: Vec<(usize, usize)> = if last < 2 * half {
            vec![(0, last)]
        } else {
            (half..=last - half).map(|k| (k - half, k + half)).collect()
        };
        for (lo, hi) in windows {
            let dt = (hi - lo) as f64 / graph.fps;
            let (a, b) = (run[lo], run[hi]);
            let turned: f64 =
                run[lo..=hi].windows(2).map(|w| wrap_angle(w[1].heading - w[0].heading)).sum();
            speeds.push((b.x - a.x).hypot(b.y - a.y) / dt);
            turns.push(turned / dt);
        }
    }
    let samples = speeds.len();
    Some(MotionEnvelopes {
        speed_mps: Envelope::of(speeds)?,
        turn_rate_rad_per_s: Envelope::of(turns)?,
        samples,
    })
}

/// The root poses of each maximal chain of clip edges (one edge's end node
/// is the next one's start), in one frame per chain; every run has at
/// least two poses.
fn clip_runs(graph: &MotionGraph) -> Vec<Vec<GroundPose>> {
    let clip_edges: Vec<usize> =
        (0..graph.edges.len()).filter(|&i| graph.edges[i].kind == EdgeKind::Clip).collect();
    // A clip edge runs forward through one clip, so at most one leaves a
    // node and at most one arrives.
    let mut leaving = vec![None; graph.nodes.len()];
    let mut arrived = vec![false; graph.nodes.len()];
    for &i in &clip_edges {
        let e = &graph.edges[i];
        leaving[e.from as usize] = Some(i);
        arrived[e.to as usize] = true;
    }
    let mut runs = Vec::new();
    for &i in &clip_edges {
        if arrived[graph.edges[i].from as usize] {
            continue;
        }
        let (mut run, mut at, mut next) =
            (vec![GroundPose::default()], GroundPose::default(), Some(i));
        // A clip is finite, so a chain ends; the bound guards a damaged graph.
        for _ in 0..clip_edges.len() {
            let Some(e) = next.map(|i| &graph.edges[i]) else { break };
            run.extend(e.path[1..].iter().map(|&p| at.compose(p)));
            at = at.compose(e.delta);
            next = leaving[e.to as usize];
        }
        runs.push(run);
    }
    runs
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::{ClipInfo, Edge, Node};

    /// One clip of `frames` frames at 30 Hz cut into edges of `cut` frames,
    /// moving at `speed` m/s while turning at `turn` rad/s.
    fn arc(frames: u32, cut: u32, speed: f64, turn: f64) -> MotionGraph {
        let fps = 30.0;
        let pose = |k: u32| {
            let t = f64::from(k) / fps;
            let h = turn * t;
            if turn == 0.0 {
                GroundPose::new(speed * t, 0.0, 0.0)
            } else {
                GroundPose::new(speed / turn * h.sin(), speed / turn * (1.0 - h.cos()), h)
            }
        };
        let cuts: Vec<u32> = (0..=frames).step_by(cut as usize).collect();
        let nodes = cuts.iter().map(|&f| Node { clip: 0, frame: f }).collect();
        let edges = cuts
            .windows(2)
            .enumerate()
            .map(|(i, w)| {
                let path: Vec<GroundPose> =
                    (w[0]..=w[1]).map(|k| pose(w[0]).relative(pose(k))).collect();
                Edge {
                    id: i as u32,
                    from: i as u32,
                    to: i as u32 + 1,
                    kind: EdgeKind::Clip,
                    frames: w[1] - w[0],
                    delta: *path.last().unwrap(),
                    path,
                    max_speed: speed,
                    turn_rate: turn.abs(),
                    labels: 1,
                }
            })
            .collect();
        MotionGraph {
            mirror: false,
            endurance: None,
            class: "test".into(),
            fps,
            window: 10,
            behaviors: vec!["walk".into()],
            clips: vec![ClipInfo { name: "c".into(), frames: frames as usize + 1 }],
            nodes,
            edges,
        }
    }

    #[test]
    fn a_steady_arc_has_its_speed_and_signed_turn_rate() {
        for turn in [-0.8, 0.0, 0.5] {
            let env = envelopes(&arc(90, 7, 1.5, turn)).unwrap();
            let s = env.speed_mps;
            // A chord is a little shorter than its arc.
            assert!(s.min <= s.median && s.median <= s.max);
            assert!((s.max - 1.5).abs() < 0.01 && s.min > 1.49, "{s:?}");
            let r = env.turn_rate_rad_per_s;
            assert!((r.min - turn).abs() < 1e-9 && (r.max - turn).abs() < 1e-9, "{r:?}");
        }
    }

    #[test]
    fn windows_span_edge_cuts() {
        // 90 frames, full 15-frame windows at frames 7..=83: 77 of them,
        // however short the edges.
        assert_eq!(envelopes(&arc(90, 3, 1.0, 0.2)).unwrap().samples, 77);
        assert_eq!(envelopes(&arc(90, 45, 1.0, 0.2)).unwrap().samples, 77);
    }

    #[test]
    fn a_run_shorter_than_a_window_is_one_sample() {
        assert_eq!(envelopes(&arc(6, 2, 1.0, 0.0)).unwrap().samples, 1);
    }

    #[test]
    fn a_graph_without_clip_edges_has_no_envelope() {
        let mut g = arc(30, 10, 1.0, 0.0);
        g.edges.clear();
        assert_eq!(envelopes(&g), None);
    }

    #[test]
    fn median_of_even_and_odd_counts() {
        let e = Envelope::of(vec![3.0, 1.0, 2.0]).unwrap();
        assert_eq!((e.min, e.median, e.max), (1.0, 2.0, 3.0));
        assert_eq!(Envelope::of(vec![4.0, 1.0, 2.0, 3.0]).unwrap().median, 2.5);
        assert_eq!(Envelope::of(Vec::new()), None);
    }
}
