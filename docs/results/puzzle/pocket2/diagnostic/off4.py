import pickle, sys, math, numpy as np
from scipy.spatial import cKDTree
from jigsawbot.vision.track import fit_outline
from jigsawbot.frames import Pose2
P = pickle.load(open(sys.argv[1], "rb")); D = P["dumps"]
def terr(outline, truth):
    f = fit_outline(outline, truth, trims_m=(1e-3, 0.3e-3))
    return -math.degrees(f.pose.theta), f.pose
def p2l(model, seen, start, trims=(0.6e-3,), iters=30):
    # point-to-line ICP: normals of the seen contour from neighbours in the tree
    tree = cKDTree(seen)
    # normals: PCA of 5 nearest
    _, nn = tree.query(seen, k=7)
    nrm = np.zeros_like(seen)
    for i in range(len(seen)):
        q = seen[nn[i]] - seen[nn[i]].mean(axis=0)
        w, v = np.linalg.eigh(q.T @ q); nrm[i] = v[:, 0]
    pose = start
    for trim in trims:
        for _ in range(iters):
            m = pose.apply(model)
            d, idx = tree.query(m, distance_upper_bound=trim)
            k = np.isfinite(d)
            p, q, n = m[k], seen[idx[k]], nrm[idx[k]]
            c = p.mean(axis=0)
            r = p - c
            A = np.stack([n[:, 0], n[:, 1], r[:, 0] * n[:, 1] - r[:, 1] * n[:, 0]], axis=1)
            b = ((q - p) * n).sum(axis=1)
            x = np.linalg.lstsq(A, b, rcond=None)[0]
            step = Pose2.about(c, x[2]).compose(Pose2(0,0,0)) 
            step = Pose2(x[0], x[1], 0.0).compose(Pose2.about(c, x[2]))
            pose = step.compose(pose)
            if abs(x[2]) < 1e-7 and np.hypot(x[0], x[1]) < 1e-7: break
    return pose
rows = []
for i, dmp in enumerate(D):
    seen = dmp["seen"]
    for nb in dmp["neighbours"]:
        b = dmp["before"][nb]
        e0, p0 = terr(b, dmp["truth"][nb])
        f = fit_outline(b, seen)
        e1, _ = terr(f.pose.apply(b), dmp["truth"][nb])
        pl = p2l(b, seen, f.pose)
        e2, _ = terr(pl.apply(b), dmp["truth"][nb])
        plt_ = p2l(b, seen, p0)
        e3, _ = terr(plt_.apply(b), dmp["truth"][nb])
        rows.append((e1, e2, e3))
        print(i, tuple(dmp["slot"]), nb, f"job {e1:+.3f} p2l-from-job {e2:+.3f} p2l-from-truth {e3:+.3f}")
r = np.array(rows); print("rms", np.sqrt((r**2).mean(axis=0)))
