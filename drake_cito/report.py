"""One static HTML page (no network needed) of the results found under a directory.

It leads with the results themselves: the execution table (each plan played with
the virtual force off, in both engines), the outcome and the paper's metrics,
the stages and times, the robustness test (robustness.json: the plans executed in
perturbed worlds, open loop and with MPC; only a file of the plan of the result beside it,
its figure across the page); then the reproduction tables, engine comparisons, figures and
links to the recordings."""

from __future__ import annotations

import base64
import html
import json
import os
from pathlib import Path

from drake_cito.errors import InputError
from drake_cito.result import write_text


def _md_table_to_html(md: str) -> str:
    out, rows = [], []

    def flush():
        if rows:
            head, body = rows[0], rows[2:]
            out.append("<table><tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in head)
                       + "</tr>" + "".join("<tr>" + "".join(
                           f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in body)
                       + "</table>")
            rows.clear()

    for line in md.splitlines():
        if line.startswith("|"):
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
            continue
        flush()
        if line.startswith("#"):
            level = min(len(line) - len(line.lstrip("#")) + 1, 4)
            out.append(f"<h{level}>{html.escape(line.lstrip('#').strip())}</h{level}>")
        elif line.strip():
            out.append(f"<p>{html.escape(line)}</p>")
    flush()
    return "\n".join(out)


#: The page's style: figures two to a row in a grid, a full-width figure across the page.
STYLE = ("body{font-family:sans-serif;margin:2em;max-width:80em}"
         "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;"
         "padding:3px 8px;font-size:90%}"
         ".figures{display:grid;grid-template-columns:repeat(2,minmax(0,1fr));gap:1em}"
         "figure{margin:0.5em 0}figure img{max-width:100%}"
         "figure.full-width{margin:1em 0}figure.full-width img{width:100%}")


def _img(path: Path, *, full_width: bool = False) -> str:
    data = base64.b64encode(path.read_bytes()).decode()
    cls = ' class="full-width"' if full_width else ""
    return (f'<figure{cls}><img src="data:image/png;base64,{data}" '
            f'alt="{html.escape(path.stem)}">'
            f"<figcaption>{html.escape(path.parent.name + '/' + path.name)}</figcaption>"
            "</figure>")


def _fmt(v, spec=".4f"):
    if v is None:
        return "none"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        return format(v, spec)
    return html.escape(str(v))


def _row(cells) -> str:
    return "<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>"


def _case(d: Path, source: Path) -> str:
    """A result directory's name in the report: its path below source (source's name)."""
    return html.escape(str(d.relative_to(source)) if d != source else d.name)


def _results_section(results: list[tuple[Path, dict]], source: Path) -> list[str]:
    parts = ["<h2>Execution: each plan played with the virtual force off</h2>",
             "<table><tr><th>case</th><th>method</th><th>solved on</th>"
             "<th>task success</th><th>execution error Drake / MuJoCo [m]</th>"
             "<th>orientation error Drake / MuJoCo [rad]</th>"
             "<th>first contact Drake / MuJoCo [s]</th>"
             "<th>contact impulse Drake / MuJoCo [N s]</th>"
             "<th>virtual impulse of the optimized rollout [N s]</th></tr>"]
    for d, r in results:
        ex = r.get("execution", {})
        dr, mj = ex.get("drake", {}), ex.get("mujoco", {})

        def pair(key, spec=".4f", a=dr, b=mj):
            return f"{_fmt(a.get(key), spec)} / {_fmt(b.get(key), spec)}"

        parts.append(_row([
            _case(d, source),
            _fmt(r.get("method", "paper")), _fmt(r["engine"]), _fmt(r.get("task_success")),
            pair("execution_error_m"), pair("execution_orientation_error_rad"),
            pair("first_contact_time_s", ".2f"), pair("contact_impulse_Ns", ".3f"),
            _fmt(dr.get("virtual_impulse_Ns", mj.get("virtual_impulse_Ns")), ".3f")]))
    parts.append("</table>")
    parts += ["<h2>Outcome and the paper's metrics (the reported plan's rollout: the "
              "optimized one for the paper method, the execution for a physical plan)</h2>",
              "<table><tr><th>case</th><th>status</th><th>success</th>"
              "<th>plan from</th><th>plan status</th><th>discovery status</th>"
              "<th>position error [m]</th><th>orientation error [rad]</th>"
              "<th>physical inaccuracy [N s]</th><th>discovery [s]</th><th>total [s]</th>"
              "<th>stages (status, s)</th></tr>"]
    for d, r in results:
        stages = ", ".join(f"{html.escape(st['name'])} ({html.escape(st['status'])}, "
                           f"{st['time_s']:.1f})" for st in r.get("stages", []))
        # Results before the "discovery" block held discovery's fields at the top level.
        disc = r.get("discovery", r)
        parts.append(_row([
            _case(d, source),
            _fmt(r.get("status")), _fmt(r["success"]), _fmt(r.get("produced_by")),
            _fmt(r["solver_status"]), _fmt(disc["solver_status"]),
            _fmt(r["position_error_m"]), _fmt(r["orientation_error_rad"]),
            _fmt(r["physical_inaccuracy_Ns"]), _fmt(disc["solve_time_s"], ".1f"),
            _fmt(r.get("total_time_s", disc["solve_time_s"]), ".1f"), stages]))
    parts.append("</table>")
    return parts


def _robustness_files(source: Path, results: dict) -> tuple[list, list]:
    """The robustness.json files below source that belong to what the report shows, as
    (path, content), and those left off: a file beside a result.json is that result's
    only if it records the result's plan_id (``result.plan_id``: the plan it tested);
    a file with no result beside it stands for itself."""
    shown, left_off = [], []
    for f in sorted(source.rglob("robustness.json")):
        try:
            r = json.loads(f.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise InputError(f"{f} is not valid JSON") from None
        beside = results.get(f.parent)
        if beside is None or (r.get("plan_id") is not None
                              and r.get("plan_id") == beside.get("plan_id")):
            shown.append((f, r))
        else:
            left_off.append(f)
    return shown, left_off


def _robustness_section(files: list, left_off: list, source: Path) -> list[str]:
    """Per robustness.json shown, (path, content): each world engine and controller's
    success rate, median and worst error, contact share, MPC planning time and the goal's
    regime, then that engine's ceilings of a throw (``robustness.ceiling_rows``); the
    regime's line (why a throw) and the ceilings' line; the files left off (of another
    plan); then each file's figure across the page."""
    from drake_cito.robustness import ceiling_line, ceiling_rows, regime_line

    parts = ["<h2>Robustness: each plan executed in perturbed worlds</h2>",
             "<table><tr><th>case</th><th>world</th><th>controller</th><th>samples (seed)</th>"
             "<th>success</th><th>median error [m]</th><th>worst error [m]</th>"
             "<th>contact share</th><th>planning time, median [s] (real-time factor)</th>"
             "<th>regime</th></tr>"]
    for f, r in files:
        for engine, per in r["summary"].items():
            for controller, s in per.items():
                plan = (f"{s['planning_time_median_s']:.4f} ({s['real_time_factor']:.2f})"
                        if "planning_time_median_s" in s else "-")
                parts.append(_row([
                    _case(f.parent, source), _fmt(engine), _fmt(controller),
                    f"{r['samples']} ({r['seed']})", f"{100 * s['success_rate']:.0f} %",
                    _fmt(s["median_error_m"]), _fmt(s["worst_error_m"]),
                    _fmt(s["contact_share"], ".2f"), plan,
                    _fmt(r.get("regime", {}).get("regime"))]))
            for label, s in ceiling_rows(r, engine):
                parts.append(_row([
                    _case(f.parent, source), _fmt(engine), _fmt(label),
                    f"{r['samples']} ({r['seed']})", f"{100 * s['success_rate']:.0f} %",
                    _fmt(s["median_error_m"]), _fmt(s["worst_error_m"]), "-", "-",
                    _fmt(r.get("regime", {}).get("regime"))]))
    parts.append("</table>")
    parts += [f"<p>{_case(f.parent, source)}: {html.escape(line)}</p>"
              for f, r in files for line in (regime_line(r), ceiling_line(r)) if line]
    if left_off:
        parts.append("<p>Left off, not recorded as of the plan of the result beside them: "
                     + ", ".join(html.escape(str(f.relative_to(source))) for f in left_off)
                     + "</p>")
    parts += [_img(f.parent / "robustness.png", full_width=True) for f, _ in files
              if (f.parent / "robustness.png").is_file()]
    return parts


def _comparison_section(source: Path) -> list[str]:
    comparisons = sorted(source.rglob("comparison.json"))
    if not comparisons:
        return []
    parts = ["<h2>Engine comparison (each plan as solved)</h2><table><tr><th>case</th>"
             "<th>replay gap [m] (at t [s])</th>"
             "<th>engine gap [m]</th><th>largest end-effector gap [m]</th>"
             "<th>first contact Drake / MuJoCo [s]</th></tr>"]
    for f in comparisons:
        c = json.loads(f.read_text())
        e = c["engines"]
        parts.append(
            f"<tr><td>{html.escape(f.parent.name)}</td><td>{c['replay_gap_m']:.2e} "
            f"({_fmt(c.get('replay_gap_time_s'), '.2f')})</td>"
            f"<td>{c['engine_gap_m']:.4f}</td><td>{c['max_end_effector_gap_m']:.4f}</td>"
            f"<td>{e['drake']['first_contact_time_s']} / "
            f"{e['mujoco']['first_contact_time_s']}</td></tr>")
    parts.append("</table>")
    return parts


def _figures_and_recordings(source: Path, output: Path) -> list[str]:
    """The figures (PNG) below source in a grid, but robustness.png (drawn across the
    page in the robustness section); links to the recordings (HTML but the report)."""
    parts = []
    images = [p for p in sorted(source.rglob("*.png")) if p.name != "robustness.png"]
    if images:
        parts.append('<h2>Figures</h2><div class="figures">' + "".join(_img(p) for p in images)
                     + "</div>")
    recordings = [r for r in sorted(source.rglob("*.html")) if r.resolve() != output.resolve()]
    if recordings:
        parts.append("<h2>Recordings</h2><ul>")
        for r in recordings:
            href = html.escape(os.path.relpath(r.resolve(), output.resolve().parent))
            parts.append(f'<li><a href="{href}">{html.escape(str(r.relative_to(source)))}</a></li>')
        parts.append("</ul>")
    return parts


def build_report(source: Path, output: Path) -> Path:
    """Writes the report of everything under `source` (one result or many) to `output`:
    the results, the robustness files that belong to them (``_robustness_files``), the
    tables, comparisons, figures and recordings."""
    source, output = Path(source), Path(output)
    if not source.is_dir():
        raise InputError(f"{source} is not a directory")
    results = {}
    for f in sorted(source.rglob("result.json")):
        try:
            results[f.parent] = json.loads(f.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise InputError(f"{f} is not valid JSON") from None
    tables = sorted(source.rglob("table.md"))
    robust, left_off = _robustness_files(source, results)
    if not results and not tables and not robust:
        raise InputError(f"{source} holds no result (no result.json, table.md or "
                         f"robustness.json below it)")
    parts = ["<h1>drake_cito report</h1>"]
    if results:
        parts += _results_section(list(results.items()), source)
    if robust or left_off:
        parts += _robustness_section(robust, left_off, source)
    for table in tables:
        parts.append(_md_table_to_html(table.read_text()))
    parts += _comparison_section(source)
    parts += _figures_and_recordings(source, output)
    page = ("<!DOCTYPE html><html><head><meta charset='utf-8'><title>drake_cito report</title>"
            f"<style>{STYLE}</style></head><body>" + "\n".join(parts) + "</body></html>")
    output.parent.mkdir(parents=True, exist_ok=True)
    write_text(output, page)
    return output
