//! WGS-84 geodesy for the gateway: DIS puts every entity in geocentric
//! ECEF metres, our maps live on a flat ground in metres, so each entity
//! is taken into the east-north-up frame tangent to the ellipsoid at the
//! site's origin.
//!
//! # Conventions
//! - ECEF: x through (0°, 0°), y through (0°, 90° E), z through the
//!   north pole, metres (DIS's world coordinates).
//! - [`LocalFrame`]: x east, y north, z up at the origin, metres. Its
//!   ground is the tangent plane, so far from the origin (kilometres) the
//!   Earth's curvature drops below it (about 8 cm at 1 km): the frame is
//!   meant for one site, as a simulation exercise's area.
//! - Headings are counter-clockwise from east (+x) in that frame, radians,
//!   as every pose in this crate: 0 faces east, π/2 north.
//! - DIS orientation: Euler angles ψ, θ, φ (IEEE 1278.1 §1.3.2, the
//!   "Tait–Bryan" z-y-x sequence) turn the ECEF axes into the entity's
//!   body axes (x forward, y right, z down): first ψ about z, then θ about
//!   the new y, then φ about the newest x.

use glam::{DMat3, DVec3};

/// WGS-84 semi-major axis, metres.
pub const WGS84_A: f64 = 6_378_137.0;
/// WGS-84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// First eccentricity squared, `f (2 − f)`.
pub const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);

/// A point given as latitude and longitude (degrees) and height above the
/// ellipsoid (metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geodetic {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
}

impl Geodetic {
    /// A checked point: finite, latitude within ±90°, longitude within
    /// ±180°, height within ±100 km of the ellipsoid.
    #[must_use]
    pub fn try_new(lat_deg: f64, lon_deg: f64, alt_m: f64) -> Option<Self> {
        let ok = lat_deg.is_finite()
            && lon_deg.is_finite()
            && alt_m.is_finite()
            && lat_deg.abs() <= 90.0
            && lon_deg.abs() <= 180.0
            && alt_m.abs() <= 100_000.0;
        ok.then_some(Self { lat_deg, lon_deg, alt_m })
    }

    /// The point in ECEF metres (closed form).
    #[must_use]
    pub fn to_ecef(self) -> DVec3 {
        let (slat, clat) = self.lat_deg.to_radians().sin_cos();
        let (slon, clon) = self.lon_deg.to_radians().sin_cos();
        // Radius of curvature in the prime vertical.
        let n = WGS84_A / (1.0 - WGS84_E2 * slat * slat).sqrt();
        DVec3::new(
            (n + self.alt_m) * clat * clon,
            (n + self.alt_m) * clat * slon,
            (n * (1.0 - WGS84_E2) + self.alt_m) * slat,
        )
    }
}

/// Whether an ECEF point is somewhere an entity can be: finite, and
/// between 1,000 km under the surface and the geostationary orbit's
/// altitude above it (a loose bound; the gateway's job is to drop
/// garbage, not aircraft).
#[must_use]
pub fn plausible_ecef(p: DVec3) -> bool {
    let r = p.length();
    r.is_finite() && (WGS84_A - 1.0e6..=WGS84_A + 3.6e7).contains(&r)
}

/// The east-north-up frame tangent to the ellipsoid at an origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalFrame {
    origin: DVec3,
    /// Rows east, north, up in ECEF: multiplies ECEF vectors into ENU.
    enu_from_ecef: DMat3,
    geodetic: Geodetic,
}

impl LocalFrame {
    #[must_use]
    pub fn new(origin: Geodetic) -> Self {
        let (slat, clat) = origin.lat_deg.to_radians().sin_cos();
        let (slon, clon) = origin.lon_deg.to_radians().sin_cos();
        let east = DVec3::new(-slon, clon, 0.0);
        let north = DVec3::new(-slat * clon, -slat * slon, clat);
        let up = DVec3::new(clat * clon, clat * slon, slat);
        Self {
            origin: origin.to_ecef(),
            enu_from_ecef: DMat3::from_cols(east, north, up).transpose(),
            geodetic: origin,
        }
    }

    /// The origin it was made at.
    #[must_use]
    pub fn origin(&self) -> Geodetic {
        self.geodetic
    }

    /// An ECEF point in this frame, metres east, north, up.
    #[inline]
    #[must_use]
    pub fn point(&self, ecef: DVec3) -> DVec3 {
        self.enu_from_ecef * (ecef - self.origin)
    }

    /// An ECEF vector (a velocity, an axis) in this frame.
    #[inline]
    #[must_use]
    pub fn vector(&self, ecef: DVec3) -> DVec3 {
        self.enu_from_ecef * ecef
    }

    /// An ENU vector of this frame in ECEF.
    #[inline]
    #[must_use]
    pub fn ecef_vector(&self, enu: DVec3) -> DVec3 {
        self.enu_from_ecef.transpose() * enu
    }

    /// The heading of a body whose forward axis is `forward_ecef`: its
    /// direction in this frame's ground plane, counter-clockwise from
    /// east. `None` for a body facing straight up or down.
    #[must_use]
    pub fn heading(&self, forward_ecef: DVec3) -> Option<f64> {
        let f = self.vector(forward_ecef);
        let ground = f.x.hypot(f.y);
        (ground > 1e-9 * f.length().max(1.0)).then(|| f.y.atan2(f.x))
    }
}

