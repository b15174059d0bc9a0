"""A robot's URDF and its meshes, found once and read the same way by every consumer.

A robot definition names its URDF as an absolute path, a path relative to the definition
file, a ``package://NAME/...`` URI, or (the shipped robots) a path inside
``example-robot-data``'s ``robots/`` folder. Mesh URIs ``package://NAME/rest`` resolve to
``DIR/NAME/rest`` for the first folder ``DIR`` of the package search path that has it:

1. the definition's ``package_dirs`` (folders that hold ROS packages, or packages themselves),
2. the folders of ``ROS_PACKAGE_PATH`` (``os.pathsep``-separated; ROS 1),
3. ``PREFIX/share`` for each ``PREFIX`` of ``AMENT_PREFIX_PATH`` (ROS 2: an installed package
   ``NAME`` lives in ``PREFIX/share/NAME``),
4. the share folder of ``example-robot-data`` (it holds the package ``example-robot-data``).

The URDF may be a ``.xacro`` file, expanded with the definition's ``xacro_args``
(:mod:`coop_qp.arms.xacro_files`; its ``$(find PKG)`` uses the same search path).

:func:`prepare_urdf` resolves every mesh of the URDF once and writes two texts with absolute
mesh paths: one for Pinocchio (dynamics and the collision ``GeometryModel`` the viewer
draws) and one for MuJoCo. So the three views of a robot read the same files. The texts
differ only where the two libraries model a joint differently:

* ``<visual>`` elements are dropped from both: nothing draws them (the viewer and MuJoCo
  use the collision geometry), but their meshes must resolve like the others.
* Collision meshes that are not STL (``.dae``, ``.obj``, ...) are converted to binary STL
  with trimesh, once per file content (SHA-256), into the cache folder
  (``COOP_QP_CACHE_DIR``, else ``$XDG_CACHE_HOME/coop_qp``, else ``~/.cache/coop_qp``).
* Continuous joints: Pinocchio would make them unbounded revolute joints with two
  coordinates (cos, sin); coop_qp controls one angle per joint, so Pinocchio reads them as
  revolute joints whose position limits are then set to +-inf, and MuJoCo reads them as
  unlimited hinges (one coordinate). Same dynamics, the angle is not wrapped.
* Mimic joints are coupled by MuJoCo and not by Pinocchio's default parser. coop_qp drives
  every joint with its own motor, so a mimic joint must be locked (``locked_joints``); its
  ``<mimic>`` tag is then removed. An unlocked mimic joint is an error.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from coop_qp.arms.catalog import RobotDefinition
from coop_qp.arms.robot_data import robots_directory
from coop_qp.exceptions import MeshNotFoundError, RobotDataError, RobotDefinitionError

_PACKAGE = "package://"
_FILE = "file://"
_CONVERTER_VERSION = b"coop_qp-stl-1"  # part of the cache key: bump when the conversion changes


def package_search_path(definition: RobotDefinition) -> tuple[Path, ...]:
    """Folders searched for ``package://`` URIs, first match wins (see module docstring)."""
    paths = list(definition.package_dirs)
    paths += [Path(p) for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]
    ament = os.environ.get("AMENT_PREFIX_PATH", "")
    paths += [Path(p) / "share" for p in ament.split(os.pathsep) if p]
    with contextlib.suppress(RobotDataError):  # a robot of the user's own needs none
        paths.append(robots_directory().parent.parent)  # .../share, holds example-robot-data/
    unique: list[Path] = []
    for p in paths:
        if p not in unique:
            unique.append(p)
    return tuple(unique)


def _package_root(name: str, search: tuple[Path, ...]) -> Path | None:
    for folder in search:
        if (folder / name).is_dir():
            return folder / name
        if folder.name == name and folder.is_dir():  # a ROS_PACKAGE_PATH entry may be the package
            return folder
    return None


