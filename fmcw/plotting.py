"""Pictures: one frame of a capture (range profile, range-Doppler and range-azimuth maps, points), and
point files (top, side and 3-D views, a GIF over frames).

:func:`plot_capture_frame` runs a :class:`fmcw.chain.Chain` on one frame of a
capture and draws one of its intermediate maps with the frame's points on it:
the mean range profile of the channels, the chain's detection matrix over
range and signed velocity, or the beam power over range and azimuth after
TDM-MIMO Doppler compensation (the angle FFT the chain applies to each
detection, here on every cell).

:func:`plot_point_file` draws the clouds that ``fmcw process``, ``fmcw board
stream`` or ``fmcw board parse`` wrote: the radar where its provenance
(:mod:`fmcw.provenance`) says it sits (the origin in the board's own frame),
its field-of-view wedge (the profile's ``aoaFovCfg`` angles and the smaller of
``cfarFovCfg``'s far range and the profile's maximum range), and the points
coloured by radial velocity (diverging colour map, limits symmetric about 0,
so white is static) or by SNR.

Axes are named for what they are: in the board frame x is right of the board,
y boresight and z up from the board; in world axes x is right, y depth and z
up, and each axis says which of the board's measurements it carries. The
paper's R-2 (turned -90° about boresight) measures world z with its azimuth,
so its side view is labelled *elevation*, and an axis along which a board
without elevation antennas measures nothing says so.

matplotlib is imported inside the functions, so ``import fmcw`` stays light.
"""

from __future__ import annotations

import os

import numpy as np

from .errors import ParameterError

__all__ = ["KINDS", "CAPTURE_KINDS", "COLORS", "plot_capture_frame", "plot_point_file", "plot_clouds",
           "view_geometry"]

KINDS = ("top", "side", "3d")
#: What :func:`plot_capture_frame` draws.
CAPTURE_KINDS = ("range", "range-doppler", "range-azimuth", "points")
COLORS = ("velocity", "snr")
_WORLD = {"x": "right", "y": "depth", "z": "up"}
_BOARD = {"x": "right of the board", "y": "boresight", "z": "up from the board"}


def _rotation(mounting: dict | None) -> tuple:
    """``(R, position, axes)``: board-to-world rotation, board position, ``"board"`` or ``"world"``."""
    from .boards import Mounting

    if not mounting or mounting.get("axes") == "board":
        return np.eye(3), np.zeros(3), "board"
    m = Mounting(position_m=mounting.get("position_m", (0, 0, 0)), yaw_deg=float(mounting.get("yaw_deg", 0)),
                 pitch_deg=float(mounting.get("pitch_deg", 0)), roll_deg=float(mounting.get("roll_deg", 0)))
    return m.rotation, np.asarray(m.position_m, float), "world"


