"""Open3D peer jobs for asbuilt-bench: one job per process, JSON on the last stdout line.

  open3d_jobs.py read FILE
  open3d_jobs.py sor FILE K STD
  open3d_jobs.py radius FILE NB_POINTS RADIUS
  open3d_jobs.py normals FILE K
  open3d_jobs.py voxel FILE SIZE
  open3d_jobs.py raycast MESH POINTS OUT_F32
  open3d_jobs.py register SCAN_PLY DESIGN_PLY POSES_JSON VOXEL SEED
Loading the input of a cleaning job is not timed; only the call is.

register: the "Global registration" tutorial's pipeline (voxel_down_sample, normals, FPFH,
RANSAC on feature matches, point-to-plane ICP on the full clouds) from each pose of POSES_JSON
(scan frame -> design frame; the scan given is pose^-1 * SCAN_PLY, made before the timer); the
design side (DESIGN_PLY: points with normals) is preprocessed once, timed apart.
"""
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _measure import emit, timed  # noqa: E402

import json  # noqa: E402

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
    elif job == "register":
        m = register(args[0], args[1], args[2], float(args[3]), int(args[4]))
    else:
        raise SystemExit(f"unknown job {job}")
    out.update(m)
    emit(out)


def register(scan_path, design_path, poses_path, voxel, seed):
    reg = o3d.pipelines.registration
    pts = np.asarray(o3d.io.read_point_cloud(scan_path).points, dtype=np.float64)
    target = o3d.io.read_point_cloud(design_path)
    with open(poses_path) as f:
        poses = json.load(f)

    def preprocess(pcd):
        down = pcd.voxel_down_sample(voxel)
        down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel, max_nn=30))
        fpfh = reg.compute_fpfh_feature(down, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100))
        return down, fpfh

    (target_down, target_fpfh), build = timed(lambda: preprocess(target))
    per = []
    for k, p in enumerate(poses):
        t = np.array(p["matrix"], dtype=np.float64).reshape(4, 4)
        rot, tr = t[:3, :3], t[:3, 3]
        source = o3d.geometry.PointCloud(o3d.utility.Vector3dVector((pts - tr) @ rot))
        o3d.utility.random.seed(seed + k)
        stages = {}

        def run():
            t0 = time.perf_counter()
            down, fpfh = preprocess(source)
            t1 = time.perf_counter()
            d = 1.5 * voxel
            ransac = reg.registration_ransac_based_on_feature_matching(
                down, target_down, fpfh, target_fpfh, True, d,
                reg.TransformationEstimationPointToPoint(False), 3,
                [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(d)],
                reg.RANSACConvergenceCriteria(100000, 0.999))
            t2 = time.perf_counter()
            icp = reg.registration_icp(source, target, 0.4 * voxel, ransac.transformation,
                                       reg.TransformationEstimationPointToPlane())
            t3 = time.perf_counter()
            stages.update(preprocess_seconds=t1 - t0, ransac_seconds=t2 - t1, icp_seconds=t3 - t2)
            return ransac, icp

        (ransac, icp), m = timed(run)
        per.append({"seconds": m["seconds"], "peak_extra_bytes": m["hwm_after"] - m["rss_before"],
                    "hwm_after": m["hwm_after"], "pose": np.asarray(icp.transformation).reshape(-1).tolist(),
                    "fitness": icp.fitness, "inlier_rmse": icp.inlier_rmse,
                    "ransac_fitness": ransac.fitness, "ransac_pose": np.asarray(ransac.transformation).reshape(-1).tolist(),
                    **stages})
        print(f"open3d register pose {k}: fitness {icp.fitness:.3f} in {m['seconds']:.2f} s", file=sys.stderr, flush=True)
    return {"points": len(pts), "poses": per, "design_build": build, "design_points": len(target.points),
            "design_down_points": len(target_down.points), "hwm_reset": build["hwm_reset"],
            "seed_note": f"o3d.utility.random.seed({seed} + pose index) before each pose (RANSAC is multithreaded: "
                         "the draws may still differ between runs)"}


if __name__ == "__main__":
    main(sys.argv[1:])
