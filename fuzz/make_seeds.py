#!/usr/bin/env python3
"""Build the fuzz targets' seed corpora (one folder per target) at run time.

Seeds come from the shared cases (../shared/data/ossicles, read in place, never copied into the
repository) cut down to small inputs — libFuzzer mutates small inputs many times faster — and from
the models shipped in models/; a few hand-written seeds cover layouts the data do not (negative OBJ
indices, polygons, big-endian PLY, STL binary with a "solid" header, VTK strips and skipped
sections, the other camera and pose layouts). Without ../shared only the
hand-written and models/ seeds are written, and the script says so.

    python fuzz/make_seeds.py OUT_DIR [--shared ../shared/data/ossicles]
"""

import argparse
import json
import struct
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CASES = ("5997", "6088", "6742")


def write(out: Path, target: str, name: str, data) -> None:
    d = out / target
    d.mkdir(parents=True, exist_ok=True)
    (d / name).write_bytes(data.encode() if isinstance(data, str) else data)


def read_obj(path: Path):
    verts, faces = [], []
    for line in path.read_text().splitlines():
        w = line.split()
        if w and w[0] == "v":
            verts.append(tuple(float(x) for x in w[1:4]))
        elif w and w[0] == "f":
            faces.append(tuple(int(c.split("/")[0]) - 1 for c in w[1:]))
    return verts, faces


def submesh(verts, faces, n_faces: int):
    """The first `n_faces` triangles with their vertices renumbered in first-use order."""
    index, out_v, out_f = {}, [], []
    for f in faces[:n_faces]:
        tri = []
        for v in f[:3]:
            if v not in index:
                index[v] = len(out_v)
                out_v.append(verts[v])
            tri.append(index[v])
        out_f.append(tuple(tri))
    return out_v, out_f


def obj_text(verts, faces) -> str:
    lines = ["# seed"] + [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in verts]
    lines += ["f " + " ".join(str(i + 1) for i in f) for f in faces]
    return "\n".join(lines) + "\n"


def ply_bytes(verts, faces, fmt: str, normals=False, colors=False) -> bytes:
    props = ["property float x", "property float y", "property float z"]
    if normals:
        props += ["property float nx", "property float ny", "property float nz"]
    if colors:
        props += ["property uchar red", "property uchar green", "property uchar blue"]
    header = "\n".join(
        ["ply", f"format {fmt} 1.0", "comment seed", f"element vertex {len(verts)}"]
        + props
        + [f"element face {len(faces)}", "property list uchar int vertex_indices", "end_header"]
    ) + "\n"

    def vrow(i, v):
        row = list(v)
        if normals:
            row += [0.0, 0.0, 1.0]
        if colors:
            row += [(37 * i) % 256, (91 * i) % 256, (13 * i) % 256]
        return row

    if fmt == "ascii":
        body = "".join(" ".join(f"{x:g}" for x in vrow(i, v)) + "\n" for i, v in enumerate(verts))
        body += "".join("3 " + " ".join(map(str, f)) + "\n" for f in faces)
        return (header + body).encode()
    e = "<" if fmt == "binary_little_endian" else ">"
    vfmt = e + "fff" + ("fff" if normals else "") + ("BBB" if colors else "")
    body = b"".join(struct.pack(vfmt, *vrow(i, v)) for i, v in enumerate(verts))
    body += b"".join(struct.pack(e + "Biii", 3, *f) for f in faces)
    return header.encode() + body


def vanderbilt_bytes(header: dict, verts_vox, faces, opacity) -> bytes:
    """A `.mesh` file (README of the shared data): header, float32 vertices, int32 triangles."""
    out = struct.pack("<iiii", header["id"], len(verts_vox), len(faces), header["n"])
    out += header["rest"]
    out += b"".join(struct.pack("<fff", *v) for v in verts_vox)
    out += b"".join(struct.pack("<iii", *f) for f in faces)
    if opacity is not None:
        out += struct.pack("<f", opacity)
    return out


def read_vanderbilt(path: Path):
    b = path.read_bytes()
    ident, nv, nt, n = struct.unpack_from("<iiii", b, 0)
    pos = 16
    rest_len = 48 if n == -1 else 8
    rest = b[pos : pos + rest_len]
    pos += rest_len
    verts = [struct.unpack_from("<fff", b, pos + 12 * i) for i in range(nv)]
    pos += 12 * nv
    faces = [struct.unpack_from("<iii", b, pos + 12 * i) for i in range(nt)]
    pos += 12 * nt
    opacity = struct.unpack_from("<f", b, pos)[0] if len(b) - pos == 4 else None
    return {"id": ident, "n": n, "rest": rest}, verts, faces, opacity


