"""The warehouse twin of paper 001's dataset (section 3.2), written in its on-disk format.

Layout of a data folder (the loader in :mod:`.dataset` reads exactly this)::

    camera.json                 fx, fy, cx, cy, width, height, depth_scale (units per m),
                                camera_height (m), camera_pitch_deg
    rgb/000000.png              RGB image
    depth/000000.png            uint16 depth, depth_scale units per metre, 0 = no return
    freespace/000000.png        uint8 mask, 255 = free space (visible floor), 0 = obstacle
    annotations_{train,test}.jsonl   one person detection per line: frame, image, depth_map,
                                box [x0, y0, x1, y1] px, keypoints 17 x [x, y, confidence,
                                depth m] (COCO-17 order, validated depth, 0 = none),
                                distance m (LiDAR ground truth), distance_clustered,
                                lidar_points, position [x, y] m (robot frame: x right, y
                                forward; ground truth, for the top-down map)
    freespace_{train,test}.txt  "rgb/000000.png freespace/000000.png" per line
    twin_config.json            what generated it (cache key)

Keypoints are made to look like a detector's (YOLOv8-pose, section 4.1): the projected
COCO-17 joints with pixel noise growing with the person's size, a confidence per joint,
joints outside the image placed at its edge with low confidence, joints hidden by
another object made low-confidence, a few joints missed at random.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from perceptlab.io import background_writes, cached_dir, write_bytes, write_json, write_text
from perceptlab.sim import PinholeCamera, render
from perceptlab.sim import sensors as sn
from perceptlab.warehouse.depth import ground_truth_distance, validate_keypoint_depth
from perceptlab.warehouse.scene import (
    CAMERA_HEIGHT,
    CAMERA_PITCH_DEG,
    FREE_SPACE_CLASSES,
    REFLECTIVE,
    camera_pose,
    warehouse_scene,
)

DEPTH_SCALE = 1000.0  # depth PNG units per metre (mm)
L515_RANGE = (0.25, 9.0)  # m: what the depth camera returns


def l515_camera(scale: float = 1.0) -> PinholeCamera:
    """The twin's camera: 640 x 480, fx = fy = 600, cx = 319, cy = 248 (an L515), scaled."""
    cam = PinholeCamera.from_intrinsics(600.0, 600.0, 319.0, 248.0, 640, 480)
    return cam if scale == 1.0 else cam.scaled(scale)


def detector_keypoints(camera, T_cw, worker, ideal_depth, instance, rng) -> np.ndarray:
    """Detector-like COCO-17 keypoints (17, 3): x, y (px) and confidence in [0, 1]."""
    uv, z = camera.project(T_cw, worker.keypoints3d)
    pelvis_z = camera.project(T_cw, worker.joints["pelvis"][None])[1][0]
    h_px = camera.fy * worker.shape.height / max(pelvis_z, 0.3)
    sigma = 0.012 * h_px + 0.8 * camera.fx / 600
    W, H = camera.width, camera.height
    out = np.zeros((17, 3))
    for k in range(17):
        u, v = uv[k]
        inside = z[k] > 0.05 and 0 <= u <= W - 1 and 0 <= v <= H - 1
        if not inside:
            if not np.isfinite(u + v):  # behind the camera: straight below the person
                u, v = np.nanmean(uv[:, 0]) if np.isfinite(uv[:, 0]).any() else W / 2, H - 1
            out[k] = (np.clip(u, 0, W - 1), np.clip(v, 0, H - 1), rng.uniform(0.01, 0.15))
            continue
        iu, iv = int(round(u)), int(round(v))
        d = ideal_depth[iv, iu]
        noise = sigma
        if instance[iv, iu] != worker.instance_id and 0 < d < z[k] - 0.05:
            conf, noise = rng.uniform(0.02, 0.3), 3 * sigma  # hidden by a rack, a box, ...
        elif d > 0 and d < z[k] - 0.15:
            conf = rng.uniform(0.35, 0.8)  # hidden by the body itself: still guessed well
        else:
            conf = rng.uniform(0.6, 0.99) * (0.85 if h_px < 80 * camera.fy / 600 else 1.0)
        if rng.random() < 0.03:
            conf = rng.uniform(0.05, 0.19)  # missed
        x, y = np.array([u, v]) + rng.normal(0, noise, 2)
        out[k] = (np.clip(x, 0, W - 1), np.clip(y, 0, H - 1), conf)
    return out


