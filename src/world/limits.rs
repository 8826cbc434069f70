//! How big a world may be. A world is uploaded once and then held in
//! memory and in every map request made in it, so each dimension has a
//! bound, checked from counts and headers before anything is allocated.

/// Bounds on a world, with defaults that fit a 2000 × 2000 ROS map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorldLimits {
    /// Obstacle polygons.
    pub max_polygons: usize,
    /// Vertices of every polygon and zone together.
    pub max_vertices: usize,
    /// Terrain zones (a zone is one bit of a map's state).
    pub max_zones: usize,
    /// Cells of the occupancy raster (width × height of its image).
    pub max_raster_cells: u64,
    /// Bytes of a ROS map's YAML text.
    pub max_yaml_bytes: usize,
}

impl Default for WorldLimits {
    fn default() -> Self {
        Self {
            max_polygons: 1024,
            max_vertices: 1 << 16,
            max_zones: 64,
            max_raster_cells: 1 << 22,
            max_yaml_bytes: 64 << 10,
        }
    }
}
