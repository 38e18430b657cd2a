"""ROS 2 message definitions (msgdef text, as ``ros2 interface show`` prints them, ROS 2 Humble)
and the mapping of the simulator's quantities to messages, kept free of any ROS installation."""

from __future__ import annotations

from typing import Any

import numpy as np

_SEP = "=" * 80

HEADER = """builtin_interfaces/Time stamp
string frame_id"""
TIME = """int32 sec
uint32 nanosec"""
DURATION = TIME
POINT = """float64 x
float64 y
float64 z"""
QUATERNION = """float64 x
float64 y
float64 z
float64 w"""
POSE = """Point position
Quaternion orientation"""
VECTOR3 = POINT
COLOR = """float32 r
float32 g
float32 b
float32 a"""


def _msgdef(main: str, deps: list[tuple[str, str]]) -> str:
    parts = [main] + [f"{_SEP}\nMSG: {name}\n{text}" for name, text in deps]
    return "\n".join(parts)


POSE_STAMPED = ("geometry_msgs/msg/PoseStamped", _msgdef(
    "std_msgs/Header header\ngeometry_msgs/Pose pose",
    [("std_msgs/Header", HEADER), ("builtin_interfaces/Time", TIME), ("geometry_msgs/Pose", POSE),
     ("geometry_msgs/Point", POINT), ("geometry_msgs/Quaternion", QUATERNION)]))

TWIST = ("geometry_msgs/msg/Twist", _msgdef(
    "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular",
    [("geometry_msgs/Vector3", VECTOR3)]))

MARKER = """std_msgs/Header header
string ns
int32 id
int32 type
int32 action
geometry_msgs/Pose pose
geometry_msgs/Vector3 scale
std_msgs/ColorRGBA color
builtin_interfaces/Duration lifetime
bool frame_locked
geometry_msgs/Point[] points
std_msgs/ColorRGBA[] colors
string texture_resource
sensor_msgs/CompressedImage texture
visualization_msgs/UVCoordinate[] uv_coordinates
string text
string mesh_resource
visualization_msgs/MeshFile mesh_file
bool mesh_use_embedded_materials"""

MARKER_ARRAY = ("visualization_msgs/msg/MarkerArray", _msgdef(
    "visualization_msgs/Marker[] markers",
    [("visualization_msgs/Marker", MARKER), ("std_msgs/Header", HEADER),
     ("builtin_interfaces/Time", TIME), ("geometry_msgs/Pose", POSE), ("geometry_msgs/Point", POINT),
     ("geometry_msgs/Quaternion", QUATERNION), ("geometry_msgs/Vector3", VECTOR3),
     ("std_msgs/ColorRGBA", COLOR), ("builtin_interfaces/Duration", DURATION),
     ("sensor_msgs/CompressedImage", "std_msgs/Header header\nstring format\nuint8[] data"),
     ("visualization_msgs/UVCoordinate", "float32 u\nfloat32 v"),
     ("visualization_msgs/MeshFile", "string filename\nuint8[] data")]))

FLOAT64 = ("std_msgs/msg/Float64", "float64 data")

LOG = ("rcl_interfaces/msg/Log", _msgdef(
    "builtin_interfaces/Time stamp\nuint8 level\nstring name\nstring msg\nstring file\nstring function\n"
    "uint32 line", [("builtin_interfaces/Time", TIME)]))

#: visualization_msgs/Marker types and actions used here
SPHERE, CYLINDER, LINE_STRIP, SPHERE_LIST = 2, 3, 4, 7
ADD = 0


def stamp(t: float) -> dict[str, int]:
    ns = round(t * 1e9)
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def yaw_quaternion(theta: float) -> dict[str, float]:
    """REP 103: a rotation of θ (rad, CCW) about z."""
    return {"x": 0.0, "y": 0.0, "z": float(np.sin(theta / 2)), "w": float(np.cos(theta / 2))}


def pose_stamped(t: float, x: float, y: float, theta: float, frame: str = "world") -> dict[str, Any]:
    return {"header": {"stamp": stamp(t), "frame_id": frame},
            "pose": {"position": {"x": float(x), "y": float(y), "z": 0.0},
                     "orientation": yaw_quaternion(theta)}}


def twist(v: float, omega: float) -> dict[str, Any]:
    """Body-frame command: linear.x forward (m/s), angular.z CCW (rad/s)."""
    return {"linear": {"x": float(v), "y": 0.0, "z": 0.0},
            "angular": {"x": 0.0, "y": 0.0, "z": float(omega)}}


def marker(t: float, ns: str, ident: int, kind: int, points: Any = (),
           center: tuple[float, float] = (0, 0), scale: tuple[float, float, float] = (0.01, 0.01, 0.01),
           color: tuple[float, float, float, float] = (0.12, 0.47, 0.71, 1.0),
           frame: str = "world") -> dict[str, Any]:
    return {
        "header": {"stamp": stamp(t), "frame_id": frame}, "ns": ns, "id": ident, "type": kind, "action": ADD,
        "pose": {"position": {"x": float(center[0]), "y": float(center[1]), "z": 0.0},
                 "orientation": yaw_quaternion(0.0)},
        "scale": dict(zip("xyz", map(float, scale), strict=True)),
        "color": dict(zip("rgba", map(float, color), strict=True)),
        "lifetime": {"sec": 0, "nanosec": 0}, "frame_locked": False,
        "points": [{"x": float(px), "y": float(py), "z": 0.0} for px, py in points],
        "colors": [], "texture_resource": "",
        "texture": {"header": {"stamp": stamp(t), "frame_id": frame}, "format": "", "data": b""},
        "uv_coordinates": [], "text": "", "mesh_resource": "", "mesh_file": {"filename": "", "data": b""},
        "mesh_use_embedded_materials": False,
    }