def stl_bytes(verts, faces, ascii_: bool, solid_header=False) -> bytes:
    """STL, a triangle soup: every facet repeats its corners (the reader welds them back)."""
    if ascii_:
        lines = ["solid seed"]
        for f in faces:
            lines += ["  facet normal 0 0 0", "    outer loop"]
            lines += ["      vertex " + " ".join(f"{x:.6e}" for x in verts[i]) for i in f]
            lines += ["    endloop", "  endfacet"]
        return ("\n".join(lines + ["endsolid seed"]) + "\n").encode()
    # Exporters often start the binary header with "solid" too: the size rule must win.
    header = (b"solid seed binary" if solid_header else b"seed binary STL").ljust(80, b" ")
    body = b"".join(
        struct.pack("<3f", 0.0, 0.0, 0.0) + b"".join(struct.pack("<3f", *verts[i]) for i in f)
        + b"\0\0"
        for f in faces
    )
    return header + struct.pack("<I", len(faces)) + body


def vtk_bytes(verts, faces, layout: str) -> bytes:
    """Legacy VTK polydata in one of the layouts the reader takes: `ascii42` (POLYGONS n size,
    what incusreg writes), `ascii51` (OFFSETS / CONNECTIVITY), `binary42` (big-endian float
    points, int cells) or `strips` (ASCII, a TRIANGLE_STRIPS section, FIELD and METADATA blocks
    to skip, POINT_DATA that ends the geometry)."""
    head = "# vtk DataFile Version {}\nseed\n{}\nDATASET POLYDATA\n"
    n, m = len(verts), len(faces)
    if layout == "binary42":
        out = head.format("4.2", "BINARY").encode() + f"POINTS {n} float\n".encode()
        out += b"".join(struct.pack(">3f", *v) for v in verts) + b"\n"
        out += f"POLYGONS {m} {4 * m}\n".encode()
        out += b"".join(struct.pack(">4i", 3, *f) for f in faces) + b"\n"
        return out
    points = "".join(f"{x:.6g} {y:.6g} {z:.6g}\n" for x, y, z in verts)
    if layout == "ascii42":
        cells = f"POLYGONS {m} {4 * m}\n" + "".join("3 {} {} {}\n".format(*f) for f in faces)
        return (head.format("4.2", "ASCII") + f"POINTS {n} double\n" + points + cells).encode()
    if layout == "ascii51":
        cells = f"POLYGONS {m + 1} {3 * m}\nOFFSETS vtktypeint64\n"
        cells += " ".join(str(3 * i) for i in range(m + 1)) + "\nCONNECTIVITY vtktypeint64\n"
        cells += " ".join(str(i) for f in faces for i in f) + "\n"
        return (head.format("5.1", "ASCII") + f"POINTS {n} float\n" + points + cells).encode()
    assert layout == "strips"
    strip = list(faces[0]) + [i for f in faces[1:] for i in f[2:]]
    text = head.format("3.0", "ASCII") + "FIELD FieldData 1\nTIME 1 1 double\n0\n"
    text += f"POINTS {n} float\n" + points + "METADATA\nINFORMATION 0\n\n"
    text += f"VERTICES 1 2\n1 0\nLINES 1 3\n2 0 1\n"
    text += f"TRIANGLE_STRIPS 1 {len(strip) + 1}\n{len(strip)} " + " ".join(map(str, strip))
    text += f"\nPOINT_DATA {n}\nSCALARS s float 1\nLOOKUP_TABLE default\n" + "0\n" * n
    return text.encode()


def model_metadata(path: Path):
    import onnx  # in the project's .venv (requirements.txt)

    m = onnx.load(str(path), load_external_data=False)
    return {p.key: p.value for p in m.metadata_props}