def render_frame(rng: np.random.Generator, camera: PinholeCamera) -> dict:
    """One twin frame: rgb, sensor depth, free-space mask and its person annotations."""
    T_cw = camera_pose()
    hfov = np.rad2deg(2 * np.arctan(camera.width / 2 / camera.fx))
    prims, workers = warehouse_scene(rng, hfov_deg=hfov)
    f = render(prims, camera, T_cw, near=0.05, background=(25, 25, 30))
    rgb = sn.add_rgb_noise(f.rgb, rng, sigma=2.0)
    depth = sn.add_depth_noise(f.depth, rng)
    depth = sn.add_depth_holes(depth, rng, n_blobs=1)
    depth[f.class_id == REFLECTIVE] = 0  # glossy floor: no return (section 3.1.2)
    depth = sn.limit_range(depth, *L515_RANGE)
    free = np.isin(f.class_id, FREE_SPACE_CLASSES)
    min_px = 60 * (camera.fx / 600) ** 2
    people = []
    for w in workers:
        mask = f.instance == w.instance_id
        if mask.sum() < min_px:
            continue  # too small or hidden: the detector finds nobody
        ys, xs = np.nonzero(mask)
        box = [int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1]
        kp = detector_keypoints(camera, T_cw, w, f.depth, f.instance, rng)
        if (kp[:, 2] > 0.2).sum() == 0:
            continue
        dist, dist_cl, n_pts = ground_truth_distance(
            camera, f.depth, f.instance, w.instance_id, box, rng
        )
        if not np.isfinite(dist):
            continue  # no LiDAR return on the person: annotation filtered out (section 3.2)
        kp = np.column_stack([np.round(kp[:, :2], 2), np.round(kp[:, 2], 3)])  # as stored
        kd = validate_keypoint_depth(sn.quantize_depth(depth, DEPTH_SCALE) / DEPTH_SCALE, kp)
        people.append(
            {
                "person_id": int(w.instance_id),
                "box": box,
                "keypoints": [
                    [round(float(a), 2), round(float(b), 2), round(float(c), 3), round(float(d), 3)]
                    for (a, b, c), d in zip(kp, kd)
                ],
                "distance": round(dist, 4),
                "distance_clustered": round(dist_cl, 4),
                "lidar_points": n_pts,
                "position": [
                    round(float(w.joints["pelvis"][0]), 3),
                    round(float(w.joints["pelvis"][1]), 3),
                ],
            }
        )
    return {"rgb": rgb, "depth": depth, "free": free, "people": people}


def write_twin(
    out_dir,
    n_frames: int,
    seed: int = 0,
    scale: float = 1.0,
    test_fraction: float = 0.3,
    progress: bool = False,
) -> Path:
    """Render ``n_frames`` frames into ``out_dir`` in the layout of the module docstring.

    ``scale`` shrinks the 640 x 480 camera (the stubs use 0.25). The last
    ``test_fraction`` of the frames form the test split of both tasks.
    """
    out = Path(out_dir)
    for sub in ("rgb", "depth", "freespace"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    camera = l515_camera(scale)
    rng = np.random.default_rng(seed)
    n_test = max(1, int(round(n_frames * test_fraction)))
    lines = {"train": [], "test": []}
    pairs = {"train": [], "test": []}
    frames = range(n_frames)
    if progress:
        from tqdm.auto import tqdm

        frames = tqdm(frames, desc="rendering the warehouse twin")
    with background_writes() as submit:  # PNG encoding overlaps the next frame's render
        for i in frames:
            fr = render_frame(rng, camera)
            name = f"{i:06d}"
            split = "test" if i >= n_frames - n_test else "train"
            _submit_images(submit, out, name, fr)
            pairs[split].append(f"rgb/{name}.png freespace/{name}.png")
            where = {"frame": name, "image": f"rgb/{name}.png", "depth_map": f"depth/{name}.png"}
            lines[split] += [json.dumps({**where, **p}) for p in fr["people"]]
    write_json(
        out / "camera.json",
        {
            "fx": camera.fx,
            "fy": camera.fy,
            "cx": camera.cx,
            "cy": camera.cy,
            "width": camera.width,
            "height": camera.height,
            "depth_scale": DEPTH_SCALE,
            "camera_height": CAMERA_HEIGHT,
            "camera_pitch_deg": CAMERA_PITCH_DEG,
        },
    )
    for split in ("train", "test"):
        write_text(out / f"annotations_{split}.jsonl", "".join(x + "\n" for x in lines[split]))
        write_text(out / f"freespace_{split}.txt", "".join(x + "\n" for x in pairs[split]))
    return out


def _submit_images(submit, out: Path, name: str, fr: dict) -> None:
    """Hand a frame's rgb, depth and free-space PNGs to ``submit(fn, *args)``."""
    submit(_write_png, out / "rgb" / f"{name}.png", fr["rgb"][..., ::-1])
    submit(_write_png, out / "depth" / f"{name}.png", sn.quantize_depth(fr["depth"], DEPTH_SCALE))
    submit(_write_png, out / "freespace" / f"{name}.png", fr["free"].astype(np.uint8) * 255)


def _write_png(path: Path, img: np.ndarray) -> None:
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise OSError(f"could not encode {path}")
    write_bytes(path, buf.tobytes())


def ensure_twin(
    data_dir, n_frames: int, seed: int = 0, scale: float = 1.0, progress: bool = True
) -> Path:
    """Generate the full-scale twin into ``data_dir`` unless a matching one is cached there.

    Built in a temporary sibling and swapped in whole (:func:`perceptlab.io.cached_dir`), so
    an interrupted run never leaves a half-written twin that a later run would trust.
    """
    data_dir = Path(data_dir)
    # version 3: the sim.body abduction fix (arms swing outward), workers kept clear of the lens
    config = {"version": 3, "n_frames": n_frames, "seed": seed, "scale": scale}
    cached_dir(
        data_dir,
        config,
        lambda tmp: write_twin(tmp, n_frames, seed, scale, progress=progress),
        stamp="twin_config.json",
    )
    return data_dir
