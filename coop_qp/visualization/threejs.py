"""Meshcat commands as plain data: three.js JSON objects and the viewer's command dicts.

These are the dicts meshcat-python's ``lower()`` produces and the meshcat viewer's
``handle_command`` consumes (three.js object format 4.5). Building them here, without
importing meshcat, lets one scene description feed both back ends: the live viewer packs
them with msgpack for the meshcat server, the replay writer stores them as JSON in a
self-contained page. Typed arrays are numpy arrays in the dicts; each back end encodes
them (msgpack extension types, or base64 blobs).

Matrices are 4x4 numpy arrays here and column-major lists of 16 floats on the wire
(three.js ``Matrix4.fromArray``). Node paths are meshcat paths: ``/meshcat/...``.
"""

from __future__ import annotations

import uuid
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from coop_qp.visualization.meshes import TriangleMesh

Json = dict[str, Any]
_NAMESPACE = uuid.UUID("6f1c2a47-55b2-4a53-9a53-8f0c3a8e0c11")

# Element type -> msgpack extension code of the meshcat viewer's msgpack-lite decoder.
TYPED_ARRAYS: dict[np.dtype, tuple[str, int]] = {
    np.dtype(np.uint8): ("Uint8Array", 0x12),
    np.dtype(np.uint16): ("Uint16Array", 0x14),
    np.dtype(np.int32): ("Int32Array", 0x15),
    np.dtype(np.uint32): ("Uint32Array", 0x16),
    np.dtype(np.float32): ("Float32Array", 0x17),
}

# three.js constants
DOUBLE_SIDE = 2
LOOP_REPEAT = 2201


def column_major(matrix: npt.ArrayLike) -> list[float]:
    """A (4, 4) matrix as the 16 column-major floats three.js expects."""
    m = np.asarray(matrix, dtype=float)
    if m.shape != (4, 4):
        raise ValueError(f"expected a 4x4 matrix, got shape {m.shape}.")
    return m.T.ravel().tolist()


def typed(array: npt.ArrayLike, dtype: npt.DTypeLike) -> np.ndarray:
    """A flat, contiguous array of a type three.js has a typed array for."""
    a = np.ascontiguousarray(np.asarray(array, dtype=dtype).ravel())
    if a.dtype not in TYPED_ARRAYS:
        raise ValueError(f"no three.js typed array for {a.dtype}.")
    return a


def _attribute(array: np.ndarray, item_size: int) -> Json:
    return {
        "itemSize": item_size,
        "type": TYPED_ARRAYS[array.dtype][0],
        "array": array,
        "normalized": False,
    }


# --- geometries -----------------------------------------------------------------------


def box(size: npt.ArrayLike) -> Json:
    """A box centred on its node, edges ``size`` (3,) [m] along x, y, z."""
    x, y, z = (float(v) for v in np.asarray(size, dtype=float))
    return {"type": "BoxGeometry", "width": x, "height": y, "depth": z}


def cylinder(height: float, radius_top: float, radius_bottom: float, segments: int = 24) -> Json:
    """A cylinder (or cone, ``radius_top = 0``) along y, centred on its node [m]."""
    return {
        "type": "CylinderGeometry",
        "radiusTop": float(radius_top),
        "radiusBottom": float(radius_bottom),
        "height": float(height),
        "radialSegments": int(segments),
    }


def sphere(radius: float, segments: int = 16) -> Json:
    """A sphere [m]."""
    return {
        "type": "SphereGeometry",
        "radius": float(radius),
        "widthSegments": int(segments),
        "heightSegments": int(segments),
    }


def torus(radius: float, tube: float) -> Json:
    """A ring in the node's xy plane around its z axis [m]."""
    return {
        "type": "TorusGeometry",
        "radius": float(radius),
        "tube": float(tube),
        "radialSegments": 8,
        "tubularSegments": 32,
        "arc": 2 * np.pi,
    }


def plane(width: float, height: float) -> Json:
    """A rectangle in the node's xy plane, facing +z [m]."""
    return {"type": "PlaneGeometry", "width": float(width), "height": float(height)}


def triangle_mesh(mesh: TriangleMesh) -> Json:
    """An indexed buffer geometry; normals are computed by the viewer."""
    return {
        "type": "BufferGeometry",
        "data": {
            "attributes": {"position": _attribute(typed(mesh.vertices, np.float32), 3)},
            "index": _attribute(typed(mesh.faces, mesh.faces.dtype), 1),
        },
    }


def line_segments_geometry(points: npt.ArrayLike, colours: npt.ArrayLike) -> Json:
    """Line segments between consecutive pairs of ``points`` (2K, 3) [m], per-point RGB."""
    return {
        "type": "BufferGeometry",
        "data": {
            "attributes": {
                "position": _attribute(typed(points, np.float32), 3),
                "color": _attribute(typed(colours, np.float32), 3),
            }
        },
    }


# --- materials and textures -------------------------------------------------------------