def hand_written(out: Path) -> None:
    write(out, "obj", "quad_negative.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf -4 -3 -2 -1\n")
    write(
        out,
        "obj",
        "corners_colours.obj",
        "v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 0 0 1\nvt 0 0\nvn 0 0 1\nf 1/1/1 2/1/1 3/1/1\n",
    )
    tri = [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)]
    tet = [(0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)]
    for fmt in ("ascii", "binary_little_endian", "binary_big_endian"):
        write(out, "ply", f"tet_{fmt}.ply", ply_bytes(tri, tet, fmt, normals=True, colors=True))
    write(out, "stl", "tet_ascii.stl", stl_bytes(tri, tet, True))
    write(out, "stl", "tet_binary_solid_header.stl", stl_bytes(tri, tet, False, solid_header=True))
    for layout in ("ascii42", "ascii51", "binary42", "strips"):
        write(out, "vtk", f"tet_{layout}.vtk", vtk_bytes(tri, tet, layout))
    hdr = {"id": 1, "n": 200, "rest": struct.pack("<ii", 100, 50)}
    write(out, "vanderbilt", "tet_plain.mesh", vanderbilt_bytes(hdr, tri, tet, None))
    write(out, "camera_json", "bop.json", json.dumps(
        {"fx": 50000.0, "fy": 50000.0, "cx": 960.0, "cy": 540.0, "width": 1920, "height": 1080,
         "depth_scale": 1.0}))
    write(out, "camera_json", "cam_K.json", json.dumps(
        {"cam_K": [600.0, 0, 320.0, 0, 620.0, 240.0, 0, 0, 1], "width": 640, "height": 480}))
    identity = {"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 400]}
    write(out, "pose_json", "object.json", json.dumps(identity))
    write(out, "pose_json", "list.json", json.dumps([identity]))
    write(out, "pose_text", "identity_commas.txt",
          "# comment\n1,0,0,0\n0,1,0,0\n0,0,1,400\n0,0,0,1\n")
    write(out, "atlas_map", "tiny.json", json.dumps(
        {"north": 0, "south": 3, "latitude": [0.0, 0.5, 0.5, 1.0, None],
         "longitude": [0.0, 0.25, 0.75, 0.5, None]}))


def from_shared(out: Path, shared: Path) -> int:
    written = 0
    for case in CASES:
        d = shared / "cases" / case
        if not d.is_dir():
            continue
        verts, faces = read_obj(d / "ossicles.obj")
        for n in (12, 64):
            v, f = submesh(verts, faces, n)
            write(out, "obj", f"ossicles_{case}_{n}.obj", obj_text(v, f))
            for fmt in ("ascii", "binary_little_endian", "binary_big_endian"):
                write(out, "ply", f"ossicles_{case}_{n}_{fmt}.ply",
                      ply_bytes(v, f, fmt, normals=(n == 12), colors=(n == 64)))
            write(out, "stl", f"ossicles_{case}_{n}_binary.stl", stl_bytes(v, f, False))
            write(out, "stl", f"ossicles_{case}_{n}_ascii.stl", stl_bytes(v, f, True))
            for layout in ("ascii42", "ascii51", "binary42"):
                write(out, "vtk", f"ossicles_{case}_{n}_{layout}.vtk", vtk_bytes(v, f, layout))
        cv, cf = read_obj(d / "chorda.obj")
        v, f = submesh(cv, cf, 24)
        write(out, "obj", f"chorda_{case}_24.obj", obj_text(v, f))
        for raw in sorted((d / "raw").glob("*ossicles.mesh")):
            hdr, rv, rf, opacity = read_vanderbilt(raw)
            v, f = submesh(rv, rf, 16)
            write(out, "vanderbilt", f"{raw.stem}_16.mesh", vanderbilt_bytes(hdr, v, f, opacity))
        write(out, "pose_text", f"gt_{case}.txt", (d / "gt_cam_T_obj.txt").read_text())
        written += 1
    if (shared / "camera.json").is_file():
        write(out, "camera_json", "shared_camera.json", (shared / "camera.json").read_text())
    if (shared / "gt_bop_style.json").is_file():
        gt = json.loads((shared / "gt_bop_style.json").read_text())
        write(out, "pose_json", "gt_bop_style.json", json.dumps(gt))
        for key, entry in gt.items():
            write(out, "pose_json", f"gt_{key}.json", json.dumps(entry))
    return written


def from_models(out: Path) -> None:
    atlas = json.loads((ROOT / "models" / "atlas_map.json").read_text())
    mapped = [i for i, x in enumerate(atlas["latitude"]) if x is not None]
    keep = [atlas["north"], atlas["south"]] + [i for i in mapped[:48] if i not in
                                               (atlas["north"], atlas["south"])]
    keep.append(next(i for i, x in enumerate(atlas["latitude"]) if x is None))
    small = {"north": 0, "south": 1,
             "latitude": [atlas["latitude"][i] for i in keep],
             "longitude": [atlas["longitude"][i] for i in keep]}
    write(out, "atlas_map", "atlas_map_51.json", json.dumps(small))
    for name in ("coordmap.onnx", "locator.onnx", "phantom_coordmap.onnx", "phantom_locator.onnx"):
        path = ROOT / "models" / name
        if path.is_file():
            meta = model_metadata(path)
            write(out, "model_meta", name.replace(".onnx", ".txt"),
                  "".join(f"{k}={v}\n" for k, v in sorted(meta.items())))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared" / "data" / "ossicles")
    args = ap.parse_args()
    hand_written(args.out)
    from_models(args.out)
    if args.shared.is_dir():
        n = from_shared(args.out, args.shared)
        print(f"seeds: {n} shared cases from {args.shared}")
    else:
        print(f"seeds: {args.shared} not found: hand-written and models/ seeds only")
    for d in sorted(args.out.iterdir()):
        print(f"  {d.name}: {len(list(d.iterdir()))} seeds")
    return 0


if __name__ == "__main__":
    sys.exit(main())