def view_geometry(provenance: dict | None) -> dict:
    """What the plot needs from a provenance record.

    Returns
    -------
    dict
        ``rotation`` (3, 3) board to world, ``position_m`` (3,), ``axes``
        (``"board"``/``"world"``), ``has_elevation`` (bool or None),
        ``azimuth_deg`` / ``elevation_deg`` (FoV limits), ``max_range_m``
        (None when no profile is known), ``labels`` {"x", "y", "z"} axis labels.
    """
    prov = provenance or {}
    rot, pos, axes = _rotation(prov.get("mounting"))
    chain = prov.get("chain") or {}
    fov = chain.get("aoa_fov_deg") or [-90.0, 90.0, -90.0, 90.0]
    az = (max(-90.0, float(fov[0])), min(90.0, float(fov[1])))
    el = (max(-90.0, float(fov[2])), min(90.0, float(fov[3])))
    has_el = None
    if prov.get("board"):
        from .boards import get_board

        try:
            has_el = bool(get_board(prov["board"]).has_elevation)
        except (ParameterError, KeyError, ValueError):
            has_el = None
    max_r = None
    profile = prov.get("profile") or {}
    if profile.get("text"):
        from .config import RadarConfig
        from .errors import FmcwError

        try:
            max_r = float(RadarConfig.from_text(profile["text"], source="provenance").max_range_m)
        except FmcwError:
            max_r = None
    far = chain.get("cfar_fov_range_m")
    if far:
        max_r = float(far[1]) if max_r is None else min(max_r, float(far[1]))
    names = _WORLD if axes == "world" else _BOARD
    labels = {}
    for i, a in enumerate("xyz"):
        # which board axis lies along this world axis
        j = int(np.argmax(np.abs(rot[i])))
        along = abs(rot[i, j]) > 0.9
        text = f"{a} (m, {names[a]})"
        if axes == "world" and along:
            meaning = {0: "the board's azimuth", 1: "the board's boresight", 2: "the board's elevation"}[j]
            if j == 2 and a == "x":
                meaning = "lateral, from the board's elevation"
            if j == 0 and a == "z":
                meaning = "elevation"  # a board turned about boresight: its angle axis is vertical
            if j == 2 and has_el is False:
                meaning = "not measured: the board has no elevation antennas"
            text = f"{a} (m, {names[a]}; {meaning})"
        elif axes == "board" and a == "z" and has_el is False:
            text = f"z (m, {names[a]}; not measured: the board has no elevation antennas)"
        labels[a] = text
    return {"rotation": rot, "position_m": pos, "axes": axes, "has_elevation": has_el, "azimuth_deg": az,
            "elevation_deg": el, "max_range_m": max_r, "labels": labels}


def _fans(geom, range_m):
    """World-frame polylines of the FoV wedge: the azimuth fan, and the elevation fan where measured."""
    out = []
    rot, pos = geom["rotation"], geom["position_m"]
    a = np.radians(np.linspace(*geom["azimuth_deg"], 61))
    board = np.stack([range_m * np.sin(a), range_m * np.cos(a), np.zeros_like(a)], -1)
    out.append(("azimuth field of view", np.vstack([[0, 0, 0], board, [0, 0, 0]]) @ rot.T + pos))
    if geom["has_elevation"]:
        e = np.radians(np.linspace(*geom["elevation_deg"], 61))
        board = np.stack([np.zeros_like(e), range_m * np.cos(e), range_m * np.sin(e)], -1)
        out.append(("elevation field of view", np.vstack([[0, 0, 0], board, [0, 0, 0]]) @ rot.T + pos))
    return out


def _colour(points, color):
    if color == "velocity":
        v = np.asarray(points["velocity_mps"], float)
        lim = float(np.nanmax(np.abs(v))) if v.size and np.isfinite(v).any() else 1.0
        lim = max(lim, 1e-3)
        return v, dict(cmap="RdBu_r", vmin=-lim, vmax=lim), "radial velocity (m/s, + away; 0 = white)"
    s = np.asarray(points["snr_db"], float)
    if not np.isfinite(s).any():
        return None
    return s, dict(cmap="viridis", vmin=float(np.nanmin(s)), vmax=float(np.nanmax(s))), "SNR (dB)"


_VIEW_AXES = {"top": (0, 1), "side": (1, 2)}


