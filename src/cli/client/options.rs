//! Command-line options as request messages: the local map options, the
//! environment flags, poses and model names become their `pb` messages
//! here and nowhere else, so every client subcommand asks the server for
//! exactly the map its local twin would compute.

use anyhow::bail;
use clap::Args;

use crate::cli::costmap::{MapOptions, flag_error};
use motioncost::costmap::{AlgorithmSpec, Environment, MotionState, Obstacle, Polygon};
use motioncost::graph::{Endurance, GroundPose};
use motioncost::service::pb;

/// Which model answers a map command: a class, its variant and a behavior.
#[derive(Debug, Clone, Args)]
pub struct ModelArgs {
    /// The agent class, e.g. soldier.
    #[arg(value_name = "CLASS")]
    pub class: String,
    /// The behavior to unroll.
    #[arg(long)]
    pub behavior: String,
    /// One of the class's variants (e.g. wounded); default the class's own
    /// graph.
    #[arg(long, default_value = "")]
    pub variant: String,
}

impl ModelArgs {
    #[must_use]
    pub fn model(&self) -> pb::ModelRef {
        model(&self.class, &self.variant, &self.behavior)
    }
}

#[must_use]
pub fn model(class: &str, variant: &str, behavior: &str) -> pb::ModelRef {
    pb::ModelRef {
        class_name: class.to_string(),
        variant: variant.to_string(),
        behavior: behavior.to_string(),
    }
}

/// Parses `NAME[@VERSION]`: a stored world, its current version or the
/// one named.
pub fn world_ref(text: &str) -> anyhow::Result<pb::WorldRef> {
    let (name, version) = match text.split_once('@') {
        None => (text, None),
        Some((name, v)) => match v.parse::<u64>() {
            Ok(v) if v > 0 => (name, Some(v)),
            _ => bail!("{text:?}: expected NAME[@VERSION], the version a whole number from 1"),
        },
    };
    if name.is_empty() {
        bail!("{text:?}: the world needs a name");
    }
    Ok(pb::WorldRef { name: name.to_string(), version })
}

/// Splits `CLASS[/VARIANT]`.
#[must_use]
pub fn class_and_variant(text: &str) -> (&str, &str) {
    text.split_once('/').unwrap_or((text, ""))
}

/// The request's map options: the local commands' [`MapSpec`] (checked
/// here first, so a bad value fails as it does locally instead of meaning
/// the server's default), with `environment` (obstacles and zones around a
/// start pose) if any, spelled as the message.
pub fn map_options(
    options: &MapOptions,
    environment: Option<&Environment>,
) -> anyhow::Result<pb::MapOptions> {
    let spec = options.spec(environment.cloned())?;
    spec.check().map_err(flag_error)?;
    let Ok(cells) = u32::try_from(spec.cells) else {
        bail!("--cells {}: too many", spec.cells);
    };
    let algorithm = match spec.algorithm {
        AlgorithmSpec::Exact(e) => pb::map_options::Algorithm::Exact(pb::Exact {
            heading_bins: Some(e.heading_bins),
            subdivision: Some(e.subdivision),
            min_lattice_m: Some(e.min_lattice_m),
        }),
        AlgorithmSpec::MonteCarlo { seed, patience, max_walks, time_limit_s } => {
            pb::map_options::Algorithm::MonteCarlo(pb::MonteCarlo {
                seed,
                patience: Some(patience),
                max_walks: Some(max_walks),
                time_limit_s: Some(time_limit_s),
            })
        }
        AlgorithmSpec::Grassfire => pb::map_options::Algorithm::Grassfire(pb::Grassfire {}),
    };
    // The service reads the reserve from the current motion, which needs a
    // speed; a map from any state is a fresh agent's.
    let current = spec.motion.as_ref().map(|m| motion_message(m, spec.reserve_fraction));
    if current.is_none() && spec.reserve_fraction != 1.0 {
        bail!("--reserve {}: the service needs --speed with it", spec.reserve_fraction);
    }
    Ok(pb::MapOptions {
        grid: Some(pb::Grid { size_m: spec.size_m, cells }),
        algorithm: Some(algorithm),
        alpha: spec.alpha,
        max_depth_frames: spec.max_depth_frames,
        environment: spec.environment.as_ref().map(environment_message).transpose()?,
        current,
        world: None,
        clearance_m: Some(spec.clearance_m),
    })
}

/// A current motion, with what is left of the agent's reserve, as the
/// service takes it.
pub fn motion_message(m: &MotionState, reserve_fraction: f64) -> pb::MotionState {
    pb::MotionState {
        speed_mps: m.speed_mps,
        speed_tolerance_mps: Some(m.speed_tolerance_mps),
        turn_rate_rad_s: m.turn_rate_rad_s,
        turn_tolerance_rad_s: Some(m.turn_tolerance_rad_s),
        reserve_fraction: Some(reserve_fraction),
    }
}

