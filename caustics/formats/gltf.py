"""The glTF export folder: a pool's scene as one glTF 2.0 binary, and its encoder.

::

    GLTFDIR/.caustics-kind      "caustics-gltf"
    GLTFDIR/pool.glb            the scene: meshes, materials, images in one buffer
    GLTFDIR/manifest.json       written last

The scene arrives as plain data (:class:`Mesh`, :class:`Material`) already in
glTF's frame (y up, metres; :mod:`caustics.exports.gltf` converts from the world's z up)
and is encoded here with pygltflib: one buffer, each buffer view 4-byte aligned,
float32 positions (with their min/max) and normals, uint32 triangle indices, each
distinct PNG stored once as an image.  The same scene gives the same bytes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pygltflib as gltf2

from caustics import __version__
from caustics.formats import FolderKind
from caustics.formats.schema import FileName
from caustics.io.atomic import write_bytes_atomic

GLB = "pool.glb"
_ALIGN = 4  # bytes: glTF requires every accessor's data to start on its component size
TRANSMISSION, IOR, VOLUME = ("KHR_materials_transmission", "KHR_materials_ior",
                             "KHR_materials_volume")


@dataclass(frozen=True)
class Material:
    """A metallic-roughness material that emits nothing: ``base_colour`` (linear RGBA
    factor) times the optional sRGB PNG ``base_colour_png``; ``ior`` makes it a clear dielectric
    (KHR_materials_transmission, KHR_materials_ior) instead of an opaque one, over
    a volume ``thickness`` m deep (KHR_materials_volume, which rasterisers such
    as three.js use to refract) if that is > 0, which passes the linear RGB
    fraction ``attenuation`` of the light through that thickness."""

    name: str
    base_colour: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    base_colour_png: bytes | None = None
    roughness: float = 1.0
    ior: float | None = None
    thickness: float = 0.0
    attenuation: tuple[float, float, float] = (1.0, 1.0, 1.0)
    extras: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Mesh:
    """One node's triangles in glTF's frame: float32 (n, 3) ``positions`` (m) and unit
    ``normals``, float32 (n, 2) ``uvs`` (origin at the image's top-left) or None,
    uint32 (m, 3) ``indices``, counter-clockwise seen from the front."""

    name: str
    positions: np.ndarray
    normals: np.ndarray
    indices: np.ndarray
    material: Material
    uvs: np.ndarray | None = None


class _Buffer:
    """The binary chunk being assembled: buffer views and accessors into it."""

    def __init__(self) -> None:
        self.parts: list[bytes] = []
        self.size = 0
        self.views: list[gltf2.BufferView] = []
        self.accessors: list[gltf2.Accessor] = []

    def view(self, data: bytes, target: int | None = None) -> int:
        self.views.append(gltf2.BufferView(buffer=0, byteOffset=self.size,
                                           byteLength=len(data), target=target))
        padded = data + b"\0" * (-len(data) % _ALIGN)
        self.parts.append(padded)
        self.size += len(padded)
        return len(self.views) - 1

    def accessor(self, array: np.ndarray, kind: str, target: int, bounds: bool = False) -> int:
        """An accessor of ``array``, one row per element of ``kind``; ``bounds`` adds
        the per-component min and max (glTF requires them for POSITION)."""
        component = gltf2.UNSIGNED_INT if array.dtype == np.uint32 else gltf2.FLOAT
        self.accessors.append(gltf2.Accessor(
            bufferView=self.view(np.ascontiguousarray(array).tobytes(), target),
            componentType=component, count=len(array), type=kind,
            min=array.min(axis=0).tolist() if bounds else None,
            max=array.max(axis=0).tolist() if bounds else None))
        return len(self.accessors) - 1

    def blob(self) -> bytes:
        return b"".join(self.parts)


class _Textures:
    """Images (each distinct PNG once) and the textures that sample them."""

    def __init__(self, buffer: _Buffer) -> None:
        self.buffer = buffer
        self.images: list[gltf2.Image] = []
        self.index: dict[bytes, int] = {}

    def info(self, png: bytes | None) -> gltf2.TextureInfo | None:
        if png is None:
            return None
        if png not in self.index:
            self.images.append(gltf2.Image(bufferView=self.buffer.view(png), mimeType="image/png"))
            self.index[png] = len(self.images) - 1
        return gltf2.TextureInfo(index=self.index[png])

    def textures(self) -> list[gltf2.Texture]:
        return [gltf2.Texture(sampler=0, source=i) for i in range(len(self.images))]


def _material(m: Material, textures: _Textures) -> gltf2.Material:
    extensions = ({TRANSMISSION: {"transmissionFactor": 1.0}, IOR: {"ior": m.ior}}
                  if m.ior is not None else {})
    if m.ior is not None and m.thickness > 0:
        extensions[VOLUME] = {"thicknessFactor": m.thickness}
        if min(m.attenuation) < 1:  # glTF: attenuationColor is what passes that distance
            extensions[VOLUME].update(attenuationDistance=m.thickness,
                                      attenuationColor=list(m.attenuation))
    return gltf2.Material(
        name=m.name, doubleSided=False, extras=m.extras, extensions=extensions,
        pbrMetallicRoughness=gltf2.PbrMetallicRoughness(
            baseColorFactor=list(m.base_colour), metallicFactor=0.0, roughnessFactor=m.roughness,
            baseColorTexture=textures.info(m.base_colour_png)))


def _primitive(mesh: Mesh, buffer: _Buffer, material: int) -> gltf2.Primitive:
    attributes = gltf2.Attributes(
        POSITION=buffer.accessor(mesh.positions, gltf2.VEC3, gltf2.ARRAY_BUFFER, bounds=True),
        NORMAL=buffer.accessor(mesh.normals, gltf2.VEC3, gltf2.ARRAY_BUFFER))
    if mesh.uvs is not None:
        attributes.TEXCOORD_0 = buffer.accessor(mesh.uvs, gltf2.VEC2, gltf2.ARRAY_BUFFER)
    indices = buffer.accessor(mesh.indices.ravel(), gltf2.SCALAR, gltf2.ELEMENT_ARRAY_BUFFER)
    return gltf2.Primitive(attributes=attributes, indices=indices, material=material)


def document(meshes: list[Mesh], extras: dict) -> gltf2.GLTF2:
    """The glTF document of ``meshes``, one node each (named as the mesh), in one
    scene whose ``extras`` are ``extras``; its binary blob holds every array and
    image."""
    buffer = _Buffer()
    textures = _Textures(buffer)
    materials = [_material(m.material, textures) for m in meshes]
    primitives = [_primitive(m, buffer, i) for i, m in enumerate(meshes)]
    used = sorted({e for m in materials for e in m.extensions})
    doc = gltf2.GLTF2(
        asset=gltf2.Asset(version="2.0", generator=f"caustics {__version__}"),
        scene=0, scenes=[gltf2.Scene(name="pool", nodes=list(range(len(meshes))), extras=extras)],
        nodes=[gltf2.Node(name=m.name, mesh=i) for i, m in enumerate(meshes)],
        meshes=[gltf2.Mesh(name=m.name, primitives=[p])
                for m, p in zip(meshes, primitives, strict=True)],
        materials=materials, textures=textures.textures(), images=textures.images,
        samplers=[gltf2.Sampler(magFilter=gltf2.LINEAR, minFilter=gltf2.LINEAR_MIPMAP_LINEAR,
                                wrapS=gltf2.CLAMP_TO_EDGE, wrapT=gltf2.CLAMP_TO_EDGE)],
        accessors=buffer.accessors, bufferViews=buffer.views,
        buffers=[gltf2.Buffer(byteLength=buffer.size)], extensionsUsed=used)
    doc.set_binary_blob(buffer.blob())
    return doc


def encode_glb(doc: gltf2.GLTF2) -> bytes:
    """The ``.glb`` file bytes of ``doc`` (JSON chunk, then its binary chunk)."""
    return b"".join(doc.save_to_bytes())


def write_glb(folder: Path, doc: gltf2.GLTF2) -> str:
    """Write ``doc`` as :data:`GLB` in ``folder`` atomically; return the file name."""
    write_bytes_atomic(folder / GLB, encode_glb(doc))
    return GLB


@dataclass(frozen=True)
class GltfFiles:
    """The export's files."""

    glb: FileName


@dataclass(frozen=True)
class NodeSize:
    """One node's mesh size."""

    vertices: int
    triangles: int


@dataclass(frozen=True)
class GltfManifest:
    """``manifest.json`` of a glTF export (besides kind and version)."""

    pool: str                        # the pool folder exported
    frame: int
    time_s: float
    files: GltfFiles
    axes: str                        # glTF's axes in the world's (exports.gltf.AXES)
    nodes: dict[str, NodeSize]       # by node name
    albedo: str                      # the albedo image, or "pool tiles"

    def names(self) -> tuple[FileName, ...]:
        """Every file the manifest names."""
        return (self.files.glb,)


# A pool's scene as one glTF binary; 2: the caustics baked into the base colour (PBR
# Neutral, SCENE_EXPOSURE), no emission.
GLTF = FolderKind("caustics-gltf", 2, "export gltf", GltfManifest,
                  "re-run caustics export gltf --out {folder}")
