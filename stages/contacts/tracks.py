"""Each contact link's contact point over time, from the ingest tables (obstacle frame).

Two recordings can see a link, and neither sees the contact point itself:

- Xsens: the segment a link belongs to (``link_points[link].segment``) and a
  point fixed in that segment's frame, given in units of body height
  (``point``: sole under the heel, palm, underside of the forearm below the
  elbow, front of the shin below the patella), or several ``candidates`` of
  which the lowest is taken each sample: fixed points, or points along the
  bone to the next joint less a skin radius, which the recording's own bone
  lengths place (xsens_candidates).  Complete, but only as good as the body
  model and the Xsens-to-obstacle alignment.
- OptiTrack: skin markers (``link_points[link].markers``), accurate in the
  obstacle frame but 1–3 cm off the contact point.  When Xsens is present the
  marker-to-contact-point offset is fitted in the segment frame, together with
  the residual shift of the Xsens world, over the frames both see
  (skin_offset_and_bias; accepted up to ``max_marker_offset_m``), so the marker
  carries the body-model point with the marker's accuracy.

Reconciled per sample: the marker-derived point where a marker is valid (or
filled by ingest), else the Xsens point with the fitted shift removed; NaN where neither covers the link.  The
remaining height of the point above a surface it rests on is removed later
(detect.rest_offsets, per rest).  Everything is sampled on the Xsens time axis when
Xsens is present (ingest already puts markers on the Xsens clock), else on the
OptiTrack one.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd

from mcplan.errors import ConfigError, StageError
from schemas import LINKS
from schemas.ingest import marker_columns, segment_columns
from stages.contacts.analysis import LinkTrack
from stages.contacts.detect import speed


@dataclass
class Recordings:
    """The ingest tables this stage reads (either may be missing)."""

    segments: pd.DataFrame | None      # xsens_segments.parquet
    markers: pd.DataFrame | None       # markers.parquet


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(N, 4) unit quaternions w,x,y,z -> (N, 3, 3) rotation matrices."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=1)


def link_spec(params: dict, link: str) -> dict:
    spec = params.get("link_points", {}).get(link)
    if not isinstance(spec, dict):
        raise ConfigError(f"missing parameter 'contacts.link_points.{link}' (segment, point, markers)")
    return spec


def xsens_point(segments: pd.DataFrame, spec: dict, body_height: float):
    """(points (N,3), rotations (N,3,3)) of a link's model point, or (None, None) without its segment."""
    points, rotation, _speeds, _which = xsens_candidates(segments, spec, body_height)
    return points, rotation


def _segment_pose(segments: pd.DataFrame, name: str):
    """(positions (N,3), rotations (N,3,3)) of one Xsens segment, or (None, None) when it is not recorded."""
    columns = segment_columns(name)
    if segments is None or any(c not in segments.columns for c in columns):
        return None, None
    data = segments[columns].to_numpy(dtype=float, copy=True)
    rotation = quat_to_matrix(np.nan_to_num(data[:, 3:], nan=0.0) + np.array([1e-12, 0, 0, 0]))
    position = data[:, :3]
    position[np.isnan(data).any(axis=1)] = np.nan
    return position, rotation


def candidate_specs(spec: dict) -> dict:
    """name -> candidate of a link: a point fixed in its segment (body heights) or a point along a bone.

    ``candidates`` in the link's config (a null one is switched off, so a config
    file can add one the defaults leave out); a lone ``point`` is the candidate "point".
    """
    candidates = spec.get("candidates")
    if candidates is None:
        return {"point": spec["point"]}
    if isinstance(candidates, dict):
        candidates = {name: c for name, c in candidates.items() if c is not None}
    if not isinstance(candidates, dict) or not candidates:
        raise ConfigError("'contacts.link_points.<link>.candidates' must map names to points or "
                          "{along, at, radius_m}")
    return candidates


