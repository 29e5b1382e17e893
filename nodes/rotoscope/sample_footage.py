"""Deterministic sample footage: `python -m nodes.rotoscope.sample_footage --out graphs/data`.

Renders the capsule mannequin (humanoid17) doing the sample walk and kick-and-punch through
a front and a side perspective camera (4 m, 50° FOV, 640x360, taped floor cross), with a
sync flash near the start and the side camera started SIDE_LEAD frames before the front;
plus one ChArUco calibration clip per camera, keyframe traces of the actor (from the known
poses, with 1-2 px of hand-like jitter), a page of 2D keyframe drawings with its
single-view trace (thesis Fig. 4.1), and `sample_truth.json` holding the ground truth.

Clocks: the sync clock is the front camera's frame index. Side video frame j shows sync
frame j - SIDE_LEAD. Traces are keyed in the sync clock.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from nodes.anim.camera import Camera, front_camera, side_camera
from nodes.anim.motion import Clip, forward_kinematics
from nodes.anim.skeleton import Skeleton, humanoid17
from nodes.anim.trace import Trace, TraceKey, ViewInfo, write_trace

from .calibrate import BoardPlacement, BoardSpec, rig_to_dict
from .mannequin_render import SceneRenderer, mannequin_capsules
from .sample_motions import MOTIONS, WALK_PERIOD

FPS = 24
SIZE = (640, 360)
DISTANCE, FOV_DEG = 4.0, 50.0
FOCAL_POINT = (0.0, 0.85, 0.0)  # cameras level, aimed at the actor's mid-height
SECONDS = 2.5
SIDE_LEAD = 3  # the side camera started this many frames before the front one
FLASH_FRAME = 3  # sync clock frame of the flash
KEY_STEP = 5  # the animator traces every fifth frame
JITTER_PX = 0.8  # sigma of the hand jitter, clipped to 2 px
CALIB_MOVING, CALIB_STILL = 24, 4  # board views for intrinsics, then at its reference place
SEED = 1998
FOURCC = "mp4v"


def sample_cameras(size: tuple[int, int] = SIZE) -> list[Camera]:
    fp = np.array(FOCAL_POINT)
    return [front_camera(DISTANCE, FOV_DEG, size, fp), side_camera(DISTANCE, FOV_DEG, size, fp)]


def clip_for(motion: str, start: int, frames: int, skeleton: Skeleton) -> Clip:
    root, ch = MOTIONS[motion](np.arange(start, start + frames) / FPS, skeleton)
    return Clip(skeleton, float(FPS), root, ch)


def _write_video(path: Path, frames: list[np.ndarray], fps: float = FPS) -> None:
    import cv2

    from nodegraph.fileio import atomic_target

    h, w = frames[0].shape[:2]
    with atomic_target(path) as tmp:  # a failed render never leaves half a video
        out = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*FOURCC), fps, (w, h))
        if not out.isOpened():
            raise RuntimeError(f"OpenCV cannot write {FOURCC} video to {tmp}")
        for f in frames:
            out.write(f)
        out.release()


def flash(image: np.ndarray, strength: float, region: tuple[slice, slice] | None = None
          ) -> np.ndarray:
    """Brighten toward white by `strength` (0..1), over the whole image or one region."""
    out = image.astype(np.float32)
    sl = region or (slice(None), slice(None))
    out[sl] += (255.0 - out[sl]) * strength
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)


FLASH_PROFILE = (0.75, 0.3)  # strength on the flash frame and the next (phosphor decay)


def render_views(clip: Clip, cameras: list[Camera], starts: dict[str, int],
                 n_frames: dict[str, int], flash_frame: int | None) -> dict[str, list[np.ndarray]]:
    """Frames per view; view v's frame j shows clip frame j - starts[v] (clip frame 0 = sync 0)."""
    sk = clip.skeleton
    pos, tips = forward_kinematics(sk, clip.root, clip.quats, with_tips=True)
    li = sk.link_indices
    out = {}
    for cam in cameras:
        r = SceneRenderer(cam)
        frames = []
        for j in range(n_frames[cam.name]):
            c = int(np.clip(j - starts[cam.name], 0, clip.n_frames - 1))
            img = r.render(mannequin_capsules(sk.links, pos[c, li], tips[c, li]))
            if flash_frame is not None:
                k = j - starts[cam.name] - flash_frame
                if 0 <= k < len(FLASH_PROFILE):
                    img = flash(img, FLASH_PROFILE[k])
            frames.append(img)
        out[cam.name] = frames
    return out