def plot_clouds(clouds, provenance, output, *, kind="top", color="velocity", gif=False, title="", what="points"):
    """Draw ``clouds`` (sequence of :class:`fmcw.pointcloud.PointCloud`) to ``output``.

    Parameters
    ----------
    clouds : sequence of PointCloud
        The frames to draw (overlaid in one picture, or one GIF frame each).
    provenance : dict or None
        The point file's record (:mod:`fmcw.provenance`): mounting, FoV, board.
    output : path-like
        Image file (``.png``, ``.pdf``, ...; ``.gif`` with ``gif=True``).
    kind : {"top", "side", "3d"}
        x-y plane, y-z plane, or a 3-D scatter.
    color : {"velocity", "snr"}
    gif : bool
        An animation over the frames (matplotlib's Pillow writer).
    """
    if kind not in KINDS:
        raise ParameterError(f"--kind = {kind!r} is not one of {KINDS}")
    if color not in COLORS:
        raise ParameterError(f"--color = {color!r} is not one of {COLORS}")
    out = os.fspath(output)
    if gif and not out.lower().endswith(".gif"):
        raise ParameterError(f"-o {out}: with --gif the output must be a .gif file")
    clouds = list(clouds)
    allpts = np.concatenate([c.points for c in clouds]) if clouds else None
    if allpts is None or allpts.size == 0:
        raise ParameterError(f"{what}: no points in the requested frames")
    picked = _colour(allpts, color)
    if picked is None:
        raise ParameterError(f"{what}: --color snr, but the points carry no SNR (all NaN); use --color velocity")
    _, cargs, clabel = picked
    geom = view_geometry(provenance)
    xyz = np.stack([allpts["x_m"], allpts["y_m"], allpts["z_m"]], -1).astype(float)
    r_far = geom["max_range_m"] or float(np.nanmax(np.linalg.norm(xyz - geom["position_m"], axis=1))) * 1.1 or 1.0
    fans = _fans(geom, r_far)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(7, 6))
    if kind == "3d":
        ax = fig.add_subplot(projection="3d")
    else:
        ax = fig.add_subplot()
    ij = _VIEW_AXES.get(kind)

    def project(p):
        p = np.atleast_2d(p)
        return (p[:, 0], p[:, 1], p[:, 2]) if ij is None else (p[:, ij[0]], p[:, ij[1]])

    for name, line in fans:
        ax.plot(*project(line), color="0.5", lw=1.0, ls="-" if name.startswith("azimuth") else "--", label=name)
    ax.scatter(*project(geom["position_m"]), marker="s", s=60, color="k", label="radar", zorder=5)
    bore = geom["position_m"] + geom["rotation"][:, 1] * 0.15 * r_far
    ax.plot(*project(np.vstack([geom["position_m"], bore])), color="k", lw=2)
    # fixed limits over all frames (the GIF must not jump)
    every = np.vstack([xyz] + [f[1] for f in fans])
    lo, hi = np.nanmin(every, 0), np.nanmax(every, 0)
    pad = 0.05 * max(float(np.max(hi - lo)), 1e-3)
    lo, hi = lo - pad, hi + pad
    names = "xyz"
    if ij is None:
        ax.set_xlim(lo[0], hi[0]), ax.set_ylim(lo[1], hi[1]), ax.set_zlim(lo[2], hi[2])
        ax.set_xlabel(geom["labels"]["x"], fontsize=7), ax.set_ylabel(geom["labels"]["y"], fontsize=7)
        ax.set_zlabel(geom["labels"]["z"], fontsize=7)
    else:
        ax.set_xlim(lo[ij[0]], hi[ij[0]]), ax.set_ylim(lo[ij[1]], hi[ij[1]])
        ax.set_xlabel(geom["labels"][names[ij[0]]], fontsize=8)
        ax.set_ylabel(geom["labels"][names[ij[1]]], fontsize=8)
        ax.set_aspect("equal", adjustable="box")
        ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=7)

    def draw(frame_clouds, label):
        pts = np.concatenate([c.points for c in frame_clouds])
        p = np.stack([pts["x_m"], pts["y_m"], pts["z_m"]], -1).astype(float)
        c = (pts["velocity_mps"] if color == "velocity" else pts["snr_db"]).astype(float)
        sc = ax.scatter(*project(p), c=c, s=10, **cargs)
        ax.set_title(f"{title}{label}, {len(pts)} points", fontsize=9)
        return sc

    try:
        if gif:
            from matplotlib.animation import FuncAnimation, PillowWriter

            sc = draw(clouds[:1], f"frame {clouds[0].frame}")
            fig.colorbar(sc, ax=ax, label=clabel, shrink=0.8)
            state = {"sc": sc}

            def update(k):
                state["sc"].remove()
                state["sc"] = draw(clouds[k : k + 1], f"frame {clouds[k].frame}")
                return (state["sc"],)

            anim = FuncAnimation(fig, update, frames=len(clouds), blit=False)
            period = _frame_period_ms(clouds)
            anim.save(out, writer=PillowWriter(fps=max(1.0, min(30.0, 1000.0 / period))))
        else:
            first, last = clouds[0].frame, clouds[-1].frame
            sc = draw(clouds, f"frame {first}" if len(clouds) == 1 else f"frames {first}-{last}")
            fig.colorbar(sc, ax=ax, label=clabel, shrink=0.8)
            fig.savefig(out, dpi=110)
    except OSError as exc:
        raise ParameterError(f"-o {out}: cannot write: {exc.strerror or exc}") from None
    finally:
        plt.close(fig)
    return out


