"""Real offscreen rendering (EGL): a known pose lands where the camera says it does."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SAMPLE_ARCHIVE

import engine

pytestmark = pytest.mark.render

# A figure in metres, facing +Z, arms out to the sides (left = +X), one frame
# standing and one frame with the right arm raised (ZXY: Z first, about the shoulder).
KNOWN_POSE_BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 0.25 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT Neck
    {
      OFFSET 0 0.30 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT Head
      {
        OFFSET 0 0.12 0.02
        CHANNELS 3 Zrotation Xrotation Yrotation
        End Site
        {
          OFFSET 0 0.15 0
        }
      }
      JOINT LeftArm
      {
        OFFSET 0.18 0 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        JOINT LeftHand
        {
          OFFSET 0.50 0 0
          CHANNELS 3 Zrotation Xrotation Yrotation
          End Site
          {
            OFFSET 0.08 0 0
          }
        }
      }
      JOINT RightArm
      {
        OFFSET -0.18 0 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        JOINT RightHand
        {
          OFFSET -0.50 0 0
          CHANNELS 3 Zrotation Xrotation Yrotation
          End Site
          {
            OFFSET -0.08 0 0
          }
        }
      }
    }
  }
  JOINT LeftUpLeg
  {
    OFFSET 0.10 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT LeftFoot
    {
      OFFSET 0 -0.85 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 0 0.12
      }
    }
  }
  JOINT RightUpLeg
  {
    OFFSET -0.10 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT RightFoot
    {
      OFFSET 0 -0.85 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 0 0.12
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
0.3 0.9 -0.2 0 0 0  0 0 0  0 0 0  0 0 0  0 0 0  0 0 0  0 0 0  0 0 0  0 0 0  0 0 0  0 0 0  0 0 0
0.3 0.9 -0.2 0 0 0  0 0 0  0 0 0  0 0 0  0 0 0  0 0 0  -60 0 0  0 0 0  0 0 0  0 0 0  0 0 0  0 0 0
"""


@pytest.fixture(scope="module")
def service():
    from engine.render.renderer import RenderError, render_service

    try:
        return render_service()
    except RenderError as exc:
        pytest.skip(f"EGL cannot initialise here: {exc}")


@pytest.fixture(scope="module")
def known():
    from engine.render.frames import avatar_frames

    return avatar_frames(engine.parse_bvh(KNOWN_POSE_BVH), metres_per_unit=1.0)


