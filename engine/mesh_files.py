"""Records of mesh files that trimesh's loaders do not keep: polygons and exact materials.

trimesh reads the geometry (:func:`engine.meshes.load_mesh_file`); this module reads what it
drops or rounds, straight from the file:

* the polygons of OBJ ``f`` records and PLY face lists with more than three vertices, which
  trimesh cuts into triangles (:func:`file_polygons`, matched back to trimesh's triangles by
  their corner positions, :func:`match_polygons`);
* MTL materials (:func:`read_mtl`) and glTF materials, cameras and lights
  (:func:`read_gltf_json`), whose colours trimesh stores as 8-bit integers;
* the encoded bytes of images stored in a glTF or GLB file (:func:`read_gltf_image`), which
  textures decode like image files.

Nothing here depends on the rest of the engine; errors are :class:`engine.errors.SceneError`
with the caller's ``where`` prefix (:func:`read_gltf_image`: ValueError / OSError, which the
texture reader words).
"""

from __future__ import annotations

import base64
import json
import os
import re
import struct
import urllib.parse
from pathlib import Path

import numpy as np

from .errors import SceneError

__all__ = ["file_polygons", "match_polygons", "read_gltf_image", "read_gltf_json", "read_mtl"]


def _fail(where: str, message: str) -> SceneError:
    return SceneError(f"{where}: {message}" if where else message)


# ----------------------------------------------------------------------------- polygons


def fan(polygons: list[list[int]]) -> tuple[np.ndarray, np.ndarray]:
    """Fan triangles (v0, v_i, v_i+1) of polygons given as vertex-index lists: (T, 3) int64
    and (T,) int64 the index of the polygon each came from. This is how trimesh cuts OBJ and
    PLY polygons (a quad's two triangles share the diagonal v0–v2 either way)."""
    tris, owner = [], []
    for k, poly in enumerate(polygons):
        for i in range(1, len(poly) - 1):
            tris.append((poly[0], poly[i], poly[i + 1]))
            owner.append(k)
    return np.array(tris, dtype=np.int64).reshape(-1, 3), np.array(owner, dtype=np.int64)


_WIDE_FACE = re.compile(r"^[ \t]*f(?:[ \t]++[^\s]++){4,}", re.MULTILINE)
"""An OBJ face record of four or more vertices (possessive: a triangle's record fails without
backtracking into its tokens, which halves the scan of a large file)."""


def _obj_polygons(text: str) -> tuple[np.ndarray, list[list[int]]] | None:
    """(V, 3) positions and the polygons (0-based position indices) of an OBJ text, or None
    when every face record is a triangle. Negative indices count back from the last vertex
    read so far (the OBJ rule)."""
    vertices: list[list[float]] = []
    polygons: list[list[int]] = []
    wide = False
    for line in text.splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v" and len(parts) >= 4:
            vertices.append([float(x) for x in parts[1:4]])
        elif parts[0] == "f" and len(parts) >= 4:
            n = len(vertices)
            poly = []
            for token in parts[1:]:
                i = int(token.split("/", 1)[0])
                poly.append(i - 1 if i > 0 else n + i)
            wide |= len(poly) > 3
            polygons.append(poly)
    if not wide:
        return None
    return np.array(vertices, dtype=np.float64).reshape(-1, 3), polygons


def _ply_polygons(path: str) -> tuple[np.ndarray, list[list[int]]] | None:
    """(V, 3) positions and the face lists of a PLY file (ASCII or binary), read with
    trimesh's own PLY element parser, or None when every face is a triangle."""
    from trimesh.exchange import ply

    with open(path, "rb") as fh:
        elements, is_ascii, _ = ply._parse_header(fh)
        (ply._ply_ascii if is_ascii else ply._ply_binary)(elements, fh)
    face = elements.get("face", {}).get("data")
    vertex = elements.get("vertex", {}).get("data")
    if face is None or vertex is None:
        return None
    # ASCII: dicts of arrays; binary: structured arrays whose list field is (count, indices)
    names = face.keys() if isinstance(face, dict) else face.dtype.names
    key = next((k for k in ("vertex_indices", "vertex_index") if k in names), None)
    if key is None or not all(k in (vertex.keys() if isinstance(vertex, dict)
                                    else vertex.dtype.names) for k in "xyz"):
        return None
    lists = face[key]
    if not isinstance(face, dict) and lists.dtype.names:  # binary: ('f0' count, 'f1' indices)
        lists = lists[lists.dtype.names[1]]
    if isinstance(lists, np.ndarray) and lists.dtype != object and lists.ndim == 2:
        # faces of one length: trimesh's (F, k) array (a loop over it took 1.5 s at 328k)
        if lists.shape[1] <= 3:
            return None
        polygons = lists.astype(np.int64).tolist()
    else:
        polygons = [list(map(int, np.ravel(p))) for p in lists]
        if not any(len(p) > 3 for p in polygons):
            return None
    positions = np.column_stack([np.asarray(vertex[k], dtype=np.float64) for k in "xyz"])
    return positions, polygons


