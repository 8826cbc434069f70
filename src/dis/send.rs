//! Entity State PDUs out, written with `dis-rs` (the crate the gateway
//! reads with): `motioncost dis send`, the benchmark and the tests make
//! their packets here.

use bytes::BytesMut;
use dis_rs::BodyRaw;
use dis_rs::entity_state::model::{DrParameters, EntityAppearance, EntityMarking, EntityState};
use dis_rs::enumerations::{Country, DeadReckoningAlgorithm, EntityKind, PduType, PlatformDomain};
use dis_rs::model::{self, Location, Orientation, Pdu, PduHeader, TimeUnits, Timestamp, VectorF32};
use glam::DVec3;

use super::EntityId;
use super::geodesy::{Geodetic, LocalFrame, euler_facing};
use super::reckon::Algorithm;
use super::rules::EntityType;

/// A person at a place, facing and moving one way.
#[derive(Debug, Clone, PartialEq)]
pub struct Outgoing {
    pub id: EntityId,
    pub entity_type: EntityType,
    pub exercise: u8,
    /// 6 or 7.
    pub version: u8,
    pub at: Geodetic,
    /// Counter-clockwise from east in the ENU frame at `at`, radians.
    pub heading_rad: f64,
    /// Along the heading, m/s.
    pub speed_mps: f64,
    /// Counter-clockwise (left) positive, rad/s.
    pub turn_rate_rad_s: f64,
    pub algorithm: Algorithm,
    pub deactivated: bool,
    /// Up to 11 ASCII characters.
    pub marking: String,
}

/// The PDU's bytes.
///
/// # Errors
/// `dis-rs` refuses the PDU (it does not, for these fields).
pub fn encode(o: &Outgoing) -> Result<Vec<u8>, dis_rs::DisError> {
    let local = LocalFrame::new(o.at);
    let (s, c) = o.heading_rad.sin_cos();
    let velocity = local.ecef_vector(DVec3::new(c, s, 0.0) * o.speed_mps);
    let p = o.at.to_ecef();
    let [psi, theta, phi] = euler_facing(o.at, o.heading_rad);
    let t = &o.entity_type;
    let entity_type = model::EntityType {
        kind: EntityKind::from(t.kind),
        domain: PlatformDomain::from(t.domain),
        country: Country::from(t.country),
        category: t.category,
        subcategory: t.subcategory,
        specific: t.specific,
        extra: t.extra,
    };
    let appearance = if o.deactivated { 1u32 << 23 } else { 0 };
    let f = |v: f64| v as f32;
    // Body z points down: a left (counter-clockwise) turn is a negative
    // rate about it.
    let dr = DrParameters::default()
        .with_algorithm(DeadReckoningAlgorithm::from(o.algorithm.field()))
        .with_angular_velocity(VectorF32::new(0.0, 0.0, f(-o.turn_rate_rad_s)));
    let body = EntityState::builder()
        .with_entity_id(model::EntityId::new(o.id.site, o.id.application, o.id.entity))
        .with_entity_type(entity_type)
        .with_velocity(VectorF32::new(f(velocity.x), f(velocity.y), f(velocity.z)))
        .with_location(Location::new(p.x, p.y, p.z))
        .with_orientation(Orientation::new(f(psi), f(theta), f(phi)))
        .with_appearance(EntityAppearance::from_bytes(appearance, &entity_type))
        .with_dead_reckoning_parameters(dr)
        .with_marking(EntityMarking::new_ascii(o.marking.chars().take(11).collect::<String>()))
        .build()
        .into_pdu_body();
    let header = match o.version {
        6 => PduHeader::new_v6(o.exercise, PduType::EntityState),
        _ => PduHeader::new_v7(o.exercise, PduType::EntityState),
    };
    let timestamp = Timestamp::Relative(TimeUnits::default());
    let pdu = Pdu::finalize_from_parts(header, body, timestamp);
    let mut buf = BytesMut::with_capacity(usize::from(pdu.pdu_length()));
    pdu.serialize(&mut buf)?;
    Ok(buf.to_vec())
}

#[cfg(test)]
mod tests {
    use std::time::Instant;

    use super::*;
    use crate::dis::pdu::{PduResult, decode};
    use crate::dis::rules::Rules;
    use crate::dis::table::{Entities, TableConfig};

