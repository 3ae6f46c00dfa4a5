"""The documents that make a recording explain itself: ``/info/scenario``, ``/info/params`` and
``/info/metrics``, static markdown."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import rerun as rr

from upes_twin.sim.simulation import RunResult
from upes_twin.viewer.columns import EntityColumn, archetype_columns


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    if value is None:
        return "-"
    return str(value).replace("|", "\\|")


def _flatten(data: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    out = []
    for key, value in data.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping) and value:
            out.extend(_flatten(value, name + "."))
        else:
            out.append((name, value))
    return out


def _table(header: list[str], rows: list[list[Any]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_fmt(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


def _trajectory(segments: list[Mapping[str, Any]]) -> str:
    return "; ".join(
        " ".join(
            f"{k}={_fmt(v)}" if k != "kind" else str(v) for k, v in seg.items() if v is not None
        )
        for seg in segments
    )


def scenario_markdown(result: RunResult) -> str:
    """The scenario, the driven joints with controller and trajectory, and the gains."""
    scn = result.scenario.model_dump()
    top = [
        [k, v]
        for k, v in scn.items()
        if k not in ("description", "joint", "disturbance", "overrides", "sweep", "paper")
    ]
    text = [f"# {scn['name']}", "", scn.get("description") or "", ""]
    text.append(_table(["field", "value"], top))
    text += [
        "",
        "## Driven joints",
        "",
        _table(
            ["joint", "controller", "trajectory [N]"],
            [
                [
                    j["name"],
                    result.controllers.get(j["name"], j["controller"]),
                    _trajectory(j["trajectory"]),
                ]
                for j in scn["joint"]
            ],
        ),
    ]
    gains = sorted({g for gj in result.gains.values() for g in gj})
    if gains:
        text += [
            "",
            "## Gains",
            "",
            _table(
                ["gain", *result.driven],
                [[g, *(result.gains.get(j, {}).get(g) for j in result.driven)] for g in gains],
            ),
        ]
    if scn["disturbance"]:
        text += [
            "",
            "## Disturbances",
            "",
            _table(list(scn["disturbance"][0]), [list(d.values()) for d in scn["disturbance"]]),
        ]
    if scn["overrides"]:
        text += [
            "",
            "## Overrides",
            "",
            _table(["parameter", "value"], [list(kv) for kv in scn["overrides"].items()]),
        ]
    return "\n".join(text) + "\n"


def params_markdown(result: RunResult) -> str:
    """Every plant parameter of the run as a dotted-name table."""
    return (
        "# Plant parameters\n\n"
        + _table(["parameter", "value"], [list(kv) for kv in _flatten(result.params.model_dump())])
        + "\n"
    )


def metrics_markdown(result: RunResult) -> str:
    """Metrics per driven joint (and the paper's values when the scenario lists them), and the
    safety supervisor's trips."""
    if not result.metrics:
        return "# Metrics\n\n(computed at the end of the run)\n"
    names = sorted({k for m in result.metrics.values() for k in m})
    text = [
        "# Metrics",
        "",
        _table(
            ["metric", *result.metrics],
            [[k, *(m.get(k) for m in result.metrics.values())] for k in names],
        ),
    ]
    paper = result.scenario.paper
    if paper:
        text += ["", "## Published values", "", _table(["key", "value"], _flatten(paper))]
    trips = result.safety.get("trips", [])
    safe = result.safety.get("time_to_safe_s", {})
    text += ["", "## Safety trips", ""]
    text += (
        [
            _table(
                ["time [s]", "joint", "reason", "to safe state [s]"],
                [[t["time_s"], t["joint"], t["reason"], safe.get(t["joint"])] for t in trips],
            )
        ]
        if trips
        else ["none"]
    )
    return "\n".join(text) + "\n"


#: The info documents, ``/info/<name>``, and what writes each.
INFO_DOCS = {"scenario": scenario_markdown, "params": params_markdown, "metrics": metrics_markdown}


def info_columns(result: RunResult, names: Sequence[str] = tuple(INFO_DOCS)) -> list[EntityColumn]:
    """The info documents ``names`` (all by default) as static markdown at ``/info/<name>``."""
    return [
        col
        for name in names
        for col in archetype_columns(
            f"/info/{name}", rr.TextDocument(INFO_DOCS[name](result), media_type="text/markdown")
        )
    ]