def resolve_uri(uri: str, base: Path, search: tuple[Path, ...]) -> Path | None:
    """The file a URDF names: ``package://``, ``file://``, absolute, or relative to ``base``.

    Returns None when no such file exists.
    """
    if uri.startswith(_PACKAGE):
        name, _, rest = uri[len(_PACKAGE) :].partition("/")
        root = _package_root(name, search)
        path = None if root is None else root / rest
    elif uri.startswith(_FILE):
        path = Path(uri[len(_FILE) :])
    elif "://" in uri:
        return None
    else:
        path = Path(uri) if Path(uri).is_absolute() else base / uri
    return path if path is not None and path.is_file() else None


def locate_urdf(definition: RobotDefinition) -> Path:
    """Absolute path of a definition's URDF.

    Raises:
        RobotDefinitionError: no such file; the message lists the places looked at.
    """
    where = definition.source.parent if definition.source is not None else Path.cwd()
    search = package_search_path(definition)
    found = resolve_uri(definition.urdf, where, search)
    looked = [str(where / definition.urdf)]
    if found is None and not definition.urdf.startswith(_PACKAGE):
        # The shipped definitions name a file of example-robot-data's robots/ folder.
        try:
            legacy = robots_directory() / definition.urdf
            looked.append(str(legacy))
            found = legacy if legacy.is_file() else None
        except RobotDataError:
            pass
    if found is None:
        if definition.urdf.startswith(_PACKAGE):
            looked = [f"packages in {', '.join(str(p) for p in search) or '(none)'}"]
        raise RobotDefinitionError(
            f"{definition.source}: 'urdf' = {definition.urdf!r} is not a file (looked at "
            f"{'; '.join(looked)}). Give a path relative to the robot file, an absolute path, "
            f"or package://NAME/... with the folder holding NAME in 'package_dirs'."
        )
    return found.resolve()


def cache_directory() -> Path:
    """Folder for converted meshes (see module docstring)."""
    override = os.environ.get("COOP_QP_CACHE_DIR")
    if override:
        return Path(override)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "coop_qp"


def stl_mesh(path: Path) -> Path:
    """An STL file with the geometry of mesh ``path``: itself if STL, else a cached conversion.

    Non-STL meshes (COLLADA ``.dae``, ``.obj``, ``.ply``, ...) are read with trimesh (the
    scene's node transforms and the COLLADA unit applied) and written as binary STL, named by
    the SHA-256 of the source file, so an edited mesh is converted again.

    Raises:
        RobotDataError: the file cannot be read or converted.
    """
    if path.suffix.lower() == ".stl":
        return path
    try:
        content = path.read_bytes()
    except OSError as exc:
        raise RobotDataError(f"cannot read mesh {path}: {exc}") from exc
    digest = hashlib.sha256(_CONVERTER_VERSION + content).hexdigest()
    target = cache_directory() / "meshes" / f"{digest}.stl"
    if target.is_file():
        return target
    try:
        import trimesh
    except ImportError as exc:  # a dependency, but say what to do if it was removed
        raise RobotDataError(
            f"mesh {path} is not STL and converting it needs trimesh: pip install trimesh pycollada"
        ) from exc
    try:
        mesh = trimesh.load(str(path), force="mesh")
        faces = len(getattr(mesh, "faces", ()))
        data = mesh.export(file_type="stl") if faces else b""  # type: ignore[call-arg]
    except Exception as exc:  # trimesh raises many types; this is the library boundary
        raise RobotDataError(
            f"cannot convert mesh {path} to STL with trimesh ({type(exc).__name__}: {exc}); "
            f"export it as STL and point the URDF at that file."
        ) from exc
    if not isinstance(data, bytes) or not data:
        raise RobotDataError(f"mesh {path} holds no triangles; trimesh found nothing to convert.")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_bytes(data)
        tmp.replace(target)
    except OSError as exc:  # COOP_QP_CACHE_DIR a file, read-only, /proc, a full disk
        raise RobotDataError(
            f"cannot write the converted mesh to the cache folder {target.parent} "
            f"({exc.strerror or exc}); point COOP_QP_CACHE_DIR at a writable folder."
        ) from exc
    return target


