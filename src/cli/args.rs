//! Parsing the small value syntaxes the map commands share: poses,
//! points, rectangles and `GRAPH:BEHAVIOR:POSE[@SPEED[,TURN_RATE]]` actors.

use anyhow::{Context, bail};

use motioncost::costmap::{MotionState, Obstacle, Polygon, TerrainZone};
use motioncost::graph::GroundPose;

/// Parses `x,y` (meters).
pub fn parse_point(text: &str) -> anyhow::Result<(f64, f64)> {
    let [x, y] = numbers(text)?;
    Ok((x, y))
}

/// Parses `x,y,heading`: meters and degrees counter-clockwise from +x
/// (`…,1.57rad` for radians).
pub fn parse_pose(text: &str) -> anyhow::Result<GroundPose> {
    let (body, radians) = match text.strip_suffix("rad") {
        Some(body) => (body, true),
        None => (text.strip_suffix("deg").unwrap_or(text), false),
    };
    let [x, y, h] = numbers(body)?;
    Ok(GroundPose::new(x, y, if radians { h } else { h.to_radians() }))
}

/// Parses `x0,y0,x1,y1`: an axis-aligned rectangle in world meters.
pub fn parse_rectangle(text: &str) -> anyhow::Result<Obstacle> {
    let [x0, y0, x1, y1] = numbers(text)?;
    if x0 == x1 || y0 == y1 {
        bail!("obstacle {text:?} has no area");
    }
    let vertices = vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]];
    Ok(Obstacle::Polygon(Polygon { vertices }))
}

/// Parses `x,y;x,y;x,y[;…]`: a polygon's vertices in world meters, in
/// order (either winding).
pub fn parse_polygon(text: &str) -> anyhow::Result<Polygon> {
    let vertices = text
        .split(';')
        .map(|p| parse_point(p.trim()).map(|(x, y)| [x, y]))
        .collect::<anyhow::Result<Vec<_>>>()
        .with_context(|| format!("polygon {text:?}: expected x,y;x,y;x,y[;…]"))?;
    if vertices.len() < 3 {
        bail!("polygon {text:?} needs at least 3 vertices");
    }
    Ok(Polygon { vertices })
}

/// Parses `POLY=BEHAVIOR[,BEHAVIOR…]`, `POLY` a rectangle `x0,y0,x1,y1`
/// or a polygon `x,y;x,y;…`: terrain only those behaviors may cross (a
/// chasm only `jump` crosses).
pub fn parse_zone(text: &str) -> anyhow::Result<TerrainZone> {
    let Some((shape, behaviors)) = text.split_once('=') else {
        bail!("{text:?}: expected x0,y0,x1,y1=BEHAVIOR[,BEHAVIOR…] or x,y;x,y;…=BEHAVIOR[,…]");
    };
    let polygon = if shape.contains(';') {
        parse_polygon(shape)?
    } else {
        let Obstacle::Polygon(polygon) = parse_rectangle(shape)? else {
            bail!("{text:?}: not a rectangle");
        };
        polygon
    };
    let behaviors: Vec<String> = behaviors.split(',').map(str::to_string).collect();
    if behaviors.iter().any(String::is_empty) {
        bail!("{text:?}: empty behavior name");
    }
    Ok(TerrainZone { polygon, behaviors })
}

/// An agent on the field: `GRAPH:BEHAVIOR:x,y,heading[@SPEED[,TURN_RATE]]`.
#[derive(Debug, Clone)]
pub struct ActorArg {
    pub graph: std::path::PathBuf,
    pub behavior: String,
    pub pose: GroundPose,
    /// How it is moving now; `None`: from any state.
    pub motion: Option<MotionState>,
}

impl ActorArg {
    pub fn parse(text: &str) -> anyhow::Result<Self> {
        let actor = split_actor(text, "GRAPH")?;
        Ok(Self {
            graph: actor.model.into(),
            behavior: actor.behavior.to_string(),
            pose: actor.pose,
            motion: actor.motion,
        })
    }
}

