"""One self-contained HTML page about a processed demo: figures (matplotlib, inlined PNG) and tables.

Each figure reads the artifacts it needs and is left out, with a note, when
they have not been produced yet, so the report works at any point of the
pipeline.
"""

from __future__ import annotations

import base64
import html
import io
import json
import os
import pickle
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from mcplan.artifacts import MANIFEST, parquet_metadata, read_manifest, write_bytes_atomic  # noqa: E402
from mcplan.config import load_config, load_yaml  # noqa: E402
from mcplan.errors import InputError  # noqa: E402
from schemas import LINKS  # noqa: E402
from schemas import ingest as I  # noqa: E402
from schemas import contacts as C  # noqa: E402
from schemas import postures as P  # noqa: E402
from schemas import retarget as R  # noqa: E402
from schemas import transitions as T  # noqa: E402
from schemas import validate as V  # noqa: E402
from stages.validate.criteria import integrated  # noqa: E402


def find_stage_dirs(out_dir: Path) -> dict[str, list[Path]]:
    """stage name -> its folders below ``out_dir`` (robot stages may exist for several obstacles)."""
    found: dict[str, list[Path]] = {}
    for manifest in sorted(Path(out_dir).rglob(MANIFEST)):
        data = read_manifest(manifest.parent) or {}
        if data.get("status") == "ok":
            found.setdefault(data.get("stage"), []).append(manifest.parent)
    return found


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight", metadata={"Software": None})
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode()


def fig_contact_timeline(contacts_dir: Path, demo_dir: Path | None):
    path = contacts_dir / C.CONTACTS
    if not path.is_file():
        return None
    df = pd.read_parquet(path)
    fig, ax = plt.subplots(figsize=(10, 3.6))
    links = [l for l in LINKS if l in set(df["link"])]
    for row, link in enumerate(links):
        d = df[df["link"] == link].sort_values("time_s")
        t = d["time_s"].to_numpy()
        on = d["in_contact"].to_numpy().astype(bool)
        for start, end in _intervals(t, on):
            ax.barh(row, end - start, left=start, height=0.5, color="tab:blue")
    truth = _truth_intervals(demo_dir)
    for row, link in enumerate(links):
        for start, end in truth.get(link, []):
            ax.barh(row + 0.33, end - start, left=start, height=0.12, color="tab:orange")
    contact_stages_path = contacts_dir / C.CONTACT_STAGES
    if contact_stages_path.is_file():
        for _, s in pd.read_parquet(contact_stages_path).iterrows():
            ax.axvline(s["t_start"], color="grey", lw=0.6, ls="--")
            ax.text(s["t_start"], len(links) - 0.4, f"C{int(s['contact_stage'])}", fontsize=8)
    ax.set_yticks(range(len(links)), links)
    ax.set_xlabel("time (s)")
    ax.set_title("Contact timeline (blue: detected" + (", orange: ground truth)" if truth else ")"))
    return _png(fig)


def _intervals(t, on):
    out, start = [], None
    for ti, oi in zip(t, on):
        if oi and start is None:
            start = ti
        elif not oi and start is not None:
            out.append((start, ti))
            start = None
    if start is not None:
        out.append((start, t[-1]))
    return out


def _truth_intervals(demo_dir: Path | None) -> dict[str, list[tuple[float, float]]]:
    """Ground-truth contact intervals from truth/stages.csv (synthetic demos), per link."""
    if demo_dir is None or not (Path(demo_dir) / "truth" / "stages.csv").is_file():
        return {}
    try:
        df = pd.read_csv(Path(demo_dir) / "truth" / "stages.csv")
        per_link: dict[str, list[tuple[float, float]]] = {}
        for _, row in df.iterrows():
            for link in str(row["contacts"]).replace(";", " ").replace(",", " ").split():
                per_link.setdefault(link, []).append((float(row["t_start"]), float(row["t_end"])))
        return per_link
    except (KeyError, ValueError):
        return {}


