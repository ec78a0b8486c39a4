"""Open3D peer jobs for asbuilt-bench: one job per process, JSON on the last stdout line.

  open3d_jobs.py read FILE
  open3d_jobs.py sor FILE K STD
  open3d_jobs.py radius FILE NB_POINTS RADIUS
  open3d_jobs.py normals FILE K
  open3d_jobs.py voxel FILE SIZE
  open3d_jobs.py raycast MESH POINTS OUT_F32
Loading the input of a cleaning job is not timed; only the call is.
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _measure import emit, timed  # noqa: E402

import numpy as np  # noqa: E402
import open3d as o3d  # noqa: E402


def main(argv):
    job, args = argv[0], argv[1:]
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    out = {"peer": "open3d", "version": o3d.__version__, "job": job}
    if job == "read":
        pcd, m = timed(lambda: o3d.io.read_point_cloud(args[0]))
        m["points"] = len(pcd.points)
    elif job in ("sor", "radius", "normals", "voxel"):
        pcd = o3d.io.read_point_cloud(args[0])
        if job == "sor":
            (_, ind), m = timed(lambda: pcd.remove_statistical_outlier(int(args[1]), float(args[2])))
            m["kept"] = len(ind)
        elif job == "radius":
            (_, ind), m = timed(lambda: pcd.remove_radius_outlier(int(args[1]), float(args[2])))
            m["kept"] = len(ind)
        elif job == "normals":
            _, m = timed(lambda: pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(int(args[1]))))
            m["normals"] = len(pcd.normals)
        else:
            down, m = timed(lambda: pcd.voxel_down_sample(float(args[1])))
            m["voxels"] = len(down.points)
        m["points"] = len(pcd.points)
    elif job == "raycast":
        mesh = o3d.io.read_triangle_mesh(args[0])
        pts = np.asarray(o3d.io.read_point_cloud(args[1]).points, dtype=np.float32)
        tmesh = o3d.t.geometry.TriangleMesh.from_legacy(mesh)
        one = o3d.core.Tensor(pts[:1])

        def build():
            scene = o3d.t.geometry.RaycastingScene()
            scene.add_triangles(tmesh)
            scene.compute_signed_distance(one)  # the BVH is built on the first query
            return scene

        scene, b = timed(build)
        q = o3d.core.Tensor(pts)
        d, m = timed(lambda: scene.compute_signed_distance(q).numpy())
        d.astype(np.float32).tofile(args[2])
        m["build"] = b
        m["points"] = len(pts)
        m["triangles"] = len(mesh.triangles)
        m["watertight"] = bool(mesh.is_watertight())
    else:
        raise SystemExit(f"unknown job {job}")
    out.update(m)
    emit(out)


if __name__ == "__main__":
    main(sys.argv[1:])
