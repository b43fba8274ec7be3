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

__all__ = ["KINDS", "CAPTURE_KINDS", "COLORS", "MIN_VELOCITY_SCALE_MPS", "plot_capture_frame", "plot_point_file",
           "plot_clouds", "clouds_figure", "detection_db", "view_geometry"]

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


#: Smallest half-range of the velocity colour scale, m/s: a static scene (every point at 0 m/s) still gets a
#: scale on which walking speeds stand out.
MIN_VELOCITY_SCALE_MPS = 0.5
#: Every point has a dark edge, so that the colour map's white (0 m/s) stays visible on the white axes.
_POINT_EDGE = {"edgecolors": "0.2", "linewidths": 0.5}
#: Least margin round the points and radars of a point picture, m.
_MARGIN_M = 0.5
#: Marker of each radar's points, in the order the layers are given (R-1, R-2, ...).
_MARKERS = ("o", "^", "s", "D")


def _colour(points, color):
    if color == "velocity":
        v = np.asarray(points["velocity_mps"], float)
        lim = float(np.nanmax(np.abs(v))) if v.size and np.isfinite(v).any() else 0.0
        lim = max(lim, MIN_VELOCITY_SCALE_MPS)
        return v, dict(cmap="RdBu_r", vmin=-lim, vmax=lim), "radial velocity (m/s, + away; 0 = white)"
    s = np.asarray(points["snr_db"], float)
    if not np.isfinite(s).any():
        return None
    return s, dict(cmap="viridis", vmin=float(np.nanmin(s)), vmax=float(np.nanmax(s))), "SNR (dB)"


_VIEW_AXES = {"top": (0, 1), "side": (1, 2)}


