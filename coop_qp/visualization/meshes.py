"""Collision geometry of a URDF: STL meshes and primitives, read once and shared.

The viewer draws the URDF's ``<collision>`` elements, the same geometry the MuJoCo scene
loads (the ``.dae`` visuals are large and MuJoCo cannot read them). STL files are read with
numpy into an indexed triangle mesh (vertices shared between faces), about four times
smaller than the STL itself, and cached per (file, scale): two arms of one model share one
copy.
"""

from __future__ import annotations

import enum
import functools
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from coop_qp.arms.robot_data import resolve_package_uris
from coop_qp.exceptions import RobotDataError

_STL_HEADER = 80
_STL_RECORD = 50  # normal (3 float32), 3 vertices (9 float32), attribute (uint16)


class ShapeKind(enum.Enum):
    """What a collision element is."""

    MESH = "mesh"
    BOX = "box"
    CYLINDER = "cylinder"
    SPHERE = "sphere"


@dataclass(frozen=True)
class TriangleMesh:
    """An indexed triangle mesh.

    Attributes:
        vertices: (V, 3) float32 vertex positions [m], in the mesh file's frame (scaled).
        faces: (F, 3) vertex indices, counter-clockwise seen from outside; uint16 when
            ``V <= 65536``, uint32 otherwise.
    """

    vertices: np.ndarray
    faces: np.ndarray

    @property
    def nbytes(self) -> int:
        """Size of the vertex and index buffers [bytes]."""
        return int(self.vertices.nbytes + self.faces.nbytes)


@dataclass(frozen=True)
class CollisionShape:
    """One ``<collision>`` element of a URDF link.

    Attributes:
        link: URDF link name.
        origin: (4, 4) placement of the geometry in the link frame.
        kind: mesh or primitive.
        size: box edge lengths [m] (3,); cylinder (radius, length) [m]; sphere (radius,) [m];
            mesh scale (3,) [-].
        mesh_file: absolute path of the mesh file (meshes only).
    """

    link: str
    origin: np.ndarray
    kind: ShapeKind
    size: tuple[float, ...]
    mesh_file: Path | None = None

    def mesh(self) -> TriangleMesh:
        """The (cached) triangle mesh of a MESH shape, with its scale applied."""
        if self.kind is not ShapeKind.MESH or self.mesh_file is None:
            raise ValueError(f"collision shape of link {self.link!r} is a {self.kind.value}.")
        return load_stl(self.mesh_file, self.size)


def _floats(text: str | None, count: int, default: float, where: str) -> tuple[float, ...]:
    if text is None:
        return (default,) * count
    try:
        values = tuple(float(x) for x in text.split())
    except ValueError as exc:
        raise RobotDataError(f"{where}: cannot read numbers from {text!r}.") from exc
    if len(values) != count:
        raise RobotDataError(f"{where}: expected {count} numbers, got {text!r}.")
    return values


def _origin(element: ET.Element | None, where: str) -> np.ndarray:
    if element is None:
        return np.eye(4)
    xyz = _floats(element.get("xyz"), 3, 0.0, where)
    rpy = _floats(element.get("rpy"), 3, 0.0, where)
    return pin.SE3(pin.rpy.rpyToMatrix(np.array(rpy)), np.array(xyz)).homogeneous


def _mesh_path(filename: str, urdf_dir: Path, where: str) -> Path:
    resolved = resolve_package_uris(filename)
    if resolved.startswith("file://"):
        resolved = resolved[len("file://") :]
    if "://" in resolved:
        raise RobotDataError(f"{where}: cannot resolve mesh URI {filename!r}.")
    path = Path(resolved)
    if not path.is_absolute():
        path = urdf_dir / path
    if not path.is_file():
        raise RobotDataError(f"{where}: mesh file {path} does not exist.")
    if path.suffix.lower() != ".stl":
        raise RobotDataError(
            f"{where}: collision mesh {path.name} is not an STL file; only STL meshes are drawn."
        )
    return path


