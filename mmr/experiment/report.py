"""Prints an evaluation as the paper prints its tables (rich), with the paper's figures beside it."""

from __future__ import annotations

from rich.console import Console
from rich.table import Table

from mmr.experiment.evaluate import Evaluation
from mmr.experiment.paper_tables import PAPER


def _count(n: object, c: object) -> str:
    return f"{n} ({c * 100:.1f}%)" if isinstance(c, float) else f"{n}"


def _num(v: object, fmt: str = "{:.2f}") -> str:
    return fmt.format(v) if isinstance(v, (int, float)) else "-"


_LINES = [  # the paper's rows: what each shows of a table cell
    ("id (C_id)", lambda v: _count(v["id_count"], v["id_conf_mean"])),
    ("type (C_type)", lambda v: _count(v["type_count"], v["type_conf_mean"])),
    ("mean err (m)", lambda v: _num(v["err_mean"])),
    ("std err (m)", lambda v: _num(v["err_std"])),
    ("fps", lambda v: _num(v["fps"])),
]


def table(ev: Evaluation, row: str, title: str, paper: dict | None = None) -> Table:
    cols = ev.tables[row]
    t = Table(title=title, title_justify="left")
    t.add_column(row)
    for c in cols:
        t.add_column(c, justify="right")
    for name, fn in _LINES:
        t.add_row(name, *[fn(cols[c]) for c in cols])
        if paper is not None:
            t.add_row("[dim]  paper[/dim]",
                      *[f"[dim]{fn(paper[c])}[/dim]" if c in paper else "" for c in cols])
    return t


def print_report(ev: Evaluation, scenario: str, duration: float, console: Console | None = None,
                 missing: list[str] | None = None, deaths: list[str] | None = None) -> None:
    console = console or Console()
    paper = PAPER.get(scenario, {})
    for row in ev.tables:
        title = f"{row} — scenario {scenario}, {duration:.0f} s (dim: the paper's table)"
        console.print(table(ev, row, title, paper.get(row)))
    mot = ev.mot
    console.print(f"fused: MOTA {mot['MOTA']:.3f}  MOTP {mot['MOTP']:.3f} m  IDF1 {mot['IDF1']:.3f}  "
                  f"ID switches {mot['num_switches']}  |  id kept {ev.id_kept}  |  inputs to the MPI "
                  f"{ev.inputs}")
    x = ev.extra
    alive = _num(x.get("at_most_one_person"), "{:.1%}")
    console.print(f"at most one person object alive {alive} of the time; "
                  + "; ".join(f"{row}: {len(u)} fused object(s) over the run"
                              for row, u in x.get("object_uids", {}).items()))
    gaps = list(x.get("missing_columns", [])) + list(missing or [])
    if gaps:
        console.print(f"[yellow]missing sources: {', '.join(gaps)}[/yellow]")
    if x.get("left_out"):
        console.print(f"left out (--sensors): {', '.join(x['left_out'])}")
    for d in deaths or []:
        console.print(f"[yellow]during the run: {d}[/yellow]")


def markdown_report(ev: Evaluation, scenario: str, duration: float) -> str:
    """The tables as Markdown, each cell "this run / paper", with the metrics below them (for notes)."""
    paper = PAPER.get(scenario, {})
    out: list[str] = []
    for row, cols in ev.tables.items():
        theirs = paper.get(row, {})
        out += [f"**{scenario}, {row}** ({duration:.0f} s; this run / paper)", "",
                "| | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
        for name, fn in _LINES:
            cells = [fn(cols[c]) + (f" / {fn(theirs[c])}" if c in theirs else "") for c in cols]
            out.append(f"| {name} | " + " | ".join(cells) + " |")
        out.append("")
    mot, x = ev.mot, ev.extra
    out.append(f"MOTA {mot['MOTA']:.3f}, MOTP {mot['MOTP']:.3f} m, IDF1 {mot['IDF1']:.3f}, ID switches "
               f"{mot['num_switches']}; id kept {ev.id_kept}; at most one person object "
               f"{_num(x.get('at_most_one_person'), '{:.1%}')} of the time; inputs {ev.inputs}")
    return "\n".join(out) + "\n"


def error_structure_tables(structure: dict) -> tuple[Table, Table]:
    """The error structure (error_structure.py) as two tables: each source's error, and each pair's
    best fixed weighting at the first source's output times."""
    sources = structure["sources"]
    windows = next(iter(sources.values()))["err_mean_after_averaging"] if sources else {}
    t = Table(title=f"{structure['row']}: how each source's position error is made (m)", title_justify="left")
    for name in ("source", "outputs", "mean err", "bias x, y", "std x, y",
                 *(f"after {w} s average" for w in windows)):
        t.add_column(name, justify="left" if name == "source" else "right")
    for c, s in sources.items():
        t.add_row(c, str(s["outputs"]), _num(s["err_mean"], "{:.4f}"),
                  "{:+.3f}, {:+.3f}".format(*s["bias"]), "{:.3f}, {:.3f}".format(*s["std"]),
                  *(_num(v, "{:.4f}") for v in s["err_mean_after_averaging"].values()))
    p = Table(title="pairs: the best fixed weighting at the first source's output times (with the ground "
                    "truth; no real fusion knows it)", title_justify="left")
    for name in ("at the times of", "with", "weight of the first", "mean err", "error correlation x, y"):
        p.add_column(name, justify="left" if name in ("at the times of", "with") else "right")
    for pair, b in structure["pairs"].items():
        a, _, c = pair.partition("+")
        p.add_row(a, c, f"{b['weight']:.2f}", _num(b["err_mean"], "{:.4f}"),
                  f"{b['corr_x']:+.2f}, {b['corr_y']:+.2f}")
    return t, p