def plot_clouds(clouds, provenance, output, *, kind="top", color="velocity", gif=False, title="", what="points",
                overlays=(), name=None):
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
    overlays : sequence of (name, clouds, provenance)
        Other radars drawn in the same axes (e.g. R-2 with R-1), each with
        its own radar marker, field of view and point marker; their frames
        are matched to those of ``clouds`` by frame number.
    name : str, optional
        Legend name of ``clouds``'s radar (default "radar", or "R-1" with overlays).
    """
    out = os.fspath(output)
    if gif and not out.lower().endswith(".gif"):
        raise ParameterError(f"-o {out}: with --gif the output must be a .gif file")
    clouds = list(clouds)
    fig, update = _clouds_figure(clouds, provenance, kind=kind, color=color, gif=gif, title=title, what=what,
                                 overlays=overlays, name=name)
    import matplotlib.pyplot as plt

    try:
        if gif:
            from matplotlib.animation import FuncAnimation, PillowWriter

            anim = FuncAnimation(fig, update, frames=len(clouds), blit=False)
            period = _frame_period_ms(clouds)
            anim.save(out, writer=PillowWriter(fps=max(1.0, min(30.0, 1000.0 / period))))
        else:
            fig.savefig(out, dpi=110)
    except OSError as exc:
        raise ParameterError(f"-o {out}: cannot write: {exc.strerror or exc}") from None
    finally:
        plt.close(fig)
    return out


def clouds_figure(clouds, provenance, *, kind="top", color="velocity", title="", what="points", overlays=(),
                  name=None):
    """The figure :func:`plot_clouds` writes, open (the caller closes it: ``plt.close(fig)``)."""
    return _clouds_figure(list(clouds), provenance, kind=kind, color=color, gif=False, title=title, what=what,
                          overlays=overlays, name=name)[0]


def _clouds_figure(clouds, provenance, *, kind, color, gif, title, what, overlays, name):
    """``(figure, update)``: the picture, and with ``gif`` the function that draws GIF frame ``k`` instead."""
    if kind not in KINDS:
        raise ParameterError(f"--kind = {kind!r} is not one of {KINDS}")
    if color not in COLORS:
        raise ParameterError(f"--color = {color!r} is not one of {COLORS}")
    if gif and overlays:
        raise ParameterError("--gif draws one point file; leave out --overlay")
    layers = [(name or ("R-1" if overlays else "radar"), clouds, view_geometry(provenance))]
    frames_wanted = {c.frame for c in clouds}
    for other_name, other, other_prov in overlays:
        layers.append((other_name, [c for c in other if c.frame in frames_wanted], view_geometry(other_prov)))
    every_cloud = [c for _n, cl, _g in layers for c in cl]
    allpts = np.concatenate([c.points for c in every_cloud]) if every_cloud else None
    if allpts is None or allpts.size == 0:
        raise ParameterError(f"{what}: no points in the requested frames")
    picked = _colour(allpts, color)
    if picked is None:
        raise ParameterError(f"{what}: --color snr, but the points carry no SNR (all NaN); use --color velocity")
    _, cargs, clabel = picked
    xyz_all = _xyz(allpts)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(7.5, 6.5), layout="constrained")
    ax = fig.add_subplot(projection="3d") if kind == "3d" else fig.add_subplot()
    ij = _VIEW_AXES.get(kind)

    def project(p):
        p = np.atleast_2d(p)
        return (p[:, 0], p[:, 1], p[:, 2]) if ij is None else (p[:, ij[0]], p[:, ij[1]])

    # fixed limits over all frames (the GIF must not jump): the points and the radars, with a margin; the
    # field of view runs on out of the picture where it is larger (a person stays big enough to see)
    every = np.vstack([xyz_all] + [g["position_m"][None, :] for _n, _c, g in layers])
    lo, hi = np.nanmin(every, 0), np.nanmax(every, 0)
    pad = max(0.1 * float(np.max(hi - lo)), _MARGIN_M)
    lo, hi = lo - pad, hi + pad
    labels = layers[0][2]["labels"]
    if len(layers) > 1 and any(g["labels"] != labels for _n, _c, g in layers[1:]):
        labels = _shared_labels(layers)
    names = "xyz"
    if ij is None:
        ax.set_xlim(lo[0], hi[0]), ax.set_ylim(lo[1], hi[1]), ax.set_zlim(lo[2], hi[2])
        ax.set_aspect("equal")
        from matplotlib.ticker import MaxNLocator

        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            axis.set_major_locator(MaxNLocator(5))
        # the short names: what each board measures along an axis is in the top and side views' labels
        ax.set_xlabel(_short(labels["x"]), fontsize=8), ax.set_ylabel(_short(labels["y"]), fontsize=8)
        ax.set_zlabel(_short(labels["z"]), fontsize=8)
    else:
        a, b = ij
        # equal metres on both axes in a square panel: the narrower axis gets the wider one's span (a view
        # along which a board measures nothing, R-2 from the top, is not squashed into a strip)
        span = max(hi[a] - lo[a], hi[b] - lo[b])
        for axis, set_lim in ((a, ax.set_xlim), (b, ax.set_ylim)):
            mid = 0.5 * (lo[axis] + hi[axis])
            lo[axis], hi[axis] = mid - span / 2, mid + span / 2
            set_lim(lo[axis], hi[axis])
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel(labels[names[a]], fontsize=8)
        ax.set_ylabel(labels[names[b]], fontsize=8)
        ax.grid(True, alpha=0.3)
    for k, (layer_name, _cl, geom) in enumerate(layers):
        r_far = geom["max_range_m"] or float(np.nanmax(np.linalg.norm(xyz_all - geom["position_m"], axis=1))) * 1.1
        r_far = r_far or 1.0
        tag = "" if len(layers) == 1 else f"{layer_name} "
        colour = "0.55" if k == 0 else "tab:green"
        for fan_name, line in _fans(geom, r_far):
            ax.plot(*project(_clip(line, lo, hi)), color=colour, lw=1.0,
                    ls="-" if fan_name.startswith("azimuth") else "--", label=tag + fan_name)
        ax.scatter(*project(geom["position_m"]), marker="s" if k == 0 else "D", s=90 if k == 0 else 30,
                   color="k" if k == 0 else "tab:green", label=f"{layer_name} position" if len(layers) > 1 else "radar",
                   zorder=5 + k)
        bore = geom["position_m"] + geom["rotation"][:, 1] * min(0.15 * r_far, 0.25 * float(np.min(hi - lo)))
        ax.plot(*project(np.vstack([geom["position_m"], bore])), color="k" if k == 0 else "tab:green", lw=2)

    state = {"artists": []}

    def draw(frame_numbers, label):
        for art in state["artists"]:
            art.remove()
        state["artists"] = []
        n = 0
        for k, (layer_name, cl, _geom) in enumerate(layers):
            chosen = [c for c in cl if c.frame in frame_numbers]
            pts = np.concatenate([c.points for c in chosen]) if chosen else None
            if pts is None or not len(pts):
                continue
            c = (pts["velocity_mps"] if color == "velocity" else pts["snr_db"]).astype(float)
            sc = ax.scatter(*project(_xyz(pts)), c=c, s=14, marker=_MARKERS[k % len(_MARKERS)], zorder=4,
                            label=f"{layer_name} points" if len(layers) > 1 else "points", **cargs, **_POINT_EDGE)
            state["artists"].append(sc)
            n += len(pts)
        ax.set_title(f"{title}{label}, {n} points", fontsize=9)
        return state["artists"]

    frames = [c.frame for c in clouds]
    if gif:
        draw({frames[0]}, f"frame {frames[0]}")

        def update(k):
            return tuple(draw({frames[k]}, f"frame {frames[k]}"))
    else:
        update = None
        first, last = frames[0], frames[-1]
        draw(set(frames), f"frame {first}" if len(clouds) == 1 else f"frames {first}-{last}")
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    bar = ScalarMappable(norm=Normalize(cargs["vmin"], cargs["vmax"]), cmap=cargs["cmap"])
    if ij is None:  # below the 3-D axes: the z label sits on the right and must stay clear of it
        fig.colorbar(bar, ax=ax, label=clabel, orientation="horizontal", shrink=0.6, pad=0.02, aspect=40)
    else:
        fig.colorbar(bar, ax=ax, label=clabel, shrink=0.8)
    # below the axes, where it covers neither points nor tick labels
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=3, fontsize=7)
    return fig, update


def _xyz(pts) -> np.ndarray:
    return np.stack([pts["x_m"], pts["y_m"], pts["z_m"]], -1).astype(float)


def _clip(line, lo, hi) -> np.ndarray:
    """The polyline ``line`` (n, 3), resampled finely, NaN outside the box ``lo``..``hi`` (3-D axes do not clip)."""
    line = np.asarray(line, float)
    t = np.linspace(0.0, 1.0, 40, endpoint=False)
    pieces = [a + (b - a) * t[:, None] for a, b in zip(line[:-1], line[1:])] + [line[-1:]]
    fine = np.vstack(pieces)
    inside = np.all((fine >= lo - 1e-9) & (fine <= hi + 1e-9), axis=1)
    fine[~inside] = np.nan
    return fine


def _short(text: str) -> str:
    """``x (m, right)`` of ``x (m, right; the board's azimuth)``."""
    head = text.split(";")[0]
    return head if head.endswith(")") else head + ")"


def _shared_labels(layers) -> dict:
    """Axis labels of several radars in world axes: the axis and, per radar, what it measures along it."""
    out = {}
    for a in "xyz":
        head = layers[0][2]["labels"][a].split(";")[0].rstrip(")")
        meanings = []
        for layer_name, _c, g in layers:
            text = g["labels"][a]
            meanings.append((layer_name, text.split("; ", 1)[1].rstrip(")") if "; " in text else None))
        said = {m for _n, m in meanings}
        if said == {None}:
            out[a] = head + ")"
        elif len(said) == 1:  # the same for every radar
            out[a] = f"{head}; {meanings[0][1]})"
        else:
            out[a] = head + "; " + "; ".join(f"{n}: {m}" for n, m in meanings if m) + ")"
    return out


def _frame_period_ms(clouds) -> float:
    t = np.array([c.timestamp_s for c in clouds], float)
    d = np.diff(t)
    d = d[np.isfinite(d) & (d > 0)]
    return 1000.0 * float(np.median(d)) if d.size else 100.0


def plot_point_file(path, output, *, frames=None, kind="top", color="velocity", gif=False, overlays=()) -> dict:
    """Draw frames ``frames`` of a point file.

    ``frames`` is None (all), a ``range`` of positions in the file, or a
    callable ``frames(n_frames) -> range`` (e.g. a parsed ``--frames A:B``).
    ``overlays``: other point files (another radar's, e.g. R-2's beside
    R-1's) drawn in the same axes, their frames matched by frame number.

    Returns ``{"output", "n_frames", "n_points"}``; a file with no points in
    those frames is a :class:`~fmcw.errors.ParameterError`.
    """
    from .pointcloud import load_npz

    clouds, prov = load_npz(path, with_provenance=True)
    if callable(frames):
        frames = frames(len(clouds))
    picked = [clouds[k] for k in (range(len(clouds)) if frames is None else frames)]
    extra = []
    for k, other in enumerate(overlays):
        other_clouds, other_prov = load_npz(other, with_provenance=True)
        extra.append((_radar_name(other_prov, f"radar {k + 2}"), other_clouds, other_prov))
    wanted = {c.frame for c in picked}
    n_points = sum(len(c) for c in picked) + sum(len(c) for _n, cl, _p in extra for c in cl if c.frame in wanted)
    if not picked or n_points == 0:
        sel = "" if frames is None else f" {frames.start}:{frames.stop}" if isinstance(frames, range) else ""
        raise ParameterError(f"{path}: no points in the requested frames{sel} (the file has {len(clouds)} frames, "
                             f"{sum(len(c) for c in clouds)} points)")
    name = os.path.basename(os.fspath(path))
    if extra:
        name = " + ".join([name] + [os.path.basename(os.fspath(o)) for o in overlays])
    plot_clouds(picked, prov, output, kind=kind, color=color, gif=gif, title=f"{name}: ", what=str(path),
                overlays=extra, name=_radar_name(prov, "R-1") if extra else None)
    return {"output": os.fspath(output), "n_frames": len(picked), "n_points": int(n_points)}


def _radar_name(provenance, default: str) -> str:
    """R-1 or R-2 for the paper's mountings (R-2 is turned about boresight), else ``default``."""
    mounting = (provenance or {}).get("mounting") or {}
    if mounting.get("axes") == "board" or not mounting:
        return default
    return "R-2" if abs(abs(float(mounting.get("roll_deg", 0))) - 90) < 1 else default


def plot_capture_frame(capture, chain, output, *, frame=0, kind="range-doppler", title=None, view="top",
                       color="velocity") -> dict:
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
        Doppler compensation; ``points``: the frame's points as a point file
        of them would be drawn (:func:`plot_clouds`: the radar where the
        chain's mounting puts it, its field of view, axes named for what the
        board measures). The maps mark the points.
    title : str, optional
        Start of the title (default the capture's path).
    view : {"top", "side", "3d"}
        ``points``: the view (the paper's R-2 measures elevation: draw it
        from the side).
    color : {"velocity", "snr"}
        ``points``: what colours the points.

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
    if kind == "points":
        from .provenance import chain_provenance

        if not len(cloud):
            raise ParameterError(f"{name} frame {k}: no points; nothing written to {os.fspath(output)}")
        prov = chain_provenance(chain, source=name, producer="fmcw plot")
        _save_figure(clouds_figure([cloud], prov, kind=view, color=color, title=f"{name} ", what=name), output)
        return {"output": os.fspath(output), "frame": int(k), "kind": kind, "n_points": len(cloud), "cloud": cloud}

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5), constrained_layout=True)
    try:
        label = _draw_capture_frame(ax, fig, kind, adc, chain, cloud)
        ax.set_title(f"{name} frame {k}{label}", fontsize=9)
    except BaseException:
        plt.close(fig)
        raise
    _save_figure(fig, output)
    return {"output": os.fspath(output), "frame": int(k), "kind": kind, "n_points": len(cloud), "cloud": cloud}


def detection_db(detection, settings) -> np.ndarray:
    """The chain's detection matrix ``(n_range, n_doppler)`` as mean channel power in dB.

    ``settings`` (:attr:`fmcw.chain.Chain.settings`) says how it was summed:
    TI's log2 magnitudes (``detection == "log2"``, 20·log10(2) dB a unit) or
    linear power, both over ``n_virtual`` channels.
    """
    if settings.detection == "log2":
        return np.asarray(detection, float) * (20 * np.log10(2.0) / settings.n_virtual)
    return 10 * np.log10(np.maximum(np.asarray(detection, float) / settings.n_virtual, 1e-12))


def _save_figure(fig, output) -> None:
    """Write ``fig`` atomically (:func:`fmcw.atomicio.atomic_path`) and close it."""
    import matplotlib.pyplot as plt

    from .atomicio import atomic_path

    try:
        with atomic_path(output, what="-o") as tmp:
            fig.savefig(tmp, dpi=110)
    finally:
        plt.close(fig)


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
        img = np.fft.fftshift(detection_db(chain.detection_matrix(), s), axes=1)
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
    return ""