def urdf_collision_shapes(urdf: Path) -> list[CollisionShape]:
    """Every ``<collision>`` element of a URDF file, in document order."""
    try:
        root = ET.parse(urdf).getroot()
    except (ET.ParseError, OSError) as exc:
        raise RobotDataError(f"cannot read URDF {urdf}: {exc}") from exc
    shapes = []
    for link in root.iter("link"):
        name = link.get("name", "")
        for k, collision in enumerate(link.findall("collision")):
            where = f"{urdf.name}: link {name!r}, collision {k}"
            origin = _origin(collision.find("origin"), where)
            geometry = collision.find("geometry")
            if geometry is None or len(geometry) == 0:
                raise RobotDataError(f"{where}: no <geometry>.")
            g = geometry[0]
            if g.tag == "mesh":
                path = _mesh_path(g.get("filename", ""), urdf.parent, where)
                scale = _floats(g.get("scale"), 3, 1.0, where)
                shapes.append(CollisionShape(name, origin, ShapeKind.MESH, scale, path))
            elif g.tag == "box":
                size = _floats(g.get("size"), 3, 0.0, where)
                shapes.append(CollisionShape(name, origin, ShapeKind.BOX, size))
            elif g.tag == "cylinder":
                radius = _floats(g.get("radius"), 1, 0.0, where)
                length = _floats(g.get("length"), 1, 0.0, where)
                shapes.append(CollisionShape(name, origin, ShapeKind.CYLINDER, radius + length))
            elif g.tag == "sphere":
                radius = _floats(g.get("radius"), 1, 0.0, where)
                shapes.append(CollisionShape(name, origin, ShapeKind.SPHERE, radius))
            else:
                raise RobotDataError(
                    f"{where}: unsupported geometry <{g.tag}>; "
                    "allowed: mesh, box, cylinder, sphere."
                )
    return shapes


def _stl_triangles(data: bytes, path: Path) -> np.ndarray:
    """(F, 3, 3) float32 triangle corners of a binary or ASCII STL file."""
    if len(data) >= _STL_HEADER + 4:
        count = int(np.frombuffer(data, dtype="<u4", count=1, offset=_STL_HEADER)[0])
        if len(data) == _STL_HEADER + 4 + _STL_RECORD * count:
            record = np.dtype(
                [("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("attribute", "<u2")]
            )
            records = np.frombuffer(data, dtype=record, count=count, offset=_STL_HEADER + 4)
            return np.array(records["corners"], dtype=np.float32)
    text = data.decode("ascii", errors="replace")
    if not text.lstrip().startswith("solid"):
        raise RobotDataError(f"{path} is neither a binary nor an ASCII STL file.")
    numbers = [line.split()[1:4] for line in text.splitlines() if line.strip().startswith("vertex")]
    try:
        corners = np.array(numbers, dtype=np.float32)
    except ValueError as exc:
        raise RobotDataError(f"{path}: malformed ASCII STL vertex line.") from exc
    if corners.ndim != 2 or corners.shape[0] % 3:
        raise RobotDataError(f"{path}: ASCII STL vertex count is not a multiple of three.")
    return corners.reshape(-1, 3, 3)


@functools.lru_cache(maxsize=64)
def load_stl(path: Path, scale: tuple[float, ...] = (1.0, 1.0, 1.0)) -> TriangleMesh:
    """Read an STL file into an indexed mesh; shared vertices are merged, degenerate faces dropped.

    Args:
        path: the STL file (binary or ASCII).
        scale: per-axis scale applied to the vertices (URDF ``<mesh scale>``).
    """
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise RobotDataError(f"cannot read mesh {path}: {exc}") from exc
    corners = _stl_triangles(data, Path(path)) * np.asarray(scale, dtype=np.float32)
    vertices, inverse = np.unique(corners.reshape(-1, 3), axis=0, return_inverse=True)
    faces = inverse.reshape(-1, 3)
    keep = (
        (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    )
    index_type = np.uint16 if len(vertices) <= 65536 else np.uint32
    vertices = np.ascontiguousarray(vertices, dtype=np.float32)
    faces = np.ascontiguousarray(faces[keep], dtype=index_type)
    vertices.setflags(write=False)  # cached and shared: nobody may edit it
    faces.setflags(write=False)
    return TriangleMesh(vertices=vertices, faces=faces)
