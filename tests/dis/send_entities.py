"""Entity State PDUs from a DIS implementation we did not write (PyPI's
opendis), over loopback UDP, for tests/it/dis.rs.

Moves a walking soldier and a running one in several updates, adds a DIS 6
entity, one of another exercise and one whose type no rule maps, and prints
(as JSON, last line) what an independent geodesy says each last update
means: pyproj's topocentric (east-north-up) conversion of its position
around the site origin, and its heading counter-clockwise from east.
"""

import argparse
import io
import json
import math
import socket
import time

from opendis.DataOutputStream import DataOutputStream
from opendis.RangeCoordinates import GPS
from opendis import dis7
import pyproj

p = argparse.ArgumentParser()
p.add_argument("--to", required=True)
p.add_argument("--origin", required=True, help="LAT,LON,ALT_M")
p.add_argument("--exercise", type=int, default=3)
args = p.parse_args()
host, port = args.to.rsplit(":", 1)
lat0, lon0, alt0 = (float(v) for v in args.origin.split(","))

gps = GPS()
# ECEF -> ENU around the origin, by PROJ (shares nothing with motioncost).
enu = pyproj.Transformer.from_pipeline(
    f"+proj=topocentric +ellps=WGS84 +lat_0={lat0} +lon_0={lon0} +h_0={alt0}"
)
lla_to_ecef = pyproj.Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True)

sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)


def espdu(entity, kind_domain_country_category, lat, lon, alt, compass_deg, speed, version=7, exercise=None):
    """An ESPDU of a level entity facing compass_deg (clockwise from
    north), moving forward at speed m/s, dead reckoned FPW."""
    pdu = dis7.EntityStatePdu()
    pdu.protocolVersion = version
    pdu.exerciseID = args.exercise if exercise is None else exercise
    pdu.pduType = 1
    pdu.protocolFamily = 1
    pdu.pduStatus = 0
    pdu.entityAppearance = 0
    pdu.capabilities = 0
    pdu.length = 144
    pdu.entityID = dis7.EntityID(1, 3101, entity)
    k, d, c, cat = kind_domain_country_category
    pdu.entityType = dis7.EntityType(k, d, c, cat, 0, 0, 0)
    x, y, z, psi, theta, phi = gps.llarpy2ecef(
        math.radians(lat), math.radians(lon), alt, 0.0, 0.0, math.radians(compass_deg)
    )
    # The position by PROJ too: the two must agree for the test to mean much.
    px, py, pz = lla_to_ecef.transform(lon, lat, alt)
    assert abs(px - x) + abs(py - y) + abs(pz - z) < 1e-3, (x, y, z, px, py, pz)
    pdu.entityLocation = dis7.Vector3Double(x, y, z)
    pdu.entityOrientation = dis7.EulerAngles(psi, theta, phi)
    # Forward at `speed`: north and east components at the entity, in ECEF.
    la, lo, h = math.radians(lat), math.radians(lon), math.radians(compass_deg)
    north = (-math.sin(la) * math.cos(lo), -math.sin(la) * math.sin(lo), math.cos(la))
    east = (-math.sin(lo), math.cos(lo), 0.0)
    v = [speed * (math.cos(h) * n + math.sin(h) * e) for n, e in zip(north, east)]
    pdu.entityLinearVelocity = dis7.Vector3Float(*v)
    pdu.deadReckoningParameters.deadReckoningAlgorithm = 2  # FPW
    buf = io.BytesIO()
    pdu.serialize(DataOutputStream(buf))
    data = buf.getvalue()
    assert len(data) == 144, len(data)
    sock.sendto(data, (host, int(port)))
    e, n, u = enu.transform(x, y, z)
    return {
        "x_m": e,
        "y_m": n,
        "z_m": u,
        "heading_rad": math.atan2(math.cos(h), math.sin(h)),  # pi/2 - compass
        "speed_mps": speed,
        "v_enu": [speed * math.sin(h), speed * math.cos(h)],
    }


US_LIFEFORM = (3, 1, 225, 1)
deg_per_m_lat = 1 / 111_000.0
deg_per_m_lon = 1 / (111_000.0 * math.cos(math.radians(lat0)))
expected = {}
# A soldier walking north-east at 1.3 m/s and a runner heading west at 3.6
# m/s, each in four updates 0.1 s apart (a sender's position at each).
for step in range(4):
    t = 0.1 * step
    de, dn = 1.3 * t * math.sin(math.radians(45)), 1.3 * t * math.cos(math.radians(45))
    expected["1:3101:42"] = espdu(
        42, US_LIFEFORM, lat0 + (3.0 + dn) * deg_per_m_lat, lon0 + (2.0 + de) * deg_per_m_lon,
        alt0 + 1.0, 45.0, 1.3)
    expected["1:3101:43"] = espdu(
        43, US_LIFEFORM, lat0 + 5.0 * deg_per_m_lat, lon0 + (9.0 - 3.6 * t) * deg_per_m_lon,
        alt0, 270.0, 3.6)
    time.sleep(0.1)
# DIS 6, 300 m away; another exercise; a tank (no rule maps it).
expected["1:3101:44"] = espdu(44, US_LIFEFORM, lat0 + 300 * deg_per_m_lat, lon0 - 200 * deg_per_m_lon,
                              alt0 + 30.0, 10.0, 0.0, version=6)
espdu(45, US_LIFEFORM, lat0, lon0, alt0, 0.0, 0.0, exercise=args.exercise + 1)
espdu(46, (1, 1, 225, 1), lat0, lon0, alt0, 0.0, 0.0)
print(json.dumps(expected))
