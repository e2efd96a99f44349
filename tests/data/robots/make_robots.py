#!/usr/bin/env python3
"""Writes the robot zoo of tests/data/robots/ (docs/new-robot.md). Standard library only.

  coman_zoo/  the project COMAN URDF transformed the way published URDFs differ from it:
              a root link `base_link` with the pelvis `Waist` fixed to it (offset 5 cm), the pelvis
              frame turned by pi about z (x backward), feet and shanks collide through STL meshes
              (package:// names), <transmission> blocks for every joint, zero inertia on the hip
              motor links, larger joint damping (1.0 N m s/rad), no sole links (the soles are
              offsets from the feet in robot.yaml).
  strider/    a biped written for the tests, unlike COMAN: 5-joint legs (hip roll, hip pitch,
              knee, ankle pitch, ankle roll), other masses and lengths, a torso on a waist yaw
              joint carrying the IMU (mounted turned), arms whose elbows follow the shoulders
              (<mimic> 0.5, offset 0.3 rad: a linkage) and a parallel gripper on the right hand
              (a prismatic finger and its <mimic> -1 mirror), joints in another document order.

  coman_big/  the project COMAN scaled to 1.6 m and 90 kg (lengths x 1.693, masses x 2.81,
              inertias x m L^2, torque limits and joint damping x m L), hips yaw-roll-pitch.

  quirks/     a small humanoid written the way public humanoid URDFs are (for the loaders'
              robustness tests): a massless root `base_link` with the pelvis fixed to it,
              <transmission> and <gazebo> blocks (one with an SDF <joint> inside), comments
              containing <joint and <link tags, visual meshes that are not shipped, a continuous
              lidar joint and prismatic thumbs outside the legs, zero inertia on fixed dummy links
              (IMU, camera), foot meshes in millimetres (scale 0.001) behind package:// names,
              shin meshes that are missing, three-phalanx fingers whose outer phalanges mimic the
              first (46 joints, 12 of them mimic joints).

  frames/     a 12-joint biped (no arms, no mimic joints) for the loaders' frame handling: every
              leg joint origin has rpy="3.14159 0 1.5708", compensated (axes, inertials,
              collisions, visuals and child joints re-expressed), so it is the same robot as with
              rpy 0; feet of three collision boxes (an ankle cover, heel, toe) and two visuals;
              full inertia tensors in turned inertial frames on thighs and feet.

Run from the repository root: python3 tests/data/robots/make_robots.py
"""
import math
import os
import re
import struct
import xml.etree.ElementTree as ET

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", "..", ".."))


# ---- small rotation helpers (URDF rpy: R = Rz(y) Ry(p) Rx(r)) ----
def rpy_to_matrix(r, p, y):
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr]]


def matrix_to_rpy(m):
    p = math.asin(max(-1.0, min(1.0, -m[2][0])))
    if abs(math.cos(p)) > 1e-9:
        r = math.atan2(m[2][1], m[2][2])
        y = math.atan2(m[1][0], m[0][0])
    else:
        r = 0.0
        y = math.atan2(-m[0][1], m[1][1])
    return r, p, y


def matmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def matvec(a, v):
    return [sum(a[i][k] * v[k] for k in range(3)) for i in range(3)]


def transpose(a):
    return [[a[j][i] for j in range(3)] for i in range(3)]


def fmt(x):
    s = "%.10g" % x
    return "0" if s in ("-0", "0") else s


def vec_str(v):
    return " ".join(fmt(x) for x in v)


def parse_vec(s, default=(0.0, 0.0, 0.0)):
    return [float(x) for x in s.split()] if s else list(default)


# ---- STL ----
def write_stl(path, triangles):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "wb") as f:
        f.write(b"comand test mesh".ljust(80, b" "))
        f.write(struct.pack("<I", len(triangles)))
        for tri in triangles:
            f.write(struct.pack("<3f", 0.0, 0.0, 0.0))
            for v in tri:
                f.write(struct.pack("<3f", *v))
            f.write(struct.pack("<H", 0))


