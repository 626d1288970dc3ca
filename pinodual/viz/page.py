"""The recorded page: a meshcat 'window' kept in memory, written as one self-contained HTML file.

The page holds meshcat's viewer script, the scene's commands and the animation
clip; it plays in any browser from disk, with no server and no network. Each
mesh is embedded once, however many visuals use it.
"""

from __future__ import annotations

import base64
import html
from typing import Any

from pinodual.exceptions import VisualizationError

__all__ = ["SceneWindow"]


class SceneWindow:
    """A meshcat 'window' that keeps the scene in memory instead of sending it to a server.

    Objects are remembered with a digest of their content (the path aside):
    a node whose object equals one seen before is written into the page as a
    copy of that node (three.js ``clone``: shared geometry and material), so
    each mesh is embedded once.
    """

    web_url = None

    def __init__(self) -> None:
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()
        self.object_keys: dict[tuple[str, ...], str] = {}

    def send(self, command: Any) -> None:
        """Apply a meshcat command to the scene kept in memory."""
        import hashlib

        import umsgpack
        from meshcat.servers.tree import SceneTree, find_node

        data = command.lower()
        path = [p for p in data["path"].split("/") if p]
        packed = umsgpack.packb(data)
        kind = data["type"]
        node = find_node(self.tree, path)
        if kind == "set_transform":
            node.transform = packed
        elif kind == "set_object":
            node.object = packed
            node.properties = []
            self.object_keys[tuple(path)] = hashlib.sha256(
                umsgpack.packb(data["object"])).hexdigest()
        elif kind == "set_property":
            node.properties.append(packed)
        elif kind == "set_animation":
            node.animation = packed
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()
            gone = tuple(path)
            self.object_keys = {k: v for k, v in self.object_keys.items()
                                if k[:len(gone)] != gone}

    def get_image(self) -> Any:
        """Refused: a recorded scene has no browser to take a screenshot in."""
        raise VisualizationError("a recorded scene cannot take screenshots")

    def get_scene(self) -> str:
        """The page (see :meth:`html`)."""
        return self.html()

    def html(self, title: str = "pinodual") -> str:
        """The scene as one self-contained HTML page titled ``title``."""
        import json
        import os

        import meshcat

        viewer_root = os.path.join(os.path.dirname(meshcat.__file__), "viewer", "dist")
        entries: list[str] = []
        first: dict[str, str] = {}

        def visit(node: Any, path: tuple[str, ...]) -> None:
            if node.object is not None:
                key = self.object_keys.get(path)
                shown = "/" + "/".join(path)
                if key is not None and key in first:
                    entries.append(json.dumps([first[key], shown]))
                else:
                    if key is not None:
                        first[key] = shown
                    entries.append(f'"{base64.b64encode(node.object).decode("ascii")}"')
            blobs = list(node.properties)
            if node.transform is not None:
                blobs.append(node.transform)
            if node.animation is not None:
                blobs.append(node.animation)
            entries.extend(f'"{base64.b64encode(b).decode("ascii")}"' for b in blobs)
            for name, child in node.items():
                visit(child, (*path, name))

        visit(self.tree, ())
        with open(os.path.join(viewer_root, "main.min.js"), encoding="utf-8") as fh:
            viewer_js = fh.read()
        return _PAGE.format(title=html.escape(title), viewer_js=viewer_js,
                            commands=",\n".join(entries))


# The page replays the recorded commands; an entry [from, to] sets node `to`'s
# object to a clone of node `from`'s (geometry and material shared). Once the
# first frame with the scene has been drawn, window.pinodualFirstFrame holds
# its time [ms] since navigation start.
_PAGE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title>
<style>body {{ margin: 0; }} #scene {{ width: 100vw; height: 100vh; overflow: hidden; }}</style>
</head>
<body>
<div id="scene"></div>
<script>
{viewer_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("scene"));
var pinodualCommands = [
{commands}
];
(function () {{
  function split(path) {{
    return path.split("/").filter(function (x) {{ return x.length > 0; }});
  }}
  for (var i = 0; i < pinodualCommands.length; i++) {{
    var entry = pinodualCommands[i];
    if (typeof entry !== "string") {{
      var source = viewer.scene_tree.find(split(entry[0]).concat(["<object>"])).object;
      viewer.set_object(split(entry[1]), source.clone());
      continue;
    }}
    var raw = atob(entry);
    var bytes = new Uint8Array(raw.length);
    for (var j = 0; j < raw.length; j++) {{ bytes[j] = raw.charCodeAt(j); }}
    viewer.handle_command_bytearray(bytes);
  }}
  pinodualCommands = null;
  viewer.set_dirty();
  requestAnimationFrame(function () {{
    requestAnimationFrame(function () {{ window.pinodualFirstFrame = performance.now(); }});
  }});
}})();
</script>
</body>
</html>
"""
