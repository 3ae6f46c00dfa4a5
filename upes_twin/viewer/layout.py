"""The twin's layout in Rerun's viewer: which views, where, and the 3D camera.

One row per driven joint with the paper's panels (a) force, (b) error, (c) voltage of Figs. 8-15;
on the right the 3D view of the device on its wearer above tabs with the info documents, the
plant of every driven joint and each joint's controller signals.
"""

from __future__ import annotations

import rerun.blueprint as rrb

from upes_twin.viewer.columns import TIMELINE
from upes_twin.viewer.plots import EVERY_JOINT_PLOTS, plot_path

#: Application id of every recording and of its blueprint (the viewer matches them by it).
APP_ID = "upes_twin"
#: Root entity of the 3D scene (:mod:`upes_twin.viewer.scene3d`).
WORLD = "/world"


def blueprint(driven: list[str]) -> rrb.Blueprint:
    """One row per driven joint with the paper's panels (a) force, (b) error, (c) voltage; on the
    right the 3D view above tabs with the info documents, the PMAs' pressure and contraction and
    the joint angles of every driven joint in one plot each, and each joint's controller signals.
    """
    rows = [
        rrb.Horizontal(
            rrb.TimeSeriesView(origin=plot_path(joint, "force"), name=f"{joint} (a) force [N]"),
            rrb.TimeSeriesView(
                origin=plot_path(joint, "error"), name=f"{joint} (b) control error [N]"
            ),
            rrb.TimeSeriesView(
                origin=plot_path(joint, "voltage"), name=f"{joint} (c) regulator voltage [V]"
            ),
            name=joint,
        )
        for joint in driven
    ]

    plant = rrb.Vertical(
        *(
            rrb.TimeSeriesView(origin=f"/plots/{plot}", name=title)
            for plot, title in EVERY_JOINT_PLOTS.items()
        ),
        name="PMAs and joints",
    )
    controllers = [
        rrb.TimeSeriesView(
            origin=plot_path(joint, "controller"), name=f"{joint} controller signals"
        )
        for joint in driven
    ]
    info = [
        rrb.TextDocumentView(origin=f"/info/{k}", name=k) for k in ("scenario", "metrics", "params")
    ]
    plots = rrb.Vertical(*rows, name="Figs. 8-15: (a) force, (b) error, (c) voltage")
    right = rrb.Vertical(
        rrb.Spatial3DView(origin=WORLD, name="UPES"),
        rrb.Tabs(*info, plant, *controllers),
        row_shares=[3, 2],
    )
    return rrb.Blueprint(
        rrb.Horizontal(plots, right, column_shares=[3, 2]),
        rrb.TimePanel(timeline=TIMELINE),
        collapse_panels=False,
    )
