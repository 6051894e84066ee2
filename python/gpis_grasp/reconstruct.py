"""``gpis-grasp reconstruct``: a watertight mesh, with the posterior std per vertex, from a cloud.

Reads a point cloud (PLY, PCD, XYZ/TXT, NPY), estimates and orients normals when the file has
none, fits a GPIS with :func:`gpis_grasp.fit.fit_shape`, evaluates its mean on a grid (in chunks,
optionally on Dask), extracts the zero level set by marching cubes and writes the mesh (PLY with
a vertex property ``std``, or OBJ with a sidecar ``MESH.std.npy``) and a PNG preview coloured by
the std. See docs/reconstruct.md.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

__all__ = [
    "Cloud",
    "estimate_normals",
    "read_cloud",
    "reconstruct",
    "write_cloud",
    "write_mesh",
]

#: at least this many points: fewer cannot pin down a closed surface (and k-NN PCA needs them)
MIN_POINTS = 10
#: neighbours for the PCA normals and the orientation graph
NORMAL_NEIGHBOURS = 12
#: grid points per task and per in-process chunk of the grid evaluation
CHUNK = 32768
#: names a PLY vertex property or a PCD field may use for the per-point noise std
NOISE_NAMES = ("noise", "std", "sigma", "noise_std")
CLOUD_SUFFIXES = (".ply", ".pcd", ".xyz", ".txt", ".npy")
MESH_SUFFIXES = (".ply", ".obj")


@dataclass(frozen=True)
class Cloud:
    """A point cloud: points (N, 3); normals (N, 3) or None; noise (N,) value-noise std (in the
    points' unit) or None."""

    points: np.ndarray
    normals: np.ndarray | None = None
    noise: np.ndarray | None = None


# --- reading ---------------------------------------------------------------------------------

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip


def _read_ply(path: Path) -> dict[str, np.ndarray]:
    """The vertex element of a PLY file (ascii, binary_little_endian or binary_big_endian) as
    {property name: (N,) float64}."""
    with open(path, "rb") as f:
        if f.readline().strip() != b"ply":
            raise ValueError(f"{path}: not a PLY file (no 'ply' magic line)")
        fmt = None
        elements: list[tuple[str, int, list[tuple[str, str | None, str]]]] = []
        while True:
            line = f.readline()
            if not line:
                raise ValueError(f"{path}: PLY header has no end_header")
            words = line.decode("ascii", "replace").split()
            if not words or words[0] in ("comment", "obj_info"):
                continue
            if words[0] == "end_header":
                break
            if words[0] == "format" and len(words) >= 2:
                fmt = words[1]
            elif words[0] == "element" and len(words) == 3:
                elements.append((words[1], int(words[2]), []))
            elif words[0] == "property" and elements:
                if words[1] == "list" and len(words) == 5:
                    elements[-1][2].append((words[4], words[2], words[3]))
                elif len(words) == 3 and words[1] in _PLY_TYPES:
                    elements[-1][2].append((words[2], None, words[1]))
                else:
                    raise ValueError(f"{path}: PLY property line not understood: {line!r}")
        if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
            raise ValueError(f"{path}: PLY format {fmt!r} not supported")
        names = [e[0] for e in elements]
        if "vertex" not in names:
            raise ValueError(f"{path}: PLY file has no vertex element")
        order = "<" if fmt == "binary_little_endian" else ">"
        for name, count, props in elements:
            lists = any(p[1] is not None for p in props)
            if fmt == "ascii":
                rows = [f.readline() for _ in range(count)]
                if name != "vertex":
                    continue
                if lists:
                    raise ValueError(f"{path}: PLY vertex element with list properties")
                text = b"".join(rows).decode("ascii", "replace")
                data = np.array(text.split(), dtype=np.float64)
                if data.size != count * len(props):
                    raise ValueError(
                        f"{path}: PLY vertex data has {data.size} numbers, expected "
                        f"{count} x {len(props)}"
                    )
                data = data.reshape(count, len(props))
                return {p[0]: data[:, i] for i, p in enumerate(props)}
            if lists:
                if name == "vertex":
                    raise ValueError(f"{path}: PLY vertex element with list properties")
                # Elements with lists (faces) before the vertices: their size is only known by
                # reading them through.
                for _ in range(count):
                    for _pname, ctype, vtype in props:
                        if ctype is None:
                            f.read(np.dtype(_PLY_TYPES[vtype]).itemsize)
                        else:
                            n = int(
                                np.frombuffer(
                                    f.read(np.dtype(_PLY_TYPES[ctype]).itemsize),
                                    order + _PLY_TYPES[ctype],
                                )[0]
                            )
                            f.read(n * np.dtype(_PLY_TYPES[vtype]).itemsize)
                continue
            dtype = np.dtype([(p[0], order + _PLY_TYPES[p[2]]) for p in props])
            raw = f.read(dtype.itemsize * count)
            if name != "vertex":
                continue
            if len(raw) < dtype.itemsize * count:
                raise ValueError(
                    f"{path}: PLY file ends early: {len(raw) // dtype.itemsize} of {count} vertices"
                )
            rec = np.frombuffer(raw, dtype=dtype)
            return {p[0]: rec[p[0]].astype(np.float64) for p in props}
    raise AssertionError("unreachable")


#: (PCD TYPE, SIZE) -> numpy type
_PCD_TYPES = {(t, s): f"{'f' if t == 'F' else t.lower()}{s}" for t in "FIU" for s in (1, 2, 4, 8)}
del _PCD_TYPES[("F", 1)], _PCD_TYPES[("F", 2)]


def _read_pcd(path: Path) -> dict[str, np.ndarray]:
    """The fields of a PCD file (DATA ascii or binary) as {field name: (N,) float64}; a field of
    COUNT > 1 keeps its first component."""
    header: dict[str, list[str]] = {}
    with open(path, "rb") as f:
        while True:
            line = f.readline()
            if not line:
                raise ValueError(f"{path}: PCD header has no DATA line")
            words = line.decode("ascii", "replace").split()
            if not words or words[0].startswith("#"):
                continue
            header[words[0].upper()] = words[1:]
            if words[0].upper() == "DATA":
                break
        fields = header.get("FIELDS", [])
        size = [int(s) for s in header.get("SIZE", [])]
        types = header.get("TYPE", [])
        counts = [int(c) for c in header.get("COUNT", ["1"] * len(fields))]
        if not fields or not (len(fields) == len(size) == len(types) == len(counts)):
            raise ValueError(f"{path}: PCD header's FIELDS, SIZE, TYPE, COUNT do not match")
        n = (
            int(header["POINTS"][0])
            if "POINTS" in header
            else int(
                np.prod([int(v) for v in header.get("WIDTH", ["0"]) + header.get("HEIGHT", ["1"])])
            )
        )
        kind = header["DATA"][0].lower() if header["DATA"] else ""
        if kind == "ascii":
            data = np.array(f.read().decode("ascii", "replace").split(), dtype=np.float64)
            width = sum(counts)
            if data.size != n * width:
                raise ValueError(
                    f"{path}: PCD data has {data.size} numbers, expected {n} x {width}"
                )
            data = data.reshape(n, width)
            starts = np.cumsum([0, *counts])[:-1]
            return {name: data[:, s] for name, s in zip(fields, starts)}
        if kind != "binary":
            raise ValueError(f"{path}: PCD DATA {kind!r} not supported (ascii or binary)")
        try:
            dtype = np.dtype(
                [
                    (name, "<" + _PCD_TYPES[(t.upper(), s)], (c,))
                    for name, s, t, c in zip(fields, size, types, counts)
                ]
            )
        except KeyError as e:
            raise ValueError(f"{path}: PCD field type {e.args[0]} not supported") from None
        raw = f.read(dtype.itemsize * n)
        if len(raw) < dtype.itemsize * n:
            raise ValueError(f"{path}: PCD file ends early: {len(raw) // dtype.itemsize} of {n}")
        rec = np.frombuffer(raw, dtype=dtype)
        return {name: rec[name][:, 0].astype(np.float64) for name in fields}


def _from_columns(path: Path, a: np.ndarray) -> Cloud:
    if a.ndim != 2 or a.shape[1] not in (3, 6, 7):
        raise ValueError(
            f"{path}: array of shape {a.shape}: expected N x 3 (x y z), N x 6 (with normals) or "
            "N x 7 (and the noise std)"
        )
    normals = a[:, 3:6] if a.shape[1] >= 6 else None
    noise = a[:, 6] if a.shape[1] == 7 else None
    return Cloud(a[:, :3], normals, noise)


def _from_fields(path: Path, fields: dict[str, np.ndarray], normal_names: tuple) -> Cloud:
    missing = [k for k in "xyz" if k not in fields]
    if missing:
        raise ValueError(f"{path}: no {', '.join(missing)} among its fields {sorted(fields)}")
    points = np.stack([fields[k] for k in "xyz"], axis=1)
    have = [k in fields for k in normal_names]
    if any(have) and not all(have):
        raise ValueError(
            f"{path}: has {[k for k, h in zip(normal_names, have) if h]} but not all of "
            f"{list(normal_names)}: normals need three components"
        )
    normals = np.stack([fields[k] for k in normal_names], axis=1) if all(have) else None
    noise = next((fields[k] for k in NOISE_NAMES if k in fields), None)
    return Cloud(points, normals, noise)


def read_cloud(path: str | os.PathLike) -> Cloud:
    """The cloud in a .ply, .pcd, .xyz, .txt or .npy file, checked: ValueError naming the file
    when it is missing or unreadable, of another kind, has rows with NaN or inf (it says how
    many), fewer than MIN_POINTS points, normals of zero length or a negative noise."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in CLOUD_SUFFIXES:
        raise ValueError(
            f"{path}: unknown point-cloud extension {path.suffix!r}: expected one of "
            f"{', '.join(CLOUD_SUFFIXES)}"
        )
    if not path.exists():
        raise ValueError(f"{path}: no such file")
    if not path.is_file():
        raise ValueError(f"{path}: not a file")
    try:
        if suffix == ".ply":
            cloud = _from_fields(path, _read_ply(path), ("nx", "ny", "nz"))
        elif suffix == ".pcd":
            cloud = _from_fields(path, _read_pcd(path), ("normal_x", "normal_y", "normal_z"))
        elif suffix == ".npy":
            a = np.load(path, allow_pickle=False)
            if not np.issubdtype(a.dtype, np.number) or np.iscomplexobj(a):
                raise ValueError(f"{path}: array of {a.dtype}: expected real numbers")
            cloud = _from_columns(path, np.asarray(a, dtype=np.float64))
        else:
            text = path.read_text().replace(",", " ")
            rows = [r.split() for r in text.splitlines()]
            rows = [r for r in rows if r and not r[0].startswith(("#", "//"))]
            widths = {len(r) for r in rows}
            if len(widths) > 1:
                raise ValueError(f"{path}: rows have different numbers of columns {sorted(widths)}")
            try:
                a = np.array(rows, dtype=np.float64).reshape(len(rows), -1 if rows else 3)
            except ValueError as e:
                raise ValueError(f"{path}: not a table of numbers ({e})") from None
            cloud = _from_columns(path, a)
    except (OSError, EOFError) as e:
        raise ValueError(f"{path}: cannot read: {getattr(e, 'strerror', None) or e}") from None
    except ValueError as e:  # from numpy or int() on a malformed header: say which file
        if str(path) in str(e):
            raise
        raise ValueError(f"{path}: malformed {suffix[1:].upper()} file: {e}") from None
    return _checked(path, cloud)


def _checked(path: Path, cloud: Cloud) -> Cloud:
    cols = [cloud.points]
    cols += [] if cloud.normals is None else [cloud.normals]
    cols += [] if cloud.noise is None else [cloud.noise[:, None]]
    bad = ~np.all(np.isfinite(np.hstack(cols)), axis=1)
    if np.any(bad):
        first = int(np.argmax(bad))
        raise ValueError(
            f"{path}: {int(bad.sum())} of {len(bad)} rows hold NaN or inf (the first is row "
            f"{first}); remove them"
        )
    n = len(cloud.points)
    if n < MIN_POINTS:
        raise ValueError(f"{path}: {n} points: reconstruct needs at least {MIN_POINTS}")
    if cloud.normals is not None:
        zero = np.linalg.norm(cloud.normals, axis=1) == 0.0
        if np.any(zero):
            raise ValueError(f"{path}: {int(zero.sum())} normals have zero length")
    if cloud.noise is not None and np.any(cloud.noise < 0.0):
        raise ValueError(f"{path}: {int(np.sum(cloud.noise < 0.0))} noise values are negative")
    return Cloud(
        np.ascontiguousarray(cloud.points),
        None if cloud.normals is None else np.ascontiguousarray(cloud.normals),
        None if cloud.noise is None else np.ascontiguousarray(cloud.noise),
    )


def write_cloud(path: str | os.PathLike, cloud: Cloud, binary: bool = True) -> None:
    """Writes a cloud in the format of path's extension (the inverse of :func:`read_cloud`):
    PLY and PCD binary (little-endian) or ASCII, XYZ/TXT as columns, NPY as N x 3, 6 or 7."""
    path = Path(path)
    suffix = path.suffix.lower()
    cols = [cloud.points]
    names = ["x", "y", "z"]
    if cloud.normals is not None:
        cols.append(cloud.normals)
        names += ["nx", "ny", "nz"] if suffix != ".pcd" else ["normal_x", "normal_y", "normal_z"]
    if cloud.noise is not None:
        if cloud.normals is None and suffix in (".xyz", ".txt", ".npy"):
            raise ValueError(f"{path}: a noise column needs normals in the {suffix} format")
        cols.append(np.asarray(cloud.noise)[:, None])
        names.append("noise")
    a = np.hstack(cols).astype(np.float64)
    n = len(a)
    with _atomic(path) as f:
        if suffix == ".npy":
            np.save(f, a)
        elif suffix in (".xyz", ".txt"):
            np.savetxt(f, a, fmt="%.17g")
        elif suffix == ".ply":
            fmt = "binary_little_endian" if binary else "ascii"
            head = [f"ply\nformat {fmt} 1.0\nelement vertex {n}\n"]
            head += [f"property double {k}\n" for k in names]
            f.write(("".join(head) + "end_header\n").encode("ascii"))
            if binary:
                f.write(np.ascontiguousarray(a, dtype="<f8").tobytes())
            else:
                np.savetxt(f, a, fmt="%.17g")
        elif suffix == ".pcd":
            k = len(names)
            f.write(
                (
                    f"# .PCD v0.7\nVERSION 0.7\nFIELDS {' '.join(names)}\n"
                    f"SIZE {' '.join(['8'] * k)}\nTYPE {' '.join(['F'] * k)}\n"
                    f"COUNT {' '.join(['1'] * k)}\nWIDTH {n}\n"
                    f"HEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\n"
                    f"DATA {'binary' if binary else 'ascii'}\n"
                ).encode("ascii")
            )
            if binary:
                f.write(np.ascontiguousarray(a, dtype="<f8").tobytes())
            else:
                np.savetxt(f, a, fmt="%.17g")
        else:
            raise ValueError(f"{path}: unknown point-cloud extension {path.suffix!r}")


# --- normals ---------------------------------------------------------------------------------


def estimate_normals(points: np.ndarray, k: int = NORMAL_NEIGHBOURS) -> np.ndarray:
    """Unit normals (N, 3) of points (N, 3), oriented outwards.

    Each normal is the direction of least variance of the point's k nearest neighbours (PCA).
    Orientation is propagated along a minimum spanning tree of the k-NN graph whose edge weights
    are 1 - |n_i . n_j| (Hoppe et al. 1992), so it follows the surface around concave parts
    where "away from the centroid" would be wrong; each connected part of the graph starts from
    its point farthest from the cloud's centroid, whose normal points away from the centroid."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import (
        breadth_first_order,
        connected_components,
        minimum_spanning_tree,
    )
    from scipy.spatial import cKDTree

    p = np.asarray(points, dtype=np.float64)
    n = len(p)
    k = int(min(k, n - 1))
    _, idx = cKDTree(p).query(p, k=k + 1)
    nb = p[idx]  # (N, k+1, 3), the point itself included
    centred = nb - nb.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", centred, centred)
    _, vecs = np.linalg.eigh(cov)
    normals = vecs[:, :, 0]  # eigenvalues ascending: the least-variance direction
    rows = np.repeat(np.arange(n), k)
    cols = idx[:, 1:].ravel()
    # Weights must be > 0: a zero would be read as "no edge" by the sparse graph.
    w = 1.0 - np.abs(np.einsum("ij,ij->i", normals[rows], normals[cols])) + 1e-6
    graph = coo_matrix((w, (rows, cols)), shape=(n, n)).tocsr()
    graph = graph.maximum(graph.T)
    tree = minimum_spanning_tree(graph)
    tree = tree.maximum(tree.T)
    centre = p.mean(axis=0)
    radial = np.linalg.norm(p - centre, axis=1)
    n_parts, labels = connected_components(tree, directed=False)
    for part in range(n_parts):
        members = np.nonzero(labels == part)[0]
        seed = int(members[np.argmax(radial[members])])
        if np.dot(normals[seed], p[seed] - centre) < 0.0:
            normals[seed] = -normals[seed]
        order, pred = breadth_first_order(tree, seed, directed=False, return_predecessors=True)
        for i in order[1:]:  # parents come before their children in breadth-first order
            if np.dot(normals[i], normals[pred[i]]) < 0.0:
                normals[i] = -normals[i]
    return normals


