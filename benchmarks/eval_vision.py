"""Evaluate SHAPE + CORNER + MATCH on seeded synthetic piece pairs; print JSON.

Each pair is two neighbours of a random 2..4 x 2..4 generated puzzle at random poses,
each imaged with the camera centred over it from its own arm position (table mode,
eq. 2-3), as the cell will do. Scored against the generator's truth: whether the true
side pair was chosen, the rotation error and the handle (centre of gravity) target
error. The targets: true pair >= 99.5 %, rotation error median <= 0.3 deg and
95th percentile <= 1 deg, target error 95th percentile <= 0.5 mm.

Profiles:
  camera  256x256 at 0.5 mm/px, XSCALE 1.03, dark pieces on a light table, light noise
          and blur (the cell camera's look; the rendered-cell version comes with the cell)
  hard    the same frame with either polarity, noise 3 %, blur 1 px, 30 % uneven light
  photo   1200x900 at 0.1 mm/px, either polarity, noise, 2 px blur, uneven light
  cell    (opt-in, slow: ~3 s a pair) frames rendered by the MuJoCo cell's arm camera,
          pieces 4 and a neighbour of a 3x3 puzzle; the camera model comes from
          `jigsawbot.vision.calibrate` run on the cell's calibration target (the truth
          only scores the calibration and the match). The benchmark may use the
          simulator; the vision it measures never does.

Also times the table scan (`find_blobs`) on compressed vs full-resolution frames.

    python benchmarks/eval_vision.py --n 200 [--profiles camera,hard,photo,cell] [--out FILE]
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np
from _report import emit

from jigsawbot.frames import wrap_angle
from jigsawbot.vision import (
    PAPER_CLEARANCE_M,
    PlaneFrame,
    extract_shape,
    find_blobs,
    find_corners,
    match_features,
)
from jigsawbot.vision.synthetic import (
    ImageConditions,
    camera_for,
    piece_view,
    random_pair_scene,
    render,
    true_side_index,
)

PROFILES = {
    "camera": dict(shape=(256, 256), mm_per_px=0.5, xscale=1.03),
    "hard": dict(shape=(256, 256), mm_per_px=0.5, xscale=1.03),
    "photo": dict(shape=(900, 1200), mm_per_px=0.1, xscale=1.0),
}


def _conditions(profile: str, rng: np.random.Generator) -> ImageConditions:
    if profile == "camera":
        return ImageConditions(polarity="dark", noise_std=0.01, blur_sigma_px=0.5)
    polarity = "dark" if rng.random() < 0.5 else "light"
    if profile == "hard":
        return ImageConditions(polarity=polarity, noise_std=0.03, blur_sigma_px=1.0, light_gradient=0.3)
    return ImageConditions(polarity=polarity, noise_std=0.03, blur_sigma_px=2.0, light_gradient=0.3)


def _percentile(values, q):
    return float(np.percentile(values, q)) if len(values) else None


def evaluate(profile: str, n: int, seed: int) -> dict:
    spec = PROFILES[profile]
    cam = camera_for(spec["shape"], spec["mm_per_px"], spec["xscale"], offset_m=(0.012, -0.008))
    rng = np.random.default_rng(seed)
    true_pairs, rot_err, target_err, shape_ms, match_ms, failures = 0, [], [], [], [], []
    for k in range(n):
        scene = random_pair_scene(rng, cam, spec["shape"], _conditions(profile, rng))
        try:
            t0 = time.perf_counter()
            a = find_corners(extract_shape(scene.image_a))
            t1 = time.perf_counter()
            b = find_corners(extract_shape(scene.image_b))
            t2 = time.perf_counter()
            res = match_features(a, b, PlaneFrame(cam, scene.arm_a), PlaneFrame(cam, scene.arm_b), clearance=PAPER_CLEARANCE_M)
            t3 = time.perf_counter()
        except Exception as exc:  # an evaluation counts every failure, whatever it is
            failures.append({"pair": k, "error": f"{type(exc).__name__}: {exc}"})
            continue
        shape_ms += [1e3 * (t1 - t0), 1e3 * (t2 - t1)]
        match_ms.append(1e3 * (t3 - t2))
        best = res.best
        chosen = (
            true_side_index(scene.view_a, a.sides[best.side_a].start_px) == scene.side_a
            and true_side_index(scene.view_b, b.sides[best.side_b].start_px) == scene.side_b
        )
        true_pairs += chosen
        if not chosen:
            failures.append({"pair": k, "error": "wrong side pair", "scores_mm": np.round(res.scores * 1e3, 3).tolist()})
        rot_err.append(abs(math.degrees(wrap_angle(res.theta_rad - scene.theta_true_rad))))
        target_err.append(1e3 * float(np.linalg.norm(res.handle_target - scene.target_true_m)))
    return {
        "profile": profile,
        "pairs": n,
        "frame": {"shape": list(spec["shape"]), "mm_per_px": spec["mm_per_px"], "xscale": spec["xscale"]},
        "true_pair_rate": true_pairs / n,
        "rotation_error_deg": {"median": _percentile(rot_err, 50), "p95": _percentile(rot_err, 95), "max": max(rot_err, default=None)},
        "target_error_mm": {"median": _percentile(target_err, 50), "p95": _percentile(target_err, 95), "max": max(target_err, default=None)},
        "shape_corner_ms_median": _percentile(shape_ms, 50),
        "match_ms_median": _percentile(match_ms, 50),
        "failures": failures[:10],
        "failure_count": len(failures),
    }


def scan_speedup(seed: int, downsample: int = 4, repeats: int = 20) -> dict:
    """Time `find_blobs` on a 256x256 frame with three pieces, compressed vs full."""
    from jigsawbot.frames import Pose2
    from jigsawbot.geometry import PuzzleConfig, generate_puzzle

    rng = np.random.default_rng(seed)
    cam = camera_for((256, 256), 0.5)
    puzzle = generate_puzzle(PuzzleConfig(rows=2, cols=2, seed=seed))
    poses = [Pose2(0.3 + dx, 0.2 + dy, th) for dx, dy, th in [(-0.03, -0.03, 0.3), (0.03, -0.02, 1.3), (0.0, 0.03, 2.5)]]
    image = render([piece_view(p, q, cam, (0.3, 0.2)).outline_px for p, q in zip(puzzle.pieces, poses)], (256, 256), ImageConditions(noise_std=0.01), rng)

    def timed(ds):
        best = math.inf
        for _ in range(repeats):
            t = time.perf_counter()
            blobs = find_blobs(image, downsample=ds)
            best = min(best, time.perf_counter() - t)
        return 1e3 * best, len(blobs)

    full_ms, full_n = timed(1)
    small_ms, small_n = timed(downsample)
    return {"downsample": downsample, "full_ms": full_ms, "compressed_ms": small_ms, "speedup": full_ms / small_ms, "blobs_full": full_n, "blobs_compressed": small_n}


def calibrate_in_cell(cell, steps_m=(-0.012, 0.0, 0.012)) -> tuple:
    """The calibration procedure the controller will run: centre the camera near the
    calibration target (nominal offset from the cell's drawing), move the arm over a 3x3
    grid of known displacements, take SHAPE's centroid of the target each time, and fit
    eq. (2)-(3) with the target's surveyed position as the known point."""
    from jigsawbot.hardware import ArmPose
    from jigsawbot.sim import Truth
    from jigsawbot.vision import Observation, calibrate

    cc = cell.config.camera
    tx, ty = cell.calibration_target_xy()
    here = cell.robot.measured()
    obs = []
    for dx in steps_m:
        for dy in steps_m:
            cell.robot.move_to(ArmPose(tx - cc.offset_x_m + dx, ty - cc.offset_y_m + dy, here.z, here.yaw))
            arm = cell.robot.measured()
            u, v = extract_shape(cell.camera.capture()).centroid_px
            obs.append(Observation(0, u, v, arm.x, arm.y))
    fit = calibrate(obs, known_points={0: (tx, ty)}, center_px=(cc.cols / 2.0, cc.rows / 2.0))
    true = Truth(cell).camera_model(cell.puzzle.config.thickness_m)  # scoring only
    score = {
        "projection_error_pct": 100 * (fit.camera.projection / true.projection - 1),
        "xscale_error_pct": 100 * (fit.camera.xscale / true.xscale - 1),
        "x_offset_error_mm": 1e3 * (fit.camera.x_offset - true.x_offset),
        "y_offset_error_mm": 1e3 * (fit.camera.y_offset - true.y_offset),
        "rms_px": fit.rms_px,
    }
    return fit.camera, score


def evaluate_cell(n: int, seed: int) -> dict:
    """MATCH on frames rendered by the cell camera (needs MuJoCo; slow)."""
    from jigsawbot.geometry import PuzzleConfig, generate_puzzle
    from jigsawbot.sim import Truth, build_cell
    from jigsawbot.sim.checks import camera_over

    rng = np.random.default_rng(seed)
    cam = calibration = None
    true_pairs, rot_err, target_err, shape_ms, match_ms, failures = 0, [], [], [], [], []
    for k in range(n):
        puzzle = generate_puzzle(PuzzleConfig(rows=3, cols=3, seed=int(rng.integers(1 << 31))))
        choices = [(a, sa, b, sb) for a, sa, b, sb in puzzle.neighbours() if 4 in (a, b)]
        a_id, side_a, b_id, side_b = choices[int(rng.integers(len(choices)))]
        if rng.random() < 0.5:
            a_id, side_a, b_id, side_b = b_id, side_b, a_id, side_a
        with build_cell(puzzle, seed=int(rng.integers(1 << 31)), pieces=(a_id, b_id)) as cell:
            if cam is None:
                cam, calibration = calibrate_in_cell(cell)
            image_a = camera_over(cell, "piece1")
            arm_a = cell.robot.measured()
            image_b = camera_over(cell, "piece2")
            arm_b = cell.robot.measured()
            pose_a, pose_b = Truth(cell).piece2world("piece1"), Truth(cell).piece2world("piece2")
        try:
            t0 = time.perf_counter()
            a = find_corners(extract_shape(image_a))
            t1 = time.perf_counter()
            b = find_corners(extract_shape(image_b))
            t2 = time.perf_counter()
            res = match_features(a, b, PlaneFrame(cam, (arm_a.x, arm_a.y)), PlaneFrame(cam, (arm_b.x, arm_b.y)), clearance=PAPER_CLEARANCE_M)
            t3 = time.perf_counter()
        except Exception as exc:
            failures.append({"pair": k, "error": f"{type(exc).__name__}: {exc}"})
            continue
        shape_ms += [1e3 * (t1 - t0), 1e3 * (t2 - t1)]
        match_ms.append(1e3 * (t3 - t2))
        mated = pose_a.compose(puzzle.relative_pose(b_id, a_id))
        # Which detected side is which: nearest true corner, projected with the true model.
        from jigsawbot.vision.synthetic import piece_view

        true_cam = Truth(cell).camera_model(puzzle.config.thickness_m)
        view_a = piece_view(puzzle.pieces[a_id], pose_a, true_cam, (arm_a.x, arm_a.y))
        view_b = piece_view(puzzle.pieces[b_id], pose_b, true_cam, (arm_b.x, arm_b.y))
        chosen = (
            true_side_index(view_a, a.sides[res.best.side_a].start_px) == side_a
            and true_side_index(view_b, b.sides[res.best.side_b].start_px) == side_b
        )
        true_pairs += chosen
        if not chosen:
            failures.append({"pair": k, "error": "wrong side pair", "scores_mm": np.round(res.scores * 1e3, 3).tolist()})
        rot_err.append(abs(math.degrees(wrap_angle(res.theta_rad - wrap_angle(mated.theta - pose_b.theta)))))
        target_err.append(1e3 * float(np.linalg.norm(res.handle_target - np.array([mated.x, mated.y]))))
    return {
        "profile": "cell",
        "pairs": n,
        "calibration": calibration,
        "true_pair_rate": true_pairs / n,
        "rotation_error_deg": {"median": _percentile(rot_err, 50), "p95": _percentile(rot_err, 95), "max": max(rot_err, default=None)},
        "target_error_mm": {"median": _percentile(target_err, 50), "p95": _percentile(target_err, 95), "max": max(target_err, default=None)},
        "shape_corner_ms_median": _percentile(shape_ms, 50),
        "match_ms_median": _percentile(match_ms, 50),
        "failures": failures[:10],
        "failure_count": len(failures),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=200, help="piece pairs per profile")
    parser.add_argument("--n-photo", type=int, default=50, help="piece pairs for the (slower) photo profile")
    parser.add_argument("--n-cell", type=int, default=200, help="piece pairs for the (slow) rendered-cell profile")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--profiles", default="camera,hard,photo")
    parser.add_argument("--out", default=None, help="also write the JSON here")
    args = parser.parse_args()
    report = {"profiles": [], "targets": {"true_pair_rate": 0.995, "rotation_median_deg": 0.3, "rotation_p95_deg": 1.0, "target_p95_mm": 0.5}}
    for k, profile in enumerate(p for p in args.profiles.split(",") if p):
        if profile == "cell":
            report["profiles"].append(evaluate_cell(args.n_cell, args.seed + 1000 * k))
        else:
            report["profiles"].append(evaluate(profile, args.n_photo if profile == "photo" else args.n, args.seed + 1000 * k))
    report["table_scan"] = scan_speedup(args.seed)
    emit(report, Path(args.out) if args.out else None)


if __name__ == "__main__":
    main()
