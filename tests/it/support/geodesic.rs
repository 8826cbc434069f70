//! An independent geodesic oracle: the length of the shortest path in the
//! plane from a start point to a target square that never enters the
//! interior of a polygon obstacle. It shares no code with the service's
//! geometry (`src/costmap/obstacles.rs`), so a test can hold the service's
//! maps against it.
//!
//! # Method
//! A shortest path among polygons bends only at obstacle corners, so the
//! distances from the start to every corner come from Dijkstra over the
//! visibility graph (start and corners; two nodes are joined when the
//! segment between them stays out of every interior). A path to a square
//! first meets it on its boundary, at a point outside every obstacle's
//! interior; the boundary's free part is split into pieces where it meets
//! obstacle edges. The path's last leg runs from a node to a point of a
//! piece, and that point is a piece's end or the foot of the perpendicular
//! from that node (nudging it toward the foot would shorten the path
//! unless a corner on the leg stops it, and then that corner is the last
//! node). So the distance to the square is the least `dist(node) + |node
//! q|` over those candidate points `q` that the node sees.
//!
//! # Exactness
//! The claim tested with this oracle is a lower bound, so every predicate
//! leans toward "free": a segment is blocked only when a point of it lies
//! deeper than [`SLACK_M`] inside an obstacle, and a piece of a square's
//! boundary is dropped only when its midpoint does. Rounding then makes
//! the oracle at most a few ULPs of a meter too high, never a path too
//! long. Obstacles that touch or overlap are each tested on their own, so
//! a path may slip through a point where two touch or along an edge two
//! share: that only lowers the oracle. Coordinates are whatever frame the
//! caller uses (the tests use world meters).

/// A point or vector in the plane, meters.
pub type Point = [f64; 2];

/// How deep inside an obstacle a point must be to count as inside: far
/// below any frame step (centimeters), far above rounding (1e-15 m).
pub const SLACK_M: f64 = 1e-9;

fn sub(a: Point, b: Point) -> Point {
    [a[0] - b[0], a[1] - b[1]]
}

fn dot(a: Point, b: Point) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

fn cross(a: Point, b: Point) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

fn lerp(a: Point, b: Point, t: f64) -> Point {
    [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
}

/// Euclidean distance.
pub fn dist(a: Point, b: Point) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Where on segment `ab` (as `t` in 0..=1) the point nearest `p` lies.
fn nearest_t(p: Point, a: Point, b: Point) -> f64 {
    let ab = sub(b, a);
    let len2 = dot(ab, ab);
    if len2 == 0.0 { 0.0 } else { (dot(sub(p, a), ab) / len2).clamp(0.0, 1.0) }
}

/// Distance from `p` to segment `ab`.
pub fn to_segment(p: Point, a: Point, b: Point) -> f64 {
    dist(p, lerp(a, b, nearest_t(p, a, b)))
}

/// A simple polygon, vertices in order (either winding).
#[derive(Debug, Clone)]
pub struct Shape {
    pub vertices: Vec<Point>,
}

impl Shape {
    fn edges(&self) -> impl Iterator<Item = (Point, Point)> + '_ {
        let n = self.vertices.len();
        (0..n).map(move |i| (self.vertices[i], self.vertices[(i + 1) % n]))
    }

    /// Whether `p` lies in the interior deeper than [`SLACK_M`] from the
    /// boundary (crossing parity, then the distance to every edge).
    pub fn deep_inside(&self, p: Point) -> bool {
        let mut inside = false;
        for (a, b) in self.edges() {
            if (a[1] > p[1]) != (b[1] > p[1]) {
                let x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
                if p[0] < x {
                    inside = !inside;
                }
            }
        }
        inside && self.edges().all(|(a, b)| to_segment(p, a, b) > SLACK_M)
    }

    /// Parameters `t` along `ab` where it may meet this boundary: every
    /// crossing with an edge's line inside that edge (with some give), and
    /// the nearest point to every vertex close to `ab`. Extra ones only
    /// split `ab` finer.
    fn meetings(&self, a: Point, b: Point, out: &mut Vec<f64>) {
        let d = sub(b, a);
        for (p, q) in self.edges() {
            let e = sub(q, p);
            let denom = cross(d, e);
            if denom != 0.0 {
                let w = sub(p, a);
                let (t, u) = (cross(w, e) / denom, cross(w, d) / denom);
                if (-1e-9..=1.0 + 1e-9).contains(&u) && (0.0..=1.0).contains(&t) {
                    out.push(t);
                }
            }
            if to_segment(p, a, b) <= SLACK_M {
                out.push(nearest_t(p, a, b));
            }
        }
    }
}

/// The obstacles of a world.
#[derive(Debug, Clone, Default)]
pub struct Walls {
    pub shapes: Vec<Shape>,
}

impl Walls {
    #[must_use]
    pub fn new(shapes: Vec<Vec<Point>>) -> Self {
        Self { shapes: shapes.into_iter().map(|vertices| Shape { vertices }).collect() }
    }

    /// How far `p` is from every obstacle: 0 inside one, else the distance
    /// to the nearest edge.
    #[must_use]
    pub fn clearance(&self, p: Point) -> f64 {
        let mut least = f64::INFINITY;
        for s in &self.shapes {
            if s.deep_inside(p) {
                return 0.0;
            }
            least = s.edges().fold(least, |m, (a, b)| m.min(to_segment(p, a, b)));
        }
        least
    }