def file_polygons(path: str, ext: str) -> tuple[np.ndarray, list[list[int]]] | None:
    """The file's positions and polygons (:func:`_obj_polygons`, :func:`_ply_polygons`) for
    OBJ and PLY files that have polygons of more than three vertices, else None. Any parse
    failure gives None: trimesh has read the geometry, and then each triangle is its own
    polygon."""
    try:
        if ext == ".obj":
            text = Path(path).read_bytes().decode("latin-1")
            if not _WIDE_FACE.search(text):  # a C-speed scan; most OBJ files are triangles
                return None
            return _obj_polygons(text)
        if ext == ".ply":
            return _ply_polygons(path)
    except Exception:  # trimesh accepted the file; keep its triangles as they are
        return None
    return None


def _corner_keys(points: np.ndarray) -> np.ndarray:
    """(K,) int64 ids of the distinct rows of ``points`` (K, 3) (+0.0 and −0.0 equal)."""
    rows = np.ascontiguousarray(points + 0.0)
    return np.unique(rows.view(np.dtype((np.void, 24))).ravel(), return_inverse=True)[1].ravel()


def match_polygons(vertices: np.ndarray, faces: np.ndarray, file_vertices: np.ndarray,
                   polygons: list[list[int]]) -> np.ndarray:
    """(F,) int64: for each triangle of a loaded mesh (``vertices`` (V, 3), ``faces`` (F, 3)),
    the index of the file polygon whose fan triangle (:func:`fan`) has the same three corner
    positions (in any order); a triangle no polygon explains (a loader that cut a polygon
    another way, out-of-range indices) gets a polygon of its own, numbered after the file's.

    Positions survive trimesh's loading exactly (its vertex merging keeps one of several
    equal positions), so the match is exact; coincident triangles of two polygons go to the
    first."""
    tris, owner = fan(polygons)
    n_file = len(file_vertices)
    ok = (tris >= 0).all(axis=1) & (tris < n_file).all(axis=1)
    tris, owner = tris[ok], owner[ok]
    corners = np.concatenate([np.asarray(file_vertices, dtype=np.float64)[tris].reshape(-1, 3),
                              np.asarray(vertices, dtype=np.float64)[faces].reshape(-1, 3)])
    ids = np.sort(_corner_keys(corners).reshape(-1, 3), axis=1)
    keys = _corner_keys(ids.astype(np.float64))  # one id per unordered corner triple
    file_keys, loaded_keys = keys[:len(tris)], keys[len(tris):]
    table = np.full(keys.max() + 1 if keys.size else 0, -1, dtype=np.int64)
    table[file_keys[::-1]] = owner[::-1]  # reversed: the first polygon wins
    out = table[loaded_keys] if loaded_keys.size else np.zeros(0, np.int64)
    lost = out < 0
    out[lost] = len(polygons) + np.arange(int(lost.sum()))
    return out


# ----------------------------------------------------------------------------- materials


def read_mtl(path: str | os.PathLike, where: str = "") -> dict[str, dict[str, list[str]]]:
    """The materials of an MTL file: name → {lower-case keyword → its words}, exactly as
    written (``{"kd": ["0.8", "0.1", "0.1"], "map_kd": ["wood.png"]}``); the caller converts
    and checks the values. SceneError for a file that cannot be read."""
    try:
        text = Path(path).read_bytes().decode("latin-1")
    except OSError as exc:
        raise _fail(where, f"cannot read material file '{path}' ({exc.strerror})") from None
    materials: dict[str, dict[str, list[str]]] = {}
    current: dict[str, list[str]] | None = None
    for line in text.splitlines():
        parts = line.split("#", 1)[0].split()
        if not parts:
            continue
        key = parts[0].lower()
        if key == "newmtl":
            current = materials.setdefault(" ".join(parts[1:]), {})
        elif current is not None:
            current[key] = parts[1:]
    return materials


def obj_material_library(path: str) -> tuple[str | None, list[str]]:
    """The first ``mtllib`` file an OBJ names (as written) and its ``usemtl`` names in order
    of first use."""
    library, used = None, []
    for line in Path(path).read_bytes().decode("latin-1").splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "mtllib" and library is None and len(parts) > 1:
            library = " ".join(parts[1:])
        elif parts[0] == "usemtl" and len(parts) > 1:
            name = " ".join(parts[1:])
            if name not in used:
                used.append(name)
    return library, used