def _frame_period_ms(clouds) -> float:
    t = np.array([c.timestamp_s for c in clouds], float)
    d = np.diff(t)
    d = d[np.isfinite(d) & (d > 0)]
    return 1000.0 * float(np.median(d)) if d.size else 100.0


def plot_point_file(path, output, *, frames=None, kind="top", color="velocity", gif=False) -> dict:
    """Draw frames ``frames`` of a point file.

    ``frames`` is None (all), a ``range`` of positions in the file, or a
    callable ``frames(n_frames) -> range`` (e.g. a parsed ``--frames A:B``).

    Returns ``{"output", "n_frames", "n_points"}``; a file with no points in
    those frames is a :class:`~fmcw.errors.ParameterError`.
    """
    from .pointcloud import load_npz

    clouds, prov = load_npz(path, with_provenance=True)
    if callable(frames):
        frames = frames(len(clouds))
    picked = [clouds[k] for k in (range(len(clouds)) if frames is None else frames)]
    n_points = sum(len(c) for c in picked)
    if not picked or n_points == 0:
        sel = "" if frames is None else f" {frames.start}:{frames.stop}" if isinstance(frames, range) else ""
        raise ParameterError(f"{path}: no points in the requested frames{sel} (the file has {len(clouds)} frames, "
                             f"{sum(len(c) for c in clouds)} points)")
    name = os.path.basename(os.fspath(path))
    plot_clouds(picked, prov, output, kind=kind, color=color, gif=gif, title=f"{name}: ", what=str(path))
    return {"output": os.fspath(output), "n_frames": len(picked), "n_points": int(n_points)}



def plot_capture_frame(capture, chain, output, *, frame=0, kind="range-doppler", title=None) -> dict:
    """Draw one frame of ``capture`` as ``chain`` sees it, to the image ``output``.

    Parameters
    ----------
    capture : fmcw.capture.Capture
        An open capture whose profile ``chain`` was built from.
    chain : fmcw.chain.Chain
        Runs on the frame; its settings give the axes (range and velocity bins).
    output : path-like
        Image file, written atomically (:func:`fmcw.atomicio.atomic_path`).
    frame : int
        Index among the complete frames; negative counts from the end.
    kind : {"range", "range-doppler", "range-azimuth", "points"}
        ``range``: power of the range FFT, mean over loops and channels (dB re
        1 count²); ``range-doppler``: the chain's detection matrix (mean channel
        power in dB) over range and radial velocity (+ away); ``range-azimuth``:
        beam power over range and azimuth, summed over Doppler, after TDM-MIMO
        Doppler compensation; ``points``: the frame's points, x right and y
        along boresight, coloured by radial velocity. The maps mark the points.
    title : str, optional
        Start of the title (default the capture's path).

    Returns
    -------
    dict
        ``output``, ``frame`` (the index drawn), ``kind``, ``n_points``, ``cloud`` (the frame's
        :class:`~fmcw.pointcloud.PointCloud`, from :func:`fmcw.chain.process_frames` as ``fmcw process`` makes it).
    """
    if kind not in CAPTURE_KINDS:
        raise ParameterError(f"--kind = {kind!r} is not one of {CAPTURE_KINDS}")
    name = title if title is not None else os.fspath(capture.paths[0])
    n = capture.n_complete_frames
    k = frame + n if frame < 0 else frame
    if n == 0:
        raise ParameterError(f"{name}: no complete frame to plot; nothing written to {os.fspath(output)}")
    if not 0 <= k < n:
        raise ParameterError(f"--frame = {frame} is outside the allowed range [{-n}, {n - 1}]")
    from .chain import process_frames

    (done,) = process_frames(capture, chain, [k])
    adc, cloud = done.adc, done.cloud

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .atomicio import atomic_path

    fig, ax = plt.subplots(figsize=(7, 5), constrained_layout=True)
    try:
        label = _draw_capture_frame(ax, fig, kind, adc, chain, cloud)
        ax.set_title(f"{name} frame {k}{label}", fontsize=9)
        with atomic_path(output, what="-o") as tmp:
            fig.savefig(tmp, dpi=110)
    finally:
        plt.close(fig)
    return {"output": os.fspath(output), "frame": int(k), "kind": kind, "n_points": len(cloud), "cloud": cloud}


