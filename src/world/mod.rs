//! Worlds: the obstacles, terrain zones and occupancy raster around the
//! agents, uploaded once and named by a content id, so that every map and
//! query in a town or an arena names it instead of sending it again.
//!
//! A [`World`] is plain data, reusing the cost map's own geometry
//! ([`Polygon`], [`TerrainZone`], [`Occupancy`]): a map computed in a world
//! from a start pose is the map of [`World::environment`] at that pose,
//! exactly as if the same obstacles had been sent inline.
//!
//! - [`ros`]: ROS `map_server` maps (YAML and image) into a raster;
//! - [`image`]: the PGM and PNG images those maps name;
//! - [`limits`]: how big a world may be, checked before allocating;
//! - [`error`]: what reading a world can get wrong, by field.
//!
//! A world is read from JSON of its own shape (`{"obstacles":
//! [{"vertices": [[x, y], …]}], "zones": [{"polygon": {…}, "behaviors":
//! […]}], "raster": null}`) or from a ROS map's YAML ([`World::from_file`]).

pub mod error;
pub mod image;
pub mod limits;
pub mod ros;

pub use error::WorldError;
pub use limits::WorldLimits;

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::costmap::{Environment, Obstacle, Occupancy, Polygon, TerrainZone};
use crate::digest::Digest;
use crate::graph::GroundPose;

/// The version of the encoding a world's id is the digest of: bump it if
/// [`World`]'s serialized shape changes, so that ids never collide across
/// shapes.
pub const WORLD_ENCODING: u32 = 1;

/// Obstacles, terrain zones and an optional occupancy raster, in world
/// meters.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct World {
    #[serde(default)]
    pub obstacles: Vec<Polygon>,
    #[serde(default)]
    pub zones: Vec<TerrainZone>,
    #[serde(default)]
    pub raster: Option<Occupancy>,
}

impl World {
    /// Checks the world against `limits`, and each polygon and zone on its
    /// own: at least 3 finite vertices, a zone with behaviors.
    ///
    /// # Errors
    /// The first field at fault (`obstacles[3].vertices`), or the limit
    /// the world exceeds, naming it and its value.
    pub fn check(&self, limits: &WorldLimits) -> Result<(), WorldError> {
        let count = |v: usize| v as u64;
        WorldError::check(
            "max_polygons",
            "obstacles",
            "obstacle polygons",
            count(self.obstacles.len()),
            count(limits.max_polygons),
        )?;
        WorldError::check(
            "max_zones",
            "zones",
            "terrain zones",
            count(self.zones.len()),
            count(limits.max_zones.min(64)),
        )?;
        let vertices = self.obstacles.iter().map(|p| p.vertices.len()).sum::<usize>()
            + self.zones.iter().map(|z| z.polygon.vertices.len()).sum::<usize>();
        WorldError::check(
            "max_vertices",
            "obstacles",
            "polygon and zone vertices",
            count(vertices),
            count(limits.max_vertices),
        )?;
        for (i, p) in self.obstacles.iter().enumerate() {
            check_polygon(p, &format!("obstacles[{i}].vertices"))?;
        }
        for (i, z) in self.zones.iter().enumerate() {
            check_polygon(&z.polygon, &format!("zones[{i}].polygon.vertices"))?;
            if z.behaviors.is_empty() {
                let field = format!("zones[{i}].behaviors");
                return Err(WorldError::invalid(field, "a zone needs at least one behavior"));
            }
            if z.behaviors.len() > 64 {
                let field = format!("zones[{i}].behaviors");
                return Err(WorldError::invalid(field, "a zone names at most 64 behaviors"));
            }
        }
        if let Some(r) = &self.raster {
            WorldError::check(
                "max_raster_cells",
                "raster",
                &format!("raster cells ({} × {})", r.cols(), r.rows()),
                r.cells(),
                limits.max_raster_cells,
            )?;
        }
        Ok(())
    }

    /// The content id: the digest of the world's canonical encoding (every
    /// `-0.0` written as `0.0`), so that equal worlds share an id however
    /// they were sent, and any change makes another.
    #[must_use]
    pub fn id(&self) -> Digest {
        let mut canonical = self.clone();
        let zero = |v: &mut f64| *v += 0.0;
        let polygons = canonical
            .obstacles
            .iter_mut()
            .chain(canonical.zones.iter_mut().map(|z| &mut z.polygon));
        for p in polygons {
            p.vertices.iter_mut().flatten().for_each(zero);
        }
        // Plain data always encodes.
        let body = postcard::to_allocvec(&canonical).unwrap_or_default();
        Digest::of_parts(&[b"world", &WORLD_ENCODING.to_le_bytes(), &body])
    }

    /// The environment of a map computed at `start` in this world.
    #[must_use]
    pub fn environment(&self, start: GroundPose) -> Environment {
        let mut obstacles: Vec<Obstacle> =
            self.obstacles.iter().cloned().map(Obstacle::Polygon).collect();
        obstacles.extend(self.raster.iter().cloned().map(Obstacle::Raster));
        Environment { start, obstacles, zones: self.zones.clone() }
    }

