"""An animation of the vehicle on its path (``run --animate``, ``plot --animate``).

Each frame draws the reference path (dashed), the path flown so far, the estimate where the
filter's columns are present, and the vehicle as its two crossed arms and a heading tick,
rotated by its attitude (Z-Y-X Euler angles psi, theta, phi, body to world, eq 1-6), with the
time in the title. The file is an MP4 (H.264) where an ffmpeg is found (the ``animate`` extra's
imageio-ffmpeg, or one on PATH such as Debian's ``ffmpeg``), else an animated GIF (Pillow, which
matplotlib brings). ``FPS`` frames a simulated second, so a short run plays in real time; at most
``MAX_FRAMES`` frames, so a long run is sampled evenly (and plays faster). Our rule.
"""
from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np

MAX_FRAMES = 120
FPS = 12
ARM = 0.3   # m drawn per arm (the vehicle's size is exaggerated to be seen on a metre-scale path)


def ffmpeg() -> str | None:
    """An ffmpeg executable: imageio-ffmpeg's, else one on PATH; None when there is none."""
    try:
        import imageio_ffmpeg
        return imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):
        return shutil.which("ffmpeg")


def _rotation(phi: float, theta: float, psi: float) -> np.ndarray:
    cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta), math.cos(psi), math.sin(psi)
    return np.array([[cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
                     [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
                     [-st, ct * sf, ct * cf]])


def animate(columns: list[str], data, out_dir: Path, plant: str = "plant", trajectory: str = "trajectory",
            estimator: str = "filter", stem: str = "animation") -> Path:
    """Write the animation of ``data`` (rows x ``columns``, time first) into ``out_dir``; its path."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import animation
    from quadrotor_cosim.system.engine import ConfigurationError
    col = {c: i for i, c in enumerate(columns)}
    need = [f"{plant}.{k}" for k in ("x", "y", "z")]
    missing = [n for n in need if n not in col]
    if missing:
        raise ConfigurationError(f"--animate needs the columns {', '.join(need)} (missing: {', '.join(missing)})")
    t = data[:, 0]
    pos = data[:, [col[n] for n in need]]
    att = np.column_stack([data[:, col[f"{plant}.{a}"]] if f"{plant}.{a}" in col else np.zeros(len(t))
                           for a in ("phi", "theta", "psi")])
    ref = [f"{trajectory}.{k}_d" for k in ("x", "y", "z")]
    est = [f"{estimator}.{k}" for k in ("x", "y", "z")]
    real_time = int(math.ceil((t[-1] - t[0]) * FPS)) + 1 if len(t) > 1 else 1
    frames = np.unique(np.linspace(0, len(t) - 1, max(2, min(MAX_FRAMES, len(t), real_time))).astype(int))
    fig = plt.figure(figsize=(6.4, 5.6))
    ax = fig.add_subplot(projection="3d")
    if all(r in col for r in ref):
        ax.plot(*(data[:, col[r]] for r in ref), "--", color="tab:green", lw=0.9, label="reference")
    lo, hi = pos.min(axis=0) - ARM, pos.max(axis=0) + ARM
    ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), zlim=(lo[2], hi[2]), xlabel="x [m]", ylabel="y [m]", zlabel="z [m]")
    ax.set_box_aspect(hi - lo)   # a metre is a metre on each axis
    flown, = ax.plot([], [], [], color="tab:blue", lw=1.4, label="vehicle")
    estimate = None
    if all(e in col for e in est):
        estimate, = ax.plot([], [], [], color="tab:red", lw=0.7, label="estimate")
    arms = [ax.plot([], [], [], color="k", lw=2.2)[0] for _ in range(2)]
    heading, = ax.plot([], [], [], color="tab:orange", lw=2.2)
    ax.legend(loc="upper left", fontsize=7)
    body = ARM * np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]], dtype=float)

    def draw(k):
        i = frames[k]
        flown.set_data_3d(pos[: i + 1, 0], pos[: i + 1, 1], pos[: i + 1, 2])
        if estimate is not None:
            estimate.set_data_3d(*(data[: i + 1, col[e]] for e in est))
        ends = pos[i] + body @ _rotation(*att[i]).T
        arms[0].set_data_3d(ends[:2, 0], ends[:2, 1], ends[:2, 2])
        arms[1].set_data_3d(ends[2:, 0], ends[2:, 1], ends[2:, 2])
        nose = np.vstack([pos[i], pos[i] + 0.6 * (ends[0] - pos[i])])
        heading.set_data_3d(nose[:, 0], nose[:, 1], nose[:, 2])
        ax.set_title(f"t = {t[i]:.2f} s")
        return [flown, *arms, heading] + ([estimate] if estimate is not None else [])

    anim = animation.FuncAnimation(fig, draw, frames=len(frames), blit=False)
    out_dir = Path(out_dir)
    exe = ffmpeg()
    if exe is not None:
        matplotlib.rcParams["animation.ffmpeg_path"] = exe
        path = out_dir / f"{stem}.mp4"
        writer = animation.FFMpegWriter(fps=FPS, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])
    else:
        path = out_dir / f"{stem}.gif"
        writer = animation.PillowWriter(fps=FPS)
    part = path.with_name(f".{path.stem}.part{path.suffix}")
    try:
        anim.save(str(part), writer=writer, dpi=90)
        part.replace(path)
    finally:
        plt.close(fig)
        part.unlink(missing_ok=True)
    return path
