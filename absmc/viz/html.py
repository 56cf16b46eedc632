"""The self-contained HTML page of a recorded scene.

The page inlines Meshcat's viewer (``main.min.js`` from the installed meshcat
package) and the recorded commands as base64 msgpack, decoded synchronously in
order; it needs no server and fetches nothing.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

import meshcat

#: Meshcat's bundled viewer script.
VIEWER_JS = Path(meshcat.__file__).resolve().parent / "viewer" / "dist" / "main.min.js"

_PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#absmc-legend {{ position: absolute; left: 8px; top: 8px; padding: 6px 10px;
  font: 13px sans-serif; background: rgba(255, 255, 255, 0.8); border-radius: 4px; }}
#absmc-legend b {{ display: block; margin-bottom: 3px; }}
.absmc-swatch {{ display: inline-block; width: 14px; height: 4px; margin-right: 6px;
  vertical-align: middle; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
{legend}
<script>
{viewer_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var absmcCommands = {commands};
for (var i = 0; i < absmcCommands.length; i++) {{
  var bin = atob(absmcCommands[i]);
  var bytes = new Uint8Array(bin.length);
  for (var j = 0; j < bin.length; j++) {{ bytes[j] = bin.charCodeAt(j); }}
  viewer.handle_command_bytearray(bytes);
}}
</script>
</body>
</html>
"""


def legend_html(title: str, entries: list[tuple[str, str]]) -> str:
    """An overlay box: a bold title, then one coloured swatch and label per entry.

    Args:
        title: First line of the box.
        entries: ``(css_colour, label)`` pairs.
    """
    rows = "".join(
        f'<div><span class="absmc-swatch" style="background:{html.escape(colour)}"></span>'
        f"{html.escape(label)}</div>"
        for colour, label in entries
    )
    return f'<div id="absmc-legend"><b>{html.escape(title)}</b>{rows}</div>'


def static_html(packed: list[bytes], *, title: str = "absmc", legend: str = "") -> str:
    """The complete page for the packed Meshcat commands.

    Args:
        packed: Meshcat commands as msgpack bytes, in the order to apply them.
        title: The page title.
        legend: HTML shown over the top-left corner of the viewer.
    """
    commands = json.dumps([base64.b64encode(p).decode("ascii") for p in packed])
    return _PAGE.format(title=html.escape(title), legend=legend,
                        viewer_js=VIEWER_JS.read_text(encoding="utf-8"), commands=commands)