    /// Whether the world holds nothing at all.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.obstacles.is_empty() && self.zones.is_empty() && self.raster.is_none()
    }

    /// A world from JSON of its own shape, checked.
    ///
    /// # Errors
    /// JSON that is not a world, or a world [`check`](Self::check) refuses.
    pub fn from_json(text: &str, limits: &WorldLimits) -> Result<Self, WorldError> {
        let world: World = serde_json::from_str(text)
            .map_err(|e| WorldError::invalid("world", format!("not a world's JSON: {e}")))?;
        world.check(limits)?;
        Ok(world)
    }

    /// A world from a file: a ROS map's YAML (`.yaml`, `.yml`; its image
    /// beside it), a raster and nothing else, or else JSON.
    ///
    /// # Errors
    /// A file that cannot be read, or whose content is refused.
    pub fn from_file(path: &Path, limits: &WorldLimits) -> Result<Self, WorldError> {
        let read = |p: &Path| {
            std::fs::read(p).map_err(|e| WorldError::File {
                path: p.display().to_string(),
                reason: e.to_string(),
            })
        };
        let bytes = read(path)?;
        let text = String::from_utf8(bytes).map_err(|_| WorldError::File {
            path: path.display().to_string(),
            reason: "is not UTF-8 text".into(),
        })?;
        let yaml = path.extension().is_some_and(|e| e == "yaml" || e == "yml");
        if !yaml {
            return Self::from_json(&text, limits);
        }
        let meta = ros::parse_yaml(&text, limits)?;
        let image_path = path.parent().unwrap_or(Path::new(".")).join(&meta.image);
        let gray = image::decode(&read(&image_path)?, limits.max_raster_cells)?;
        let world = World { raster: Some(ros::raster(&meta, &gray)?), ..World::default() };
        world.check(limits)?;
        Ok(world)
    }
}

fn check_polygon(p: &Polygon, field: &str) -> Result<(), WorldError> {
    if p.vertices.len() < 3 {
        return Err(WorldError::invalid(field, "a polygon needs at least 3 vertices"));
    }
    if let Some(k) = p.vertices.iter().position(|v| !v.iter().all(|c| c.is_finite())) {
        return Err(WorldError::invalid(field, format!("vertex {k} is not finite")));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(x: f64, y: f64, side: f64) -> Polygon {
        Polygon { vertices: vec![[x, y], [x + side, y], [x + side, y + side], [x, y + side]] }
    }

    #[test]
    fn ids_are_content_and_ignore_signed_zeros() {
        let a = World { obstacles: vec![square(0.0, 0.0, 1.0)], ..World::default() };
        let b = World { obstacles: vec![square(-0.0, 0.0, 1.0)], ..World::default() };
        assert_eq!(a.id(), b.id());
        let c = World { obstacles: vec![square(0.0, 0.0, 2.0)], ..World::default() };
        assert_ne!(a.id(), c.id());
        assert_ne!(World::default().id(), a.id());
    }

    #[test]
    fn limits_and_bad_polygons_name_their_field() {
        let limits = WorldLimits { max_polygons: 2, ..WorldLimits::default() };
        let many = World { obstacles: vec![square(0.0, 0.0, 1.0); 3], ..World::default() };
        let e = many.check(&limits).unwrap_err();
        let WorldError::Limit { field, source } = &e else { panic!("{e}") };
        assert_eq!(
            (field.as_str(), source.limit, source.value),
            ("obstacles", "max_polygons", 3.0)
        );
        let mut nan = square(0.0, 0.0, 1.0);
        nan.vertices[2][1] = f64::NAN;
        let bad = World { obstacles: vec![square(0.0, 0.0, 1.0), nan], ..World::default() };
        assert_eq!(bad.check(&limits).unwrap_err().field(), Some("obstacles[1].vertices"));
        let thin = World {
            obstacles: vec![Polygon { vertices: vec![[0.0, 0.0]; 2] }],
            ..World::default()
        };
        assert!(thin.check(&limits).is_err());
        let zone = TerrainZone { polygon: square(0.0, 0.0, 1.0), behaviors: vec![] };
        let zoned = World { zones: vec![zone], ..World::default() };
        assert_eq!(zoned.check(&limits).unwrap_err().field(), Some("zones[0].behaviors"));
    }

    #[test]
    fn json_round_trips() {
        let world = World {
            obstacles: vec![square(1.0, 2.0, 1.0)],
            zones: vec![TerrainZone {
                polygon: square(5.0, 5.0, 2.0),
                behaviors: vec!["jump".into()],
            }],
            raster: Some(Occupancy::new(3, 1, 0.5, [0.0, 0.0], 0.0, vec![0b010]).unwrap()),
        };
        let text = serde_json::to_string(&world).unwrap();
        assert_eq!(World::from_json(&text, &WorldLimits::default()).unwrap(), world);
        let partial = r#"{"obstacles": [{"vertices": [[0,0],[1,0],[1,1]]}]}"#;
        assert_eq!(World::from_json(partial, &WorldLimits::default()).unwrap().obstacles.len(), 1);
        assert!(World::from_json("{", &WorldLimits::default()).is_err());
        let env = world.environment(GroundPose::new(9.0, 9.0, 0.0));
        assert_eq!(env.obstacles.len(), 2);
        assert!(matches!(env.obstacles[1], Obstacle::Raster(_)));
    }
}
