//! The DIS gateway on the command line: `serve`'s `--dis-*` flags (parsed
//! once into the gateway's configuration) and `motioncost dis send`, a
//! small Entity State PDU sender for tests and demos.

use std::net::SocketAddr;

use anyhow::{Context, bail};
use clap::{Args, Subcommand};

use motioncost::dis::reckon::Algorithm;
use motioncost::dis::send::{Outgoing, encode};
use motioncost::dis::table::{DEFAULT_MAX_ENTITIES, DEFAULT_TIMEOUT};
use motioncost::dis::{EntityId, EntityType, GatewayConfig, Geodetic, LocalFrame, Rule, Rules};

use super::output::outln;

#[derive(Debug, Args)]
pub struct DisServeArgs {
    /// Receive DIS Entity State PDUs (versions 6 and 7) on this UDP
    /// address (DIS's conventional port is 3000); needs --dis-origin.
    #[arg(long, value_name = "ADDR", requires = "dis_origin")]
    pub dis_listen: Option<SocketAddr>,
    /// Only this exercise's PDUs (default: every exercise).
    #[arg(long, value_name = "N", requires = "dis_listen")]
    pub dis_exercise: Option<u8>,
    /// The site's origin, LAT,LON,ALT_M (degrees, degrees, metres above the
    /// WGS-84 ellipsoid): entities are placed east (x) and north (y) of it.
    #[arg(long, value_name = "LAT,LON,ALT_M", requires = "dis_listen", allow_hyphen_values = true)]
    pub dis_origin: Option<String>,
    /// Which entity types act as which class:
    /// KIND:DOMAIN:COUNTRY:CATEGORY[:SUB[:SPECIFIC[:EXTRA]]]=CLASS[:VARIANT],
    /// `*` for any value, missing fields match anything; the first matching
    /// rule wins, other types are ignored (and counted). Repeat it.
    #[arg(long, value_name = "RULE", requires = "dis_listen")]
    pub dis_map: Vec<String>,
    /// Seconds without a PDU after which an entity is dropped.
    #[arg(long, default_value_t = DEFAULT_TIMEOUT.as_secs_f64())]
    pub dis_timeout_s: f64,
    /// Most entities held at once; PDUs of new ones past it are dropped.
    #[arg(long, default_value_t = DEFAULT_MAX_ENTITIES)]
    pub dis_max_entities: usize,
}

/// `LAT,LON,ALT_M`, checked.
fn lla(flag: &str, text: &str) -> anyhow::Result<Geodetic> {
    let parts: Vec<f64> = text
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("{flag} {text:?}: give LAT,LON,ALT_M as numbers"))?;
    let [lat, lon, alt] = parts[..] else {
        bail!("{flag} {text:?}: give LAT,LON,ALT_M (three numbers)");
    };
    Geodetic::try_new(lat, lon, alt).with_context(|| {
        format!("{flag} {text:?}: latitude within ±90°, longitude ±180°, altitude ±100 km")
    })
}

impl DisServeArgs {
    /// The gateway's configuration; `None` without --dis-listen.
    pub fn config(&self) -> anyhow::Result<Option<GatewayConfig>> {
        let Some(listen) = self.dis_listen else { return Ok(None) };
        let origin = lla("--dis-origin", self.dis_origin.as_deref().unwrap_or_default())?;
        let rules = self
            .dis_map
            .iter()
            .map(|r| r.parse::<Rule>().with_context(|| "--dis-map".to_string()))
            .collect::<anyhow::Result<Vec<_>>>()?;
        if rules.is_empty() {
            tracing::warn!("no --dis-map rule: every entity is ignored (and counted as unmapped)");
        }
        if self.dis_max_entities == 0 {
            bail!("--dis-max-entities must be at least 1");
        }
        Ok(Some(GatewayConfig {
            listen,
            exercise: self.dis_exercise,
            table: motioncost::dis::TableConfig {
                frame: LocalFrame::new(origin),
                rules: Rules(rules),
                timeout: super::serve_options::seconds("--dis-timeout-s", self.dis_timeout_s)?,
                max_entities: self.dis_max_entities,
            },
        }))
    }
}

#[derive(Debug, Subcommand)]
pub enum DisCommand {
    /// Send an entity's Entity State PDUs, written with dis-rs (the crate
    /// the gateway reads with).
    Send(SendArgs),
}