/// The parts of `MODEL:BEHAVIOR:x,y,heading[@SPEED[,TURN_RATE]]`.
pub struct ActorParts<'a> {
    /// A graph file, or a server's `CLASS[/VARIANT]`.
    pub model: &'a str,
    pub behavior: &'a str,
    pub pose: GroundPose,
    /// `@SPEED[,TURN_RATE]`: m/s and rad/s (left positive), with the
    /// default tolerances.
    pub motion: Option<MotionState>,
}

/// Splits an actor argument; `model` names its first part in errors.
pub fn split_actor<'a>(text: &'a str, model: &str) -> anyhow::Result<ActorParts<'a>> {
    // Split from the right: a graph path may itself hold colons.
    let mut parts = text.rsplitn(3, ':');
    let (Some(state), Some(behavior), Some(first)) = (parts.next(), parts.next(), parts.next())
    else {
        bail!("{text:?}: expected {model}:BEHAVIOR:x,y,heading[@SPEED[,TURN_RATE]]");
    };
    let (pose, motion) = match state.split_once('@') {
        Some((pose, motion)) => {
            (pose, Some(parse_motion(motion).with_context(|| format!("in {text:?}"))?))
        }
        None => (state, None),
    };
    let pose = parse_pose(pose).with_context(|| format!("in {text:?}"))?;
    Ok(ActorParts { model: first, behavior, pose, motion })
}

/// Parses `SPEED[,TURN_RATE]` (m/s, rad/s left positive) into a current
/// motion with the default tolerances.
pub fn parse_motion(text: &str) -> anyhow::Result<MotionState> {
    let state = match text.split_once(',') {
        Some(_) => {
            let [speed, turn] = numbers(text)?;
            MotionState { turn_rate_rad_s: Some(turn), ..MotionState::at_speed(speed) }
        }
        None => MotionState::at_speed(numbers::<1>(text)?[0]),
    };
    state.validate().with_context(|| format!("motion {text:?}"))?;
    Ok(state)
}

/// Exactly `N` finite comma-separated numbers.
fn numbers<const N: usize>(text: &str) -> anyhow::Result<[f64; N]> {
    let values: Vec<f64> = text
        .split(',')
        .map(|part| {
            let v: f64 = part
                .trim()
                .parse()
                .with_context(|| format!("{text:?}: {part:?} is not a number"))?;
            if !v.is_finite() {
                bail!("{text:?}: {part:?} is not finite");
            }
            Ok(v)
        })
        .collect::<anyhow::Result<_>>()?;
    let found = values.len();
    values
        .try_into()
        .map_err(|_| anyhow::anyhow!("{text:?}: expected {N} comma-separated numbers, got {found}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poses_points_rectangles_and_actors() {
        let p = parse_pose("1,-2.5,90").unwrap();
        assert_eq!((p.x, p.y), (1.0, -2.5));
        assert!((p.heading - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!((parse_pose("0,0,1.5rad").unwrap().heading - 1.5).abs() < 1e-12);
        assert_eq!(parse_point("3,4").unwrap(), (3.0, 4.0));
        assert!(parse_pose("1,2").is_err());
        assert!(parse_pose("1,2,nan").is_err());
        assert!(parse_point("a,b").is_err());
        assert!(parse_rectangle("0,0,0,5").is_err());
        let a = ActorArg::parse("dir/x:y.mcgraph:run:1,2,180").unwrap();
        assert_eq!(a.graph, std::path::PathBuf::from("dir/x:y.mcgraph"));
        assert_eq!(a.behavior, "run");
        assert!(ActorArg::parse("g.mcgraph:1,2,3").is_err());
        assert!(a.motion.is_none());
        let moving = ActorArg::parse("g.mcgraph:run:1,2,180@4.5,-0.25").unwrap();
        assert_eq!((moving.pose.x, moving.pose.y), (1.0, 2.0));
        let m = moving.motion.unwrap();
        assert_eq!((m.speed_mps, m.turn_rate_rad_s), (4.5, Some(-0.25)));
        assert_eq!(ActorArg::parse("g:run:0,0,0@3").unwrap().motion.unwrap().turn_rate_rad_s, None);
        assert!(ActorArg::parse("g:run:0,0,0@-1").is_err());
        assert!(ActorArg::parse("g:run:0,0,0@fast").is_err());
    }
}