    fn soldier(version: u8) -> Outgoing {
        Outgoing {
            id: EntityId { site: 1, application: 3101, entity: 42 },
            entity_type: "3:1:225:1".parse().unwrap(),
            exercise: 5,
            version,
            at: Geodetic::try_new(36.6, -121.9, 12.0).unwrap(),
            heading_rad: 0.7,
            speed_mps: 1.4,
            turn_rate_rad_s: 0.2,
            algorithm: Algorithm::Rvw,
            deactivated: false,
            marking: "ALPHA".into(),
        }
    }

    fn decoded(
        bytes: &[u8],
        exercise: Option<u8>,
    ) -> Vec<Result<super::super::pdu::Update, PduResult>> {
        let mut all = Vec::new();
        decode(bytes, exercise, |r| all.push(r));
        all
    }

    #[test]
    fn what_we_send_we_read_back_in_both_versions() {
        for version in [6, 7] {
            let sent = soldier(version);
            let bytes = encode(&sent).unwrap();
            assert_eq!(bytes.len(), 144);
            let mut all = decoded(&bytes, Some(5));
            let Some(Ok(update)) = all.pop().filter(|_| all.is_empty()) else { panic!("one PDU") };
            assert_eq!(
                (update.id, update.entity_type, update.version),
                (sent.id, sent.entity_type, version)
            );
            let table = Entities::new(TableConfig {
                frame: LocalFrame::new(sent.at),
                rules: Rules(vec!["3:1:225=soldier".parse().unwrap()]),
                timeout: std::time::Duration::from_secs(12),
                max_entities: 4,
            });
            let now = Instant::now();
            assert_eq!(table.apply(update, now), PduResult::Accepted);
            let g = table.get(sent.id, now).unwrap().ground;
            // f32 angles and velocities on the wire.
            assert!(g.x_m.abs() < 1e-3 && g.y_m.abs() < 1e-3 && g.z_m.abs() < 1e-3, "{g:?}");
            assert!((g.heading_rad - 0.7).abs() < 1e-5, "{g:?}");
            assert!((g.speed_mps - 1.4).abs() < 1e-5, "{g:?}");
            assert!((g.turn_rate_rad_s - 0.2).abs() < 1e-5, "{g:?}");
        }
    }

    #[test]
    fn bad_packets_are_named() {
        let good = encode(&soldier(7)).unwrap();
        let only = |bytes: &[u8], exercise| match decoded(bytes, exercise).as_slice() {
            [Err(r)] => *r,
            other => panic!("{other:?}"),
        };
        assert_eq!(only(&good[..100], None), PduResult::Truncated);
        assert_eq!(only(&good[..5], None), PduResult::Truncated);
        assert_eq!(only(&good, Some(6)), PduResult::OtherExercise);
        let mut v5 = good.clone();
        v5[0] = 5;
        assert_eq!(only(&v5, None), PduResult::BadVersion);
        let mut fire = good.clone();
        fire[2] = 2;
        assert_eq!(only(&fire, None), PduResult::OtherType);
        let mut zero_length = good.clone();
        zero_length[8..10].copy_from_slice(&0u16.to_be_bytes());
        assert_eq!(only(&zero_length, None), PduResult::Malformed);
        let mut nan = good.clone();
        // Location x: after the header (12), id (6), force and count (2),
        // two types (16) and the velocity (12).
        nan[48..56].copy_from_slice(&f64::NAN.to_be_bytes());
        assert_eq!(only(&nan, None), PduResult::Implausible);
        let mut far = good.clone();
        far[48..56].copy_from_slice(&1.0e12f64.to_be_bytes());
        assert_eq!(only(&far, None), PduResult::Implausible);
        // Two PDUs in one datagram, the second cut short.
        let two = [good.as_slice(), &good[..50]].concat();
        let results = decoded(&two, None);
        assert!(matches!(results.as_slice(), [Ok(_), Err(PduResult::Truncated)]), "{results:?}");
    }

    #[test]
    fn random_garbage_never_panics() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
        let good = encode(&soldier(7)).unwrap();
        for i in 0..20_000 {
            let mut bytes = if i % 2 == 0 {
                let mut b = good.clone();
                for _ in 0..1 + i % 8 {
                    let at = rng.random_range(0..b.len());
                    b[at] = rng.random();
                }
                b
            } else {
                let n = rng.random_range(0..400);
                (0..n).map(|_| rng.random()).collect()
            };
            if i % 3 == 0 && bytes.len() >= 12 {
                // A header that points at the bytes, so the body parser runs.
                bytes[0] = 7;
                bytes[2] = 1;
                let n = bytes.len() as u16;
                bytes[8..10].copy_from_slice(&n.to_be_bytes());
            }
            decode(&bytes, None, |_| {});
        }
    }
}