@dataclass(frozen=True)
class PreparedUrdf:
    """A URDF with its meshes resolved, as Pinocchio and MuJoCo read it.

    Attributes:
        path: the URDF file.
        package_dirs: the package search path used.
        pinocchio_xml: text for Pinocchio (continuous joints as revolute joints).
        mujoco_xml: text for MuJoCo (continuous joints kept: unlimited hinges).
        continuous_joints: names of the URDF's continuous joints.
    """

    path: Path
    package_dirs: tuple[Path, ...]
    pinocchio_xml: str
    mujoco_xml: str
    continuous_joints: tuple[str, ...]


def prepare_urdf(definition: RobotDefinition) -> PreparedUrdf:
    """Resolve the URDF and every mesh of a definition (see module docstring).

    Raises:
        RobotDefinitionError: the URDF is missing or unreadable, or an unlocked joint mimics
            another.
        MeshNotFoundError: a mesh does not resolve; names the URDF, link, URI and folders.
    """
    path = locate_urdf(definition)
    search = package_search_path(definition)
    locked = tuple(sorted(definition.locked_joints))
    xacro_args = tuple(sorted(definition.xacro_args.items()))
    return _prepare(
        path, path.stat().st_mtime_ns, search, locked, str(definition.source), xacro_args
    )


def _check_tree(root: ET.Element, path: Path, source: str) -> None:
    """Raise unless the URDF's joints make its links one tree, which Pinocchio's parser
    assumes without checking (a kinematic cycle crashed it: a segmentation fault)."""
    links = {link.get("name", "") for link in root.findall("link")}
    parent_of: dict[str, str] = {}
    for joint in root.findall("joint"):  # not the <joint> of a <transmission>
        name = joint.get("name", "")
        ends = [joint.find(k) for k in ("parent", "child")]
        parent, child = (e.get("link", "") if e is not None else "" for e in ends)
        for kind, link in (("parent", parent), ("child", child)):
            if link not in links:
                raise RobotDefinitionError(
                    f"{source}: joint {name!r} of {path.name} names {kind} link {link!r}, which "
                    f"the URDF does not define."
                )
        if child in parent_of:
            raise RobotDefinitionError(
                f"{source}: link {child!r} of {path.name} is the child of two joints (of "
                f"{parent_of[child]!r} and {parent!r}): a kinematic loop, which a URDF cannot "
                f"describe. Remove one of the joints."
            )
        parent_of[child] = parent
    for start in parent_of:
        seen = {start}
        link = start
        while link in parent_of:
            link = parent_of[link]
            if link in seen:
                raise RobotDefinitionError(
                    f"{source}: the joints of {path.name} form a cycle through link {link!r}: "
                    f"a URDF's links must make a tree. Remove the joint that closes it."
                )
            seen.add(link)
    roots = sorted(links - set(parent_of))
    if len(roots) != 1:
        raise RobotDefinitionError(
            f"{source}: {path.name} must have one root link (a link that is no joint's child); "
            f"it has {len(roots)}: {', '.join(map(repr, roots)) or 'none'}."
        )