# --- writing ---------------------------------------------------------------------------------


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextmanager
def _atomic(path: Path) -> Iterator[IO[bytes]]:
    """A binary file that becomes path only when the block ends without an exception: written
    to a temporary file in the same directory, then os.replace'd (so readers never see half a
    file and a failure leaves nothing)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or ".")
    try:
        with os.fdopen(fd, "wb") as f:
            yield f
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it 0600; a plain open() would not
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_mesh(
    path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray, std: np.ndarray
) -> list[Path]:
    """Writes vertices (V, 3), faces (F, 3) and the per-vertex std (V,) atomically: PLY (binary
    little-endian, vertex properties x y z std as float) or OBJ with the std in a sidecar
    PATH.std.npy (OBJ has no standard per-vertex scalar). Returns the paths written."""
    path = Path(path)
    v = np.asarray(vertices, dtype=np.float64)
    fc = np.asarray(faces, dtype=np.int64)
    s = np.asarray(std, dtype=np.float64)
    suffix = path.suffix.lower()
    if suffix == ".ply":
        with _atomic(path) as f:
            f.write(
                (
                    f"ply\nformat binary_little_endian 1.0\nelement vertex {len(v)}\n"
                    "property float x\nproperty float y\nproperty float z\nproperty float std\n"
                    f"element face {len(fc)}\nproperty list uchar int vertex_indices\nend_header\n"
                ).encode("ascii")
            )
            vert = np.empty(len(v), dtype=[("p", "<f4", (3,)), ("s", "<f4")])
            vert["p"], vert["s"] = v, s
            f.write(vert.tobytes())
            face = np.empty(len(fc), dtype=[("n", "u1"), ("i", "<i4", (3,))])
            face["n"], face["i"] = 3, fc
            f.write(face.tobytes())
        return [path]
    if suffix == ".obj":
        side = path.with_name(path.name + ".std.npy")
        with _atomic(side) as g:
            np.save(g, s.astype(np.float32))
        try:
            with _atomic(path) as f:
                f.write(
                    f"# {len(v)} vertices, {len(fc)} faces; per-vertex std in {side.name}\n".encode(
                        "ascii"
                    )
                )
                np.savetxt(f, v, fmt="v %.7g %.7g %.7g")
                np.savetxt(f, fc + 1, fmt="f %d %d %d")
        except BaseException:
            side.unlink(missing_ok=True)
            raise
        return [path, side]
    raise ValueError(f"{path}: unknown mesh extension {path.suffix!r}: expected .ply or .obj")


def write_preview(
    path: str | os.PathLike,
    vertices: np.ndarray,
    faces: np.ndarray,
    std: np.ndarray,
    title: str = "",
) -> None:
    """A PNG of the mesh from two sides, faces coloured by the mean std of their vertices (on a
    log scale from the 1st to the 99th percentile, so a few outliers do not flatten it) and
    shaded by their angle to a light from the viewer."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    v, fc, s = np.asarray(vertices), np.asarray(faces), np.asarray(std)
    tri = v[fc]
    face_std = s[fc].mean(axis=1)
    lo_s, hi_s = (float(q) for q in np.percentile(s, [1.0, 99.0]))
    hi_s = max(hi_s, lo_s * (1 + 1e-6) + 1e-15)
    # The std spans decades (small on the data, large where the surface is guessed): log scale.
    if lo_s > 0.0:
        norm: Any = matplotlib.colors.LogNorm(vmin=lo_s, vmax=hi_s)
    else:
        norm = matplotlib.colors.Normalize(vmin=lo_s, vmax=hi_s)
    cmap = matplotlib.colormaps["viridis"]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
    lo, hi = v.min(axis=0), v.max(axis=0)
    centre, half = (lo + hi) / 2, float(np.max(hi - lo)) / 2 * 1.05
    fig = plt.figure(figsize=(10, 5), layout="constrained")
    for i, azim in enumerate((-60.0, 120.0)):
        ax = fig.add_subplot(1, 2, i + 1, projection="3d")
        el, az = np.radians(25.0), np.radians(azim)
        towards_viewer = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        shade = 0.35 + 0.65 * np.clip(fn @ towards_viewer, 0.0, 1.0)
        colours = cmap(norm(face_std))
        colours[:, :3] *= shade[:, None]
        ax.add_collection3d(
            Poly3DCollection(tri, facecolors=colours, edgecolors="none", linewidths=0)
        )
        for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
            setter(c - half, c + half)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=25.0, azim=azim)
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.set_zlabel("z")
    fig.colorbar(
        matplotlib.cm.ScalarMappable(norm=norm, cmap=cmap),
        ax=fig.axes,
        shrink=0.7,
        extend="both",
        label="posterior std of f (about a distance)",
    )
    if title:
        fig.suptitle(title)
    try:
        with _atomic(Path(path)) as f:
            fig.savefig(f, format="png", dpi=110)
    finally:
        plt.close(fig)