/// A class's endurance as the service takes it.
#[must_use]
pub fn endurance_message(e: &Endurance) -> pb::Endurance {
    pb::Endurance {
        critical_speed_mps: e.critical_speed_mps,
        reserve_m: e.reserve_m,
        recovery_tau_s: e.recovery_tau_s,
    }
}

fn environment_message(environment: &Environment) -> anyhow::Result<pb::Environment> {
    let obstacles = environment
        .obstacles
        .iter()
        .map(|o| match o {
            Obstacle::Polygon(p) => Ok(polygon(p)),
            Obstacle::Cells(_) => bail!("cell obstacles cannot be sent; use polygons"),
            Obstacle::Raster(_) => bail!("a raster cannot be sent inline; put it in a world"),
        })
        .collect::<anyhow::Result<_>>()?;
    let zones = environment
        .zones
        .iter()
        .map(|z| pb::TerrainZone {
            polygon: Some(polygon(&z.polygon)),
            behaviors: z.behaviors.clone(),
        })
        .collect();
    Ok(pb::Environment { start: Some(pose(environment.start)), obstacles, zones })
}

#[must_use]
pub fn polygon(polygon: &Polygon) -> pb::Polygon {
    pb::Polygon { vertices: polygon.vertices.iter().map(|&[x, y]| point((x, y))).collect() }
}

#[must_use]
pub fn pose(pose: GroundPose) -> pb::Pose {
    pb::Pose { x_m: pose.x, y_m: pose.y, heading_rad: pose.heading }
}

#[must_use]
pub fn point((x, y): (f64, f64)) -> pb::Point {
    pb::Point { x_m: x, y_m: y }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cli::args::parse_rectangle;
    use clap::Parser;

    #[derive(Parser)]
    struct Wrap {
        #[command(flatten)]
        map: MapOptions,
    }

    fn options(args: &[&str]) -> MapOptions {
        Wrap::parse_from(std::iter::once("x").chain(args.iter().copied())).map
    }

    #[test]
    fn defaults_are_the_papers_grid_exact() {
        let m = map_options(&options(&[]), None).unwrap();
        let grid = m.grid.unwrap();
        assert_eq!((grid.size_m, grid.cells), (15.24, 10));
        assert!(matches!(m.algorithm, Some(pb::map_options::Algorithm::Exact(_))));
        assert!(m.environment.is_none());
        assert!(map_options(&options(&["--cells", "0"]), None).is_err());
    }

    #[test]
    fn monte_carlo_and_environment() {
        let opts = options(&["--algorithm", "monte-carlo", "--seed", "7", "--iterations", "50"]);
        let env = Environment {
            start: GroundPose::new(1.0, 2.0, 0.5),
            obstacles: vec![parse_rectangle("0,0,1,1").unwrap()],
            zones: Vec::new(),
        };
        let m = map_options(&opts, Some(&env)).unwrap();
        let Some(pb::map_options::Algorithm::MonteCarlo(mc)) = m.algorithm else { panic!() };
        assert_eq!((mc.seed, mc.max_walks, mc.patience), (7, Some(50), Some(100_000)));
        let env = m.environment.unwrap();
        assert_eq!(env.start.unwrap().heading_rad, 0.5);
        assert_eq!(env.obstacles[0].vertices.len(), 4);
    }

    #[test]
    fn the_reserve_travels_in_the_current_motion() {
        let m = map_options(&options(&["--speed", "1", "--reserve", "0.5"]), None).unwrap();
        assert_eq!(m.current.unwrap().reserve_fraction, Some(0.5));
        let err = map_options(&options(&["--reserve", "0.5"]), None).unwrap_err().to_string();
        assert!(err.contains("--speed"), "{err}");
        let err = map_options(&options(&["--speed", "1", "--reserve", "2"]), None).unwrap_err();
        assert!(err.to_string().contains("--reserve"), "{err}");
        assert!(map_options(&options(&[]), None).unwrap().current.is_none());
    }

    #[test]
    fn world_refs() {
        assert_eq!(world_ref("town").unwrap(), pb::WorldRef { name: "town".into(), version: None });
        assert_eq!(world_ref("town@3").unwrap().version, Some(3));
        for bad in ["", "@2", "town@", "town@0", "town@x"] {
            assert!(world_ref(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn class_slash_variant() {
        assert_eq!(class_and_variant("soldier/wounded"), ("soldier", "wounded"));
        assert_eq!(class_and_variant("soldier"), ("soldier", ""));
    }
}
