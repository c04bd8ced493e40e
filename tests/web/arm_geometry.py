"""The arm's forward kinematics straight from assets/braccio.urdf, independent of the page's
own (web/js/urdf.js and three.js), and the camera projection the page reports: so that a test
can say where on the screenshot a link must be drawn."""

import colorsys
import math
import xml.etree.ElementTree as ET

BRACCIO_NS = "{https://braccio-twin.invalid/urdf/v1}"


def _mul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(4)) for j in range(4)] for i in range(4)]


def _origin(xyz, rpy):
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    # URDF: R = Rz(yaw) Ry(pitch) Rx(roll)
    rot = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    return [rot[0] + [xyz[0]], rot[1] + [xyz[1]], rot[2] + [xyz[2]], [0, 0, 0, 1]]


def _axis_angle(axis, angle):
    x, y, z = axis
    c, s, t = math.cos(angle), math.sin(angle), 1 - math.cos(angle)
    return [
        [t * x * x + c, t * x * y - s * z, t * x * z + s * y, 0],
        [t * x * y + s * z, t * y * y + c, t * y * z - s * x, 0],
        [t * x * z - s * y, t * y * z + s * x, t * z * z + c, 0],
        [0, 0, 0, 1],
    ]


def _numbers(text, default):
    return [float(v) for v in text.split()] if text else default


class Arm:
    def __init__(self, urdf_path):
        robot = ET.parse(urdf_path).getroot()
        self.joints = {}
        self.parent_joint = {}
        self.shapes = {}
        for link in robot.findall("link"):
            shapes = []
            for c in link.findall("collision"):
                o = c.find("origin")
                shapes.append(_numbers(o.get("xyz") if o is not None else None, [0, 0, 0]))
            self.shapes[link.get("name")] = shapes
        for j in robot.findall("joint"):
            o = j.find("origin")
            axis = j.find("axis")
            servo = j.find(BRACCIO_NS + "servo")
            mimic = j.find("mimic")
            joint = {
                "name": j.get("name"),
                "type": j.get("type"),
                "parent": j.find("parent").get("link"),
                "child": j.find("child").get("link"),
                "origin": _origin(
                    _numbers(o.get("xyz") if o is not None else None, [0, 0, 0]),
                    _numbers(o.get("rpy") if o is not None else None, [0, 0, 0]),
                ),
                "axis": _numbers(axis.get("xyz") if axis is not None else None, [1, 0, 0]),
                "servo": servo.attrib if servo is not None else None,
                "mimic": mimic.attrib if mimic is not None else None,
            }
            self.joints[joint["name"]] = joint
            self.parent_joint[joint["child"]] = joint
        self.servo_joints = sorted(
            (j for j in self.joints.values() if j["servo"]), key=lambda j: int(j["servo"]["channel"][1:])
        )

    def joint_positions(self, servo_deg):
        q = {}
        for joint, deg in zip(self.servo_joints, servo_deg):
            s = joint["servo"]
            unit = float(s["metres_per_degree"]) if joint["type"] == "prismatic" else math.pi / 180
            q[joint["name"]] = float(s["sign"]) * (deg - float(s["zero_deg"])) * unit
        for joint in self.joints.values():
            m = joint["mimic"]
            if m and m["joint"] in q:
                q[joint["name"]] = float(m.get("multiplier", 1)) * q[m["joint"]] + float(m.get("offset", 0))
        return q

    def link_frame(self, link, servo_deg):
        """X_WL: the link's frame in the world, a 4x4 row-major matrix."""
        q = self.joint_positions(servo_deg)
        chain = []
        while link in self.parent_joint:
            joint = self.parent_joint[link]
            chain.append(joint)
            link = joint["parent"]
        X = [[1 if i == j else 0 for j in range(4)] for i in range(4)]
        for joint in reversed(chain):
            X = _mul(X, joint["origin"])
            value = q.get(joint["name"], 0.0)
            if joint["type"] == "prismatic":
                ax = joint["axis"]
                X = _mul(X, [[1, 0, 0, ax[0] * value], [0, 1, 0, ax[1] * value], [0, 0, 1, ax[2] * value], [0, 0, 0, 1]])
            elif joint["type"] in ("revolute", "continuous"):
                X = _mul(X, _axis_angle(joint["axis"], value))
        return X

    def point(self, link, servo_deg, offset=(0, 0, 0)):
        """A point given in the link's frame (metres), in the world."""
        X = self.link_frame(link, servo_deg)
        return tuple(sum(X[i][k] * (list(offset) + [1])[k] for k in range(4)) for i in range(3))

    def shape_centres(self, link, servo_deg):
        return [self.point(link, servo_deg, c) for c in self.shapes[link]]


def project(projection, point):
    """World metres -> page pixels (CSS pixels, the screenshot's at scale 1), by the page's
    reported view-projection matrix (column-major) and canvas rectangle; None behind the camera."""
    m = projection["view_projection"]
    x, y, z = point
    cx = m[0] * x + m[4] * y + m[8] * z + m[12]
    cy = m[1] * x + m[5] * y + m[9] * z + m[13]
    cw = m[3] * x + m[7] * y + m[11] * z + m[15]
    if cw <= 0:
        return None
    return (
        projection["left"] + (cx / cw + 1) / 2 * projection["width"],
        projection["top"] + (1 - cy / cw) / 2 * projection["height"],
    )


def hue_of(rgb):
    r, g, b = (c / 255 for c in rgb[:3])
    h, s, v = colorsys.rgb_to_hsv(r, g, b)
    return h * 360, s, v


def colour_near(rgb, target_hex, hue_tolerance=14):
    """Whether a lit pixel is of the target colour: its hue within the tolerance, saturated and
    bright enough (shading changes brightness, not hue)."""
    target = ((target_hex >> 16) & 255, (target_hex >> 8) & 255, target_hex & 255)
    th, ts, _ = hue_of(target)
    h, s, v = hue_of(rgb)
    dh = min(abs(h - th), 360 - abs(h - th))
    return dh <= hue_tolerance and s >= 0.6 * ts and v >= 0.25


def any_pixel(image, xy, predicate, radius=2):
    x0, y0 = int(round(xy[0])), int(round(xy[1]))
    for dx in range(-radius, radius + 1):
        for dy in range(-radius, radius + 1):
            x, y = x0 + dx, y0 + dy
            if 0 <= x < image.width and 0 <= y < image.height and predicate(image.getpixel((x, y))):
                return True
    return False