# --- evaluation ------------------------------------------------------------------------------


def _values(prediction: Any, std: bool) -> np.ndarray:
    """The prediction's mean, or its standard deviation (std)."""
    if std:
        return np.sqrt(np.maximum(np.asarray(prediction.variance), 0.0))
    return np.asarray(prediction.mean)


def _chunk(potential: Any, points: np.ndarray, std: bool) -> np.ndarray:
    return _values(potential.predict(points, gradient=False, variance=std), std)


def _evaluate(
    potential: Any,
    points: np.ndarray,
    std: bool,
    client: Any,
    desc: str,
    progress: bool,
) -> np.ndarray:
    """The potential's posterior mean (or, with std, standard deviation) at points: in chunks,
    on the Dask client's workers (the potential sent once to each) or, with client None, here;
    a TiledGPIS tile by tile (each tile fitted where it is evaluated)."""
    from tqdm.auto import tqdm

    from gpis_grasp.tiled_gpis import TiledGPIS

    with tqdm(
        total=len(points), desc=desc, unit="pt", unit_scale=True, disable=not progress, leave=False
    ) as bar:
        if isinstance(potential, TiledGPIS):
            p = potential.predict(
                points, gradient=False, variance=std, client=client, progress=bar.update
            )
            return _values(p, std)
        starts = range(0, len(points), CHUNK)
        chunks = [np.ascontiguousarray(points[s : s + CHUNK]) for s in starts]
        out: list[np.ndarray | None] = [None] * len(chunks)
        if client is None:
            for i, c in enumerate(chunks):
                out[i] = _chunk(potential, c, std)
                bar.update(len(c))
        else:
            from distributed import as_completed

            remote = client.scatter(potential, broadcast=True)
            n = len(chunks)
            futures = client.map(_chunk, [remote] * n, chunks, [std] * n, pure=False)
            index = {f.key: i for i, f in enumerate(futures)}
            for fut in as_completed(futures):
                i = index[fut.key]
                out[i] = fut.result()
                bar.update(len(chunks[i]))
    return np.concatenate(out) if out else np.zeros(0)


