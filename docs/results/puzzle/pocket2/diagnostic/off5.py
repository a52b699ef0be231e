import pickle, sys, math, numpy as np
from jigsawbot.vision.track import fit_outline, refine_outline_fit
P = pickle.load(open(sys.argv[1], "rb")); D = P["dumps"]
def terr(outline, truth):
    f = fit_outline(outline, truth, trims_m=(1e-3, 0.3e-3)); return -math.degrees(f.pose.theta), f.pose
rows = []
for i, dmp in enumerate(D):
    for nb in dmp["neighbours"]:
        b = dmp["before"][nb]; seen = dmp["seen"]
        f = fit_outline(b, seen); e1, _ = terr(f.pose.apply(b), dmp["truth"][nb])
        r = refine_outline_fit(b, seen, f); e2, _ = terr(r.pose.apply(b), dmp["truth"][nb])
        rows.append((e1, e2)); print(i, nb, f"{e1:+.3f} -> {e2:+.3f}  rms {f.rms_m*1e3:.3f}->{r.rms_m*1e3:.3f} matched {f.matched:.2f}->{r.matched:.2f}")
r = np.array(rows); print("rms", np.sqrt((r**2).mean(axis=0)))
