//! Datagrams in, entity updates out: the checks every received packet
//! passes before anything of it is kept. A packet on a DIS port is
//! whatever anyone sent, so each failure is an ordinary outcome with a
//! name (the `result` label of `motioncost_dis_pdus_total`), never an
//! error that stops the gateway.
//!
//! The header is checked here first (length, version, PDU type, exercise),
//! so that only Entity State PDUs of a supported version and of our
//! exercise reach the `dis-rs` parser, and never more bytes than the PDU's
//! own length. A datagram may carry several PDUs back to back.

use glam::DVec3;

use super::EntityId;
use super::geodesy::plausible_ecef;
use super::reckon::{Algorithm, Kinematics};
use super::rules::EntityType;

/// Bytes of a PDU header, both versions.
pub const HEADER_BYTES: usize = 12;
/// Bytes of an Entity State PDU without variable parameters.
pub const ENTITY_STATE_BYTES: usize = 144;
/// The appearance bit that marks an entity deactivated (bit 23 of the
/// general appearance, the same for every kind in DIS 6 and 7).
const DEACTIVATED_BIT: u32 = 1 << 23;
/// Faster than anything near the ground has reason to be (a satellite's
/// orbit is 7.8 km/s): such a velocity is garbage.
const MAX_SPEED_MPS: f64 = 2.0e4;

/// What became of one PDU (or of a datagram's bytes that are none).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PduResult {
    /// An entity appeared or moved.
    Accepted,
    /// An entity marked deactivated: removed at once.
    Deactivated,
    /// Fewer bytes than the header or the PDU's length says.
    Truncated,
    /// Not DIS 6 or 7.
    BadVersion,
    /// Another PDU type: the gateway reads Entity State PDUs only.
    OtherType,
    /// Another exercise than `--dis-exercise`.
    OtherExercise,
    /// Coordinates or velocities that are not finite, or nowhere near the
    /// Earth.
    Implausible,
    /// The PDU does not parse.
    Malformed,
    /// No `--dis-map` rule matches its entity type.
    Unmapped,
    /// A new entity when the table holds `--dis-max-entities` already.
    TableFull,
}

impl PduResult {
    pub const ALL: [Self; 10] = [
        Self::Accepted,
        Self::Deactivated,
        Self::Truncated,
        Self::BadVersion,
        Self::OtherType,
        Self::OtherExercise,
        Self::Implausible,
        Self::Malformed,
        Self::Unmapped,
        Self::TableFull,
    ];

    /// The metric label.
    #[must_use]
    pub fn label(self) -> &'static str {
        match self {
            Self::Accepted => "accepted",
            Self::Deactivated => "deactivated",
            Self::Truncated => "truncated",
            Self::BadVersion => "bad_version",
            Self::OtherType => "other_type",
            Self::OtherExercise => "other_exercise",
            Self::Implausible => "implausible",
            Self::Malformed => "malformed",
            Self::Unmapped => "unmapped",
            Self::TableFull => "table_full",
        }
    }

    /// Its position in [`Self::ALL`].
    #[must_use]
    pub fn index(self) -> usize {
        Self::ALL.iter().position(|r| *r == self).unwrap_or(0)
    }
}

/// One Entity State PDU, checked.
#[derive(Debug, Clone, PartialEq)]
pub struct Update {
    pub id: EntityId,
    pub entity_type: EntityType,
    pub kinematics: Kinematics,
    pub deactivated: bool,
    pub version: u8,
}

/// Decodes every PDU of `datagram`, calling `each` with its update or why
/// it was dropped; `exercise` keeps only that exercise's PDUs.
///
/// # Complexity
/// O(bytes); allocates only what `dis-rs` does for one PDU at a time.
pub fn decode(
    datagram: &[u8],
    exercise: Option<u8>,
    mut each: impl FnMut(Result<Update, PduResult>),
) {
    let mut rest = datagram;
    while !rest.is_empty() {
        if rest.len() < HEADER_BYTES {
            return each(Err(PduResult::Truncated));
        }
        let length = usize::from(u16::from_be_bytes([rest[8], rest[9]]));
        if length < HEADER_BYTES {
            // No way to find the next PDU.
            return each(Err(PduResult::Malformed));
        }
        if length > rest.len() {
            return each(Err(PduResult::Truncated));
        }
        let (pdu, after) = rest.split_at(length);
        rest = after;
        each(one(pdu, exercise));
    }
}

fn one(pdu: &[u8], exercise: Option<u8>) -> Result<Update, PduResult> {
    let (version, exercise_id, pdu_type) = (pdu[0], pdu[1], pdu[2]);
    if !matches!(version, 6 | 7) {
        return Err(PduResult::BadVersion);
    }
    if pdu_type != 1 {
        return Err(PduResult::OtherType);
    }
    if exercise.is_some_and(|e| e != exercise_id) {
        return Err(PduResult::OtherExercise);
    }
    if pdu.len() < ENTITY_STATE_BYTES {
        return Err(PduResult::Truncated);
    }
    // dis-rs is a parser we did not write: a panic in it on some input we
    // did not foresee must cost one packet, not the gateway.
    let parsed =
        std::panic::catch_unwind(|| dis_rs::parse(pdu)).map_err(|_| PduResult::Malformed)?;
    let Ok(pdus) = parsed else { return Err(PduResult::Malformed) };
    let Some(es) = pdus.into_iter().find_map(|p| match p.body {
        dis_rs::model::PduBody::EntityState(es) => Some(es),
        _ => None,
    }) else {
        return Err(PduResult::Malformed);
    };
    update(&es, version)
}

fn update(es: &dis_rs::entity_state::model::EntityState, version: u8) -> Result<Update, PduResult> {
    let v3 = |v: &dis_rs::model::VectorF32| {
        DVec3::new(
            f64::from(v.first_vector_component),
            f64::from(v.second_vector_component),
            f64::from(v.third_vector_component),
        )
    };
    let l = &es.entity_location;
    let position = DVec3::new(l.x_coordinate, l.y_coordinate, l.z_coordinate);
    let o = &es.entity_orientation;
    let euler = [f64::from(o.psi), f64::from(o.theta), f64::from(o.phi)];
    let dr = &es.dead_reckoning_parameters;
    let (velocity, acceleration, angular) =
        (v3(&es.entity_linear_velocity), v3(&dr.linear_acceleration), v3(&dr.angular_velocity));
    let finite = [velocity, acceleration, angular].iter().all(|v| v.is_finite())
        && euler.iter().all(|a| a.is_finite());
    if !plausible_ecef(position) || !finite || velocity.length() > MAX_SPEED_MPS {
        return Err(PduResult::Implausible);
    }
    let id = &es.entity_id;
    let t = &es.entity_type;
    let entity_type = EntityType {
        kind: t.kind.into(),
        domain: t.domain.into(),
        country: t.country.into(),
        category: t.category,
        subcategory: t.subcategory,
        specific: t.specific,
        extra: t.extra,
    };
    let appearance = u32::from(&es.entity_appearance);
    Ok(Update {
        id: EntityId {
            site: id.simulation_address.site_id,
            application: id.simulation_address.application_id,
            entity: id.entity_id,
        },
        entity_type,
        kinematics: Kinematics {
            algorithm: Algorithm::from_field(dr.algorithm.into()),
            position,
            velocity,
            acceleration,
            euler,
            angular_velocity: angular,
        },
        deactivated: appearance & DEACTIVATED_BIT != 0,
        version,
    })
}