def _point_ids(sk: Skeleton) -> dict[tuple[str, int], int]:
    """One hand-placed point per joint and per end site: a connected trace shares them."""
    ids: dict[tuple[str, int], int] = {}
    for i in sk.link_indices:
        ids.setdefault(("joint", int(i)), len(ids))
        tip = sk.tip_index(int(i))
        ids.setdefault(("joint", tip) if tip is not None else ("end", int(i)), len(ids))
    return ids


def traced_key(sk: Skeleton, frame: int, root: np.ndarray, quats: np.ndarray,
               cameras: list[Camera], rng: np.random.Generator, jitter: float = JITTER_PX,
               project=None) -> TraceKey:
    """What an animator's stick trace of this pose looks like: every link in every view,
    endpoints jittered by up to 2 px, twist of the twist links, a root mark."""
    from nodes.anim.rotations import link_twists

    joints, tips = forward_kinematics(sk, root[None], quats[None], with_tips=True)
    joints, tips = joints[0], tips[0]
    ids = _point_ids(sk)
    segs, roots = {}, {}
    for cam in cameras:
        proj = project or (lambda c, p: c.project(p))
        noise = np.clip(rng.normal(0.0, jitter, (len(ids) + 1, 2)), -2.0, 2.0)
        view = {}
        for i in sk.link_indices:
            i = int(i)
            tip = sk.tip_index(i)
            a = proj(cam, joints[i]) + noise[ids[("joint", i)]]
            key = ("joint", tip) if tip is not None else ("end", i)
            b = proj(cam, tips[i]) + noise[ids[key]]
            view[sk.names[i]] = np.array([a, b])
        segs[cam.name] = view
        roots[cam.name] = proj(cam, joints[0]) + noise[-1]
    tw = link_twists(sk, quats[None])[0]
    twist = {sk.names[i]: round(float(tw[i]), 2) for i in sk.link_indices
             if sk.joints[int(i)].twist_link}
    return TraceKey(frame, segs, twist=twist, root=roots)


def make_trace(clip: Clip, cameras: list[Camera], sources: dict[str, str], keyframes: list[int],
               seed: int) -> Trace:
    rng = np.random.default_rng(seed)
    keys = {k: traced_key(clip.skeleton, k, clip.root[k], clip.quats[k], cameras, rng)
            for k in keyframes}
    views = {c.name: ViewInfo(c.name, sources[c.name], c.size) for c in cameras}
    return Trace(clip.skeleton.name, views, keys)


def repeated_walk_trace(seconds: float, sources: dict[str, str], seed: int = 7) -> Trace:
    """The sample walk over and over for `seconds`, traced every KEY_STEP frames through
    the sample cameras (a long clip of real-size work: walked on, it would leave the front
    camera's view in ~3 s, and triangulate rightly refuses a scene behind a camera)."""
    n = int(round(seconds * FPS))
    base = clip_for("walk", 0, int(SECONDS * FPS), humanoid17())
    idx = np.arange(n) % len(base.root)
    clip = Clip(base.skeleton, base.fps, base.root[idx], base.channels[idx])
    return make_trace(clip, sample_cameras(), sources, list(range(0, n, KEY_STEP)), seed)


# --- calibration clip ----------------------------------------------------------