def box_triangles(sx, sy, sz, cx=0.0, cy=0.0, cz=0.0):
    hx, hy, hz = sx / 2, sy / 2, sz / 2
    c = [(cx + x * hx, cy + y * hy, cz + z * hz) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = []
    for a, b, cc, d in faces:
        tris.append((c[a], c[b], c[cc]))
        tris.append((c[a], c[cc], c[d]))
    return tris


def prism_triangles(radius, length, sides=12):
    """Closed n-gon prism along z (a cylinder's convex hull), centred at the origin."""
    ring = [(radius * math.cos(2 * math.pi * k / sides), radius * math.sin(2 * math.pi * k / sides)) for k in range(sides)]
    top, bot = length / 2, -length / 2
    tris = []
    for k in range(sides):
        (x0, y0), (x1, y1) = ring[k], ring[(k + 1) % sides]
        tris.append(((x0, y0, bot), (x1, y1, bot), (x1, y1, top)))
        tris.append(((x0, y0, bot), (x1, y1, top), (x0, y0, top)))
        tris.append(((0, 0, top), (x0, y0, top), (x1, y1, top)))
        tris.append(((0, 0, bot), (x1, y1, bot), (x0, y0, bot)))
    return tris


# ---- coman_zoo ----
def set_origin(elem, xyz, rpy):
    o = elem.find("origin")
    if o is None:
        o = ET.SubElement(elem, "origin")
    o.set("xyz", vec_str(xyz))
    o.set("rpy", vec_str(rpy))


def origin_of(elem):
    o = elem.find("origin")
    if o is None:
        return [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    return parse_vec(o.get("xyz")), parse_vec(o.get("rpy"))


def make_coman_zoo():
    out = os.path.join(HERE, "coman_zoo")
    tree = ET.parse(os.path.join(ROOT, "config/robots/coman/coman.urdf"))
    robot = tree.getroot()
    links = {l.get("name"): l for l in robot.findall("link")}
    joints = robot.findall("joint")

    # Pelvis frame turned by pi about z: everything expressed in Waist axes is rotated.
    turn = rpy_to_matrix(0.0, 0.0, math.pi)
    turn_t = transpose(turn)  # new-Waist coordinates of an old-Waist vector: turn^T v
    waist = links["Waist"]
    for tag in ("inertial", "collision"):
        for e in waist.findall(tag):
            xyz, rpy = origin_of(e)
            set_origin(e, matvec(turn_t, xyz), matrix_to_rpy(matmul(turn_t, rpy_to_matrix(*rpy))))
    for j in joints:
        if j.find("parent").get("link") == "Waist":
            xyz, rpy = origin_of(j)
            set_origin(j, matvec(turn_t, xyz), matrix_to_rpy(matmul(turn_t, rpy_to_matrix(*rpy))))
            # the joint's axis is given in the joint frame, whose rotation absorbed the turn

    # Root base_link with Waist fixed 5 cm above it (published COMAN: a root link without mass).
    base = ET.Element("link", name="base_link")
    fix = ET.Element("joint", name="base_joint", type="fixed")
    ET.SubElement(fix, "parent", link="base_link")
    ET.SubElement(fix, "child", link="Waist")
    ET.SubElement(fix, "origin", xyz="0 0 -0.05", rpy="0 0 %s" % fmt(math.pi))
    robot.insert(0, fix)
    robot.insert(0, base)

    # Feet and shanks collide through STL meshes.
    write_stl(os.path.join(out, "meshes/foot.stl"), box_triangles(0.2, 0.1, 0.04))
    write_stl(os.path.join(out, "meshes/shank.stl"), prism_triangles(0.035, 0.12))
    for name, mesh in (("LFoot", "foot"), ("RFoot", "foot"), ("LLowLeg", "shank"), ("RLowLeg", "shank")):
        geom = links[name].find("collision/geometry")
        for c in list(geom):
            geom.remove(c)
        ET.SubElement(geom, "mesh", filename="package://coman_zoo/meshes/%s.stl" % mesh, scale="1 1 1")

    # Zero inertia on the hip motor links (a movable body of its own).
    for name in ("LHipMot", "RHipMot"):
        inertia = links[name].find("inertial/inertia")
        for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
            inertia.set(k, "0")

    # Larger joint damping on the legs.
    for j in joints:
        d = j.find("dynamics")
        if d is not None and re.match(r"^[LR](Hip|Knee|Ank)", j.get("name")):
            d.set("damping", "1.0")

    # No sole links: the soles become robot.yaml offsets from the feet.
    for side in ("l", "r"):
        for name in ("%s_sole" % side, "%s_toe" % side):
            robot.remove(links[name])
        for j in list(robot.findall("joint")):
            if j.find("child").get("link") in ("%s_sole" % side, "%s_toe" % side):
                robot.remove(j)

    # <transmission> blocks (ros_control style) naming every movable joint.
    for j in robot.findall("joint"):
        if j.get("type") == "fixed":
            continue
        t = ET.SubElement(robot, "transmission", name=j.get("name") + "_tran")
        ET.SubElement(t, "type").text = "transmission_interface/SimpleTransmission"
        tj = ET.SubElement(t, "joint", name=j.get("name"))
        ET.SubElement(tj, "hardwareInterface").text = "hardware_interface/EffortJointInterface"
        act = ET.SubElement(t, "actuator", name=j.get("name") + "_motor")
        ET.SubElement(act, "mechanicalReduction").text = "100"

    robot.set("name", "coman_zoo")
    ET.indent(tree, "  ")
    with open(os.path.join(out, "coman_zoo.urdf"), "w") as f:
        f.write('<?xml version="1.0"?>\n<!-- Generated by tests/data/robots/make_robots.py from config/robots/coman/coman.urdf; do not edit. -->\n')
        f.write(ET.tostring(robot, encoding="unicode"))
        f.write("\n")


# ---- strider ----
def inertial(parent, mass, com, ixx, iyy, izz):
    i = ET.SubElement(parent, "inertial")
    ET.SubElement(i, "origin", xyz=vec_str(com), rpy="0 0 0")
    ET.SubElement(i, "mass", value=fmt(mass))
    ET.SubElement(i, "inertia", ixx=fmt(ixx), ixy="0", ixz="0", iyy=fmt(iyy), iyz="0", izz=fmt(izz))


def box_inertial(parent, mass, com, sx, sy, sz):
    inertial(parent, mass, com, mass * (sy * sy + sz * sz) / 12, mass * (sx * sx + sz * sz) / 12, mass * (sx * sx + sy * sy) / 12)


def collision(parent, xyz, shape, **attrs):
    c = ET.SubElement(parent, "collision")
    ET.SubElement(c, "origin", xyz=vec_str(xyz), rpy="0 0 0")
    g = ET.SubElement(c, "geometry")
    ET.SubElement(g, shape, **attrs)


def joint(robot, name, parent, child, xyz, axis, lower, upper, effort, damping=0.05, friction=0.02,
          kind="revolute", mimic=None):
    j = ET.SubElement(robot, "joint", name=name, type=kind)
    ET.SubElement(j, "parent", link=parent)
    ET.SubElement(j, "child", link=child)
    ET.SubElement(j, "origin", xyz=vec_str(xyz), rpy="0 0 0")
    ET.SubElement(j, "axis", xyz=vec_str(axis))
    ET.SubElement(j, "limit", lower=fmt(lower), upper=fmt(upper), effort=fmt(effort), velocity="8")
    ET.SubElement(j, "dynamics", damping=fmt(damping), friction=fmt(friction))
    if mimic is not None:  # (leader, multiplier, offset)
        ET.SubElement(j, "mimic", joint=mimic[0], multiplier=fmt(mimic[1]), offset=fmt(mimic[2]))


def fixed(robot, name, parent, child, xyz, rpy=(0, 0, 0)):
    j = ET.SubElement(robot, "joint", name=name, type="fixed")
    ET.SubElement(j, "parent", link=parent)
    ET.SubElement(j, "child", link=child)
    ET.SubElement(j, "origin", xyz=vec_str(xyz), rpy=vec_str(rpy))


def make_strider():
    out = os.path.join(HERE, "strider")
    os.makedirs(out, exist_ok=True)
    robot = ET.Element("robot", name="strider")
    hip_y, thigh, shank, ankle_h = 0.085, 0.25, 0.24, 0.07
    # Upper body first in the document (COMAN lists the waist first too, but the legs come in
    # another order: right before left, and hip roll before pitch).
    pelvis = ET.SubElement(robot, "link", name="pelvis")
    box_inertial(pelvis, 4.0, (0.0, 0.0, 0.03), 0.14, 0.22, 0.1)
    collision(pelvis, (0, 0, 0.03), "box", size="0.14 0.22 0.1")
    torso = ET.SubElement(robot, "link", name="chest")
    box_inertial(torso, 9.0, (-0.01, 0.0, 0.17), 0.16, 0.26, 0.3)
    collision(torso, (0, 0, 0.17), "box", size="0.16 0.26 0.3")
    joint(robot, "torso_yaw", "pelvis", "chest", (0, 0, 0.09), (0, 0, 1), -0.8, 0.8, 60)
    imu = ET.SubElement(robot, "link", name="imu")
    # The IMU on the torso, behind the waist yaw joint, mounted turned (its frame is not the
    # pelvis's): the estimator must place it through the measured joint angles.
    fixed(robot, "imu_fixed", "chest", "imu", (0.03, 0.01, 0.12), (0.0, math.pi / 2, math.pi / 2))
    for side, sy in (("right", -1.0), ("left", 1.0)):
        s = side[0]
        arm = ET.SubElement(robot, "link", name="%s_arm" % s)
        inertial(arm, 1.0, (0, 0, -0.1), 0.004, 0.004, 0.001)
        collision(arm, (0, 0, -0.1), "cylinder", radius="0.035", length="0.16")
        joint(robot, "%s_shoulder" % s, "chest", "%s_arm" % s, (0, sy * 0.17, 0.27), (0, 1, 0), -1.5, 1.5, 30)
        # The elbow is driven by a linkage from the shoulder (URDF <mimic>): it has no motor
        # of its own and bends 0.5 rad per shoulder radian, 0.3 rad at shoulder 0.
        forearm = ET.SubElement(robot, "link", name="%s_forearm" % s)
        inertial(forearm, 0.6, (0, 0, -0.09), 0.002, 0.002, 0.0005)
        collision(forearm, (0, 0, -0.1), "cylinder", radius="0.03", length="0.12")
        joint(robot, "%s_elbow" % s, "%s_arm" % s, "%s_forearm" % s, (0, 0, -0.2), (0, 1, 0), -0.6, 1.2, 20,
              mimic=("%s_shoulder" % s, 0.5, 0.3))
    # A parallel gripper on the right forearm: one actuated finger, the other mirrors it (<mimic>
    # multiplier -1, a prismatic pair).
    for finger, sy in (("r_finger_a", 1.0), ("r_finger_b", -1.0)):
        link = ET.SubElement(robot, "link", name=finger)
        inertial(link, 0.05, (0, 0, -0.02), 1e-5, 1e-5, 1e-5)
        joint(robot, "r_grip" if finger == "r_finger_a" else "r_grip_mirror", "r_forearm", finger,
              (0, sy * 0.02, -0.17), (0, 1, 0), -0.015, 0.015, 20, kind="prismatic",
              mimic=None if finger == "r_finger_a" else ("r_grip", -1.0, 0.0))
    for side, sy in (("right", -1.0), ("left", 1.0)):
        s = side[0]
        names = ["%s_hip_roll" % s, "%s_hip_pitch" % s, "%s_knee" % s, "%s_ankle_pitch" % s, "%s_ankle_roll" % s]
        l_hip = ET.SubElement(robot, "link", name="%s_hip" % s)
        inertial(l_hip, 1.2, (0, 0, 0), 0.0015, 0.0015, 0.0015)
        joint(robot, names[0], "pelvis", "%s_hip" % s, (0, sy * hip_y, 0), (1, 0, 0), -0.5, 0.5, 90)
        l_thigh = ET.SubElement(robot, "link", name="%s_thigh" % s)
        inertial(l_thigh, 3.5, (0, 0, -0.11), 0.02, 0.02, 0.004)
        collision(l_thigh, (0, 0, -0.12), "cylinder", radius="0.045", length="0.16")
        joint(robot, names[1], "%s_hip" % s, "%s_thigh" % s, (0, 0, 0), (0, 1, 0), -1.6, 0.6, 100)
        l_shank = ET.SubElement(robot, "link", name="%s_shank" % s)
        inertial(l_shank, 2.2, (0, 0, -0.1), 0.011, 0.011, 0.0022)
        collision(l_shank, (0, 0, -0.12), "cylinder", radius="0.04", length="0.14")
        joint(robot, names[2], "%s_thigh" % s, "%s_shank" % s, (0, 0, -thigh), (0, 1, 0), 0.0, 2.2, 110)
        l_ank = ET.SubElement(robot, "link", name="%s_ankle" % s)
        inertial(l_ank, 0.5, (0, 0, 0), 4e-4, 4e-4, 4e-4)
        joint(robot, names[3], "%s_shank" % s, "%s_ankle" % s, (0, 0, -shank), (0, 1, 0), -1.0, 1.0, 80)
        l_foot = ET.SubElement(robot, "link", name="%s_foot" % s)
        box_inertial(l_foot, 1.0, (0.03, 0, -0.045), 0.22, 0.11, 0.04)
        # The foot box reaches 1 cm below the sole frame (its rubber pad): the start height must
        # come from the box, not from the sole rectangle.
        collision(l_foot, (0.03, 0, -ankle_h + 0.01), "box", size="0.22 0.11 0.04")
        joint(robot, names[4], "%s_ankle" % s, "%s_foot" % s, (0, 0, 0), (1, 0, 0), -0.5, 0.5, 80)
        sole = ET.SubElement(robot, "link", name="%s_sole" % s)
        fixed(robot, "%s_sole_fixed" % s, "%s_foot" % s, "%s_sole" % s, (0, 0, -ankle_h))
    tree = ET.ElementTree(robot)
    ET.indent(tree, "  ")
    with open(os.path.join(out, "strider.urdf"), "w") as f:
        f.write('<?xml version="1.0"?>\n<!-- Generated by tests/data/robots/make_robots.py; do not edit. A test biped, not a real robot. -->\n')
        f.write(ET.tostring(robot, encoding="unicode"))
        f.write("\n")


# ---- coman_big ----
def scale_vec_attr(elem, attr, k):
    if elem is not None and elem.get(attr) is not None:
        elem.set(attr, vec_str([k * x for x in parse_vec(elem.get(attr))]))


def make_coman_big():
    """COMAN scaled to 1.6 m / 90 kg with yaw-roll-pitch hips (the hip yaw joint first)."""
    out = os.path.join(HERE, "coman_big")
    os.makedirs(out, exist_ok=True)
    tree = ET.parse(os.path.join(ROOT, "config/robots/coman/coman.urdf"))
    robot = tree.getroot()
    masses = [float(l.find("inertial/mass").get("value")) for l in robot.findall("link") if l.find("inertial") is not None]
    sl = BIG_HEIGHT_M / COMAN_HEIGHT_M
    sm = BIG_MASS_KG / sum(masses)
    for link in robot.findall("link"):
        for o in link.iter("origin"):
            scale_vec_attr(o, "xyz", sl)
        inertial = link.find("inertial")
        if inertial is not None:
            m = inertial.find("mass")
            m.set("value", fmt(sm * float(m.get("value"))))
            inertia = inertial.find("inertia")
            for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
                inertia.set(k, fmt(sm * sl * sl * float(inertia.get(k))))
        for g in link.iter("geometry"):
            for shape in g:
                if shape.tag == "box":
                    scale_vec_attr(shape, "size", sl)
                elif shape.tag in ("cylinder", "sphere"):
                    for k in ("radius", "length"):
                        if shape.get(k) is not None:
                            shape.set(k, fmt(sl * float(shape.get(k))))
                elif shape.tag == "mesh":
                    shape.set("scale", vec_str([sl * x for x in parse_vec(shape.get("scale"), (1, 1, 1))]))
    joints = {j.get("name"): j for j in robot.findall("joint")}
    for j in joints.values():
        o = j.find("origin")
        if o is not None:
            scale_vec_attr(o, "xyz", sl)
        lim = j.find("limit")
        if lim is not None and lim.get("effort") is not None:
            lim.set("effort", fmt(round(sm * sl * float(lim.get("effort")))))  # torque ~ m g L
        d = j.find("dynamics")
        if d is not None:
            for k in ("damping", "friction"):
                if d.get(k) is not None:
                    d.set(k, fmt(sm * sl * float(d.get(k))))
    # Hips yaw-roll-pitch: the first hip joint (at the pelvis) turns about z, the third (10 cm
    # lower) about y; names, limits and dynamics travel with the axis.
    for side in ("L", "R"):
        first, third = joints[side + "HipSag"], joints[side + "HipYaw"]
        for tag in ("axis", "limit", "dynamics"):
            a, b = first.find(tag), third.find(tag)
            first.remove(a)
            third.remove(b)
            first.append(b)
            third.append(a)
        first.set("name", side + "HipYaw")
        third.set("name", side + "HipSag")
    robot.set("name", "coman_big")
    ET.indent(tree, "  ")
    with open(os.path.join(out, "coman_big.urdf"), "w") as f:
        f.write('<?xml version="1.0"?>\n<!-- Generated by tests/data/robots/make_robots.py from config/robots/coman/coman.urdf '
                '(lengths x %.4f, masses x %.4f, hips yaw-roll-pitch); do not edit. -->\n' % (sl, sm))
        f.write(ET.tostring(robot, encoding="unicode"))
        f.write("\n")
    return sl


# The project COMAN stands 0.945 m tall; the scaled one 1.6 m and 90 kg.
COMAN_HEIGHT_M = 0.945
BIG_HEIGHT_M = 1.6
BIG_MASS_KG = 90.0


# ---- quirks ----
QUIRKS_HEADER = """<?xml version="1.0" encoding="utf-8"?>
<!-- Generated by tests/data/robots/make_robots.py; do not edit. A test humanoid, not a real robot:
     laid out the way exported public humanoid URDFs are (xacro / CAD exporter output). -->
<!-- Old versions had a toe joint: <joint name="l_toe" type="revolute"> (now part of the foot). -->
<robot name="quirks">
  <material name="grey"><color rgba="0.6 0.6 0.6 1"/></material>
  <!-- Dummy root link (KDL cannot have inertia on the root): no <inertial> at all. -->
  <link name="base_link"/>
  <joint name="base_link_to_pelvis" type="fixed">
    <parent link="base_link"/>
    <child link="pelvis"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
"""


def q_inertial(mass, com, sx, sy, sz):
    ixx, iyy, izz = mass * (sy * sy + sz * sz) / 12, mass * (sx * sx + sz * sz) / 12, mass * (sx * sx + sy * sy) / 12
    return ('    <inertial>\n      <origin xyz="%s" rpy="0 0 0"/>\n      <mass value="%s"/>\n'
            '      <inertia ixx="%s" ixy="0" ixz="0" iyy="%s" iyz="0" izz="%s"/>\n    </inertial>\n'
            % (vec_str(com), fmt(mass), fmt(ixx), fmt(iyy), fmt(izz)))


def q_link(name, mass, com, size, collision="", visual_mesh=None):
    """A link with a box inertia of `size`, an optional collision block and a (not shipped) visual mesh."""
    text = '  <link name="%s">\n' % name
    if visual_mesh:
        text += ('    <visual>\n      <origin xyz="0 0 0" rpy="0 0 0"/>\n      <geometry>\n'
                 '        <mesh filename="package://quirks_description/meshes/visual/%s.dae"/>\n      </geometry>\n'
                 '      <material name="grey"/>\n    </visual>\n' % visual_mesh)
    text += q_inertial(mass, com, *size)
    if collision:
        text += '    <collision>\n%s    </collision>\n' % collision
    return text + "  </link>\n"


def q_geometry(xyz, body):
    return '      <origin xyz="%s" rpy="0 0 0"/>\n      <geometry>\n        %s\n      </geometry>\n' % (vec_str(xyz), body)


def q_joint(name, kind, parent, child, xyz, axis, lower, upper, effort, mimic=None):
    text = '  <joint name="%s" type="%s">\n    <parent link="%s"/>\n    <child link="%s"/>\n' % (name, kind, parent, child)
    text += '    <origin xyz="%s" rpy="0 0 0"/>\n    <axis xyz="%s"/>\n' % (vec_str(xyz), vec_str(axis))
    if kind == "continuous":
        text += '    <limit effort="%s" velocity="10"/>\n' % fmt(effort)
    else:
        text += '    <limit lower="%s" upper="%s" effort="%s" velocity="8"/>\n' % (fmt(lower), fmt(upper), fmt(effort))
    text += '    <dynamics damping="0.05" friction="0.02"/>\n'
    if mimic is not None:
        text += '    <mimic joint="%s" multiplier="%s" offset="0"/>\n' % (mimic[0], fmt(mimic[1]))
    return text + "  </joint>\n"


def q_fixed(name, parent, child, xyz):
    return ('  <joint name="%s" type="fixed">\n    <parent link="%s"/>\n    <child link="%s"/>\n'
            '    <origin xyz="%s" rpy="0 0 0"/>\n  </joint>\n' % (name, parent, child, vec_str(xyz)))


def q_dummy(name):
    """A fixed sensor frame with a mass but zero inertia (a common exporter artefact)."""
    return ('  <link name="%s">\n    <inertial>\n      <mass value="0.005"/>\n'
            '      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>\n    </inertial>\n  </link>\n' % name)


def make_quirks():
    out = os.path.join(HERE, "quirks")
    os.makedirs(out, exist_ok=True)
    # The foot mesh in millimetres (the URDF scales it by 0.001): a 220 x 110 x 40 mm box.
    write_stl(os.path.join(out, "meshes/foot.stl"), box_triangles(220.0, 110.0, 40.0))
    t = QUIRKS_HEADER
    t += q_link("pelvis", 5.0, (0, 0, 0), (0.16, 0.24, 0.12), q_geometry((0, 0, 0), '<box size="0.16 0.24 0.12"/>'), "pelvis")
    t += q_dummy("imu_link")
    t += q_fixed("imu_joint", "pelvis", "imu_link", (0.02, 0, 0.03))
    t += q_link("torso", 10.0, (0, 0, 0.18), (0.18, 0.28, 0.32), q_geometry((0, 0, 0.18), '<box size="0.18 0.28 0.32"/>'), "torso")
    t += q_joint("waist_yaw", "revolute", "pelvis", "torso", (0, 0, 0.08), (0, 0, 1), -0.8, 0.8, 80)
    t += "  <!-- Head: yaw, pitch, and a spinning lidar (continuous). -->\n"
    t += q_link("neck", 0.3, (0, 0, 0.02), (0.05, 0.05, 0.05))
    t += q_joint("neck_yaw", "revolute", "torso", "neck", (0, 0, 0.36), (0, 0, 1), -1.2, 1.2, 10)
    t += q_link("head", 1.5, (0.02, 0, 0.08), (0.14, 0.14, 0.16), q_geometry((0.02, 0, 0.08), '<sphere radius="0.08"/>'), "head")
    t += q_joint("neck_pitch", "revolute", "neck", "head", (0, 0, 0.04), (0, 1, 0), -0.6, 0.8, 10)
    t += q_dummy("camera_link")
    t += q_fixed("camera_joint", "head", "camera_link", (0.09, 0, 0.08))
    t += q_link("lidar", 0.3, (0, 0, 0.02), (0.07, 0.07, 0.05), q_geometry((0, 0, 0.02), '<cylinder radius="0.035" length="0.05"/>'))
    t += q_joint("lidar_spin", "continuous", "head", "lidar", (0, 0, 0.17), (0, 0, 1), 0, 0, 2)
    for side, sy in (("l", 1.0), ("r", -1.0)):
        t += "  <!-- %s arm -->\n" % ("Left" if side == "l" else "Right")
        arm = [("shoulder_pitch", "torso", "%s_shoulder" % side, (0, sy * 0.17, 0.28), (0, 1, 0), -2.0, 2.0, 40, 1.0, (0.06, 0.06, 0.06)),
               ("shoulder_roll", "%s_shoulder" % side, "%s_upper_arm_roll" % side, (0, 0, 0), (1, 0, 0), -1.5, 1.5, 40, 0.3, (0.05, 0.05, 0.05)),
               ("shoulder_yaw", "%s_upper_arm_roll" % side, "%s_upper_arm" % side, (0, 0, -0.05), (0, 0, 1), -1.5, 1.5, 20, 0.8, (0.06, 0.06, 0.18)),
               ("elbow", "%s_upper_arm" % side, "%s_forearm" % side, (0, 0, -0.18), (0, 1, 0), -2.0, 0.0, 20, 0.6, (0.05, 0.05, 0.18)),
               ("wrist_yaw", "%s_forearm" % side, "%s_hand" % side, (0, 0, -0.2), (0, 0, 1), -1.5, 1.5, 5, 0.4, (0.08, 0.04, 0.08))]
        for name, parent, child, xyz, axis, lo, hi, eff, mass, size in arm:
            com = (0, 0, -0.5 * size[2]) if name in ("shoulder_yaw", "elbow", "wrist_yaw") else (0, 0, 0)
            t += q_link(child, mass, com, size, visual_mesh=child)
            t += q_joint("%s_%s" % (side, name), "revolute", parent, child, xyz, axis, lo, hi, eff)
        # Three fingers of three phalanges: the first driven (a tendon), the others follow it
        # (<mimic>, the distal one through the middle one: a chain).
        for f, fx in (("index", 0.025), ("middle", 0.0), ("ring", -0.025)):
            prev, prev_joint = "%s_hand" % side, None
            for k, (ph, mass, length) in enumerate((("proximal", 0.03, 0.04), ("middle", 0.02, 0.03), ("distal", 0.015, 0.025))):
                link = "%s_%s_%s" % (side, f, ph)
                jname = "%s_%s_%s_joint" % (side, f, ph)
                t += q_link(link, mass, (0, 0, -0.5 * length), (0.015, 0.015, length))
                xyz = (fx, 0, -0.08) if k == 0 else (0, 0, -[0.04, 0.03][k - 1])
                mimic = None if k == 0 else ((prev_joint, 1.0) if k == 1 else (prev_joint, 0.8))
                t += q_joint(jname, "revolute", prev, link, xyz, (0, 1, 0), 0.0, 1.5, 1, mimic=mimic)
                prev, prev_joint = link, jname
        # A prismatic thumb sliding across the palm.
        t += q_link("%s_thumb" % side, 0.03, (0, 0, -0.02), (0.015, 0.015, 0.04))
        t += q_joint("%s_thumb_slide" % side, "prismatic", "%s_hand" % side, "%s_thumb" % side, (0, sy * 0.03, -0.06), (0, 1, 0), -0.02, 0.02, 10)
    for side, sy in (("l", 1.0), ("r", -1.0)):
        t += "  <!-- %s leg: hip yaw, roll, pitch, knee, ankle pitch, roll. -->\n" % ("Left" if side == "l" else "Right")
        shin = ('      <origin xyz="0 0 -0.12" rpy="0 0 0"/>\n      <geometry>\n'
                '        <mesh filename="package://quirks_description/meshes/shin.stl" scale="0.001 0.001 0.001"/>\n      </geometry>\n')
        foot = ('      <origin xyz="0.03 0 -0.05" rpy="0 0 0"/>\n      <geometry>\n'
                '        <mesh filename="package://quirks_description/meshes/foot.stl" scale="0.001 0.001 0.001"/>\n      </geometry>\n')
        leg = [("hip_yaw", "pelvis", "%s_hip_yaw_link" % side, (0, sy * 0.09, -0.06), (0, 0, 1), -0.8, 0.8, 80, 0.6, (0.06, 0.06, 0.06), (0, 0, 0), ""),
               ("hip_roll", "%s_hip_yaw_link" % side, "%s_hip_roll_link" % side, (0, 0, -0.04), (1, 0, 0), -0.5, 0.5, 150, 1.0, (0.08, 0.08, 0.08), (0, 0, 0), ""),
               ("hip_pitch", "%s_hip_roll_link" % side, "%s_thigh" % side, (0, 0, 0), (0, 1, 0), -1.6, 0.6, 150, 3.5, (0.09, 0.09, 0.22), (0, 0, -0.11),
                q_geometry((0, 0, -0.12), '<cylinder radius="0.045" length="0.16"/>')),
               ("knee", "%s_thigh" % side, "%s_shin" % side, (0, 0, -0.25), (0, 1, 0), 0.0, 2.2, 150, 2.2, (0.08, 0.08, 0.2), (0, 0, -0.1), shin),
               ("ankle_pitch", "%s_shin" % side, "%s_ankle" % side, (0, 0, -0.24), (0, 1, 0), -1.0, 1.0, 100, 0.5, (0.05, 0.05, 0.05), (0, 0, 0), ""),
               ("ankle_roll", "%s_ankle" % side, "%s_foot" % side, (0, 0, 0), (1, 0, 0), -0.5, 0.5, 100, 1.0, (0.22, 0.11, 0.04), (0.03, 0, -0.045), foot)]
        for name, parent, child, xyz, axis, lo, hi, eff, mass, size, com, col in leg:
            t += q_link(child, mass, com, size, col, visual_mesh=child)
            t += q_joint("%s_%s" % (side, name), "revolute", parent, child, xyz, axis, lo, hi, eff)
        t += '  <link name="%s_sole"/>\n' % side
        t += q_fixed("%s_sole_joint" % side, "%s_foot" % side, "%s_sole" % side, (0, 0, -0.07))
    # ros_control transmissions for every independent joint, then Gazebo extensions.
    independent = re.findall(r'<joint name="([^"]+)" type="(?:revolute|continuous|prismatic)">(?:(?!</joint>).)*?</joint>', t, re.S)
    mimics = set(re.findall(r'<joint name="([^"]+)" type="revolute">(?:(?!</joint>).)*?<mimic', t, re.S))
    for j in independent:
        if j in mimics:
            continue
        t += ('  <transmission name="%s_tran">\n    <type>transmission_interface/SimpleTransmission</type>\n'
              '    <joint name="%s">\n      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>\n'
              '    </joint>\n    <actuator name="%s_motor">\n      <mechanicalReduction>50</mechanicalReduction>\n'
              '    </actuator>\n  </transmission>\n' % (j, j, j))
    t += ('  <gazebo>\n    <plugin name="gazebo_ros_control" filename="libgazebo_ros_control.so">\n'
          '      <robotNamespace>/quirks</robotNamespace>\n    </plugin>\n  </gazebo>\n')
    t += ('  <!-- Pin the robot in Gazebo while testing: -->\n  <gazebo>\n    <joint name="world_anchor" type="fixed">\n'
          '      <parent>world</parent>\n      <child>base_link</child>\n    </joint>\n  </gazebo>\n')
    for side in ("l", "r"):
        t += '  <gazebo reference="%s_foot">\n    <mu1>1.0</mu1>\n    <mu2>1.0</mu2>\n    <kp>1000000.0</kp>\n  </gazebo>\n' % side
        t += '  <gazebo reference="%s_knee">\n    <implicitSpringDamper>true</implicitSpringDamper>\n  </gazebo>\n' % side
    t += "  <!--\n  <joint name=\"r_toe\" type=\"revolute\">\n    <parent link=\"r_foot\"/>\n    <child link=\"r_toe_link\"/>\n  </joint>\n  <link name=\"r_toe_link\"/>\n  -->\n"
    t += "</robot>\n"
    with open(os.path.join(out, "quirks.urdf"), "w") as f:
        f.write(t)


# ---- coman_knee ----
KNEE_MID_MASS_KG = 0.1     # the rolling knee's mid link (coupler)
KNEE_AXIS_OFFSET_M = 0.03  # distance between its two parallel axes


def make_coman_knee():
    """COMAN with rolling (split) knees: each knee is two parallel-axis joints 3 cm apart with a
    0.1 kg mid link between them; the lower one mimics the upper (multiplier 1), so the shank
    turns twice the driven joint's angle and the knee's axis moves with it, as a crossed
    four-bar or a rolling-contact knee does. Only the upper joint has a drive (twice COMAN's knee
    effort: by virtual work it carries both joints' torque)."""
    out = os.path.join(HERE, "coman_knee")
    os.makedirs(out, exist_ok=True)
    tree = ET.parse(os.path.join(ROOT, "config/robots/coman/coman.urdf"))
    robot = tree.getroot()
    joints = {j.get("name"): j for j in robot.findall("joint")}
    for side in ("L", "R"):
        knee = joints[side + "KneeSag"]
        shank = knee.find("child").get("link")
        mid = side + "KneeMid"
        knee.find("child").set("link", mid)
        lim = knee.find("limit")
        upper_rad, lower_rad = float(lim.get("upper")), float(lim.get("lower"))
        lim.set("lower", fmt(0.5 * lower_rad))
        lim.set("upper", fmt(0.5 * upper_rad))
        effort = float(lim.get("effort"))
        lim.set("effort", fmt(2.0 * effort))
        link = ET.SubElement(robot, "link", name=mid)
        # A 3 x 5 x 3 cm box of 0.1 kg centred between the two axes.
        sx, sy, sz = 0.03, 0.05, KNEE_AXIS_OFFSET_M
        box_inertial(link, KNEE_MID_MASS_KG, (0, 0, -0.5 * KNEE_AXIS_OFFSET_M), sx, sy, sz)
        follower = ET.SubElement(robot, "joint", name=side + "KneeSag2", type="revolute")
        ET.SubElement(follower, "parent", link=mid)
        ET.SubElement(follower, "child", link=shank)
        ET.SubElement(follower, "origin", xyz="0 0 %s" % fmt(-KNEE_AXIS_OFFSET_M), rpy="0 0 0")
        ET.SubElement(follower, "axis", xyz="0 1 0")
        ET.SubElement(follower, "limit", lower=fmt(0.5 * lower_rad), upper=fmt(0.5 * upper_rad), effort=fmt(2.0 * effort), velocity="6.0")
        ET.SubElement(follower, "dynamics", damping="0.05", friction="0.02")
        ET.SubElement(follower, "mimic", joint=side + "KneeSag", multiplier="1", offset="0")
        d = knee.find("dynamics")
        if d is not None:
            d.set("damping", "0.05")
            d.set("friction", "0.02")
    robot.set("name", "coman_knee")
    ET.indent(tree, "  ")
    with open(os.path.join(out, "coman_knee.urdf"), "w") as f:
        f.write('<?xml version="1.0"?>\n<!-- Generated by tests/data/robots/make_robots.py from config/robots/coman/coman.urdf '
                '(rolling knees: two parallel joints %g m apart, a %g kg mid link, the lower joint a <mimic> of the upper); '
                'do not edit. -->\n' % (KNEE_AXIS_OFFSET_M, KNEE_MID_MASS_KG))
        f.write(ET.tostring(robot, encoding="unicode"))
        f.write("\n")


# ---- frames ----
# Leg joint origins turned by FRAMES_RPY (a CAD exporter's link frames); the axes, inertials,
# collisions, visuals and child joints are re-expressed in the turned frames, so the robot is the
# same as with rpy 0 (only the link frames differ).
FRAMES_RPY = (3.14159, 0.0, 1.5708)


def full(x):
    s = "%.17g" % x
    return "0" if s in ("-0", "0") else s


def full_vec(v):
    return " ".join(full(x) for x in v)


def frames_inertial(mass, com, rpy, ixx, ixy, ixz, iyy, iyz, izz):
    return ('    <inertial>\n      <origin xyz="%s" rpy="%s"/>\n      <mass value="%s"/>\n'
            '      <inertia ixx="%s" ixy="%s" ixz="%s" iyy="%s" iyz="%s" izz="%s"/>\n    </inertial>\n'
            % (vec_str(com), vec_str(rpy), fmt(mass), fmt(ixx), fmt(ixy), fmt(ixz), fmt(iyy), fmt(iyz), fmt(izz)))


def frames_box(tag, xyz, size):
    return ('    <%s>\n      <origin xyz="%s" rpy="0 0 0"/>\n      <geometry>\n        <box size="%s"/>\n'
            '      </geometry>\n    </%s>\n' % (tag, vec_str(xyz), vec_str(size), tag))


def turn_child_frame(robot, joint, rot):
    """Turn `joint`'s child link frame by `rot` (its origin rpy composed with it) and re-express
    everything given in that frame (axis, inertial, collision and visual origins, child joints)."""
    links = {l.get("name"): l for l in robot.findall("link")}
    rt = transpose(rot)

    def reexpress(origin):
        xyz = parse_vec(origin.get("xyz"))
        r = rpy_to_matrix(*parse_vec(origin.get("rpy")))
        origin.set("xyz", full_vec(matvec(rt, xyz)))
        origin.set("rpy", full_vec(matrix_to_rpy(matmul(rt, r))))

    o = joint.find("origin")
    o.set("rpy", full_vec(matrix_to_rpy(matmul(rpy_to_matrix(*parse_vec(o.get("rpy"))), rot))))
    axis = joint.find("axis")
    if axis is not None:
        axis.set("xyz", full_vec(matvec(rt, parse_vec(axis.get("xyz")))))
    child = links[joint.find("child").get("link")]
    for tag in ("inertial", "collision", "visual"):
        for e in child.findall(tag):
            reexpress(e.find("origin"))
    for j in robot.findall("joint"):
        if j.find("parent").get("link") == child.get("name"):
            reexpress(j.find("origin"))


def make_frames():
    """A small 6-joint-per-leg biped (no arms, no mimic joints) for the loaders' frame handling:
    every leg joint's origin has rpy FRAMES_RPY (compensated, see turn_child_frame); each foot has
    three collision boxes (an ankle cover above the sole, a heel and a toe box whose bottoms are the
    sole) and two visuals; thighs and feet have full inertia tensors in turned inertial frames."""
    out = os.path.join(HERE, "frames")
    os.makedirs(out, exist_ok=True)
    t = ('<?xml version="1.0"?>\n<!-- Generated by tests/data/robots/make_robots.py; do not edit. Leg joint origins '
         'turned by rpy="%s" and compensated (the same robot as with rpy 0). -->\n<robot name="frames">\n' % vec_str(FRAMES_RPY))
    t += q_link("pelvis", 8.0, (0, 0, 0.05), (0.16, 0.26, 0.2), q_geometry((0, 0, 0.05), '<box size="0.16 0.26 0.2"/>'))
    t += '  <link name="imu"/>\n' + q_fixed("imu_joint", "pelvis", "imu", (0.02, 0, 0.05))
    for side, sy in (("l", 1.0), ("r", -1.0)):
        leg = [("hip_yaw", "pelvis", "%s_hip_yaw_link" % side, (0, sy * 0.09, -0.06), (0, 0, 1), -0.8, 0.8),
               ("hip_roll", "%s_hip_yaw_link" % side, "%s_hip_roll_link" % side, (0, 0, -0.04), (1, 0, 0), -0.5, 0.5),
               ("hip_pitch", "%s_hip_roll_link" % side, "%s_thigh" % side, (0, 0, 0), (0, 1, 0), -1.6, 0.6),
               ("knee", "%s_thigh" % side, "%s_shin" % side, (0, 0, -0.25), (0, 1, 0), 0.0, 2.2),
               ("ankle_pitch", "%s_shin" % side, "%s_ankle" % side, (0, 0, -0.24), (0, 1, 0), -1.0, 1.0),
               ("ankle_roll", "%s_ankle" % side, "%s_foot" % side, (0, 0, 0), (1, 0, 0), -0.5, 0.5)]
        for name, parent, child, xyz, axis, lo, hi in leg:
            if name == "hip_pitch":
                t += ('  <link name="%s">\n' % child + frames_inertial(3.5, (0.01, sy * 0.005, -0.11), (0.3, -0.5, 1.1),
                                                                     0.016, 0.002 * sy, -0.003, 0.014, 0.001 * sy, 0.004)
                      + frames_box("collision", (0, 0, -0.12), (0.08, 0.08, 0.16)) + "  </link>\n")
            elif name == "ankle_roll":
                t += ('  <link name="%s">\n' % child
                      + frames_box("visual", (0.03, 0, -0.03), (0.08, 0.08, 0.03))
                      + frames_box("visual", (0.03, 0, -0.0575), (0.22, 0.11, 0.025))
                      + frames_inertial(1.0, (0.03, 0, -0.05), (-0.2, 0.4, 0.7), 0.0012, 0.0001 * sy, -0.0002, 0.0042, 0.00005 * sy, 0.0048)
                      + frames_box("collision", (0, 0, -0.03), (0.08, 0.08, 0.03))
                      + frames_box("collision", (-0.03, 0, -0.0575), (0.1, 0.11, 0.025))
                      + frames_box("collision", (0.08, 0, -0.0575), (0.12, 0.11, 0.025)) + "  </link>\n")
            else:
                mass, size, com = {"hip_yaw": (0.6, (0.06, 0.06, 0.06), (0, 0, 0)), "hip_roll": (1.0, (0.08, 0.08, 0.08), (0, 0, 0)),
                                   "knee": (2.2, (0.08, 0.08, 0.2), (0, 0, -0.1)), "ankle_pitch": (0.5, (0.05, 0.05, 0.05), (0, 0, 0))}[name]
                col = q_geometry((0, 0, -0.12), '<box size="0.07 0.07 0.16"/>') if name == "knee" else ""
                t += q_link(child, mass, com, size, col)
            t += q_joint("%s_%s" % (side, name), "revolute", parent, child, xyz, axis, lo, hi, 150)
        t += '  <link name="%s_sole"/>\n' % side
        t += q_fixed("%s_sole_joint" % side, "%s_foot" % side, "%s_sole" % side, (0, 0, -0.07))
    t += "</robot>\n"
    robot = ET.fromstring(t)
    # The k-th leg link's frame is turned by R^k, so that every leg joint's origin (R^(k-1))^T R^k
    # is R itself (parents are visited first: their turn re-expressed the joint's origin).
    rot = rpy_to_matrix(*FRAMES_RPY)
    parent_joint = {j.find("child").get("link"): j for j in robot.findall("joint")}
    for j in robot.findall("joint"):
        if j.get("type") == "revolute":
            k, link = 0, j.find("child").get("link")
            while link in parent_joint:
                k += 1 if parent_joint[link].get("type") == "revolute" else 0
                link = parent_joint[link].find("parent").get("link")
            turn = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
            for _ in range(k):
                turn = matmul(turn, rot)
            turn_child_frame(robot, j, turn)
    ET.indent(robot, "  ")
    with open(os.path.join(out, "frames.urdf"), "w") as f:
        f.write(t[:t.index("<robot")])
        f.write(ET.tostring(robot, encoding="unicode"))
        f.write("\n")

# ---- coman_noroll ----
# coman_zoo with its two ankle roll joints fixed: 5-joint legs (hip yaw, roll, pitch, knee, ankle
# pitch) that cannot roll the sole, as Unitree H1's (docs/new-robot.md "Legs without ankle roll").
def make_coman_noroll():
    with open(os.path.join(HERE, "coman_zoo", "coman_zoo.urdf")) as f:
        urdf = f.read()
    for joint in ("LAnkLat", "RAnkLat"):
        old = '<joint name="%s" type="revolute"' % joint
        assert old in urdf, joint
        urdf = urdf.replace(old, '<joint name="%s" type="fixed"' % joint)
    out = os.path.join(HERE, "coman_noroll")
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "coman_noroll.urdf"), "w") as f:
        f.write(urdf)


if __name__ == "__main__":
    make_coman_zoo()
    make_strider()
    make_coman_big()
    make_quirks()
    make_coman_knee()
    make_frames()
    make_coman_noroll()
