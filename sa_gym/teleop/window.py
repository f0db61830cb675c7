"""The live window: the MuJoCo render beside a 2D panel, with the assistance or flash-card
overlays and a HUD (pygame).

Layout (default 960 x 540 pixels): a HUD band on top (time, episode, task, collisions,
success, missed deadlines, pause, camera), the env's offscreen MuJoCo frame on the left
(``env.render()``; ``C`` switches the camera: indoor ``overview`` (top-down) / ``chase``,
excavator ``overview`` / ``operator``) and on the right

* **indoor** -- the map (walls, objects, docking tables), the laser returns, the robot and
  every candidate target point; with an :class:`~sa_gym.wrappers.AssistanceWrapper` the
  recognised target ringed, the operator's command (``info["u_human"]``, blue) and the
  autonomous command (``info["u_auto"]``, orange) as arrows from the robot (robot-frame
  ``(v_x, v_y)`` turned into the map), and bars for the blending weight alpha, the
  normalised recognition entropy and the confidence;
* **excavator** -- a flash card like the excavator paper's: the bucket pin's current pose
  against the target pose in the arm plane (``r``, ``h``, bucket angle) and the swing from
  above, the lever actions needed (``info["hint_levers"]``: swing left / right, boom up /
  down, stick out / in, bucket dump / curl), "step k of n", the progress towards the target,
  the bucket fill and the truck load against the load target.

Everything drawn is read from the ``obs`` and ``info`` the loop receives (the env's and the
wrappers'), never from the simulator. :meth:`TeleopWindow.draw` returns the frame; the last
frame is kept for :meth:`TeleopWindow.screenshot` (a PNG written atomically). With
``display=False`` the window draws on an offscreen surface (replay to a video, tests).
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from sa_gym._io import atomic_write_stream

__all__ = ["CAMERAS", "LEVER_WORDS", "BackgroundRenderer", "TeleopWindow", "import_pygame"]

#: the cameras ``C`` cycles through, per env kind
CAMERAS = {"indoor": ("overview", "chase"), "excavator": ("overview", "operator")}
#: what each lever direction means to the operator (swing, boom, stick, bucket): (-1, +1)
LEVER_WORDS = (("swing", "right", "left"), ("boom", "down", "up"), ("stick", "in", "out"),
               ("bucket", "curl", "dump"))

#: map metres of a full-deflection command arrow
ARROW_METRES = 2.0
#: the screen direction of each lever's + on the card: swing left, boom up, stick out, bucket dump
_LEVER_GLYPH = ((-1, 0), (0, -1), (1, 0), (1, 1))
_BG, _FG, _GREY = (245, 245, 245), (20, 20, 20), (150, 150, 150)
_HUMAN, _AUTO, _EXEC = (40, 90, 220), (240, 140, 20), (40, 170, 60)
_TARGET, _WALL, _OBJ = (230, 190, 0), (70, 70, 70), (170, 190, 220)


def import_pygame():
    """pygame, or an ImportError naming the extra."""
    try:
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        import pygame
    except ImportError as exc:
        raise ImportError('the teleop window needs pygame: pip install "sa_gym[teleop]" (or pip install pygame)') from exc
    return pygame


def env_kind(env) -> str:
    """``"indoor"`` or ``"excavator"`` from the unwrapped env."""
    base = env.unwrapped
    if hasattr(base, "semantic_map"):
        return "indoor"
    if hasattr(base, "soil"):
        return "excavator"
    raise ValueError(f"the teleop window draws the sa_gym indoor and excavator envs, not {type(base).__name__}")


class BackgroundRenderer:
    """The MuJoCo view rendered on a thread of its own, so that a slow (software) OpenGL
    render does not hold up the fixed-step loop: :meth:`submit` (main thread, after a step)
    copies the env's state into a snapshot (``mj_copyData``: microseconds) and wakes the
    thread, which renders the newest snapshot with its own ``mujoco.Renderer`` (the same model
    and camera as ``env.render()``) while the loop goes on; :meth:`latest` is the newest
    finished image (one or more control steps old when the render is slower than the loop).
    MuJoCo releases the GIL while it renders. ``render_ms`` holds the render times.

    The excavator's soil visuals (pile height, soil in the bucket) are model geoms that its
    ``render()`` updates first; :meth:`submit` does the same update in the main thread.
    """

    def __init__(self, base, width: int, height: int):
        import mujoco

        self._mj = mujoco
        self.base = base
        self.width, self.height = int(width), int(height)
        self._snapshot = mujoco.MjData(base.model)
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = False
        self._frame: np.ndarray | None = None
        self._camera = getattr(base, "camera", None)
        self._error: BaseException | None = None
        self.render_ms: list[float] = []
        self.renders = 0
        self._thread = threading.Thread(target=self._run, name="sa-gym-render", daemon=True)
        self._thread.start()

    def submit(self) -> None:
        """Hand the current state to the render thread (called after each env step)."""
        if self._error is not None:
            raise RuntimeError(f"the MuJoCo render thread failed: {self._error}") from self._error
        sync = getattr(self.base, "_sync_visuals", None)
        if callable(sync):
            sync()
        with self._lock:
            self._mj.mj_copyData(self._snapshot, self.base.model, self.base.data)
            self._camera = getattr(self.base, "camera", None)
        self._wake.set()

    def latest(self, wait: float = 0.0) -> np.ndarray | None:
        """The newest finished image (``wait`` s for the first one)."""
        deadline = time.perf_counter() + wait
        while self._frame is None and time.perf_counter() < deadline and self._error is None:
            time.sleep(0.002)
        return self._frame

    def _run(self) -> None:
        mj = self._mj
        try:
            renderer = mj.Renderer(self.base.model, self.height, self.width)
        except Exception as exc:  # noqa: BLE001 -- no OpenGL platform here: submit() raises it in the loop
            self._error = exc
            return
        work = mj.MjData(self.base.model)
        try:
            while True:
                self._wake.wait()
                self._wake.clear()
                if self._stop:
                    return
                t0 = time.perf_counter()
                with self._lock:
                    mj.mj_copyData(work, self.base.model, self._snapshot)
                    camera = self._camera
                mj.mj_kinematics(self.base.model, work)
                renderer.update_scene(work, camera=camera if camera is not None else -1)
                image = renderer.render().copy()
                self._frame = image
                self.renders += 1
                self.render_ms.append(1e3 * (time.perf_counter() - t0))
        except Exception as exc:  # noqa: BLE001 -- handed to the loop: submit() raises it there
            self._error = exc
        finally:
            renderer.close()

    def close(self) -> None:
        self._stop = True
        self._wake.set()
        self._thread.join(timeout=10)


class TeleopWindow:
    """The window for ``env`` (an sa_gym env made with ``render_mode="rgb_array"``, any
    wrappers around it).

    Args:
        env: the (wrapped) env; its unwrapped env is only read (scenario, camera, sizes).
        title: the window caption.
        size: ``(width, height)`` of the whole window.
        display: open a window (pygame display; headless with ``SDL_VIDEODRIVER=dummy``) or
            draw offscreen only.
        overlays: draw the assistance / flash-card overlays (False: map / pose only; the
            screenshot test compares both).
        n_steps: the number of flash-card steps ("step k of n"; the learned structure's
            ``n_steps``), None: take it from ``info["hint_n_steps"]`` when present.
        antialias: keep the model's multisampling (``vis.quality.offsamples``); by default
            the window sets it to 0 before the first render.
        render_thread: render the MuJoCo view on a :class:`BackgroundRenderer` thread
            (default: with a display) -- :meth:`view_frame` -- instead of ``env.render()`` in
            the loop.
        view: draw the MuJoCo view at all (False: the panel and HUD only, no OpenGL).
    """

    def __init__(self, env, *, title: str = "sa-gym teleop", size: tuple[int, int] = (960, 540),
                 display: bool = True, overlays: bool = True, n_steps: int | None = None, antialias: bool = False,
                 render_thread: bool | None = None, view: bool = True):
        pg = self.pg = import_pygame()
        self.kind = env_kind(env)
        self.base = env.unwrapped
        if getattr(self.base, "render_mode", None) != "rgb_array":
            raise ValueError("TeleopWindow needs the env made with render_mode='rgb_array' (the MuJoCo frame)")
        if not antialias and getattr(self.base, "_renderer", None) is None:
            # no multisampling in the live view: a visual setting only (physics untouched), it makes
            # the software-OpenGL render of a headless machine about 1.5-3x faster
            self.base.model.vis.quality.offsamples = 0
        self.width, self.height = (int(v) for v in size)
        self.hud_h = 56
        self.view = min(self.width // 2, self.height - self.hud_h)
        self.overlays = bool(overlays)
        self.n_steps = n_steps
        self.display = bool(display)
        pg.font.init()
        if self.display:
            try:
                pg.display.init()
                self.surface = pg.display.set_mode((self.width, self.height))
            except pg.error as exc:
                raise RuntimeError(f"cannot open a window ({exc}); on a machine without a display run under "
                                   "`xvfb-run -a`, or set SDL_VIDEODRIVER=dummy for a headless run") from exc
            pg.display.set_caption(title)
        else:
            self.surface = pg.Surface((self.width, self.height))
        self.show_view = bool(view)
        self.renderer = (BackgroundRenderer(self.base, self.base.width, self.base.height)
                         if self.show_view and (self.display if render_thread is None else render_thread) else None)
        self.font = pg.font.Font(None, 20)
        self.big = pg.font.Font(None, 26)
        self.last_frame = None
        self._view_cache = None
        self.closed = False
        self._map = None

    # -- events --------------------------------------------------------------------------
    def poll(self) -> list:
        """This frame's events (pygame's queue; empty offscreen)."""
        if not self.display:
            return []
        return self.pg.event.get()

    def view_frame(self, first: bool = False) -> np.ndarray | None:
        """The MuJoCo image for this frame: with the render thread, the state is handed to
        it and its newest image returned (``first``: wait up to 10 s for one); else
        ``env.render()``."""
        if not self.show_view:
            return None
        if self.renderer is None:
            return self.base.render()
        self.renderer.submit()
        return self.renderer.latest(wait=10.0 if first else 0.0)

    def cycle_camera(self) -> str:
        cams = CAMERAS[self.kind]
        cur = getattr(self.base, "camera", cams[0])
        nxt = cams[(cams.index(cur) + 1) % len(cams)] if cur in cams else cams[0]
        self.base.camera = nxt
        return nxt

    # -- drawing -------------------------------------------------------------------------
    def draw(self, obs: Mapping[str, Any], info: Mapping[str, Any], hud: Mapping[str, Any] | None = None,
             frame: np.ndarray | None = None):
        """Draw one frame (``frame``: the MuJoCo image, default ``env.render()``); returns the surface."""
        pg = self.pg
        s = self.surface
        s.fill(_BG)
        if frame is None and self.show_view:
            frame = self.base.render()
        if frame is not None:
            if self._view_cache is None or self._view_cache[0] is not frame:  # the same image: no conversion
                buf = np.ascontiguousarray(frame, dtype=np.uint8)
                img = pg.image.frombuffer(buf, (buf.shape[1], buf.shape[0]), "RGB")
                if img.get_size() != (self.view, self.view):
                    img = pg.transform.smoothscale(img, (self.view, self.view))
                self._view_cache = (frame, buf, img)
            s.blit(self._view_cache[2], (0, self.hud_h))
        panel = pg.Rect(self.view, self.hud_h, self.width - self.view, self.height - self.hud_h)
        if self.kind == "indoor":
            self._draw_indoor(panel, obs, info)
        else:
            self._draw_excavator(panel, obs, info)
        self._draw_hud(info, dict(hud or {}))
        if self.display:
            pg.display.flip()
        self.last_frame = s
        return s

    def pixels(self) -> np.ndarray:
        """The last frame as an ``(H, W, 3)`` uint8 array."""
        if self.last_frame is None:
            raise RuntimeError("nothing drawn yet: call draw() first")
        return np.swapaxes(self.pg.surfarray.array3d(self.last_frame), 0, 1).copy()

    def screenshot(self, path: str | os.PathLike):
        """Write the last frame to ``path`` (PNG) atomically; returns the path."""
        if self.last_frame is None:
            raise RuntimeError("nothing drawn yet: no frame to save")
        if not str(path).lower().endswith(".png"):
            raise ValueError(f"screenshot path {str(path)!r} must end in .png")
        surf = self.last_frame
        return atomic_write_stream(path, lambda f: self.pg.image.save(surf, f, "frame.png"))

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()
        if not self.closed and self.display:
            self.pg.display.quit()
        self.closed = True

    # -- pieces --------------------------------------------------------------------------
    def _text(self, text, pos, colour=_FG, big=False):
        img = (self.big if big else self.font).render(str(text), True, colour)
        self.surface.blit(img, pos)
        return img.get_height()

    def _bar(self, x, y, w, label, value, colour, vmax=1.0):
        pg = self.pg
        self._text(label, (x, y))
        bx = x + 110
        pg.draw.rect(self.surface, _GREY, (bx, y + 2, w, 12), 1)
        v = 0.0 if value is None or not np.isfinite(value) else float(np.clip(value / vmax, 0.0, 1.0))
        pg.draw.rect(self.surface, colour, (bx + 1, y + 3, int((w - 2) * v), 10))
        self._text("-" if value is None else f"{value:.2f}", (bx + w + 6, y))

    def _arrow(self, start, end, colour, width=3):
        pg = self.pg
        pg.draw.line(self.surface, colour, start, end, width)
        d = np.subtract(end, start).astype(float)
        n = np.hypot(*d)
        if n < 4:
            return
        d /= n
        left = np.array(end) - 9 * d + 5 * np.array([-d[1], d[0]])
        right = np.array(end) - 9 * d - 5 * np.array([-d[1], d[0]])
        pg.draw.polygon(self.surface, colour, [tuple(end), tuple(left), tuple(right)])

    def _draw_hud(self, info, hud):
        pg = self.pg
        pg.draw.rect(self.surface, (225, 230, 240), (0, 0, self.width, self.hud_h))
        t = hud.get("time", info.get("time"))
        parts = [f"t {t:6.1f} s" if t is not None else "t -", f"episode {hud.get('episode', '-')}",
                 f"task {hud.get('task', '-')}", f"collisions {hud.get('collisions', 0)}",
                 "SUCCESS" if info.get("success") else "success -"]
        self._text("   ".join(parts), (10, 8), big=True)
        second = [f"missed deadlines {hud.get('missed', 0)}", f"camera {getattr(self.base, 'camera', '-')} (C)",
                  "P pause  R reset  Esc quit"]
        if hud.get("paused"):
            second.insert(0, "PAUSED")
        if hud.get("label"):
            second.insert(0, str(hud["label"]))
        self._text("   ".join(second), (10, 34))

    # indoor ------------------------------------------------------------------------------
    def _map_transform(self, panel):
        sc = self.base.scenario
        x0, y0, x1, y1 = sc.bounds
        area_h = panel.height - 120
        scale = min((panel.width - 20) / (x1 - x0), area_h / (y1 - y0))
        ox = panel.x + 10 + ((panel.width - 20) - scale * (x1 - x0)) / 2
        oy = panel.y + 10 + area_h - ((area_h - scale * (y1 - y0)) / 2)

        def to_px(p):
            p = np.asarray(p, dtype=float)
            return np.stack([ox + scale * (p[..., 0] - x0), oy - scale * (p[..., 1] - y0)], axis=-1)
        return to_px, scale

    def _static_map(self, panel, to_px):
        from sa_gym.envs.indoor.geometry import Box2D

        def corners(b):
            hx, hy = b.half
            local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
            c, s = math.cos(b.yaw), math.sin(b.yaw)
            return np.asarray(b.center) + local @ np.array([[c, s], [-s, c]])

        sc = self.base.scenario
        shapes = [("poly", _WALL, corners(w.box())) for w in sc.wall_pieces()]
        for o in sc.objects:
            if o.shape == "box":
                shapes.append(("poly", _OBJ, corners(Box2D(o.pos, o.yaw, o.size))))
            else:
                shapes.append(("circle", _OBJ, (np.asarray(o.pos, float), float(o.radius))))
        for t in sc.docking_tables:
            shapes.append(("outline", (60, 160, 80), corners(Box2D(t.pos, t.yaw, t.size))))
        return shapes

    def _draw_indoor(self, panel, obs, info):
        pg = self.pg
        to_px, scale = self._map_transform(panel)
        if self._map is None:  # the static map is drawn once, then blitted
            self._map = pg.Surface(self.surface.get_size())
            self._map.fill(_BG)
            for kind, colour, geo in self._static_map(panel, to_px):
                if kind == "circle":
                    pg.draw.circle(self._map, colour, to_px(geo[0]), max(1, int(geo[1] * scale)))
                else:
                    pg.draw.polygon(self._map, colour, [tuple(p) for p in to_px(geo)], 0 if kind == "poly" else 2)
        self.surface.blit(self._map, panel.topleft, panel)
        pose = np.asarray(obs["pose"], dtype=float)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        rot = np.array([[c, -s], [s, c]])
        laser = np.asarray(obs.get("laser", ()), dtype=float)
        angles = getattr(self.base, "beam_angles", None)
        if laser.size and angles is not None and len(angles) == laser.size:
            hit = laser < float(getattr(self.base, "laser_range", np.inf)) - 1e-6
            pts = pose[:2] + (np.stack([laser * np.cos(angles), laser * np.sin(angles)], -1)[hit] @ rot.T)
            px = np.rint(to_px(pts)).astype(int)
            w, h = self.surface.get_size()
            pixels = pg.surfarray.pixels3d(self.surface)  # 2x2 dots in one vectorised write
            for dx in (0, 1):
                for dy in (0, 1):
                    x, y = px[:, 0] + dx, px[:, 1] + dy
                    ok = (x >= panel.left) & (x < min(w, panel.right)) & (y >= panel.top) & (y < min(h, panel.bottom))
                    pixels[x[ok], y[ok]] = (220, 30, 30)
            del pixels  # unlock the surface
        cand = info.get("candidates") or {}
        points = np.asarray(cand.get("points", np.zeros((0, 2))), dtype=float).reshape(-1, 2)
        world = pose[:2] + points @ rot.T
        for p in to_px(world):
            pg.draw.circle(self.surface, _GREY, p, 3)
        centre = to_px(pose[:2])
        pg.draw.circle(self.surface, (40, 60, 160), centre, max(3, int(0.25 * scale)))
        pg.draw.line(self.surface, (255, 255, 255), centre, to_px(pose[:2] + rot @ np.array([0.25, 0.0])), 2)
        y = panel.bottom - 104
        if not self.overlays:
            return
        k = info.get("component_index")
        if k is not None and 0 <= int(k) < len(world):
            tp = to_px(world[int(k)])
            pg.draw.circle(self.surface, _TARGET, tp, 11, 3)
            self._text(str(info.get("component", "")), (tp[0] + 12, tp[1] - 8), (150, 110, 0))
        for key, colour in (("u_exec", _EXEC), ("u_auto", _AUTO), ("u_human", _HUMAN)):  # the operator's on top
            u = info.get(key)
            if u is None or key == "u_exec" and "u_auto" not in info:
                continue
            u = np.asarray(u, dtype=float).reshape(-1)
            tip = pose[:2] + rot @ (u[:2] * ARROW_METRES)
            self._arrow(centre, to_px(tip), colour, 2 if key == "u_exec" else 4)
        if "alpha" in info:
            w = panel.width - 190
            self._bar(panel.x + 10, y, w, "alpha", info.get("alpha"), _AUTO)
            self._bar(panel.x + 10, y + 20, w, "entropy", info.get("entropy"), (150, 60, 160))
            self._bar(panel.x + 10, y + 40, w, "confidence", info.get("confidence"), _EXEC)
            self._text(f"recognised: {info.get('component', '-')} (cluster {info.get('cluster', '-')})",
                       (panel.x + 10, y + 62))
            self._text("arrows: operator (blue), autonomy (orange), executed (green)", (panel.x + 10, y + 82), _GREY)
        else:
            self._text("no assistance", (panel.x + 10, y))

    # excavator ---------------------------------------------------------------------------
    def _draw_excavator(self, panel, obs, info):
        pg = self.pg
        ee = np.asarray(obs["end_effector"], dtype=float).reshape(-1)  # h, r, theta
        beta = float(np.asarray(obs["bucket_angle"]).reshape(-1)[0])
        cur = np.array([ee[0], ee[1], ee[2], beta])
        target = info.get("hint_target_pose")
        levers = info.get("hint_levers")
        x, y = panel.x + 10, panel.y + 8
        if self.overlays and target is not None:
            step, n = info.get("hint_step"), info.get("hint_n_steps", self.n_steps)
            k = f"step {int(step) + 1} of {n}" if step is not None and step >= 0 and n else "flash card"
            self._text(f"Flash card: {k}", (x, y), big=True)
        else:
            self._text("Excavator", (x, y), big=True)
        # arm plane: r to the right, h up
        box = pg.Rect(x, y + 28, panel.width - 150, 190)
        pg.draw.rect(self.surface, (255, 255, 255), box)
        pg.draw.rect(self.surface, _GREY, box, 1)
        r_max, h_min, h_max = 1.0, -0.4, 0.8

        def arm_px(h, r):
            return (box.x + 8 + (box.width - 16) * np.clip(r / r_max, 0, 1),
                    box.bottom - 8 - (box.height - 16) * np.clip((h - h_min) / (h_max - h_min), 0, 1))

        g = arm_px(0.0, 0.0)
        pg.draw.line(self.surface, (140, 110, 70), (box.x, g[1]), (box.right, g[1]), 1)
        self._text("arm plane (r, h)", (box.x + 4, box.y + 2), _GREY)

        def pose_mark(p, colour, hollow):
            c = arm_px(p[0], p[1])
            tip = (c[0] + 22 * math.cos(p[3]), c[1] - 22 * math.sin(p[3]))
            pg.draw.line(self.surface, colour, c, tip, 3)
            pg.draw.circle(self.surface, colour, c, 7, 2 if hollow else 0)
            return c

        c_now = pose_mark(cur, _HUMAN, False)
        dial = (box.right + 62, box.y + 70)
        pg.draw.circle(self.surface, (255, 255, 255), dial, 50)
        pg.draw.circle(self.surface, _GREY, dial, 50, 1)
        self._text("swing", (dial[0] - 18, dial[1] + 54), _GREY)

        def swing_line(theta, colour):
            pg.draw.line(self.surface, colour, dial, (dial[0] - 46 * math.sin(theta), dial[1] - 46 * math.cos(theta)), 3)

        if self.overlays and target is not None:
            tgt = np.asarray(target, dtype=float).reshape(-1)
            c_t = pose_mark(tgt, _AUTO, True)
            self._arrow(c_now, c_t, (200, 200, 200), 1)
            swing_line(tgt[2], _AUTO)
        swing_line(cur[2], _HUMAN)
        y2 = box.bottom + 8
        if self.overlays and levers is not None:
            self._text("levers needed:", (x, y2))
            lv = np.asarray(levers, dtype=float).reshape(-1)
            u = info.get("u_exec")
            u = np.zeros(4) if u is None else np.asarray(u, dtype=float).reshape(-1)
            for j, (name, neg, pos) in enumerate(LEVER_WORDS):
                yy = y2 + 20 + 18 * j
                word = pos if lv[j] > 0 else neg if lv[j] < 0 else "hold"
                agree = lv[j] != 0 and np.sign(u[j]) == lv[j] and abs(u[j]) > 0.05
                colour = _EXEC if agree else (_AUTO if lv[j] != 0 else _GREY)
                self._text(f"{name}:", (x + 10, yy), colour)
                self._text(word, (x + 70, yy), colour)
                cx, cy = x + 170, yy + 7
                if lv[j] != 0:
                    dx, dy = _LEVER_GLYPH[j]
                    self._arrow((cx - 12 * dx * lv[j], cy - 7 * dy * lv[j]), (cx + 12 * dx * lv[j], cy + 7 * dy * lv[j]),
                                colour, 3)
            self._bar(x + 230, y2 + 20, 80, "progress", info.get("hint_progress"), _AUTO)
        fill = float(np.asarray(obs["bucket_fill"]).reshape(-1)[0])
        load = float(np.asarray(obs["truck_load"]).reshape(-1)[0])
        target_load = float(info.get("load_target", 1.0) or 1.0)
        yb = panel.bottom - 50
        self._bar(x, yb, panel.width - 190, "bucket fill", fill, (140, 110, 70))
        self._bar(x, yb + 22, panel.width - 190, f"truck / {target_load:.1f}", load, (90, 140, 90), vmax=target_load)
