import pickle, sys, math, numpy as np
from jigsawbot.vision.track import fit_outline, refine_outline_fit
P = pickle.load(open(sys.argv[1], "rb")); D = P["dumps"]
def terr(outline, truth):
    f = fit_outline(outline, truth, trims_m=(1e-3, 0.3e-3)); return -math.degrees(f.pose.theta)
rows = []
for dmp in D:
    for j, nb in enumerate(dmp["neighbours"]):
        b = dmp["before"][nb]; seen = dmp["seens"][j]
        f = fit_outline(b, seen); r = refine_outline_fit(b, seen, f)
        rows.append((terr(f.pose.apply(b), dmp["truth"][nb]), terr(r.pose.apply(b), dmp["truth"][nb])))
r = np.array(rows); print(r.round(3)); print("centred p2p rms/max", np.sqrt((r[:,0]**2).mean()).round(3), abs(r[:,0]).max().round(3), " centred+refined", np.sqrt((r[:,1]**2).mean()).round(3), abs(r[:,1]).max().round(3))
