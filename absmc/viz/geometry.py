"""Meshcat geometry for a robot: its visual meshes and primitives, one part each.

A :class:`Part` is one shape rigidly attached to a joint. Meshes come from the
triangles Pinocchio already loaded (coal BVH models, scale applied), sent as
binary vertex and index arrays: several times smaller than the Collada text.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
import umsgpack
from pinocchio.visualize.meshcat_visualizer import loadPrimitive

try:
    import coal
except ImportError:  # Pinocchio built without coal: no primitives nor meshes to read
    coal = None


@dataclass(frozen=True)
class Part:
    """One shape of a robot, fixed in a joint's frame.

    Attributes:
        name: Unique name inside its robot (a Meshcat path element).
        joint: Index of the Pinocchio joint it moves with (0: the fixed world).
        placement: Pose of the shape in that joint's frame, (4, 4) homogeneous [m].
        geometry: The Meshcat geometry.
        rgba: Colour and opacity, each in [0, 1].
    """

    name: str
    joint: int
    placement: np.ndarray
    geometry: mg.Geometry
    rgba: tuple[float, float, float, float]


class IndexedMesh(mg.Geometry):
    """A triangle mesh with float32 vertices and the smallest index type that fits.

    Meshcat's viewer computes the normals; ``TriangularMeshGeometry`` always sends
    32-bit indices, this sends 16-bit ones when there are fewer than 65536 vertices.

    Args:
        vertices: (n, 3) vertex positions [m].
        faces: (m, 3) vertex indices of the triangles.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        super().__init__()
        self.vertices = np.asarray(vertices, dtype=np.float32)
        index_type = np.uint16 if len(self.vertices) < 2**16 else np.uint32
        self.faces = np.asarray(faces).astype(index_type)

    def lower(self, object_data) -> dict:
        """The three.js BufferGeometry JSON, arrays as msgpack typed-array extensions."""
        if self.faces.dtype == np.uint16:
            index = {"itemSize": 1, "type": "Uint16Array", "normalized": False,
                     "array": umsgpack.Ext(0x14, self.faces.ravel().tobytes())}
        else:
            index = mg.pack_numpy_array(self.faces.ravel())
        return {
            "uuid": self.uuid,
            "type": "BufferGeometry",
            "data": {"attributes": {"position": mg.pack_numpy_array(self.vertices.T)},
                     "index": index},
        }


def material(rgba) -> mg.MeshPhongMaterial:
    """A Phong material of colour ``rgba`` (translucent when alpha < 1)."""
    r, g, b, a = (float(c) for c in rgba)
    colour = (int(r * 255) << 16) + (int(g * 255) << 8) + int(b * 255)
    if a < 1.0:
        return mg.MeshPhongMaterial(color=colour, opacity=a, transparent=True, depthWrite=False)
    return mg.MeshPhongMaterial(color=colour)


def _mesh(shape) -> IndexedMesh | None:
    if shape.num_tris == 0:
        return None
    faces = np.empty((shape.num_tris, 3), dtype=np.int64)
    for k in range(shape.num_tris):
        tri = shape.tri_indices(k)
        faces[k] = (tri[0], tri[1], tri[2])
    return IndexedMesh(shape.vertices(), faces)


def _meshcat_geometry(obj: pin.GeometryObject):
    shape = obj.geometry
    if coal is None:
        return None
    if isinstance(shape, coal.BVHModelBase):
        return _mesh(shape)
    if isinstance(shape, coal.ShapeBase):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return loadPrimitive(obj)
    return None


def visual_parts(visual_model: pin.GeometryModel | None) -> list[Part]:
    """The parts Meshcat can draw from a Pinocchio visual model.

    Geometry it cannot draw (no coal, octrees, height fields) is skipped with a
    warning; an empty list means "draw a skeleton instead".

    Args:
        visual_model: The robot's visual geometry, or ``None``.
    """
    if visual_model is None:
        return []
    parts = []
    for obj in visual_model.geometryObjects:
        geometry = _meshcat_geometry(obj)
        if geometry is None:
            warnings.warn(f"absmc.viz cannot draw geometry {obj.name!r}; skipped", stacklevel=2)
            continue
        parts.append(Part(name=obj.name.replace("/", "_"), joint=int(obj.parentJoint),
                          placement=obj.placement.homogeneous,
                          geometry=geometry, rgba=tuple(float(c) for c in obj.meshColor)))
    return parts
