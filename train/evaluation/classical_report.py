"""Text tables of baseline results (one row per recording and method, then the mean rows)."""

from __future__ import annotations

from typing import Any

_ATTITUDE_COLUMNS = [
    ("aoe_deg", "AOE°"), ("roll_deg", "roll°"), ("pitch_deg", "pitch°"), ("yaw_deg", "yaw°"),
    ("total_deg", "total°"), ("heading_deg", "head°"), ("inclination_deg", "incl°"),
]
_POSITION_COLUMNS = [("ape_rmse_m", "APE m"), ("rmse", "RMSE m"), ("mae", "MAE m"), ("r2", "R²")]


def _table(title: str, rows: list[tuple[str, str, dict]], columns: list[tuple[str, str]]) -> list[str]:
    name_width = max([len(r[0]) for r in rows] + [9])
    method_width = max([len(r[1]) for r in rows] + [16])  # long pipeline names keep the columns in line
    head = f"{'recording':<{name_width}}  {'method':<{method_width}}" + "".join(f"{label:>10}" for _, label in columns)
    lines = [title, head, "-" * len(head)]
    for name, method, values in rows:
        if "note" in values:
            cells = f"  n/a: {values['note']}"
        else:
            cells = "".join(f"{values[key]:>10.3g}" if abs(values[key]) >= 1e4 else f"{values[key]:>10.3f}" for key, _ in columns)
        lines.append(f"{name:<{name_width}}  {method:<{method_width}}{cells}")
    return lines


def format_report(results: list[dict[str, Any]], means: dict[str, dict]) -> str:
    """Attitude table then position table, each ending with the MEAN rows."""
    out: list[str] = []
    for group, title, columns in (
        ("attitude", "Attitude error over the evaluation mask (deg)", _ATTITUDE_COLUMNS),
        ("position", "Position error of strapdown INS over the evaluation mask (m)", _POSITION_COLUMNS),
    ):
        rows = [(r["recording"], m, v) for r in results for m, v in r[group].items()]
        rows += [(f"MEAN of {len(results)}", m, v) for m, v in means[group].items()]
        out += _table(title, rows, columns) + [""]
    return "\n".join(out)
