//! Resampling a clip's poses to the graph rate (default 30 Hz) from any
//! source rate, by linear interpolation between the two nearest source
//! frames (for integer ratios such as 120 → 30 this lands on source frames).

use super::{GroundPose, Poses, Trajectory};
use crate::limit::LimitExceeded;

/// The motion graph's default frame rate.
pub const GRAPH_FPS: f64 = 30.0;

/// Number of frames at `fps` covering `source_frames` at `source_fps`, or
/// `None` when that count is not a number a computer can hold (a rate of
/// 10⁹ Hz over a long clip, a non-finite rate).
#[must_use]
pub fn resampled_len(source_frames: usize, source_fps: f64, fps: f64) -> Option<usize> {
    if source_frames == 0 {
        return Some(0);
    }
    let frames = ((source_frames - 1) as f64 / source_fps * fps + 1e-9).floor() + 1.0;
    // Below 2^53 every count is exact, and far above any limit.
    (1.0..9e15).contains(&frames).then_some(frames as usize)
}

/// Source position (fractional frame) of output frame `k`.
#[must_use]
pub fn source_position(k: usize, source_fps: f64, fps: f64) -> f64 {
    k as f64 * source_fps / fps
}

/// `poses` resampled to `fps` frames per second, if the result holds at
/// most `max_samples` frames × joints.
///
/// # Errors
/// `max_samples`, with the frames × joints the rate would need, before
/// anything is allocated.
pub fn resample(poses: &Poses, fps: f64, max_samples: usize) -> Result<Poses, LimitExceeded> {
    let n = poses.frame_count();
    let joints = poses.joints();
    let too_many = |frames: f64| {
        LimitExceeded::new(
            "max_samples",
            "resampled frames × joints",
            frames * joints as f64,
            max_samples as f64,
        )
    };
    let out_len = resampled_len(n, poses.fps, fps).ok_or_else(|| too_many(f64::INFINITY))?;
    if out_len.checked_mul(joints).is_none_or(|s| s > max_samples) {
        return Err(too_many(out_len as f64));
    }
    let mut positions = Vec::with_capacity(out_len * joints);
    let mut trajectory = Vec::with_capacity(out_len);
    for k in 0..out_len {
        let s = source_position(k, poses.fps, fps).min((n - 1) as f64);
        let lo = s.floor() as usize;
        let hi = (lo + 1).min(n - 1);
        let t = s - lo as f64;
        let (a, b) = (poses.frame(lo), poses.frame(hi));
        positions.extend(a.iter().zip(b).map(|(p, q)| p.lerp(*q, t)));
        let (pa, pb) = (poses.trajectory.poses[lo], poses.trajectory.poses[hi]);
        trajectory.push(GroundPose::new(
            pa.x + (pb.x - pa.x) * t,
            pa.y + (pb.y - pa.y) * t,
            pa.heading + (pb.heading - pa.heading) * t,
        ));
    }
    Ok(Poses {
        joint_names: poses.joint_names.clone(),
        parents: poses.parents.clone(),
        fps,
        positions,
        trajectory: Trajectory { poses: trajectory, pelvis: poses.trajectory.pelvis },
    })
}