def _segment_distance(px: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of every pixel centre px (P, 2) to each segment a-b (S, 2) -> (P, S)."""
    ab = b - a
    t = np.clip(np.einsum("psk,sk->ps", px[:, None] - a[None], ab) / np.maximum((ab * ab).sum(1), 1e-12), 0, 1)
    closest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(px[:, None] - closest, axis=2)


@pytest.mark.parametrize("frame", [0, 1])
@pytest.mark.parametrize(
    "camera",
    ["yaw=0,pitch=0", "yaw=50,pitch=25,distance=3.2", "yaw=200,pitch=-10,fixed,target=0.3:0.8:-0.2,distance=4"],
)
def test_joints_project_onto_avatar_pixels_and_the_rest_stays_background(service, known, frame, camera):
    from engine.render.camera import camera_for_frame, camera_from_spec, project
    from engine.render.renderer import RenderJob
    from engine.render.spec import Style

    W, H = 200, 150
    style = Style(show_grid=False, show_shadow=False, show_contacts=False)
    cam = camera_from_spec(camera, known.joints[frame : frame + 1], W, H)
    points = known.points[frame]
    image = service.render(RenderJob(known.skeleton, points, cam, (W, H), style, known.floor))
    assert image.shape == (H, W, 3) and image.dtype == np.uint8
    background = np.array(style.background)
    is_bg = (image == background).all(axis=2)

    used = camera_for_frame(cam, points[: known.skeleton.num_joints])
    px, depth = project(points, used, W, H)
    assert (depth > 0).all()
    # every joint's pixel is drawn (joint or bone colour), never background
    for j in range(known.skeleton.num_joints):
        x, y = int(px[j, 0]), int(px[j, 1])
        assert 0 <= x < W and 0 <= y < H, f"joint {j} projects outside the image"
        assert not is_bg[y, x], f"joint {j} at pixel {(x, y)} is background"
        assert np.abs(image[y, x].astype(int) - background).sum() > 60
    # pixels farther from every projected bone than a joint's projected radius are background
    focal = H / (2 * np.tan(np.radians(used.fov_y) / 2))
    reach = focal * style.joint_radius / depth.min() + 2.5
    bones = known.skeleton.bones
    ys, xs = np.mgrid[0:H, 0:W]
    centres = np.c_[xs.ravel() + 0.5, ys.ravel() + 0.5]
    far = (_segment_distance(centres, px[bones[:, 0]], px[bones[:, 1]]) > reach).all(axis=1).reshape(H, W)
    assert far.mean() > 0.5
    assert is_bg[far].all(), f"{(~is_bg[far]).sum()} pixels away from the avatar are not background"
    # and the avatar covers a real area
    assert (~is_bg).sum() > 150


def test_raised_arm_moves_the_hand_pixels(service, known):
    """Frame 1 lifts the right arm: the hand's projected pixel is drawn only in frame 1."""
    from engine.render.camera import Camera, camera_for_frame, project
    from engine.render.renderer import RenderJob
    from engine.render.spec import Style

    W, H = 160, 160
    style = Style(show_grid=False, show_shadow=False, show_contacts=False)
    cam = Camera(yaw=0, pitch=0, distance=3.5, track=False, target=(0.3, 1.0, -0.2))
    hand = engine.parse_bvh(KNOWN_POSE_BVH).index("RightHand")
    imgs = [service.render(RenderJob(known.skeleton, known.points[f], cam, (W, H), style, known.floor)) for f in (0, 1)]
    px = [project(known.points[f, hand], camera_for_frame(cam, known.points[f]), W, H)[0].astype(int) for f in (0, 1)]
    bg = np.array(style.background)
    assert np.linalg.norm(px[0] - px[1]) > 10
    assert not (imgs[1][px[1][1], px[1][0]] == bg).all()
    assert (imgs[0][px[1][1], px[1][0]] == bg).all()  # where the raised hand is, frame 0 is empty
    assert (imgs[1][px[0][1], px[0][0]] == bg).all()


def test_ground_grid_shadow_and_contacts_are_drawn_under_the_avatar(service, known):
    from engine.render.camera import Camera, camera_for_frame, project
    from engine.render.renderer import RenderJob
    from engine.render.spec import Style

    W, H = 200, 150
    cam = Camera(yaw=20, pitch=35, distance=3.5)
    plain = service.render(
        RenderJob(
            known.skeleton,
            known.points[0],
            cam,
            (W, H),
            Style(show_grid=False, show_shadow=False, show_contacts=False),
            known.floor,
        )
    )
    full = service.render(RenderJob(known.skeleton, known.points[0], cam, (W, H), Style(), known.floor))
    style = Style()
    assert ((full == style.grid).all(axis=2)).sum() > 100
    shadow = (full == style.shadow).all(axis=2)
    assert shadow.sum() > 30
    # the shadow lies on the floor, below the hips on screen
    hips = project(known.points[0, 0], camera_for_frame(cam, known.points[0]), W, H)[0]
    assert np.nonzero(shadow)[0].mean() > hips[1]
    assert ((plain == style.shadow).all(axis=2)).sum() == 0
    # the toes are on the floor: contact rings there, none in the plain render
    contact = (full == style.contact).all(axis=2)
    assert contact.sum() > 10 and ((plain == style.contact).all(axis=2)).sum() == 0
    toes = project(known.points[0, known.skeleton.num_joints :][-2:], camera_for_frame(cam, known.points[0]), W, H)[0]
    ys, xs = np.nonzero(contact)
    assert min(np.hypot(xs - toes[0, 0], ys - toes[0, 1]).min(), np.hypot(xs - toes[1, 0], ys - toes[1, 1]).min()) < 8


def test_tracking_camera_keeps_a_walking_avatar_centred(service):
    from engine.render.camera import Camera, camera_fit
    from engine.render.frames import avatar_frames
    from engine.render.renderer import RenderJob
    from engine.render.spec import Style

    fr = avatar_frames(engine.load_bvh(SAMPLE_ARCHIVE / "walk" / "walk_02_01.bvh"))
    first, last = 20, fr.num_frames - 20
    travel = np.linalg.norm(fr.joints[last, 0] - fr.joints[first, 0])
    assert travel > 1.0  # the walker really goes somewhere
    W, H = 160, 120
    style = Style(show_grid=False, show_shadow=False, show_contacts=False)

    def centre_of_avatar(cam, i):
        img = service.render(RenderJob(fr.skeleton, fr.points[i], cam, (W, H), style, fr.floor))
        ys, xs = np.nonzero(~(img == style.background).all(axis=2))
        return np.array([(xs.min() + xs.max()) / 2, (ys.min() + ys.max()) / 2])

    tracking = camera_fit(fr.joints[first:last], Camera(), W, H)
    fixed = camera_fit(fr.joints[first:last], Camera(track=False), W, H)
    for i in (first, last):
        assert np.linalg.norm(centre_of_avatar(tracking, i) - (W / 2, H / 2)) < 10
    moved = np.linalg.norm(centre_of_avatar(fixed, first) - centre_of_avatar(fixed, last))
    assert moved > 20


def test_render_thread_drops_stale_jobs_and_keeps_the_newest(known):
    from engine.render.renderer import RenderJob, render_service

    service = render_service()
    seen = []
    for i in range(200):
        service.submit(
            RenderJob(known.skeleton, known.points[i % 2], size=(64, 48), tag=i),
            on_frame=lambda img, job: seen.append(job.tag),
        )
    # a blocking render is served after at most the one pending job
    service.render(RenderJob(known.skeleton, known.points[0], size=(64, 48)))
    import time

    for _ in range(200):
        if service.latest() is not None and service.latest()[1].tag == 199:
            break
        time.sleep(0.01)
    assert service.latest()[1].tag == 199
    assert seen == sorted(seen) and seen[-1] == 199
    assert len(seen) < 200  # stale ones were dropped, not queued
    assert service.stats["dropped"] >= 200 - len(seen)


def test_thumbnail_is_a_png_of_a_moving_frame(service, tmp_path):
    from PIL import Image

    from engine.render.frames import avatar_frames
    from engine.render.thumbnail import render_thumbnail, representative_frame

    m = engine.load_bvh(SAMPLE_ARCHIVE / "jump" / "jump_balance_02_04.bvh")
    out = tmp_path / "thumb.png"
    render_thumbnail(m, out, size=(160, 120))
    im = Image.open(out)
    assert im.format == "PNG" and im.size == (160, 120)
    a = np.asarray(im.convert("RGB"))
    assert len(np.unique(a.reshape(-1, 3), axis=0)) > 20
    i = representative_frame(avatar_frames(m).joints)
    assert m.num_frames // 10 <= i < m.num_frames - m.num_frames // 10  # never CMU's synthetic T-pose frame 0


def test_gif_has_the_right_frame_count_and_duration(service, tmp_path):
    from PIL import Image

    from engine.render.gif import render_gif

    m = engine.load_bvh(SAMPLE_ARCHIVE / "run" / "run_09_01.bvh")
    out = tmp_path / "run.gif"
    n = render_gif(m, out, size=(80, 60), frames=slice(0, 90), stride=4)
    assert n == 23  # frames 0, 4, ..., 88
    im = Image.open(out)
    assert im.n_frames == 23
    total = 0
    for k in range(im.n_frames):
        im.seek(k)
        assert im.size == (80, 60)
        total += im.info["duration"]
    assert abs(total - 23 * 4 * m.frame_time * 1000) <= 10  # GIF delays are whole centiseconds


def test_avatar_render_command_writes_png_and_gif(service, tmp_path, capsys):
    from PIL import Image

    from avatar.cli import main

    bvh = SAMPLE_ARCHIVE / "walk" / "walk_02_01.bvh"
    assert (
        main(
            [
                "render",
                str(bvh),
                "-o",
                str(tmp_path / "a.png"),
                "--size",
                "120x90",
                "--frames",
                "50",
                "--camera",
                "yaw=90,pitch=5",
            ]
        )
        == 0
    )
    assert Image.open(tmp_path / "a.png").size == (120, 90)
    assert (
        main(
            ["render", str(bvh), "-o", str(tmp_path / "a.gif"), "--size", "64x48", "--frames", "0:40", "--stride", "10"]
        )
        == 0
    )
    assert Image.open(tmp_path / "a.gif").n_frames == 4
    assert main(["render", str(bvh), "-o", str(tmp_path / "a.jpg")]) == 2
    assert main(["render", str(bvh), "-o", str(tmp_path / "b.png"), "--camera", "zoom=2"]) == 2
    assert "unknown camera setting" in capsys.readouterr().err


def test_camera_pan_zoom_and_orbit_move_the_projection_as_promised():
    """Pure numpy: no renderer needed."""
    from engine.render.camera import Camera, camera_orbit, camera_pan, camera_zoom, project

    W, H = 200, 100
    cam = Camera(yaw=0, pitch=0, distance=5, target=(1.0, 1.0, -2.0), track=False)
    centre = np.array(cam.target)
    assert np.allclose(project(centre, cam, W, H)[0], (W / 2, H / 2))
    panned = camera_pan(cam, 0.1, -0.2)  # view moves right and down: the old centre goes left and up
    assert np.allclose(project(centre, panned, W, H)[0], (W / 2 - 0.1 * H, H / 2 - 0.2 * H))
    side = centre + (0.5, 0.0, 0.0)
    off = project(side, cam, W, H)[0][0] - W / 2
    assert off > 0  # +X (the character's left, facing the camera) is on screen right at yaw 0
    assert np.isclose(project(side, camera_zoom(cam, 2.0), W, H)[0][0] - W / 2, 2 * off)
    turned = camera_orbit(cam, 90.0)
    assert project(centre + (0.0, 0.0, -0.5), turned, W, H)[0][0] > W / 2 + 1
    assert np.isclose(project(side, turned, W, H)[0][0], W / 2)
    assert camera_orbit(cam, 0, 200).pitch == 89.0


def test_osmesa_is_selectable_and_draws_the_same_picture(service, tmp_path):
    """PYOPENGL_PLATFORM=osmesa in a fresh process (the platform is fixed at import)."""
    import subprocess
    import sys

    from conftest import ROOT

    from engine.render.camera import Camera
    from engine.render.frames import avatar_frames
    from engine.render.renderer import RenderJob

    code = (
        "import sys, numpy as np, engine\n"
        "from engine.render.frames import avatar_frames\n"
        "from engine.render.renderer import Renderer, RenderJob\n"
        "from engine.render.camera import Camera\n"
        "fr = avatar_frames(engine.load_bvh(sys.argv[1]))\n"
        "r = Renderer((96, 72))\n"
        "np.save(sys.argv[2], r.render(RenderJob(fr.skeleton, fr.points[60], Camera(distance=3.5), (96, 72), "
        "floor=fr.floor)))\n"
        "import OpenGL; print(OpenGL.platform.PLATFORM.__class__.__name__)\n"
    )
    bvh = SAMPLE_ARCHIVE / "walk" / "walk_02_01.bvh"
    env = {**__import__("os").environ, "PYOPENGL_PLATFORM": "osmesa"}
    out = subprocess.run(
        [sys.executable, "-c", code, str(bvh), str(tmp_path / "o.npy")],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    if out.returncode != 0 and "OSMesa" in out.stderr and "cannot start" in out.stderr:
        pytest.skip(f"OSMesa is not installed: {out.stderr[-300:]}")
    assert out.returncode == 0, out.stderr
    assert "OSMesa" in out.stdout
    osmesa = np.load(tmp_path / "o.npy")
    fr = avatar_frames(engine.load_bvh(bvh))
    egl = service.render(RenderJob(fr.skeleton, fr.points[60], Camera(distance=3.5), (96, 72), floor=fr.floor))
    assert osmesa.shape == egl.shape
    assert np.abs(osmesa.astype(int) - egl).mean() < 2.0


def test_our_forward_pass_draws_what_pyrenders_own_pass_draws(tmp_path):
    """The renderer draws the avatar scene with its own lean pass (pyrender's programs and
    buffers, the per-draw lookups done once per scene). In a fresh process (one EGL
    renderer per process), pictures of several poses, with and without antialiasing and at
    two sizes, are compared with pyrender's own forward pass over the same posed scene."""
    import subprocess
    import sys

    from conftest import ROOT

    code = (
        "import sys, numpy as np, engine\n"
        "import engine.render.renderer as R\n"
        "from engine.render.frames import avatar_frames\n"
        "from engine.render.camera import Camera\n"
        "fr = avatar_frames(engine.load_bvh(sys.argv[1]))\n"
        "r = R.Renderer((96, 72))\n"
        "out = []\n"
        "cases = [((96, 72), False, 0), ((96, 72), False, 60), ((160, 120), True, 30), ((64, 48), False, 90)]\n"
        "for size, aa, i in cases:\n"
        "    job = R.RenderJob(fr.skeleton, fr.points[i], Camera(distance=3.5), size, floor=fr.floor, antialias=aa)\n"
        "    ours = r.render(job)\n"
        "    scene = r._scene(job.skeleton, job.style)\n"
        "    R._MSAA_SAMPLES[0] = 4 if aa else 0\n"
        "    r._offscreen.viewport_width, r._offscreen.viewport_height = size\n"
        "    theirs, _ = r._offscreen.render(scene.scene, r._pyrender.RenderFlags.FLAT)\n"
        "    r._pass._scene = None  # pyrender's pass may have changed GL state: prepare again\n"
        "    r._offscreen._platform.make_current()\n"
        "    out += [ours, theirs]\n"
        "np.savez(sys.argv[2], *out)\n"
    )
    bvh = SAMPLE_ARCHIVE / "walk" / "walk_02_01.bvh"
    got = subprocess.run(
        [sys.executable, "-c", code, str(bvh), str(tmp_path / "p.npz")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    if got.returncode != 0 and "cannot start offscreen OpenGL" in got.stderr:
        pytest.skip(f"no offscreen OpenGL: {got.stderr[-300:]}")
    assert got.returncode == 0, got.stderr
    pictures = np.load(tmp_path / "p.npz")
    pairs = [(pictures[f"arr_{k}"], pictures[f"arr_{k + 1}"]) for k in range(0, len(pictures.files), 2)]
    for ours, theirs in pairs:
        assert ours.shape == theirs.shape and ours.dtype == np.uint8
        assert len(np.unique(ours.reshape(-1, 3), axis=0)) > 8  # a picture, not a cleared frame
        differ = (ours != theirs).any(axis=2)
        # the same picture, up to the order of draws whose depths tie (pyrender's is a set's)
        assert differ.mean() < 0.002, f"{differ.sum()} of {differ.size} pixels differ"