#[derive(Debug, Args)]
pub struct SendArgs {
    /// Where to send: a gateway's --dis-listen address.
    #[arg(long, default_value = "127.0.0.1:3000")]
    pub to: SocketAddr,
    /// The entity id, site:application:entity.
    #[arg(long)]
    pub entity: String,
    /// Its entity type, KIND:DOMAIN:COUNTRY:CATEGORY[:…] (the rest 0).
    #[arg(long, value_name = "TYPE", default_value = "3:1:225:1")]
    pub r#type: String,
    /// Where it is, LAT,LON,ALT_M.
    #[arg(long, value_name = "LAT,LON,ALT_M", allow_hyphen_values = true)]
    pub lla: String,
    /// Its heading, degrees counter-clockwise from east (0 east, 90
    /// north), the heading of every pose in motioncost.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub heading_deg: f64,
    /// Its speed along the heading, m/s.
    #[arg(long, default_value_t = 0.0)]
    pub speed_mps: f64,
    /// Its turn rate, degrees a second counter-clockwise.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub turn_deg_s: f64,
    #[arg(long, default_value_t = 0)]
    pub exercise: u8,
    /// DIS version: 6 or 7.
    #[arg(long, default_value_t = 7, value_parser = clap::value_parser!(u8).range(6..=7))]
    pub version: u8,
    /// PDUs to send; each places the entity where dead reckoning from the
    /// first says it is by then.
    #[arg(long, default_value_t = 1)]
    pub count: u32,
    /// Seconds between PDUs.
    #[arg(long, default_value_t = 1.0)]
    pub interval_s: f64,
    /// Mark it deactivated (the gateway drops it at once).
    #[arg(long)]
    pub deactivate: bool,
}

pub fn run(command: &DisCommand) -> anyhow::Result<()> {
    match command {
        DisCommand::Send(args) => send(args),
    }
}

fn send(args: &SendArgs) -> anyhow::Result<()> {
    let id: EntityId = args.entity.parse()?;
    let entity_type: EntityType =
        args.r#type.parse().with_context(|| format!("--type {:?}", args.r#type))?;
    let start = lla("--lla", &args.lla)?;
    if !(args.speed_mps.is_finite() && args.heading_deg.is_finite() && args.turn_deg_s.is_finite())
    {
        bail!("--speed-mps, --heading-deg and --turn-deg-s must be finite");
    }
    let interval = super::serve_options::seconds("--interval-s", args.interval_s)?;
    let socket = std::net::UdpSocket::bind(if args.to.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" })
        .context("binding a UDP socket")?;
    let frame = LocalFrame::new(start);
    let heading = args.heading_deg.to_radians();
    let turn = args.turn_deg_s.to_radians();
    for i in 0..args.count {
        let t = f64::from(i) * interval.as_secs_f64();
        // Where it is after t seconds at a steady speed and turn rate.
        let (x, y, h) = if turn.abs() < 1e-12 {
            let (s, c) = heading.sin_cos();
            (args.speed_mps * t * c, args.speed_mps * t * s, heading)
        } else {
            let r = args.speed_mps / turn;
            let h = heading + turn * t;
            (r * (h.sin() - heading.sin()), -r * (h.cos() - heading.cos()), h)
        };
        let at = geodetic_at(&frame, x, y);
        let pdu = encode(&Outgoing {
            id,
            entity_type,
            exercise: args.exercise,
            version: args.version,
            at,
            heading_rad: h,
            speed_mps: args.speed_mps,
            turn_rate_rad_s: turn,
            algorithm: if turn == 0.0 { Algorithm::Fpw } else { Algorithm::Rvw },
            deactivated: args.deactivate,
            marking: String::new(),
        })?;
        socket.send_to(&pdu, args.to).with_context(|| format!("sending to {}", args.to))?;
        outln!(
            "sent {id} ({entity_type}) at {:.7},{:.7},{:.2} heading {:.1}° {:.2} m/s to {}",
            at.lat_deg,
            at.lon_deg,
            at.alt_m,
            h.to_degrees(),
            args.speed_mps,
            args.to
        )?;
        if i + 1 < args.count {
            std::thread::sleep(interval);
        }
    }
    Ok(())
}

/// The point `x` metres east and `y` north of `frame`'s origin, on the
/// ground (a few Newton steps on the tangent plane; exact to well under a
/// millimetre within kilometres).
fn geodetic_at(frame: &LocalFrame, x: f64, y: f64) -> Geodetic {
    let origin = frame.origin();
    let mut at = origin;
    for _ in 0..4 {
        let p = frame.point(at.to_ecef());
        let (dx, dy) = (x - p.x, y - p.y);
        let m_per_deg_lat = 111_132.0;
        let m_per_deg_lon = 111_320.0 * at.lat_deg.to_radians().cos().max(1e-6);
        at.lat_deg += dy / m_per_deg_lat;
        at.lon_deg += dx / m_per_deg_lon;
    }
    at
}

/// The gateway bound for `serve`, and a line saying where.
pub async fn bind(config: GatewayConfig) -> anyhow::Result<motioncost::dis::Gateway> {
    let addr = config.listen;
    let gateway = motioncost::dis::Gateway::bind(config)
        .await
        .with_context(|| format!("listening for DIS on {addr}"))?;
    eprintln!("motioncost DIS gateway on udp {}", gateway.local_addr());
    Ok(gateway)
}
