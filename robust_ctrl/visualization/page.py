"""The standalone replay page: its legend strip, and its notebook embedding.

The legend is HTML added to the standalone page (Meshcat has none), a strip
under the view rather than over it (an overlay hid what it covered): it
survives :meth:`~robust_ctrl.visualization.scene.RobotScene.static_html` and
the notebook embed, and its text is in the page, not in a texture. The page
is one plain colour behind the scene (meshcat's gradient drew black here).
"""

from __future__ import annotations

import html
from collections.abc import Sequence
from typing import Any

from robust_ctrl.errors import ConfigurationError
from robust_ctrl.outputs import require

#: CSS colour of the page behind the scene (one colour, so that what is drawn
#: is told from it by comparison).
BACKGROUND = "#f5f5f5"
#: id of the legend's element in the standalone page.
LEGEND_ID = "robust-ctrl-legend"

#: Swatch of a legend entry, by kind: a block (arm), a translucent block
#: with an outline (ghost), a line (path).
_SWATCH = {
    "arm": "width:14px;height:14px;background:{color}",
    "ghost": "width:14px;height:14px;background:{color};opacity:0.5;"
    "outline:1px solid {color}",
    "path": "width:18px;height:4px;background:{color}",
    "dashed": "width:18px;height:4px;background:repeating-linear-gradient("
    "90deg,{color} 0 4px,transparent 4px 7px)",
    "note": "display:none",
}


def page_additions(title: str, entries: Sequence[tuple[str, str, str]]) -> str:
    """The page's background, the legend strip and the view sized above it.

    Args:
        title: The legend's first line ("" for none).
        entries: The legend's entries, in order: (kind, CSS colour, text),
            kind "arm", "ghost", "path", "dashed" (a dashed path) or "note"
            (text only).

    Returns:
        HTML to insert before the end of meshcat's ``<body>``.
    """
    rows = "".join(
        '<span style="display:inline-flex;align-items:center;gap:5px;'
        'margin-right:14px">'
        '<span style="display:inline-block;flex:none;'
        f'{_SWATCH[kind].format(color=color)}"></span>'
        f"<span>{html.escape(text)}</span></span>"
        for kind, color, text in entries
    )
    heading = f'<b style="margin-right:14px">{html.escape(title)}</b>' if title else ""
    return f"""<style>
body {{background: {BACKGROUND}; display: flex; flex-direction: column;
    height: 100vh; margin: 0; overflow: hidden}}
#meshcat-pane {{flex: 1 1 auto; min-height: 0; height: auto !important}}
#{LEGEND_ID} {{flex: none; padding: 4px 8px; border-top: 1px solid #bbb;
    background: #fff; color: #000; font: 13px/1.5 sans-serif}}
</style>
<div id="{LEGEND_ID}">{heading}{rows}</div>
<script>
(() => {{
    // meshcat sizes its view to the window's height: here, to its pane's
    const size = viewer.set_3d_pane_size.bind(viewer);
    viewer.set_3d_pane_size = (w, h) =>
        size(w, h === undefined ? viewer.dom_element.offsetHeight : h);
    viewer.set_3d_pane_size();
}})();
</script>
"""


def embed_page(page: str, height: int = 400) -> Any:
    """A standalone replay page as notebook output that outlives its server.

    The page is inlined in an ``<iframe srcdoc=...>``, so it plays after
    the server has ended and after a reload of the saved notebook, and the
    notebook holds no link to the server.

    Args:
        page: The page
            (:meth:`~robust_ctrl.visualization.scene.RobotScene.static_html`,
            :func:`~robust_ctrl.visualization.replay.replay_page`).
        height: Height of the frame, in px; > 0 (it is as wide as the cell).

    Returns:
        An ``IPython.display.HTML`` object.

    Raises:
        ConfigurationError: If height is not a positive int, or IPython is
            not installed.
    """
    if isinstance(height, bool) or not isinstance(height, int) or height <= 0:
        raise ConfigurationError(f"height must be an int > 0 (px), got {height!r}")
    require("IPython", "notebooks", "RobotScene.embed")
    from IPython.display import HTML

    escaped = html.escape(page, quote=True)
    # IPython warns on a bare <iframe> (it suggests its IFrame, which
    # needs a URL): a wrapping <div> keeps the page inline
    return HTML(
        f'<div><iframe srcdoc="{escaped}" style="width: 100%; height: {height}px; '
        'border: none"></iframe></div>'
    )