def _rot(axis: str, deg: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler(axis, deg, degrees=True).as_matrix()


# Board views for the intrinsics: tilts up to ~40 deg both ways (they pin the focal length),
# distances 1.7-3.6 m, and centres over a 3x3 grid of the picture (edges for distortion).
_TILTS_X = (-38, 32, -20, 25, 0, -32, 38, 12)
_TILTS_Y = (32, -38, 25, -20, -32, 5, 15, 38)
_GRID = ((-1, -1), (0, 1), (1, 0), (-1, 1), (1, -1), (0, 0), (-1, 0), (1, 1), (0, -1))


def moving_board_poses(cam: Camera, spec: BoardSpec, n: int, rng: np.random.Generator
                       ) -> list[tuple[np.ndarray, np.ndarray]]:
    """(R_wb, origin) of a board held at varied tilts, distances and places in the picture."""
    w, h = cam.size
    poses = []
    for i in range(n):
        d = 1.7 + 1.9 * ((i * 5) % 8) / 7  # shuffled so near and far views alternate
        tilt_x = _TILTS_X[i % 8] + rng.uniform(-5, 5)
        tilt_y = _TILTS_Y[(i * 3) % 8] + rng.uniform(-5, 5)
        roll = rng.uniform(-25, 25)
        R_cb = _rot("x", tilt_x) @ _rot("y", tilt_y) @ _rot("z", roll)  # board -> camera
        gx, gy = _GRID[i % len(_GRID)]
        half_w = d * (w / 2) / cam.K[0, 0]  # half the picture's width at depth d, metres
        half_h = d * (h / 2) / cam.K[1, 1]
        cx = gx * max(0.0, half_w - 0.4 * spec.width) * rng.uniform(0.8, 1.0)
        cy = gy * max(0.0, half_h - 0.4 * spec.height) * rng.uniform(0.8, 1.0)
        R_wb = cam.R.T @ R_cb
        centre = cam.R.T @ (np.array([cx, cy, d]) - cam.t)
        origin = centre - R_wb @ np.array([spec.width / 2, spec.height / 2, 0.0])
        poses.append((R_wb, origin))
    return poses


def _board_texture(spec: BoardSpec, px: int = 120) -> tuple[np.ndarray, float]:
    img = spec.image(px_per_square=px, margin_squares=0.5)
    rgb = np.repeat((img.astype(np.float32) / 255.0 * 0.92)[..., None], 3, axis=2)
    return rgb, 0.5 * spec.square  # texture, margin in metres


def render_board(r: SceneRenderer, spec: BoardSpec, R_wb: np.ndarray, origin: np.ndarray
                 ) -> np.ndarray:
    import cv2

    tex, m = _board_texture(spec)
    w, h = spec.width + m, spec.height + m
    local = np.array([[-m, -m, 0], [w, -m, 0], [w, h, 0], [-m, h, 0]])
    img = r.with_plane_texture(tex, origin + local @ R_wb.T)
    small = cv2.resize(img, r.camera.size, interpolation=cv2.INTER_AREA)
    return np.clip(small * 255 + 0.5, 0, 255).astype(np.uint8)[..., ::-1].copy()


def calibration_frames(cam: Camera, spec: BoardSpec, placement: BoardPlacement,
                       rng: np.random.Generator) -> list[np.ndarray]:
    r = SceneRenderer(cam, supersample=4)
    poses = moving_board_poses(cam, spec, CALIB_MOVING, rng)
    poses += [placement.board_to_world(spec)] * CALIB_STILL
    return [render_board(r, spec, R_wb, o) for R_wb, o in poses]


# --- page of keyframe drawings (thesis Fig. 4.1) ------------------------------

PAGE_SIZE = (1200, 420)
PAGE_PX_PER_M = 200.0


def drawings_page(clip: Clip, keyframes: list[int], rng: np.random.Generator
                  ) -> tuple[np.ndarray, Trace, dict]:
    """Side-view stick drawings of the keyframes spaced along a sheet, each over a floor line.

    Each drawing is placed in its own cell (the pose's forward travel is removed so they do
    not overlap); `truth` records each cell's origin so positions can be recovered."""
    import cv2

    sk = clip.skeleton
    w, h = PAGE_SIZE
    page = np.full((h, w, 3), 250, np.uint8)
    cell = w / len(keyframes)
    floor_v = h - 50.0
    origins = {}

    def project_for(k: int, i: int):
        ox = cell * (i + 0.5) - PAGE_PX_PER_M * float(clip.root[k, 2])
        origins[k] = [ox, floor_v]
        return lambda _cam, p: np.array([ox + PAGE_PX_PER_M * p[2], floor_v - PAGE_PX_PER_M * p[1]])

    keys = {}
    for i, k in enumerate(keyframes):
        key = traced_key(sk, k, clip.root[k], clip.quats[k], [_PageView()], rng,
                         project=project_for(k, i))
        keys[k] = key
        cx = int(cell * (i + 0.5))
        cv2.line(page, (cx - 70, int(floor_v)), (cx + 70, int(floor_v)), (150, 150, 150), 2)
        cv2.putText(page, str(k), (cx - 10, h - 15), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (90, 90, 90),
                    1, cv2.LINE_AA)
        for name, s in key.segments["page"].items():
            colour = (40, 40, 200) if name.startswith("Left") else \
                (200, 80, 40) if name.startswith("Right") else (30, 30, 30)
            a, b = (tuple(int(round(c * 16)) for c in p) for p in s)
            cv2.line(page, a, b, colour, 3, cv2.LINE_AA, shift=4)
        head = key.segments["page"]["Head"]
        centre = tuple(int(round(c * 16)) for c in head.mean(axis=0))
        cv2.circle(page, centre, 16 * 14, (30, 30, 30), 2, cv2.LINE_AA, shift=4)
    trace = Trace(sk.name, {"page": ViewInfo("page", "walk_drawings.png", PAGE_SIZE)}, keys)
    truth = {"view": "side (orthographic)", "px_per_m": PAGE_PX_PER_M,
             "cell_origins": {str(k): v for k, v in origins.items()},
             "mapping": "u = origin_u + px_per_m * z, v = origin_v - px_per_m * y"}
    return page, trace, truth


class _PageView:
    name = "page"


# --- everything ---------------------------------------------------------------

def generate(out: Path) -> dict:
    import cv2

    out.mkdir(parents=True, exist_ok=True)
    sk = humanoid17()
    cams = sample_cameras()
    n = int(round(SECONDS * FPS))
    starts = {"front": 0, "side": SIDE_LEAD}
    counts = {"front": n, "side": n + SIDE_LEAD}
    keyframes = list(range(0, n, KEY_STEP))
    truth: dict = {"format": "rotograph.sample_truth", "version": 1, "fps": FPS,
                   "skeleton": sk.name, "rig": rig_to_dict(cams), "side_lead": SIDE_LEAD,
                   "sync": {"reference": "front", "offsets": {"front": 0, "side": SIDE_LEAD},
                            "meaning": "view frame = sync frame + offset"},
                   "clips": {}, "videos": {}}
    for m_i, motion in enumerate(MOTIONS):
        # The clip covers sync frames -SIDE_LEAD .. n-1; clip frame c is sync frame c - lead.
        full = clip_for(motion, -SIDE_LEAD, n + SIDE_LEAD, sk)
        sync_clip = clip_for(motion, 0, n, sk)
        views = render_views(full, cams, {"front": -SIDE_LEAD, "side": 0}, counts, FLASH_FRAME
                             + SIDE_LEAD)
        sources = {}
        for cam in cams:
            name = f"{motion}_{cam.name}.mp4"
            _write_video(out / name, views[cam.name])
            sources[cam.name] = name
            truth["videos"][name] = {"view": cam.name, "clip": motion, "frames": counts[cam.name],
                                     "first_sync_frame": -starts[cam.name],
                                     "flash_frame": FLASH_FRAME + starts[cam.name]}
        trace = make_trace(sync_clip, cams, sources, keyframes, SEED + m_i)
        write_trace(trace, out / f"{motion}.trace.json")
        truth["clips"][motion] = {"frames": n, "keyframes": keyframes,
                                  "trace": f"{motion}.trace.json",
                                  "root": np.round(sync_clip.root, 6).tolist(),
                                  "channels": np.round(sync_clip.channels, 5).tolist()}
    spec, placement = BoardSpec(), BoardPlacement()
    rng = np.random.default_rng(SEED)
    truth["calibration"] = {"board": spec.to_dict(),
                            "placement": {"kind": placement.kind,
                                          "facing_deg": placement.facing_deg,
                                          "lift": placement.lift},
                            "clips": {}}
    for cam in cams:
        frames = calibration_frames(cam, spec, placement, rng)
        name = f"calib_{cam.name}.mp4"
        _write_video(out / name, frames)
        truth["calibration"]["clips"][name] = {"view": cam.name, "frames": len(frames),
                                               "reference_frame": len(frames) - 1}
    walk = clip_for("walk", 0, n, sk)
    # One whole stride on the page, its last drawing the first pose one stride on, so the
    # walk-cycle template can cycle it (keys 4 frames apart keep V(t) from the poses monotone).
    stride = int(round(WALK_PERIOD * FPS))
    page_keys = list(range(0, stride + 1, stride // 6))
    page, page_trace, page_truth = drawings_page(walk, page_keys, np.random.default_rng(SEED))
    ok, buf = cv2.imencode(".png", page)
    assert ok
    from nodegraph.fileio import atomic_write

    atomic_write(out / "walk_drawings.png", buf.tobytes())
    write_trace(page_trace, out / "walk_drawings.trace.json")
    truth["drawings"] = {"image": "walk_drawings.png", "trace": "walk_drawings.trace.json",
                         "clip": "walk", **page_truth}
    atomic_write(out / "sample_truth.json", json.dumps(truth, indent=1) + "\n")
    atomic_write(out / "board.png", cv2.imencode(".png", spec.image(100))[1].tobytes())
    return truth


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="graphs/data", help="folder to write the sample into")
    args = ap.parse_args(argv)
    truth = generate(Path(args.out))
    files = sorted(p.name for p in Path(args.out).iterdir() if not p.name.startswith("."))
    print(f"wrote {len(files)} files to {args.out}: {', '.join(files)} "
          f"({len(truth['videos'])} videos)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