/// The entity's body axes (forward, right, down) in ECEF, from DIS's
/// Euler angles `[ψ, θ, φ]`, radians: the rows of the rotation from ECEF
/// into the body frame.
#[must_use]
pub fn body_axes(euler: [f64; 3]) -> [DVec3; 3] {
    let [psi, theta, phi] = euler;
    let (sp, cp) = psi.sin_cos();
    let (st, ct) = theta.sin_cos();
    let (sf, cf) = phi.sin_cos();
    [
        DVec3::new(ct * cp, ct * sp, -st),
        DVec3::new(sf * st * cp - cf * sp, sf * st * sp + cf * cp, sf * ct),
        DVec3::new(cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct),
    ]
}

/// DIS Euler angles `[ψ, θ, φ]` of a level body at `at`, facing `heading`
/// (counter-clockwise from east in the ENU frame at `at` itself): what a
/// sender puts in its PDU for a person standing upright.
#[must_use]
pub fn euler_facing(at: Geodetic, heading: f64) -> [f64; 3] {
    let local = LocalFrame::new(at);
    let (s, c) = heading.sin_cos();
    let forward = local.ecef_vector(DVec3::new(c, s, 0.0));
    let down = local.ecef_vector(DVec3::NEG_Z);
    let psi = forward.y.atan2(forward.x);
    let theta = (-forward.z).clamp(-1.0, 1.0).asin();
    // Roll so that the body's z axis is `down`: with φ = 0 the right and
    // down axes are y0 and z0, and rolling by φ makes
    // z = cos φ z0 − sin φ y0.
    let [_, y0, z0] = body_axes([psi, theta, 0.0]);
    let phi = (-down.dot(y0)).atan2(down.dot(z0));
    [psi, theta, phi]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: DVec3, b: DVec3, tol: f64) {
        assert!((a - b).length() <= tol, "{a} vs {b}: {}", (a - b).length());
    }

    #[test]
    fn published_reference_points() {
        // The ellipsoid's own axes: the equator at 0° and 90° E, the pole.
        let at = |lat, lon, alt| Geodetic::try_new(lat, lon, alt).unwrap().to_ecef();
        close(at(0.0, 0.0, 0.0), DVec3::new(WGS84_A, 0.0, 0.0), 1e-6);
        close(at(0.0, 90.0, 100.0), DVec3::new(0.0, WGS84_A + 100.0, 0.0), 1e-6);
        let b = WGS84_A * (1.0 - WGS84_F); // 6,356,752.314 245 m
        close(at(90.0, 0.0, 0.0), DVec3::new(0.0, 0.0, b), 1e-6);
        // 45° N 45° E, height 0: x = y = N cos²45°... from the closed form
        // in the NGA's WGS-84 document (N = a / sqrt(1 − e² sin²φ)).
        let n = WGS84_A / (1.0 - WGS84_E2 * 0.5).sqrt();
        close(
            at(45.0, 45.0, 0.0),
            DVec3::new(n * 0.5, n * 0.5, n * (1.0 - WGS84_E2) * 0.5_f64.sqrt()),
            1e-6,
        );
    }

    #[test]
    fn the_local_frame_points_east_north_up() {
        let origin = Geodetic::try_new(52.0, 4.5, 10.0).unwrap();
        let frame = LocalFrame::new(origin);
        close(frame.point(origin.to_ecef()), DVec3::ZERO, 1e-9);
        // 0.001° of longitude east: ~68.7 m east, a few mm down.
        let east = frame.point(Geodetic { lon_deg: 4.501, ..origin }.to_ecef());
        assert!(east.x > 68.0 && east.x < 69.0 && east.y.abs() < 0.01, "{east}");
        let north = frame.point(Geodetic { lat_deg: 52.001, ..origin }.to_ecef());
        assert!(north.y > 111.0 && north.y < 112.0 && north.x.abs() < 1e-6, "{north}");
        let up = frame.point(Geodetic { alt_m: 110.0, ..origin }.to_ecef());
        close(up, DVec3::new(0.0, 0.0, 100.0), 1e-6);
    }

    #[test]
    fn a_level_body_keeps_its_heading() {
        let at = Geodetic::try_new(-33.9, 151.2, 30.0).unwrap();
        let frame = LocalFrame::new(at);
        for heading in [0.0, 0.3, 1.5, 3.0, -2.0] {
            let [forward, _, down] = body_axes(euler_facing(at, heading));
            let h = frame.heading(forward).unwrap();
            let diff = (h - heading + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            assert!(diff.abs() < 1e-9, "{heading} came back {h}");
            close(frame.vector(down), DVec3::NEG_Z, 1e-9);
        }
    }

    #[test]
    fn implausible_places_are_refused() {
        assert!(Geodetic::try_new(91.0, 0.0, 0.0).is_none());
        assert!(Geodetic::try_new(0.0, f64::NAN, 0.0).is_none());
        assert!(plausible_ecef(Geodetic::try_new(10.0, 10.0, 0.0).unwrap().to_ecef()));
        assert!(!plausible_ecef(DVec3::ZERO));
        assert!(!plausible_ecef(DVec3::new(f64::NAN, 0.0, 0.0)));
        assert!(!plausible_ecef(DVec3::new(1e9, 0.0, 0.0)));
    }
}
