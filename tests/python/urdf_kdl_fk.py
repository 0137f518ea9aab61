"""Forward kinematics of a URDF with Orocos KDL (PyKDL), for test_urdf_consumers.py.

Runs in Debian's /usr/bin/python3, where python3-pykdl lives (it does not import in a virtualenv).
Debian packages kdl_parser for C++ only, so the KDL tree is built here from the URDF's joints by
kdl_parser's mapping: a joint with origin F (xyz, rpy: R = Rz(yaw) Ry(pitch) Rx(roll)) and axis a
becomes Segment(child, Joint(name, F.p, F.M * a, RotAxis), F) (a fixed joint: Joint(name, Fixed)),
so the child frame is F Rot(a, q); the link's <inertial> becomes the segment's RigidBodyInertia.
KDL itself composes the frames (ChainFkSolverPos_recursive).

stdin: JSON {"urdf": path, "root": link, "tips": [link, ...], "q": [[phi, theta], ...]} (joint values
by the joint names "phi" and "theta"). stdout: JSON {tip: [4x4 row-major, ...], "masses": {link: kg}} (the links on the chains).
Uses only the standard library and PyKDL.
"""

import json
import sys
import xml.etree.ElementTree as ET

import PyKDL as kdl


def numbers(text, count):
    values = [float(x) for x in (text or " ".join(["0"] * count)).split()]
    assert len(values) == count, text
    return values


def frame(origin):
    if origin is None:
        return kdl.Frame()
    x, y, z = numbers(origin.get("xyz"), 3)
    roll, pitch, yaw = numbers(origin.get("rpy"), 3)
    return kdl.Frame(kdl.Rotation.RPY(roll, pitch, yaw), kdl.Vector(x, y, z))


def inertia(link):
    inertial = link.find("inertial")
    if inertial is None:
        return kdl.RigidBodyInertia()
    f = frame(inertial.find("origin"))
    i = inertial.find("inertia").attrib
    rotational = kdl.RotationalInertia(*(float(i[k]) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")))
    # kdl_parser: the inertia about the centre of mass in the inertial frame's axes, rotated into
    # the link's axes, then placed at the centre of mass.
    rotated = (f.M * kdl.RigidBodyInertia(0.0, kdl.Vector.Zero(), rotational)).getRotationalInertia()
    return kdl.RigidBodyInertia(float(inertial.find("mass").get("value")), f.p, rotated)


def tree(root_xml, root):
    """The KDL tree of the URDF, segments added parent first (breadth-first from `root`)."""
    links = {link.get("name"): link for link in root_xml.findall("link")}
    children = {}
    for joint in root_xml.findall("joint"):
        children.setdefault(joint.find("parent").get("link"), []).append(joint)
    t, queue = kdl.Tree(root), [root]
    while queue:
        parent = queue.pop(0)
        for joint in children.get(parent, []):
            child = joint.find("child").get("link")
            F = frame(joint.find("origin"))
            kind = joint.get("type")
            if kind in ("revolute", "continuous"):
                axis = kdl.Vector(*numbers(joint.find("axis").get("xyz"), 3))
                j = kdl.Joint(joint.get("name"), F.p, F.M * axis, kdl.Joint.RotAxis)
            elif kind == "fixed":
                j = kdl.Joint(joint.get("name"), kdl.Joint.Fixed)
            else:
                raise SystemExit(f"joint type {kind} not handled")
            assert t.addSegment(kdl.Segment(child, j, F, inertia(links[child])), parent)
            queue.append(child)
    return t


def main():
    request = json.load(sys.stdin)
    root_xml = ET.parse(request["urdf"]).getroot()
    t = tree(root_xml, request["root"])
    out, masses = {}, {}
    for tip in request["tips"]:
        chain = t.getChain(request["root"], tip)
        names = [chain.getSegment(i).getJoint().getName() for i in range(chain.getNrOfSegments())
                 if chain.getSegment(i).getJoint().getType() != kdl.Joint.Fixed]
        assert names == ["phi", "theta"], names
        solver = kdl.ChainFkSolverPos_recursive(chain)
        poses = []
        for q_values in request["q"]:
            q = kdl.JntArray(2)
            q[0], q[1] = q_values
            f = kdl.Frame()
            assert solver.JntToCart(q, f) >= 0
            poses.append([[f.M[r, c] for c in range(3)] + [f.p[r]] for r in range(3)] + [[0.0, 0.0, 0.0, 1.0]])
        out[tip] = poses
        masses.update({chain.getSegment(i).getName(): chain.getSegment(i).getInertia().getMass()
                       for i in range(chain.getNrOfSegments())})
    out["masses"] = masses
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