_GLB_MAGIC = 0x46546C67  # "glTF"
_JSON_CHUNK = 0x4E4F534A  # "JSON"
_BIN_CHUNK = 0x004E4942  # "BIN\0"


def _gltf_chunks(raw: bytes) -> tuple[bytes, bytes | None]:
    """The JSON text and the binary chunk (None if absent) of a GLB file's bytes (glTF 2.0
    §4.4: a 12-byte header, then chunks of length, type, data, the JSON chunk first), or of
    a ``.gltf`` file (all JSON, no binary chunk). ValueError or struct.error if malformed."""
    if raw[:4] != b"glTF":
        return raw, None
    magic, _, _ = struct.unpack_from("<III", raw, 0)
    length, kind = struct.unpack_from("<II", raw, 12)
    if magic != _GLB_MAGIC or kind != _JSON_CHUNK:
        raise ValueError("no JSON chunk after the GLB header")
    text, binary = raw[20:20 + length], None
    offset = 20 + length
    if offset + 8 <= len(raw):
        bin_length, bin_kind = struct.unpack_from("<II", raw, offset)
        if bin_kind == _BIN_CHUNK:
            binary = raw[offset + 8:offset + 8 + bin_length]
    return text, binary


def read_gltf_json(path: str, where: str = "") -> dict:
    """The JSON document of a ``.gltf`` file, or of a ``.glb`` file's first chunk
    (:func:`_gltf_chunks`). SceneError if it is not there."""
    raw = Path(path).read_bytes()
    try:
        return json.loads(_gltf_chunks(raw)[0].decode("utf-8"))
    except (ValueError, struct.error, UnicodeDecodeError) as exc:
        raise _fail(where, f"cannot read the glTF JSON of '{path}' ({exc})") from None


def _data_uri_bytes(uri: str) -> bytes:
    """The bytes of a base64 ``data:`` URI (RFC 2397, as glTF writers use it)."""
    header, sep, payload = uri.partition(",")
    if not sep or not header.endswith(";base64"):
        raise ValueError("a data URI without ';base64,'")
    return base64.b64decode(payload, validate=True)


def _uri_bytes(uri: str, base: Path) -> bytes:
    """The bytes a glTF ``uri`` names: a data URI, or a file relative to ``base`` (the glTF
    file's folder; percent-escapes decoded, glTF 2.0 §3.2)."""
    if uri.startswith("data:"):
        return _data_uri_bytes(uri)
    return (base / urllib.parse.unquote(uri)).read_bytes()


def read_gltf_image(path: str | os.PathLike, index: int) -> bytes:
    """The encoded bytes (PNG or JPEG, as stored) of image ``index`` of a glTF or GLB file
    (glTF 2.0 §3.10 and §5.17): its ``bufferView``'s slice of a buffer (the GLB binary chunk
    for a buffer without ``uri``, a data URI, or a file next to the glTF), or its ``uri``
    (a data URI or a file). ValueError with a short reason for an index out of range or a
    reference that leads nowhere; OSError for an unreadable file."""
    path = Path(path)
    text, binary = _gltf_chunks(path.read_bytes())
    document = json.loads(text.decode("utf-8"))
    images = document.get("images", [])
    if not isinstance(images, list) or not 0 <= index < len(images):
        raise ValueError(f"image {index} is out of range: the file has {len(images)} "
                         f"image{'s' if len(images) != 1 else ''}")
    image = images[index]
    if not isinstance(image, dict):
        raise ValueError(f"image {index} is {image!r}, not a glTF image object")
    if isinstance(image.get("uri"), str):
        return _uri_bytes(image["uri"], path.parent)
    try:
        view = document["bufferViews"][image["bufferView"]]
        buffer = document["buffers"][view["buffer"]]
        start, length = int(view.get("byteOffset", 0)), int(view["byteLength"])
    except (KeyError, IndexError, TypeError, ValueError):
        raise ValueError(f"image {index} has neither a uri nor a valid bufferView") from None
    if "uri" in buffer:
        data = _uri_bytes(buffer["uri"], path.parent)
    elif binary is not None:
        data = binary
    else:
        raise ValueError(f"image {index}'s buffer has no uri and the file no binary chunk")
    if start < 0 or length < 0 or start + length > len(data):
        raise ValueError(f"image {index}'s bufferView (bytes {start} to {start + length}) runs "
                         f"past its buffer of {len(data)} bytes")
    return data[start:start + length]