def _candidate(segments, origin, rotation, candidate, body_height: float):
    """(rigid positions, skin radius) of one candidate point, or None when a segment it needs is not recorded.

    ``{along: Segment, at: f, radius_m: r}`` is the point a fraction f of the way
    from the link's joint to the next one (the bone from the knee to the ankle,
    from the elbow to the wrist), r below it: the skin in front of the bone when
    the bone lies on the floor.  The recording's own bone lengths place it,
    whatever the person's proportions.  The point on the bone is fixed in the
    segment (rigid: a skin marker on the segment carries it); the radius is
    straight down in the world, so it is returned apart and taken off after
    any marker fit.
    """
    if isinstance(candidate, dict):
        end, _ = _segment_pose(segments, candidate["along"])
        if end is None:
            return None
        point = origin + float(candidate.get("at", 0.0)) * (end - origin)
        return point, float(candidate.get("radius_m", 0.0))
    return origin + rotation @ (np.asarray(candidate, dtype=float) * body_height), 0.0


def candidate_tracks(segments: pd.DataFrame, spec: dict, body_height: float):
    """(names, rigid tracks [(N,3)], radii, rotations (N,3,3)) of a link's candidates; Nones without its segment."""
    origin, rotation = _segment_pose(segments, spec["segment"])
    if origin is None:
        return None, None, None, None
    names, rigid, radii = [], [], []
    for name, candidate in candidate_specs(spec).items():
        found = _candidate(segments, origin, rotation, candidate, body_height)
        if found is not None:
            names.append(name)
            rigid.append(found[0])
            radii.append(found[1])
    if not rigid:
        return None, None, None, None
    return names, rigid, radii, rotation


def lowest_candidate(names, tracks, times=None, smooth_window_s=0.1):
    """The lowest of candidate tracks per sample: (points (N,3), speeds (N,) or None, names (N,)).

    The speed is each candidate's own material point's: the chosen point jumps
    when another candidate becomes the lowest, which is no motion.
    """
    stack = np.stack(tracks)
    lowest = np.argmin(np.nan_to_num(stack[:, :, 2], nan=np.inf), axis=0)
    index = np.arange(stack.shape[1])
    points = stack[lowest, index]
    speeds = None
    if times is not None and len(times) > 1:
        speeds = np.stack([speed(times, track, smooth_window_s) for track in tracks])[lowest, index]
    return points, speeds, np.asarray(names, dtype=object)[lowest]


def _down(radius: float) -> np.ndarray:
    return np.array([0.0, 0.0, float(radius)])


def xsens_candidates(segments: pd.DataFrame, spec: dict, body_height: float, times=None, smooth_window_s=0.1):
    """The lowest of a link's candidate contact points per sample, and which one it is.

    A straight bone's lowest point is always one of its ends, so a bone enters as
    its two ends and the lowest candidate is the lowest point of the link.
    Returns (points (N,3), rotations (N,3,3), speed of the chosen candidate's own
    material point (N,) or None without ``times``, candidate names (N,)) or four
    Nones without the link's segment.
    """
    names, rigid, radii, rotation = candidate_tracks(segments, spec, body_height)
    if names is None:
        return None, None, None, None
    points, speeds, which = lowest_candidate(names, [r - _down(radius) for r, radius in zip(rigid, radii)],
                                             times, smooth_window_s)
    return points, rotation, speeds, which


def marker_track(markers: pd.DataFrame, names) -> np.ndarray | None:
    """Mean position of a link's markers where measured or gap-filled (NaN elsewhere); None without any."""
    tracks = []
    for name in names or ():
        x, y, z, valid, filled = marker_columns(name)
        if markers is None or x not in markers.columns:
            continue
        pts = np.array(markers[[x, y, z]].to_numpy(dtype=float))
        ok = markers[valid].to_numpy(dtype=bool)
        if filled in markers.columns:
            ok = ok | markers[filled].to_numpy(dtype=bool)
        pts[~ok] = np.nan
        tracks.append(pts)
    if not tracks:
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # all-NaN frames stay NaN
        return np.nanmean(np.stack(tracks), axis=0)