def _draw_capture_frame(ax, fig, kind, adc, chain, cloud) -> str:
    """Draw ``kind`` of the frame ``adc`` that ``chain`` has just processed; return a title suffix."""
    from .dsp import angle_spectrum, compensate_doppler, range_fft

    s = chain.settings
    rng_axis = np.arange(s.n_range) * s.range_bin_m
    if kind == "range":
        prof = np.abs(range_fft(adc, s.n_range_fft, s.range_window)) ** 2
        prof = prof[..., : s.n_range].mean(axis=(0, 1, 2))
        ax.plot(rng_axis, 10 * np.log10(np.maximum(prof, 1e-12)))
        ax.set_xlabel("range (m)")
        ax.set_ylabel("power (dB re 1 count²)")
        ax.grid(True, alpha=0.3)
    elif kind == "range-doppler":
        det = chain.detection_matrix()
        if s.detection == "log2":
            img = det * (20 * np.log10(2.0) / s.n_virtual)
        else:
            img = 10 * np.log10(np.maximum(det / s.n_virtual, 1e-12))
        img = np.fft.fftshift(img, axes=1)
        vel = (np.arange(s.n_doppler) - s.n_doppler // 2) * s.velocity_bin_mps
        m = ax.imshow(img, origin="lower", aspect="auto",
                      extent=(vel[0], vel[-1] + s.velocity_bin_mps, rng_axis[0], rng_axis[-1] + s.range_bin_m))
        if len(cloud):
            ax.plot(cloud.velocity_mps, cloud.range_m, "r+", ms=6, label="points")
            ax.legend(loc="upper right")
        fig.colorbar(m, ax=ax, label="mean channel power (dB)")
        ax.set_xlabel("radial velocity (m/s, + away)")
        ax.set_ylabel("range (m)")
    elif kind == "range-azimuth":
        dop = chain.doppler_cube()  # (n_doppler, n_virtual, n_range)
        kbin = np.fft.fftfreq(s.n_doppler, 1.0 / s.n_doppler)
        x = np.moveaxis(dop, 1, -1)  # (n_doppler, n_range, n_virtual)
        x = compensate_doppler(x * s.rx_phase_comp, kbin[:, None], s.n_doppler, s.n_tx, s.n_rx)
        pw = angle_spectrum(x, chain.array).sum(axis=0)  # (n_range, M)
        u = chain.array.u_grid
        ok = np.abs(u) <= 1.0
        az = np.degrees(np.arcsin(u[ok]))
        img = 10 * np.log10(np.maximum(pw[:, ok], 1e-12))
        m = ax.pcolormesh(az, rng_axis, img, shading="nearest")
        if len(cloud):
            ax.plot(np.degrees(cloud.azimuth_rad), cloud.range_m, "r+", ms=6, label="points")
            ax.legend(loc="upper right")
        fig.colorbar(m, ax=ax, label="beam power (dB)")
        ax.set_xlabel("azimuth (deg, + towards +x)")
        ax.set_ylabel("range (m)")
    else:
        if len(cloud):
            sc = ax.scatter(cloud.x_m, cloud.y_m, c=cloud.velocity_mps, cmap="coolwarm", s=12)
            fig.colorbar(sc, ax=ax, label="radial velocity (m/s)")
        ax.set_xlabel("x (m, right)")
        ax.set_ylabel("y (m, boresight)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        return f", {len(cloud)} points"
    return ""
