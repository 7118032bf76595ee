"""Writing benchmark figures in the project's one results shape, with a Markdown table beside.

`{"command": ..., "machine": ..., "date": "YYYY-MM-DD", "rows": [{...}]}`; rates are fractions,
lengths metres, times seconds.
"""

from __future__ import annotations

import datetime
import json
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path

from rgbgrasp_env.protocol.records import machine_description

__all__ = ["RESULTS_DIR", "invoked_command", "write_results"]

RESULTS_DIR = Path(__file__).resolve().parent / "results"


def invoked_command() -> str:
    """The command line that runs this process, as a user would type it: a console script by its
    name (`rgbgrasp-report ...`), a module of this repository as `python -m` from its root."""
    script = Path(sys.argv[0]).resolve()
    root = Path(__file__).resolve().parent.parent
    if script.name.startswith("rgbgrasp-") and script.suffix == "":  # a console script
        head = [script.name]
    elif script.is_relative_to(root) and script.suffix == ".py":
        module = ".".join(script.relative_to(root).with_suffix("").parts)
        head = ["python", "-m", module]
    else:
        head = ["python", sys.argv[0]]
    return " ".join(head + [shlex.quote(a) for a in sys.argv[1:]])


def write_results(
    name: str,
    rows: Sequence[dict],
    title: str,
    out_dir: Path = RESULTS_DIR,
    notes: str = "",
    machine: str | None = None,
    command: str | None = None,
    markdown_rows: Sequence[dict] | None = None,
) -> Path:
    """Write `<name>.json` and `<name>.md` under `out_dir`; returns the JSON path.

    `markdown_rows` are what the Markdown table shows instead of `rows`: the same figures laid
    out for people (one line where the JSON has several), which the JSON does not hold.

    `machine` names where the figures were measured when that is not this machine (rows gathered
    from logs that several machines wrote); by default, `machine_description()`. `command` is
    the command that reproduces the figures; by default, this process's (`invoked_command`).

    When the JSON already there holds the same machine and rows, its date is kept: rewriting a
    finished run's summary, or the same figures under a command spelt anew (a renamed module or
    subcommand), does not move the date the figures were measured on."""
    out_dir.mkdir(parents=True, exist_ok=True)
    result = {
        "command": command or invoked_command(),
        "machine": machine or machine_description(),
        "date": datetime.date.today().isoformat(),
        "rows": json.loads(json.dumps(list(rows))),  # as they read back: tuples become lists
    }
    path = out_dir / f"{name}.json"
    result["date"] = _date_of_same_figures(path, result) or result["date"]
    path.write_text(json.dumps(result, indent=2) + "\n")
    shown = result if markdown_rows is None else {**result, "rows": list(markdown_rows)}
    (out_dir / f"{name}.md").write_text(markdown_table(shown, title, notes))
    return path


def _date_of_same_figures(path: Path, result: dict) -> str | None:
    """The date in `path` if it holds `result`'s machine and rows, else None."""
    try:
        stored = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    same = all(stored.get(k) == result[k] for k in ("machine", "rows"))
    return stored.get("date") if same else None


def markdown_table(result: dict, title: str, notes: str = "") -> str:
    rows = result["rows"]
    columns = list(dict.fromkeys(k for row in rows for k in row))
    lines = [
        f"# {title}",
        "",
        f"Command: `{result['command']}`  ",
        f"Machine: {result['machine']}  ",
        f"Date: {result['date']}",
        "",
        "| " + " | ".join(columns) + " |",
        "|" + "---|" * len(columns),
    ]
    for row in rows:
        lines.append("| " + " | ".join(_cell(row.get(c, "")) for c in columns) + " |")
    if notes:
        lines += ["", notes]
    return "\n".join(lines) + "\n"


def _cell(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list) and value and all(isinstance(v, (int, float)) for v in value):
        return "[" + ", ".join(_cell(v) for v in value) + "]"  # an interval
    return str(value)
