"""One static HTML page (no network needed) with the tables, figures, engine
comparisons and links to the recordings found under a directory."""

from __future__ import annotations

import base64
import html
import json
import os
from pathlib import Path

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


def _img(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode()
    return (f'<figure><img src="data:image/png;base64,{data}" alt="{html.escape(path.stem)}">'
            f"<figcaption>{html.escape(path.parent.name + '/' + path.name)}</figcaption>"
            "</figure>")


def build_report(source: Path, output: Path) -> Path:
    """Writes the report of everything under `source` (reproduce output) to `output`."""
    source, output = Path(source), Path(output)
    if not source.is_dir():
        raise ValueError(f"{source} is not a directory")
    parts = ["<h1>drake_cito report</h1>"]
    for table in sorted(source.rglob("table.md")):
        parts.append(_md_table_to_html(table.read_text()))
    comparisons = sorted(source.rglob("comparison.json"))
    if comparisons:
        parts.append("<h2>Engine comparison</h2><table><tr><th>case</th><th>replay gap [m]</th>"
                     "<th>engine gap [m]</th><th>largest end-effector gap [m]</th>"
                     "<th>first contact Drake / MuJoCo [s]</th></tr>")
        for f in comparisons:
            c = json.loads(f.read_text())
            e = c["engines"]
            parts.append(
                f"<tr><td>{html.escape(f.parent.name)}</td><td>{c['replay_gap_m']:.2e}</td>"
                f"<td>{c['engine_gap_m']:.4f}</td><td>{c['max_end_effector_gap_m']:.4f}</td>"
                f"<td>{e['drake']['first_contact_time_s']} / "
                f"{e['mujoco']['first_contact_time_s']}</td></tr>")
        parts.append("</table>")
    images = sorted(source.rglob("*.png"))
    if images:
        parts.append("<h2>Figures</h2>" + "".join(_img(p) for p in images))
    recordings = [r for r in sorted(source.rglob("*.html")) if r.resolve() != output.resolve()]
    if recordings:
        parts.append("<h2>Recordings</h2><ul>")
        for r in recordings:
            href = html.escape(os.path.relpath(r.resolve(), output.resolve().parent))
            parts.append(f'<li><a href="{href}">{html.escape(str(r.relative_to(source)))}</a></li>')
        parts.append("</ul>")
    page = ("<!DOCTYPE html><html><head><meta charset='utf-8'><title>drake_cito report</title>"
            "<style>body{font-family:sans-serif;margin:2em;max-width:80em}"
            "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;"
            "padding:3px 8px;font-size:90%}figure{display:inline-block;margin:0.5em}"
            "img{max-width:36em}</style></head><body>" + "\n".join(parts) + "</body></html>")
    output.parent.mkdir(parents=True, exist_ok=True)
    write_text(output, page)
    return output
