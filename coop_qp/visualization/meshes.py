"""Collision geometry of an arm: STL meshes and primitives, read once and shared.

The viewer draws the collision ``GeometryModel`` Pinocchio builds from the robot's URDF
(:func:`coop_qp.arms.packages.collision_geometry`): the same links, placements, mesh files
and scales the MuJoCo scene loads, so the views cannot disagree (the ``.dae`` visuals are
large and MuJoCo cannot read them; non-STL collision meshes arrive converted). STL files
(binary or ASCII) are read with trimesh and indexed here (vertices shared between faces),
about four times smaller than the STL itself, and cached per (file, scale): two arms of one
model share one copy.
"""

from __future__ import annotations

import enum
import functools
from dataclasses import dataclass
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from coop_qp.exceptions import RobotDataError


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
    """One collision geometry of a link (a URDF ``<collision>`` element).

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


def geometry_shapes(model: pin.Model, geometry: pin.GeometryModel) -> list[CollisionShape]:
    """The collision shapes of a Pinocchio ``GeometryModel``, placed in their links' frames.

    Each geometry object is attached to a link's body frame (``parentFrame``); its placement,
    given in the parent joint's frame, is re-expressed in that link frame, which does not
    change when joints are locked or the base is moved.

    Args:
        model: the model the geometry was built for (``buildGeomFromUrdf``).
        geometry: its collision geometry; meshes must be STL files.

    Raises:
        RobotDataError: a shape the viewer cannot draw (a non-STL mesh, an unknown primitive).
    """
    shapes = []
    for obj in geometry.geometryObjects:
        frame = model.frames[obj.parentFrame]
        where = f"geometry {obj.name!r} of link {frame.name!r}"
        origin = (frame.placement.inverse() * obj.placement).homogeneous
        g = obj.geometry
        if isinstance(g, coal.BVHModelBase):
            path = Path(obj.meshPath)
            if path.suffix.lower() != ".stl":
                raise RobotDataError(f"{where}: mesh {path} is not an STL file.")
            scale = tuple(float(x) for x in obj.meshScale)
            shapes.append(CollisionShape(frame.name, origin, ShapeKind.MESH, scale, path))
        elif isinstance(g, coal.Box):
            size = tuple(float(x) for x in 2.0 * np.asarray(g.halfSide))
            shapes.append(CollisionShape(frame.name, origin, ShapeKind.BOX, size))
        elif isinstance(g, coal.Cylinder):
            size = (float(g.radius), 2.0 * float(g.halfLength))
            shapes.append(CollisionShape(frame.name, origin, ShapeKind.CYLINDER, size))
        elif isinstance(g, coal.Sphere):
            shapes.append(CollisionShape(frame.name, origin, ShapeKind.SPHERE, (float(g.radius),)))
        else:
            raise RobotDataError(
                f"{where}: unsupported geometry {type(g).__name__}; "
                "the viewer draws meshes, boxes, cylinders and spheres."
            )
    return shapes


def _stl_triangles(path: Path) -> np.ndarray:
    """(F, 3, 3) float32 triangle corners of a binary or ASCII STL file, read by trimesh.

    ``process=False`` keeps the file's triangles as they are (no merging, no repair): the
    indexing below is ours, so the mesh does not depend on trimesh's processing defaults.
    """
    import trimesh

    try:
        mesh = trimesh.load_mesh(str(path), file_type="stl", process=False)
    except OSError as exc:
        raise RobotDataError(f"cannot read mesh {path}: {exc}") from exc
    except Exception as exc:  # trimesh raises many types; this is the library boundary
        raise RobotDataError(
            f"{path} is neither a binary nor an ASCII STL file ({type(exc).__name__}: {exc})."
        ) from exc
    vertices = np.asarray(getattr(mesh, "vertices", ()), dtype=np.float32)
    faces = np.asarray(getattr(mesh, "faces", ()), dtype=np.int64)
    if faces.ndim != 2 or faces.shape[1] != 3 or faces.shape[0] == 0:
        raise RobotDataError(f"{path} is neither a binary nor an ASCII STL file (no triangles).")
    return vertices[faces]


@functools.lru_cache(maxsize=64)
def load_stl(path: Path, scale: tuple[float, ...] = (1.0, 1.0, 1.0)) -> TriangleMesh:
    """Read an STL file into an indexed mesh; shared vertices are merged, degenerate faces dropped.

    Args:
        path: the STL file (binary or ASCII).
        scale: per-axis scale applied to the vertices (URDF ``<mesh scale>``).
    """
    corners = _stl_triangles(Path(path)) * np.asarray(scale, dtype=np.float32)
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
