"""Pictures of the arm (issue 23): offscreen MuJoCo frames of a run — the arm as capsules between its
joint frames, a translucent ghost at the reference pose q_d, the time and the law in a corner —
written as .mp4 (imageio + imageio-ffmpeg) or .gif (imageio's Pillow writer).

Headless: MuJoCo renders through EGL (``MUJOCO_GL=egl``, set here unless the user chose another);
without a working GL context it is one ``RenderError`` line naming the ``MUJOCO_GL`` values to try.
"""

import os

import numpy as np

from robust_pid_control.core.mujoco_plant import MujocoEngine, import_mujoco

FORMATS = (".mp4", ".gif")
ARM_RGBA = (0.85, 0.45, 0.1, 1.0)      # the arm: opaque orange
GHOST_RGBA = (0.35, 0.75, 1.0, 0.45)   # the reference pose: translucent light blue


class RenderError(RuntimeError):
    """Rendering is not possible here; the message says what to do."""


def _check_path(path):
    suffix = os.path.splitext(str(path))[1].lower()
    if suffix not in FORMATS:
        raise RenderError(f"--render {path}: must end in {' or '.join(FORMATS)}")
    return suffix


def _link_segments(engine, q):
    """[(from, to)] world points of the arm's links at q: each body's origin to its parent's."""
    mj, model, data = engine._mj, engine.model, engine.data
    engine._set_state(q, np.zeros(len(q)))
    mj.mj_kinematics(model, data)
    segments = []
    for body in range(1, model.nbody):
        start, end = data.xpos[model.body_parentid[body]].copy(), data.xpos[body].copy()
        if np.linalg.norm(end - start) > 1e-6:
            segments.append((start, end))
    return segments


def _add_capsules(mj, scene, segments, radius, rgba):
    for start, end in segments:
        if scene.ngeom >= scene.maxgeom:
            return
        geom = scene.geoms[scene.ngeom]
        mj.mjv_initGeom(geom, mj.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.zeros(9),
                        np.array(rgba, dtype=np.float32))
        mj.mjv_connector(geom, mj.mjtGeom.mjGEOM_CAPSULE, radius, start, end)
        scene.ngeom += 1


def _label(frame, text):
    """``text`` drawn in the top-left corner of an RGB frame (Pillow, which matplotlib brings)."""
    from PIL import Image, ImageDraw

    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image)
    box = draw.textbbox((8, 6), text)
    draw.rectangle((box[0] - 4, box[1] - 3, box[2] + 4, box[3] + 3), fill=(255, 255, 255))
    draw.text((8, 6), text, fill=(0, 0, 0))
    return np.asarray(image)


def plant_arm(arm_sim):
    """The arm to draw for arm_sim's parameters (a run's, a bag's): its URDF plant, else the paper
    arm's URDF with the closed form's plant.r1..m2 (kinematics only: r1, r2 matter)."""
    from robust_pid_control.core import config
    from robust_pid_control.core.mujoco_plant import paper_arm_urdf
    from robust_pid_control.core.robots import load_urdf, resolve

    values = {**config.defaults(config.ARM_SIM), **arm_sim}
    arm = config.urdf_arm(values, plant=True)
    if arm is None:
        model = config.model_from(values, "plant")
        arm = load_urdf(paper_arm_urdf(resolve("two_link_paper")[0], model.r1, model.r2, model.m1, model.m2),
                        "the closed-form paper arm")
    return arm


def render_run(arm, t, q, q_d, law, path, fps=30, width=480, height=360):
    """Write the frames of a run to ``path`` (.mp4 or .gif): ``arm`` the plant's ``UrdfArm``, t (N,) s,
    q and q_d (N, n) rad; one frame per 1/fps s of sim time. Returns the number of frames."""
    suffix = _check_path(path)
    mj = import_mujoco()        # sets MUJOCO_GL=egl unless the user chose
    try:
        import imageio.v2 as imageio
    except ImportError as error:
        raise RenderError(f"--render needs the Python package imageio ({error}): pip install imageio "
                          "imageio-ffmpeg") from None
    engine, ghost = MujocoEngine(arm), MujocoEngine(arm)
    headlight = engine.model.vis.headlight      # the URDF has no lights: a bright headlight instead
    headlight.ambient[:], headlight.diffuse[:] = (0.5, 0.5, 0.5), (0.7, 0.7, 0.7)
    try:
        renderer = mj.Renderer(engine.model, height, width)
    except Exception as error:
        raise RenderError(f"cannot render offscreen with MUJOCO_GL={os.environ['MUJOCO_GL']} "
                          f"({' '.join(str(error).split())}): try MUJOCO_GL=egl (GPU or Mesa EGL) or "
                          "MUJOCO_GL=osmesa (software; apt install libosmesa6)") from None
    reach = max(np.linalg.norm(end) for _, end in _link_segments(engine, q[0])) or 1.0
    camera = mj.MjvCamera()
    camera.lookat[:] = [0.0, 0.0, 0.3 * reach] if arm.n_joints > 2 else [0.0, 0.0, 0.0]
    camera.distance = 3.2 * reach
    camera.azimuth, camera.elevation = (90.0, 0.0) if arm.n_joints == 2 else (135.0, -20.0)
    radius = 0.03 * reach
    times = np.arange(t[0], t[-1] + 1e-12, 1.0 / fps)
    indices = np.searchsorted(t, times).clip(0, len(t) - 1)
    options = {"fps": fps, "macro_block_size": 8} if suffix == ".mp4" else {"duration": 1000.0 / fps, "loop": 0}
    writer = imageio.get_writer(str(path), **options)
    try:
        for k in indices:
            renderer.update_scene(engine.data, camera)
            scene = renderer.scene
            _add_capsules(mj, scene, _link_segments(ghost, q_d[k]), 1.3 * radius, GHOST_RGBA)
            _add_capsules(mj, scene, _link_segments(engine, q[k]), radius, ARM_RGBA)
            frame = renderer.render()
            writer.append_data(_label(frame, f"t = {t[k]:5.2f} s   {law}   (blue: reference q_d)"))
    finally:
        writer.close()
        renderer.close()
    return len(indices)