@functools.lru_cache(maxsize=32)
def _prepare(
    path: Path,
    mtime: int,
    search: tuple[Path, ...],
    locked: tuple[str, ...],
    source: str,
    xacro_args: tuple[tuple[str, str], ...] = (),
) -> PreparedUrdf:
    del mtime  # part of the cache key only: an edited URDF is read again
    try:
        if path.suffix == ".xacro":
            from coop_qp.arms.xacro_files import expand_xacro

            root = ET.fromstring(expand_xacro(path, dict(xacro_args), search, source))
        else:
            root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise RobotDefinitionError(f"{source}: cannot read URDF {path}: {exc}") from exc
    if root.tag != "robot":
        raise RobotDefinitionError(f"{source}: {path} is not a URDF (root <{root.tag}>).")
    _check_tree(root, path, source)
    for link in root.iter("link"):
        name = link.get("name", "")
        for kind in ("visual", "collision"):
            for element in link.findall(kind):
                for mesh in element.iter("mesh"):
                    uri = mesh.get("filename", "")
                    found = resolve_uri(uri, path.parent, search)
                    if found is None:
                        raise MeshNotFoundError(path, name, uri, search)
                    if kind == "collision":
                        mesh.set("filename", str(stl_mesh(found.resolve())))
        for element in link.findall("visual"):
            link.remove(element)

    continuous = []
    for joint in root.iter("joint"):
        name = joint.get("name", "")
        mimic = joint.find("mimic")
        if mimic is not None:
            if name not in locked:
                raise RobotDefinitionError(
                    f"{source}: joint {name!r} of {path.name} mimics {mimic.get('joint')!r}. "
                    f"coop_qp drives every joint with its own motor and does not model mimic "
                    f"couplings (MuJoCo would, Pinocchio would not): lock it, e.g. "
                    f"locked_joints = {{ {name} = 0.0 }}."
                )
            joint.remove(mimic)
        if joint.get("type") == "continuous":
            continuous.append(name)
    mujoco_xml = ET.tostring(root, encoding="unicode")
    for joint in root.iter("joint"):
        if joint.get("type") == "continuous":
            joint.set("type", "revolute")
            limit = joint.find("limit")
            if limit is None:  # torque and velocity 0: Robot then asks for limits.torque
                limit = ET.SubElement(joint, "limit", effort="0", velocity="0")
            for key in ("lower", "upper"):
                limit.attrib.pop(key, None)
    return PreparedUrdf(
        path=path,
        package_dirs=search,
        pinocchio_xml=ET.tostring(root, encoding="unicode"),
        mujoco_xml=mujoco_xml,
        continuous_joints=tuple(continuous),
    )


def load_model(definition: RobotDefinition) -> pin.Model:
    """The full Pinocchio model of a definition's URDF (nothing locked, base at the origin).

    Continuous joints are revolute joints with position limits -inf and +inf.

    Raises:
        RobotDataError: Pinocchio cannot parse the URDF.
    """
    prepared = prepare_urdf(definition)
    try:
        model = pin.buildModelFromXML(prepared.pinocchio_xml)
    except (RuntimeError, ValueError) as exc:
        raise RobotDataError(f"Pinocchio cannot read {prepared.path}: {exc}") from exc
    lower = np.array(model.lowerPositionLimit, dtype=float)
    upper = np.array(model.upperPositionLimit, dtype=float)
    for name in prepared.continuous_joints:
        idx = model.joints[model.getJointId(name)].idx_q
        lower[idx], upper[idx] = -np.inf, np.inf
    model.lowerPositionLimit = lower
    model.upperPositionLimit = upper
    return model


def collision_geometry(definition: RobotDefinition) -> tuple[pin.Model, pin.GeometryModel]:
    """The full model and its collision ``GeometryModel`` (``buildGeomFromUrdfString``).

    Geometry placements are relative to their parent joint of the returned (full) model;
    mesh paths are absolute STL files, scales as the URDF gives them.

    Raises:
        RobotDataError: Pinocchio (coal) cannot build the geometry.
    """
    prepared = prepare_urdf(definition)
    model = load_model(definition)
    try:
        geometry = pin.buildGeomFromUrdfString(
            model,
            prepared.pinocchio_xml,
            pin.GeometryType.COLLISION,
            package_dirs=[str(p) for p in prepared.package_dirs],
        )
    except (RuntimeError, ValueError) as exc:
        raise RobotDataError(
            f"Pinocchio cannot build the collision geometry of {prepared.path}: {exc}"
        ) from exc
    return model, geometry