def phong(
    colour: int,
    opacity: float = 1.0,
    *,
    depth_test: bool = True,
    flat: bool = False,
    shininess: float = 30.0,
) -> Json:
    """A Phong material; ``depth_test=False`` draws it over everything (an overlay)."""
    return {
        "type": "MeshPhongMaterial",
        "color": int(colour),
        "opacity": float(opacity),
        "transparent": bool(opacity < 1.0),
        "depthTest": bool(depth_test),
        "depthWrite": bool(depth_test),
        "flatShading": bool(flat),
        "shininess": float(shininess),
        "side": DOUBLE_SIDE,
    }


def line_material() -> Json:
    """A line material coloured per vertex."""
    return {"type": "LineBasicMaterial", "vertexColors": True, "linewidth": 1.0}


def text_material(text: str, font_size: int = 48) -> tuple[Json, Json]:
    """A transparent material showing ``text`` (black), and its texture.

    Uses the meshcat viewer's ``_text`` texture: the text is drawn on a 256x256 canvas.
    """
    texture = {
        "type": "_text",
        "text": text,
        "font_size": int(font_size),
        "font_face": "sans-serif",
    }
    material = {
        "type": "MeshBasicMaterial",
        "color": 0xFFFFFF,
        "transparent": True,
        "side": DOUBLE_SIDE,
        "map": None,  # filled with the texture's uuid by :func:`object_json`
    }
    return material, texture


# --- objects and commands ---------------------------------------------------------------


def object_json(
    kind: str,
    geometry: Json,
    material: Json,
    *,
    key: str,
    matrix: npt.ArrayLike | None = None,
    texture: Json | None = None,
    render_order: int = 0,
) -> Json:
    """A three.js object (``Mesh``, ``LineSegments``) with its geometry and material.

    Args:
        kind: three.js object type.
        geometry, material: from the builders above (copied, not modified).
        key: a name unique in the scene; the uuids derive from it, so a page written twice
            from the same run is byte-identical.
        matrix: (4, 4) placement of the object in its node (default identity).
        texture: a texture for ``material['map']``.
        render_order: three.js draw order; overlays use a higher one.
    """
    ids = {role: str(uuid.uuid5(_NAMESPACE, f"{key}#{role}")) for role in ("o", "g", "m", "t")}
    g = dict(geometry, uuid=ids["g"])
    m = dict(material, uuid=ids["m"])
    data: Json = {
        "metadata": {"version": 4.5, "type": "Object"},
        "geometries": [g],
        "materials": [m],
        "object": {
            "uuid": ids["o"],
            "type": kind,
            "geometry": ids["g"],
            "material": ids["m"],
            "matrix": column_major(np.eye(4) if matrix is None else matrix),
            "renderOrder": int(render_order),
        },
    }
    if texture is not None:
        data["textures"] = [dict(texture, uuid=ids["t"])]
        m["map"] = ids["t"]
    return data


def set_object(path: str, obj: Json) -> Json:
    """Command: put ``obj`` at ``path`` (replacing what was there)."""
    return {"type": "set_object", "path": path, "object": obj}


def set_transform(path: str, matrix: npt.ArrayLike) -> Json:
    """Command: place the node ``path`` in its parent (a 4x4 that may scale its axes)."""
    return {"type": "set_transform", "path": path, "matrix": column_major(matrix)}


def set_property(path: str, name: str, value: Any) -> Json:
    """Command: set a property of the node (``color`` takes RGBA in [0, 1])."""
    return {"type": "set_property", "path": path, "property": name, "value": value}


def delete(path: str) -> Json:
    """Command: remove the node ``path`` and its children."""
    return {"type": "delete", "path": path}


def track(name: str, kind: str, values: npt.ArrayLike) -> Json:
    """An animation track with one key per frame (times are frame numbers).

    Args:
        name: three.js property path relative to the node, e.g. ``.position``,
            ``.material.color``.
        kind: three.js track type: ``vector3``, ``quaternion`` or ``color``.
        values: (n_frames, k) values.
    """
    v = np.asarray(values, dtype=np.float32)
    times = np.arange(v.shape[0], dtype=np.float32)
    return {"name": name, "type": kind, "times": times, "values": typed(v, np.float32)}


def set_animation(
    clips: Sequence[tuple[str, Sequence[Json]]], fps: float, *, play: bool = True, loop: bool = True
) -> Json:
    """Command: animate nodes, one clip of tracks per node path, ``fps`` frames per second."""
    return {
        "type": "set_animation",
        "path": "",
        "animations": [
            {"path": path, "clip": {"fps": float(fps), "name": "default", "tracks": list(tracks)}}
            for path, tracks in clips
        ],
        "options": {
            "play": bool(play),
            "loopMode": LOOP_REPEAT,
            # JSON and msgpack have no infinity; 2**31 - 1 plays for years.
            "repetitions": 2**31 - 1 if loop else 1,
        },
    }