def fig_joints(table: Path, title: str):
    if not table.is_file():
        return None
    from models import load_robot

    robot = load_robot()
    df = pd.read_parquet(table)
    names = [n for n in robot.joint_names if n in df.columns]
    if not names:
        return None
    cols = 4
    rows = int(np.ceil(len(names) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(12, 1.7 * rows), sharex=True)
    for ax, name in zip(np.ravel(axes), names):
        i = robot.joint_names.index(name)
        ax.plot(df["time_s"], df[name], lw=0.8)
        ax.axhline(robot.lower[i], color="r", lw=0.6)
        ax.axhline(robot.upper[i], color="r", lw=0.6)
        ax.set_title(name, fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in np.ravel(axes)[len(names):]:
        ax.axis("off")
    fig.suptitle(title)
    return _png(fig)


def fig_margins(postures_dir: Path | None, transitions_dir: Path | None):
    series = []
    if postures_dir and (postures_dir / P.POSTURES).is_file():
        p = pd.read_parquet(postures_dir / P.POSTURES)
        if "stability_margin_n" in p:
            series.append(("per stage", p))
    traj = None
    if transitions_dir and (transitions_dir / T.TRAJECTORY).is_file():
        traj = pd.read_parquet(transitions_dir / T.TRAJECTORY)
    if not series and traj is None:
        return None
    fig, axes = plt.subplots(1, 2 if traj is not None else 1, figsize=(11, 3.2), squeeze=False)
    if series:
        p = series[0][1]
        axes[0, 0].bar(p["contact_stage"].astype(str), p["stability_margin_n"])
        axes[0, 0].set_xlabel("contact stage")
        axes[0, 0].set_ylabel("stability margin (N)")
        axes[0, 0].set_title("Stability margin per stage posture")
    if traj is not None:
        ax = axes[0, -1]
        ax.plot(traj["time_s"], traj["stability_margin_n"], lw=0.8, label="stability margin (N)")
        ax2 = ax.twinx()
        ax2.plot(traj["time_s"], traj["clearance_m"] * 100, lw=0.8, color="tab:green", label="clearance (cm)")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("margin (N)")
        ax2.set_ylabel("clearance (cm)")
        ax.set_title("Along the trajectory")
    return _png(fig)


def fig_com(postures_dir: Path | None):
    if not postures_dir or not (postures_dir / P.POSTURES).is_file():
        return None
    p = pd.read_parquet(postures_dir / P.POSTURES)
    if not {"com_x", "com_y"} <= set(p.columns):
        return None
    fig, ax = plt.subplots(figsize=(5, 4))
    for _, row in p.iterrows():
        pts = [(row[f"target_{l}_x"], row[f"target_{l}_y"]) for l in LINKS
               if f"target_{l}_x" in p and np.isfinite(row.get(f"target_{l}_x", np.nan))]
        if pts:
            xs, ys = zip(*pts)
            ax.scatter(xs, ys, s=8, alpha=0.5)
        ax.plot(row["com_x"], row["com_y"], "k+")
        ax.annotate(f"C{int(row['contact_stage'])}", (row["com_x"], row["com_y"]), fontsize=7)
    ax.axvline(0, color="brown", lw=0.8)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal")
    ax.set_title("CoM (+) against the contact points, per stage")
    return _png(fig)


def contact_traces(sim: pd.DataFrame) -> dict[str, pd.DataFrame]:
    """Per link that touched during the run: time, normal force, friction (N) and the path slid at its
    contacts since the start (mm: the sliding speed integrated at the log rate, every slide counted, so it
    only grows; the slip criterion measures displacement within a contact phase instead)."""
    t = sim["time_s"].to_numpy()
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0  # the log's fixed rate
    traces = {}
    for link in LINKS:
        force = sim[f"force_{link}_n"].to_numpy()
        if not (force > 0).any():
            continue
        slid = integrated(sim[f"slide_{link}_mps"].to_numpy(), dt) * 1000
        friction = sim.get(f"friction_{link}_n", pd.Series(np.nan, index=sim.index))  # older sim.parquet: none
        traces[link] = pd.DataFrame({"time_s": t, "force_n": force, "friction_n": friction.to_numpy(),
                                     "slid_mm": slid})
    return traces


def fig_sim_contacts(validate_dir: Path | None):
    """The simulated contacts link by link: normal force and friction, and how far each has slid."""
    path = validate_dir / V.SIM if validate_dir else None
    if not path or not path.is_file():
        return None
    sim = pd.read_parquet(path)
    traces = contact_traces(sim)
    if not traces:
        return None
    changes = sim["time_s"].to_numpy()[np.flatnonzero(np.diff(sim["contact_stage"].to_numpy())) + 1]
    fig, axes = plt.subplots(len(traces), 1, figsize=(11, 1.5 * len(traces)), sharex=True, squeeze=False)
    for ax, (link, d) in zip(axes[:, 0], traces.items()):
        ax.plot(d["time_s"], d["force_n"], lw=0.6, label="normal force (N)")
        ax.plot(d["time_s"], d["friction_n"], lw=0.6, color="tab:red", label="friction (N)")
        ax.set_ylabel(link)
        slid = ax.twinx()
        slid.plot(d["time_s"], d["slid_mm"], lw=0.8, color="k", label="slid (mm)")
        slid.set_ylabel("mm", fontsize=7)
        for t in changes:
            ax.axvline(t, color="0.8", lw=0.5)
    axes[0, 0].legend(loc="upper left", fontsize=7, ncol=2)
    axes[0, 0].set_title("Simulated contacts: normal force and friction (N); path slid at the contacts since the start "
                         "(mm, black)")
    axes[-1, 0].set_xlabel("time (s); grey lines: contact-stage changes")
    return _png(fig)


def read_validation(validate_dir: Path | None) -> dict:
    """validation.json of a validate folder ({} when there is none)."""
    if not validate_dir or not (validate_dir / V.VALIDATION).is_file():
        return {}
    return json.loads((validate_dir / V.VALIDATION).read_text())


def verdict_table(data: dict) -> str | None:
    """The criteria of a validation.json as a table (None: no validation yet)."""
    if not data:
        return None
    rows = "".join(
        f"<tr class='{'ok' if c.get('passed') else 'bad'}'><td>{html.escape(name)}</td>"
        f"<td>{html.escape(str(c.get('value')))}</td><td>{html.escape(str(c.get('threshold')))}</td>"
        f"<td>{'pass' if c.get('passed') else 'FAIL'}</td></tr>"
        for name, c in sorted(data.get("criteria", {}).items()))
    return (f"<p>Verdict: <b>{html.escape(str(data.get('verdict')))}</b></p>"
            f"<table><tr><th>criterion</th><th>value</th><th>threshold</th><th></th></tr>{rows}</table>"
            + slide_table(data.get("criteria", {})))


def slide_table(criteria: dict) -> str:
    """The slip criterion's largest_slides (the contacts that slid most within one plan phase) as a table;
    empty when validation.json has none."""
    slides = ((criteria.get("support_slip") or {}).get("detail") or {}).get("largest_slides") or []
    rows = "".join(f"<tr><td>{html.escape(s['link'])}</td><td>{s['contact_stage']} {html.escape(s['phase'])}</td>"
                   f"<td>{s['time_s'][0]:.2f}–{s['time_s'][1]:.2f}</td><td>{1000 * s['slide_m']:.1f}</td></tr>"
                   for s in slides)
    return ("<p>Largest slips within one plan phase:</p><table><tr><th>contact</th><th>stage, phase</th>"
            f"<th>time (s)</th><th>slip (mm)</th></tr>{rows}</table>") if rows else ""


SERIES_CRITERIA = {"no_fall_base_position": "base_error_m", "no_fall_base_angle": "base_angle_deg",
                   "max_penetration": "penetration_m"}  # criteria judged on a sim.parquet column


def failure_time(name: str, criterion: dict, validation: dict, sim: pd.DataFrame | None) -> float | None:
    """When criterion ``name`` is first violated in the simulated run (s, the log's clock; None: unknown)."""
    column = SERIES_CRITERIA.get(name)
    if sim is not None and column in sim:
        over = np.flatnonzero(sim[column].to_numpy() > float(criterion["threshold"]))
        if len(over):
            return float(sim["time_s"].iloc[over[0]])
    if name.startswith("contact_fidelity"):
        failed = [e for e in validation.get("contact_stages") or [] if not e.get("passed")]
        if failed:
            return float(failed[0]["time_s"])
    detail = criterion.get("detail") or {}
    slides = [s for s in detail.get("largest_slides") or [] if s["slide_m"] > float(criterion["threshold"])]
    if slides:
        return float(min(s["time_s"][1] for s in slides))  # the end of the first slide beyond the threshold
    t = detail.get("time_s")
    return float(t[0] if isinstance(t, list) else t) if t is not None else None


def first_failure(validation: dict, sim: pd.DataFrame | None) -> tuple[float, str] | None:
    """(time, criterion) of the earliest failure of a failed verdict; None for a pass."""
    failed = validation.get("failed") or [n for n, c in validation.get("criteria", {}).items() if not c.get("passed")]
    if validation.get("verdict") != "fail" or not failed:
        return None
    times = [(t, name) for name in failed
             if (t := failure_time(name, validation["criteria"][name], validation, sim)) is not None]
    end = float(sim["time_s"].iloc[-1]) if sim is not None and len(sim) else float(validation.get("duration_s", 0.0))
    return min(times) if times else (end, failed[0])


def _img(png: bytes, alt: str, **data) -> str:
    attrs = "".join(f" data-{k.replace('_', '-')}='{html.escape(str(v))}'" for k, v in data.items())
    return (f"<img class='picture'{attrs} alt='{html.escape(alt)}' "
            f"src='data:image/png;base64,{base64.b64encode(png).decode()}'>")


def _cell(picture, view: str, source: str) -> str:
    if picture is None or view not in picture.png:
        return "<td class='missing'>—</td>"
    return (f"<td>{_img(picture.png[view], picture.caption, source=source, contact_stage=picture.contact_stage, view=view)}"
            f"<div class='caption'>{html.escape(picture.caption)}</div></td>")


PICTURE_STAGES = ("ingest", "contacts", "postures", "validate")  # the stage folders the pictures are drawn from
PICTURE_CACHE = ".report-pictures"  # in the demo output folder: the last pictures, keyed on what they show


def demonstration_pictures(stages, demo_dir: Path | None, postures: pd.DataFrame, views, params: dict) -> list:
    """The demonstrator at each demonstrated stage (side view), when ingest and contacts have run."""
    from mcplan import pictures
    from mcplan.synth.skeleton import PARENT_JOINT

    ingest_dir, contacts_dir = stages.get("ingest", [None])[0], stages.get("contacts", [None])[0]
    if (ingest_dir is None or contacts_dir is None or demo_dir is None
            or not (ingest_dir / I.XSENS_SEGMENTS).is_file() or not (Path(demo_dir) / "scene.yaml").is_file()):
        return []
    segments = pd.read_parquet(ingest_dir / I.XSENS_SEGMENTS)
    if "Pelvis_z" not in segments:
        return []
    human_obstacle = ((load_yaml(Path(demo_dir) / "scene.yaml").get("human") or {}).get("obstacle") or {}).get("size")
    if human_obstacle is None:
        return []
    contact_stages = pd.read_parquet(contacts_dir / C.CONTACT_STAGES)
    points = pd.read_parquet(contacts_dir / C.CONTACT_POINTS) if (contacts_dir / C.CONTACT_POINTS).is_file() else None
    scale = float(np.nanmedian(segments["Pelvis_z"])) / float(postures["base_z"].iloc[0])
    parents = {child: parent for child, (parent, _) in PARENT_JOINT.items()}
    return pictures.human_pictures(segments, contact_stages, points, [float(v) for v in human_obstacle],
                                   parents, views[:1], scale, params)


class Pictures:
    """Everything the report renders offscreen, for one demo output folder; ``skipped`` says why when nothing was.

    Rendering takes seconds, so the pictures are kept in OUT/.report-pictures/ under a key digesting what
    they are drawn from (the manifests' input and output digests of PICTURE_STAGES, the report's parameters and
    the code that draws them): a report of unchanged artifacts reuses them.
    """

    def __init__(self, stages: dict[str, list[Path]], demo_dir: Path | None, params: dict, cache_dir: Path | None = None):
        self.params, self.skipped = params, None
        self.plan, self.sim, self.human, self.failure, self.preview = [], [], [], None, None
        from mcplan import render
        self.views = render.views(params)
        if stages.get("postures") is None:
            self.skipped = "run the postures stage"
            return
        key = self._key(stages, params)
        cached = cache_dir / f"{key}.pickle" if cache_dir is not None else None
        if cached is not None and cached.is_file():
            self.plan, self.sim, self.human, self.failure, self.preview = pickle.loads(cached.read_bytes())
            return
        try:
            self._render(stages, demo_dir)
        except render.OffscreenUnavailable as exc:
            self.skipped = str(exc)  # this machine's, not the artifacts': not cached
            return
        if cached is not None:
            for old in cache_dir.glob("*.pickle"):
                old.unlink()
            write_bytes_atomic(cached, pickle.dumps((self.plan, self.sim, self.human, self.failure, self.preview)))

    @staticmethod
    def _key(stages, params: dict) -> str:
        from mcplan.code_version import code_digest
        from mcplan.config import PROJECT_ROOT, digest

        drawn_from = {name: {k: (read_manifest(stages[name][0]) or {}).get(k) for k in ("inputs", "outputs")}
                      for name in PICTURE_STAGES if stages.get(name)}
        code = code_digest(PROJECT_ROOT, ["mcplan.report", "mcplan.pictures"])
        return digest({"drawn_from": drawn_from, "params": params, "code": code})

    def _render(self, stages, demo_dir: Path | None) -> None:
        from mcplan import pictures, render
        from models import build_mujoco_scene

        params = self.params
        postures_dir, validate_dir = stages["postures"][0], stages.get("validate", [None])[0]
        obstacle = (read_manifest(postures_dir) or {})["params"]["robot_scene"]["obstacle"]["size"]
        scene = build_mujoco_scene(obstacle_size=tuple(float(v) for v in obstacle))
        width, height = (int(v) for v in params["image_size"])
        postures = pd.read_parquet(postures_dir / P.POSTURES)
        validation = read_validation(validate_dir)
        sim = pd.read_parquet(validate_dir / V.SIM) if validation else None
        with render.Renderer(render.robot_model(scene), width, height, "the report's pictures") as renderer:
            self.plan = pictures.plan_pictures(renderer, scene, postures, self.views, params)
            if sim is not None and {"base_x", *scene.robot.joint_names} <= set(sim.columns):
                self.sim = pictures.sim_pictures(renderer, scene, sim, validation, self.views, params)
                failure = first_failure(validation, sim)
                if failure:
                    t, name = failure
                    self.failure = (t, name, pictures.sim_picture(
                        renderer, scene, sim, t, validation, self.views, params, f"t = {t:.2f} s: {name}"))
        if self.sim and not (validate_dir / V.VIDEO).is_file():
            self.preview = pictures.preview(scene, sim, params)
        self.human = demonstration_pictures(stages, demo_dir, postures, self.views, params)

    # -- HTML ----------------------------------------------------------------------------------------------
    def failure_section(self, validation: dict) -> str | None:
        if self.failure is None:
            return None
        t, name, picture = self.failure
        rows = "".join(f"<li><b>{html.escape(n)}</b>: {html.escape(str(c.get('value')))} {html.escape(c.get('unit', ''))}"
                       f" (threshold {html.escape(str(c.get('threshold')))})</li>"
                       for n, c in sorted(validation.get("criteria", {}).items()) if not c.get("passed"))
        images = "".join(_img(png, picture.caption, source="failure", view=view) for view, png in picture.png.items())
        return (f"<p class='verdict-fail'>Verdict: <b>fail</b>. The first failure is <b>{html.escape(name)}</b> "
                f"at t = {t:.2f} s of the simulated run, shown here:</p><div class='row'>{images}</div>"
                f"<p>Failed criteria:</p><ul>{rows}</ul>")

    def filmstrip_section(self) -> str | None:
        if self.skipped:
            return f"<p class='missing'>pictures skipped: {html.escape(self.skipped)}</p>"
        by_stage = lambda pics: {p.contact_stage: p for p in pics}  # noqa: E731
        plan, sim, human = by_stage(self.plan), by_stage(self.sim), by_stage(self.human)
        human_view = self.views[0].name
        header = ("<tr>" + ("<th>demonstration</th>" if human else "")
                  + "".join(f"<th>plan, {v.name.replace('_', ' ')}</th>" for v in self.views)
                  + ("".join(f"<th>physics at mid-hold, {v.name.replace('_', ' ')}</th>" for v in self.views) if sim else "") + "</tr>")
        rows = []
        for stage in sorted(set(plan) | set(sim) | set(human)):
            cells = [_cell(human.get(stage), human_view, "demonstration")] if human else []
            cells += [_cell(plan.get(stage), v.name, "plan") for v in self.views]
            cells += [_cell(sim.get(stage), v.name, "physics") for v in self.views] if sim else []
            rows.append(f"<tr>{''.join(cells)}</tr>")
        return f"<table class='filmstrip'>{header}{''.join(rows)}</table>"

    def run_section(self, validate_dir: Path | None, report_path: Path) -> str | None:
        if validate_dir is not None and (validate_dir / V.VIDEO).is_file():
            src = os.path.relpath(validate_dir / V.VIDEO, report_path.parent)
            return (f"<video id='sim-video' controls preload='metadata' src='{html.escape(Path(src).as_posix())}'>"
                    "</video><p>The simulated run (sim.mp4): plan time, contact stage and phase in the corner.</p>")
        if self.preview is None:
            return None
        data, mime = self.preview
        return (f"<img class='preview' alt='preview of the simulated run' "
                f"src='data:{mime};base64,{base64.b64encode(data).decode()}'>"
                "<p>A preview of the whole simulated run; `--video` renders it in full as sim.mp4.</p>")


def read_contact_plan(postures_dir: Path | None) -> tuple[pd.DataFrame, list] | None:
    """contact_plan.parquet and its demonstrated sequence (metadata), None when absent."""
    path = postures_dir / P.CONTACT_PLAN if postures_dir else None
    if path is None or not path.is_file():
        return None
    return pd.read_parquet(path), parquet_metadata(path).get("demonstrated", [])


def fig_contact_sequences(contacts_dir: Path | None, postures_dir: Path | None):
    """The demonstrated contact stages and the robot's, side by side stage by stage; a robot stage that is not a
    demonstrated stage unchanged (contact_plan.parquet's origin) is marked as an edit."""
    if contacts_dir is None or not (contacts_dir / C.CONTACT_STAGES).is_file():
        return None
    from stages.postures.artifacts import change_text

    demo = pd.read_parquet(contacts_dir / C.CONTACT_STAGES)
    plan = read_contact_plan(postures_dir)
    rows = [("demonstration", demo)] + ([("robot plan", plan[0])] if plan is not None else [])
    n = max(len(d) for _, d in rows)
    fig, ax = plt.subplots(figsize=(min(2 + 1.3 * n, 14), 1.2 + 0.9 * len(rows)))
    for y, (label, table) in enumerate(reversed(rows)):
        previous = None
        for i, (_, r) in enumerate(table.iterrows()):
            edited = label == "robot plan" and r["origin"] != "demonstrated"
            ax.add_patch(plt.Rectangle((i + 0.05, y + 0.1), 0.9, 0.8, fill=True, lw=2 if edited else 0.8,
                                       facecolor="#fdd" if edited else "#dde8f6", edgecolor="red" if edited else "k"))
            contacts = list(r["contacts"])
            change = change_text(contacts if previous is None else previous, contacts, names={}, start="start")
            ax.text(i + 0.5, y + 0.62, f"C{int(r['contact_stage'])}", ha="center", fontsize=8, weight="bold")
            ax.text(i + 0.5, y + 0.32, change, ha="center", fontsize=6.5)
            if edited:
                ax.text(i + 0.5, y + 0.15, str(r["origin"]), ha="center", fontsize=6, color="red")
            previous = contacts
    ax.set_xlim(0, n)
    ax.set_ylim(0, len(rows))
    ax.set_yticks([y + 0.5 for y in range(len(rows))], [label for label, _ in reversed(rows)])
    ax.set_xticks([])
    ax.set_title("Contact sequences, stage by stage (red: a robot stage that departs from the demonstration)")
    return _png(fig)


def contact_plan_section(postures_dir: Path | None) -> str | None:
    """The robot's stages beside the demonstrated ones, with the reason for every departure."""
    plan = read_contact_plan(postures_dir)
    if plan is None:
        return None
    from stages.postures.artifacts import format_contact_plan

    return f"<pre>{html.escape(format_contact_plan(*plan))}</pre>"


def build_report(out_dir: Path, report_path: Path | None = None, params: dict | None = None) -> str:
    """The page for ``out_dir``; ``report_path`` is where it will be written (links to sim.mp4 are relative to it),
    ``params`` the report's config section (default: config/defaults.yaml's)."""
    out_dir = Path(out_dir)
    report_path = Path(report_path) if report_path else out_dir / "report.html"
    stages = find_stage_dirs(out_dir)
    if not stages:
        raise InputError("no stage artifacts found (run the pipeline first)", file=out_dir)
    first = read_manifest(next(iter(stages.values()))[0]) or {}
    demo_dir = Path(first["demo_dir"]) if first.get("demo_dir") else None
    pick = lambda name: stages.get(name, [None])[0]  # noqa: E731 - the first robot scene, when several
    pictures = Pictures(stages, demo_dir, params or load_config()["report"], out_dir / PICTURE_CACHE)
    validation = read_validation(pick("validate"))

    sections = []
    def add(title, png=None, body=None, missing=""):
        if png:
            sections.append(f"<h2>{title}</h2><img class='figure' alt='{html.escape(title)}' "
                            f"src='data:image/png;base64,{png}'>")
        elif body:
            sections.append(f"<h2>{title}</h2>{body}")
        else:
            sections.append(f"<h2>{title}</h2><p class='missing'>not available: {missing}</p>")

    failure = pictures.failure_section(validation)
    if failure:
        add("Where the plan fails", body=failure)
    add("Contact stages: the demonstration, the plan, physics", body=pictures.filmstrip_section(),
        missing="run the postures stage")
    add("The simulated run", body=pictures.run_section(pick("validate"), report_path),
        missing="run the validate stage")
    add("The robot's contact plan", body=contact_plan_section(pick("postures")),
        missing="postures/contact_plan.parquet")
    add("Contact sequences: demonstrated and planned", fig_contact_sequences(pick("contacts"), pick("postures")),
        missing="run the contacts stage")
    add("Contact timeline", fig_contact_timeline(pick("contacts"), demo_dir) if pick("contacts") else None,
        missing="run the contacts stage")
    add("Retargeted joints against their limits",
        fig_joints(pick("retarget") / R.COMAN_JOINTS, "Retargeted COMAN joints") if pick("retarget") else None,
        missing="run the retarget stage")
    add("Planned joints against their limits",
        fig_joints(pick("transitions") / T.TRAJECTORY, "Planned trajectory") if pick("transitions") else None,
        missing="run the transitions stage")
    add("Stability margin and clearance", fig_margins(pick("postures"), pick("transitions")),
        missing="run the postures stage")
    add("CoM against the support region", fig_com(pick("postures")), missing="run the postures stage")
    add("Validation", body=verdict_table(validation), missing="run the validate stage")
    add("Simulated contacts", fig_sim_contacts(pick("validate")), missing="run the validate stage")

    links = "".join(f"<li><a href='{html.escape(p.resolve().as_uri())}'>{html.escape(str(p.relative_to(out_dir)))}</a></li>"
                    for p in sorted(out_dir.rglob("*.mcap")))
    sections.append(f"<h2>Recordings (open in Foxglove)</h2><ul>{links or '<li>none yet</li>'}</ul>")
    title = f"mcplan report: {html.escape(first.get('demo', out_dir.name))}"
    return f"""<!doctype html>
<html><head><meta charset="utf-8"><title>{title}</title>
<style>body{{font-family:sans-serif;max-width:1700px;margin:auto}} img.figure{{max-width:100%}}
table{{border-collapse:collapse}} td,th{{border:1px solid #ccc;padding:2px 8px}} tr.bad{{background:#fdd}}
.missing{{color:#888}} .filmstrip img{{width:260px}} .caption{{font-size:11px;max-width:260px}}
.row img{{width:400px;margin-right:8px}} .verdict-fail{{color:#a00}} video{{max-width:640px}}</style>
<script>
// what a test (or a user's console) reads back: images loaded, errors, the video's duration
var pageErrors = [];
window.addEventListener('error', function (e) {{ pageErrors.push(String(e.message || (e.target && e.target.src))); }}, true);
</script></head>
<body><h1>{title}</h1>
{''.join(sections)}
<script>
function settle() {{
  var imgs = Array.from(document.images);
  document.body.dataset.figures = imgs.length;
  document.body.dataset.rendered = imgs.filter(function (i) {{ return i.complete && i.naturalWidth > 0; }}).length;
  document.body.dataset.errors = pageErrors.length;
  document.body.dataset.errorText = pageErrors.join(' | ');
}}
window.addEventListener('load', function () {{
  settle();
  var video = document.getElementById('sim-video');
  if (video) {{
    var done = function () {{ document.body.dataset.videoDuration = video.duration || 0; settle(); }};
    if (video.readyState >= 1) {{ done(); }} else {{ video.addEventListener('loadedmetadata', done); }}
    video.addEventListener('error', function () {{ pageErrors.push('video: ' + (video.error && video.error.code)); settle(); }});
  }}
}});
</script></body></html>
"""


def write_report(out_dir: Path, path: Path | None = None, params: dict | None = None) -> Path:
    """Write the page (unless the one at ``path`` is drawn from the same artifacts, parameters and code);
    ``params``: the report's config section (default: config/defaults.yaml's)."""
    from mcplan.report_digest import is_current, meta_tag, report_digest

    path = Path(path) if path else Path(out_dir) / "report.html"
    params = params or load_config()["report"]
    key = report_digest(out_dir, params)
    if not is_current(path, key):
        page = build_report(out_dir, path, params).replace("<head>", "<head>" + meta_tag(key), 1)
        write_bytes_atomic(path, page.encode())
    return path