    /// Whether `p` is deep inside some obstacle.
    #[must_use]
    pub fn deep_inside(&self, p: Point) -> bool {
        self.shapes.iter().any(|s| s.deep_inside(p))
    }

    /// `ab` split where it meets any boundary: sorted parameters from 0 to 1.
    fn splits(&self, a: Point, b: Point) -> Vec<f64> {
        let mut ts = vec![0.0, 1.0];
        for s in &self.shapes {
            s.meetings(a, b, &mut ts);
        }
        ts.sort_by(f64::total_cmp);
        ts.dedup();
        ts
    }

    /// Whether segment `ab` stays out of every interior: between two
    /// consecutive meetings with a boundary it is wholly in or out, so its
    /// midpoint there decides.
    #[must_use]
    pub fn sees(&self, a: Point, b: Point) -> bool {
        let ts = self.splits(a, b);
        ts.windows(2).all(|w| !self.deep_inside(lerp(a, b, (w[0] + w[1]) / 2.0)))
    }

    /// The parts of segment `ab` outside every interior: closed pieces,
    /// each meeting point that is not itself inside counting as a piece of
    /// its own (a path may squeeze through a point).
    fn free_pieces(&self, a: Point, b: Point, out: &mut Vec<(Point, Point)>) {
        let ts = self.splits(a, b);
        for w in ts.windows(2) {
            if !self.deep_inside(lerp(a, b, (w[0] + w[1]) / 2.0)) {
                out.push((lerp(a, b, w[0]), lerp(a, b, w[1])));
            }
        }
        for &t in &ts {
            let p = lerp(a, b, t);
            if !self.deep_inside(p) {
                out.push((p, p));
            }
        }
    }
}

/// Shortest free distances from one start to every obstacle corner, ready
/// to answer distances to points and squares.
#[derive(Debug, Clone)]
pub struct Geodesic {
    walls: Walls,
    /// The start, then every corner not inside another obstacle.
    nodes: Vec<Point>,
    /// Shortest free distance from the start to each node (infinite if
    /// walled off).
    dist: Vec<f64>,
}

impl Geodesic {
    /// Dijkstra over the visibility graph from `start`.
    ///
    /// # Complexity
    /// `O(n² · v)` for `n` corners and `v` vertices in all.
    #[must_use]
    pub fn from(start: Point, walls: Walls) -> Self {
        let mut nodes = vec![start];
        let corners = walls.shapes.iter().flat_map(|s| s.vertices.iter().copied());
        nodes.extend(corners.filter(|&c| !walls.deep_inside(c)));
        let n = nodes.len();
        let mut dist = vec![f64::INFINITY; n];
        let mut done = vec![false; n];
        dist[0] = 0.0;
        while let Some(i) = (0..n)
            .filter(|&i| !done[i] && dist[i].is_finite())
            .min_by(|&i, &j| dist[i].total_cmp(&dist[j]))
        {
            done[i] = true;
            for j in 0..n {
                if done[j] {
                    continue;
                }
                let d = dist[i] + self::dist(nodes[i], nodes[j]);
                if d < dist[j] && walls.sees(nodes[i], nodes[j]) {
                    dist[j] = d;
                }
            }
        }
        Self { walls, nodes, dist }
    }

    /// The obstacles this oracle avoids.
    #[must_use]
    pub fn walls(&self) -> &Walls {
        &self.walls
    }

    /// Shortest free distance from the start to point `p` (infinite if
    /// walled off; a point inside an obstacle is measured like any other).
    #[must_use]
    pub fn to_point(&self, p: Point) -> f64 {
        self.best_leg(&[(p, p)])
    }

    /// Shortest free distance from the start to the convex polygon
    /// `corners` (a grid cell's square, in order): to the nearest point of
    /// its boundary outside every obstacle interior. 0 if the start is in
    /// it; infinite if no free point of it can be reached.
    #[must_use]
    pub fn to_convex(&self, corners: &[Point]) -> f64 {
        let square = Shape { vertices: corners.to_vec() };
        if square.deep_inside(self.nodes[0]) {
            return 0.0;
        }
        let mut pieces = Vec::new();
        for i in 0..corners.len() {
            let (a, b) = (corners[i], corners[(i + 1) % corners.len()]);
            self.walls.free_pieces(a, b, &mut pieces);
        }
        self.best_leg(&pieces)
    }

    /// The least `dist(node) + |node q|` over nodes and candidate points
    /// `q` the node sees: the pieces' ends and the foot of the
    /// perpendicular from the node onto each piece.
    fn best_leg(&self, pieces: &[(Point, Point)]) -> f64 {
        let mut best = f64::INFINITY;
        let mut candidates = Vec::new();
        for (&v, &d) in self.nodes.iter().zip(&self.dist) {
            if !d.is_finite() || d >= best {
                continue;
            }
            candidates.clear();
            for &(a, b) in pieces {
                candidates.extend([a, b, lerp(a, b, nearest_t(v, a, b))]);
            }
            for &q in &candidates {
                let total = d + dist(v, q);
                if total < best && self.walls.sees(v, q) {
                    best = total;
                }
            }
        }
        best
    }
}