def resample(t_from: np.ndarray, values: np.ndarray, t_to: np.ndarray, max_gap_s: float) -> np.ndarray:
    """Linear interpolation per column between valid samples no further apart than ``max_gap_s``."""
    out = np.full((len(t_to), values.shape[1]), np.nan)
    ok = ~np.isnan(values).any(axis=1)
    tf, vf = t_from[ok], values[ok]
    if len(tf) < 2:
        return out
    right = np.clip(np.searchsorted(tf, t_to), 1, len(tf) - 1)
    left = right - 1
    span = tf[right] - tf[left]
    inside = (t_to >= tf[left] - 1e-9) & (t_to <= tf[right] + 1e-9) & (span <= max_gap_s)
    w = np.where(span > 0, (t_to - tf[left]) / np.where(span > 0, span, 1), 0.0)[:, None]
    interp = vf[left] * (1 - w) + vf[right] * w
    out[inside] = interp[inside]
    return out


def _both(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return ~np.isnan(a).any(axis=1) & ~np.isnan(b).any(axis=1)


def skin_offset_and_bias(marker: np.ndarray, model: np.ndarray, rotation: np.ndarray, prior: float):
    """Fit model − marker = bias + R·offset over the frames both see (least squares).

    ``offset`` is the contact point relative to the skin marker in the segment
    frame; ``bias`` the residual shift of the Xsens world against the obstacle
    frame.  The two separate only when the segment turns; a small ridge
    (``prior`` × frames on the bias) gives a still segment's difference to the
    offset.  Returns (offset, bias), or None without common frames.
    """
    both = _both(marker, model)
    if not both.any():
        return None
    r, d = rotation[both], (model - marker)[both]
    n = len(d)
    a = np.concatenate([np.tile(np.eye(3), (n, 1)), r.reshape(-1, 3)], axis=1)     # rows: [I, R_n]
    ridge = np.concatenate([np.sqrt(prior * n) * np.eye(3), np.zeros((3, 3))], axis=1)
    solution, *_ = np.linalg.lstsq(np.vstack([a, ridge]), np.concatenate([d.reshape(-1), np.zeros(3)]),
                                   rcond=None)
    return solution[3:], solution[:3]


def reconcile(marker: np.ndarray | None, model: np.ndarray | None, rotation, params: dict, fit=None,
              accept: bool | None = None):
    """One contact-point track and its source per sample from a marker track and a model-point track.

    ``fit``: the (offset, bias) to use (None: fitted here); ``accept``: whether the
    marker carries the model point with that offset (None: when the offset is
    within ``max_marker_offset_m``).  Without it the marker is used as it is and
    the Xsens point is shifted by the median difference.
    """
    n = len(marker) if marker is not None else len(model)
    points = np.full((n, 3), np.nan)
    source = np.full(n, "none", dtype=object)
    if marker is not None and model is not None:
        fit = fit if fit is not None else skin_offset_and_bias(marker, model, rotation, params["bias_prior"])
        if fit is not None:
            offset, bias = fit
            if accept is None:
                accept = np.linalg.norm(offset) <= params["max_marker_offset_m"]
            if accept:
                marker = marker + np.einsum("nij,j->ni", rotation, offset)
            else:
                bias = np.median((model - marker)[_both(marker, model)], axis=0)
            model = model - bias
    if model is not None:
        ok = ~np.isnan(model).any(axis=1)
        points[ok], source[ok] = model[ok], "xsens"
    if marker is not None:
        ok = ~np.isnan(marker).any(axis=1)
        points[ok], source[ok] = marker[ok], "markers"
    return points, source


def reconcile_candidates(marker, names, rigid, radii, rotation, params, times):
    """Every candidate reconciled with the link's marker, then the lowest per sample: (points, source, speeds, names).

    Each candidate gets its own skin offset from the same marker (the marker and
    the point on the bone ride on one rigid segment, however far apart).  The
    marker carries them when it sits within ``max_marker_offset_m`` of a
    candidate's skin: of a fixed point, or of a bone point plus its radius (the
    skin marker rides on the skin, a radius from the bone: a patella marker is
    6 cm from the knee joint centre).  Each candidate's skin radius is taken off
    straight down afterwards: it is not fixed in the segment.
    """
    fits, accept = [None] * len(rigid), None
    if marker is not None:
        fits = [skin_offset_and_bias(marker, bone, rotation, params["bias_prior"]) for bone in rigid]
        accept = any(fit is not None and np.linalg.norm(fit[0]) <= params["max_marker_offset_m"] + radius
                     for fit, radius in zip(fits, radii))
    tracks, source = [], None
    for bone, radius, fit in zip(rigid, radii, fits):
        points, src = reconcile(marker, bone, rotation, params, fit=fit, accept=accept)
        source = src if source is None else source
        tracks.append(points - _down(radius))
    points, speeds, which = lowest_candidate(names, tracks, times, params["smooth_window_s"])
    return points, source, speeds, which, tracks


def reference_track(segments, spec: dict, body_height: float, marker, rigid, radii, params) -> np.ndarray | None:
    """The link's ``point`` (fixed in its segment, body heights) reconciled with its marker, or None without one.

    Where a resting link is: the lowest candidate says when it touches, but on a
    flat hand palm, knuckles and wrist all touch and the lowest of them flips by
    millimetres; the contact point of a stage is this one point (the palm, the
    sole under the heel, the forearm below the elbow, the shin below the knee).
    """
    if spec.get("point") is None or spec.get("candidates") is None:
        return None
    origin, rotation = _segment_pose(segments, spec["segment"])
    point = origin + rotation @ (np.asarray(spec["point"], dtype=float) * body_height)
    accept = None
    if marker is not None:
        fits = [skin_offset_and_bias(marker, bone, rotation, params["bias_prior"]) for bone in rigid]
        accept = any(fit is not None and np.linalg.norm(fit[0]) <= params["max_marker_offset_m"] + radius
                     for fit, radius in zip(fits, radii))
    return reconcile(marker, point, rotation, params, accept=accept)[0]


def link_tracks(rec: Recordings, params: dict, body_height: float, skin_markers: dict | None = None
                ) -> tuple[np.ndarray, dict[str, LinkTrack]]:
    """The common time axis and every link's reconciled contact-point track.

    ``skin_markers`` (scene.yaml ``human.skin_markers``: link -> marker name or
    names) names the markers of this recording, in place of the configured ones.
    """
    if rec.segments is not None and len(rec.segments):
        times = rec.segments["time_s"].to_numpy(dtype=float)
    elif rec.markers is not None and len(rec.markers):
        times = rec.markers["time_s"].to_numpy(dtype=float)
    else:
        raise StageError("the ingest tables hold no frames (neither Xsens segments nor OptiTrack markers)",
                         stage="contacts")
    tracks = {}
    for link in LINKS:
        spec = link_spec(params, link)
        names, rigid, radii, rotation = candidate_tracks(rec.segments, spec, body_height)
        marker_names = (skin_markers or {}).get(link, spec.get("markers"))
        marker = marker_track(rec.markers, [marker_names] if isinstance(marker_names, str) else marker_names)
        if marker is not None and rec.segments is not None and len(rec.segments):
            marker = resample(rec.markers["time_s"].to_numpy(dtype=float), marker, times,
                              params["max_resample_gap_s"])
        if names is None and marker is None:
            tracks[link] = LinkTrack(np.full((len(times), 3), np.nan), np.full(len(times), "none", dtype=object))
            continue
        if names is None:
            points, source = reconcile(marker, None, None, params)
            tracks[link] = LinkTrack(points, source)
            continue
        points, source, model_speed, candidate, each = reconcile_candidates(marker, names, rigid, radii, rotation,
                                                                            params, times)
        single = len(names) == 1
        tracks[link] = LinkTrack(points, source, model_speed, None if single else candidate,
                                 None if single else each,
                                 reference_track(rec.segments, spec, body_height, marker, rigid, radii, params))
    return times, tracks