def grid_for(points: np.ndarray, resolution: int, margin: float = 0.1) -> tuple[np.ndarray, ...]:
    """Axes of a grid of cubic voxels over the points' bounding box grown by margin times its
    longest side (and at least two voxels) per side, resolution points along the longest axis."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    extent = float(np.max(hi - lo))
    step = extent * (1.0 + 2.0 * margin) / (resolution - 1)
    pad = max(margin * extent, 2.0 * step)
    lo, hi = lo - pad, hi + pad
    counts = np.ceil((hi - lo) / step).astype(int) + 1
    centre = (lo + hi) / 2
    return tuple(centre[k] + (np.arange(counts[k]) - (counts[k] - 1) / 2) * step for k in range(3))


@dataclass
class Result:
    """What :func:`reconstruct` made: the mesh, its std per vertex, the fit, timings in s."""

    vertices: np.ndarray
    faces: np.ndarray
    std: np.ndarray
    gp: Any
    normals_estimated: bool
    watertight: bool
    seconds: dict[str, float]


def reconstruct(
    cloud: Cloud,
    noise: float | None = None,
    method: str = "auto",
    resolution: int = 64,
    client: Any = None,
    progress: bool = False,
) -> Result:
    """A closed mesh of the zero level set of fit_shape(cloud) on a grid of cubic voxels,
    resolution along the cloud's longest side, with the posterior std at each vertex.
    noise: value-noise std for every point (in the cloud's unit), or None for the cloud's
    per-point noise, else a quarter of the median nearest-neighbour spacing."""
    import trimesh
    from scipy.spatial import cKDTree
    from skimage import measure
    from tqdm.auto import tqdm

    from gpis_grasp.fit import fit_shape

    if resolution < 8:
        raise ValueError(f"--resolution must be at least 8, got {resolution}")
    if noise is not None and not (np.isfinite(noise) and noise > 0.0):
        raise ValueError(f"--noise must be a positive number, got {noise}")
    seconds: dict[str, float] = {}
    # One bar over the steps (the fit is one call that cannot report its own progress), with a
    # bar per chunked evaluation below it.
    steps = tqdm(total=5, desc="reconstruct", unit="step", disable=not progress)
    t = time.perf_counter()

    def done(name: str, following: str) -> None:
        nonlocal t
        seconds[name] = time.perf_counter() - t
        steps.update(1)
        steps.set_postfix_str(following)
        t = time.perf_counter()

    steps.set_postfix_str("normals")
    p = cloud.points
    estimated = cloud.normals is None
    normals = estimate_normals(p) if estimated else cloud.normals
    if noise is not None:
        sigma: Any = float(noise)
    elif cloud.noise is not None:
        sigma = cloud.noise
    else:
        sigma = None
    spacing = float(np.median(cKDTree(p).query(p, k=2)[0][:, 1]))
    if sigma is None:
        sigma = 0.25 * spacing
    # A noise of 0 (allowed in a file) would make the Gram matrix singular for duplicated points.
    sigma = np.maximum(sigma, 1e-3 * spacing + 1e-12)
    done("normals", f"fit ({len(p)} points, {method})")

    # estimated normals may point in on a thin part, where the winding number would then say
    # the wrong side: the dense fit is not told the side from them
    gp = fit_shape(p, normals, value_noise=np.square(sigma), method=method, winding=not estimated)
    done("fit", "grid")

    axes = grid_for(p, resolution)
    mesh = np.meshgrid(*axes, indexing="ij")
    grid = np.stack([m.ravel() for m in mesh], axis=1)
    values = _evaluate(gp, grid, False, client, "grid", progress)
    values = values.reshape([len(a) for a in axes])
    # The box's faces are made outside, so the level set is closed even where the estimate
    # crosses the box (there the mesh follows the box).
    tiny = 1e-9 * float(np.max(np.abs(values)) or 1.0)
    for k in range(3):
        sl = [slice(None)] * 3
        for end in (0, -1):
            sl[k] = end
            values[tuple(sl)] = np.maximum(values[tuple(sl)], tiny)
    if values.min() >= 0.0:
        steps.close()
        raise ValueError("the fitted surface has no inside on the grid: try a finer --resolution")
    done("grid", "marching cubes")

    step = tuple(float(a[1] - a[0]) for a in axes)
    verts, faces, _, _ = measure.marching_cubes(values, 0.0, spacing=step)
    verts = verts + np.array([a[0] for a in axes])
    tm = trimesh.Trimesh(verts, faces, process=True)
    tm.update_faces(tm.nondegenerate_faces())
    tm.remove_unreferenced_vertices()
    verts, faces = np.asarray(tm.vertices), np.asarray(tm.faces, dtype=np.int64)
    done("mesh", "std at the vertices")

    std = _evaluate(gp, np.ascontiguousarray(verts), True, client, "std", progress)
    done("std", "")
    steps.close()
    return Result(verts, faces, std, gp, estimated, bool(tm.is_watertight), seconds)


# --- command line ----------------------------------------------------------------------------


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "cloud",
        type=Path,
        help="point cloud: .ply (ascii or binary; x y z, optional nx ny nz and a per-point "
        f"noise std property named one of {', '.join(NOISE_NAMES)}), .pcd (ascii or binary; "
        "x y z, optional normal_x normal_y normal_z), .xyz/.txt (3 or 6 columns, optional 7th "
        "= noise std) or .npy (N x 3, 6 or 7)",
    )
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        required=True,
        metavar="MESH",
        help="mesh to write: .ply (with a float vertex property 'std') or .obj (with the std "
        "per vertex in MESH.std.npy)",
    )
    p.add_argument(
        "--noise",
        type=float,
        default=None,
        metavar="SIGMA",
        help="value-noise std of every point, in the cloud's unit (default: the file's per-point "
        "noise, else a quarter of the median nearest-neighbour spacing; the fit may raise it)",
    )
    p.add_argument(
        "--method",
        choices=("auto", "exact", "sparse", "tiled"),
        default="auto",
        help="GP: exact, sparse (local GPs blended, for large clouds), tiled (the sparse one "
        "in tiles fitted apart, for clouds one process cannot hold) or auto (sparse above "
        "1000 points, tiled above 200000)",
    )
    p.add_argument(
        "--resolution",
        type=int,
        default=64,
        help="marching-cubes grid points along the cloud's longest side (cubic voxels, over "
        "its bounding box with a 10%% margin)",
    )
    p.add_argument(
        "--preview",
        type=Path,
        default=None,
        metavar="PNG",
        help="PNG preview coloured by the std (default: MESH with the extension .png)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=1,
        help="grid evaluation (and a tiled GP's tiles) on a Dask LocalCluster of this many "
        "processes when > 1 (1: in this process)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        help="address of a running Dask scheduler (e.g. tcp://HOST:8786) for the grid "
        "evaluation and a tiled GP's tiles (default: --workers decides)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.epilog = (
        "Normals missing from the file are estimated by PCA of each point's "
        f"{NORMAL_NEIGHBOURS} nearest neighbours and oriented by propagation along a minimum "
        "spanning tree of the neighbour graph, starting from the point farthest from the "
        "centroid, whose normal points away from it."
    )


def run(args: argparse.Namespace) -> int:
    out: Path = args.output
    if out.suffix.lower() not in MESH_SUFFIXES:
        raise ValueError(f"{out}: unknown mesh extension {out.suffix!r}: expected .ply or .obj")
    if not out.parent.is_dir():
        raise ValueError(f"{out}: directory {out.parent} does not exist")
    preview = args.preview if args.preview is not None else out.with_suffix(".png")
    if preview.suffix.lower() != ".png":
        raise ValueError(f"--preview {preview}: expected a .png file")
    if not preview.parent.is_dir():
        raise ValueError(f"--preview {preview}: directory {preview.parent} does not exist")
    if args.workers < 1:
        raise ValueError(f"--workers must be at least 1, got {args.workers}")
    cloud = read_cloud(args.cloud)
    progress = not args.no_progress
    start = time.perf_counter()
    client = cluster = None
    if args.scheduler or args.workers > 1:
        from gpis_grasp.experiments.runner import _make_client

        client, cluster = _make_client(args.workers, args.scheduler, 1, True)
    try:
        result = reconstruct(cloud, args.noise, args.method, args.resolution, client, progress)
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    kind = type(result.gp).__name__
    written = write_mesh(out, result.vertices, result.faces, result.std)
    try:
        write_preview(
            preview,
            result.vertices,
            result.faces,
            result.std,
            title=f"{args.cloud.name}: {len(cloud.points)} points, {kind}",
        )
    except BaseException:
        for w in written:
            w.unlink(missing_ok=True)
        raise
    total = time.perf_counter() - start
    steps = ", ".join(f"{k} {v:.1f}" for k, v in result.seconds.items())
    print(
        f"{args.cloud}: {len(cloud.points)} points, normals "
        f"{'estimated' if result.normals_estimated else 'from the file'}, {kind}; "
        f"{len(result.vertices)} vertices, {len(result.faces)} faces, "
        f"{'watertight' if result.watertight else 'NOT watertight'}; std "
        f"{result.std.min():.3g}..{result.std.max():.3g}; {total:.1f} s ({steps})\n"
        f"wrote {', '.join(str(w) for w in written)}, {preview}"
    )
    return 0


def _ply_vertex_property(path: str | os.PathLike, name: str) -> np.ndarray:
    """One vertex property of a PLY file (e.g. a mesh's 'std')."""
    fields = _read_ply(Path(path))
    if name not in fields:
        raise ValueError(f"{path}: no vertex property {name!r} among {sorted(fields)}")
    return fields[name]
