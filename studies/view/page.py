"""The replay page: one self-contained HTML file with the scene's numbers and all its JavaScript inlined.

The page holds three.js as MeshCat's bundled viewer (``meshcat/viewer/dist/main.min.js`` of the
``meshcat`` PyPI package, read from disk, the package is not imported) with the licence texts of
what that bundle holds, :file:`player.js` beside this module, and the scene as JSON.  Its
Content-Security-Policy forbids every request (``default-src 'none'``), so it opens offline from a
``file://`` URL.  Arrays are quantised to
16-bit integers with one scale per array (positions to about 0.1 mm for a rig a few metres
across) and stored as base64.
"""

from __future__ import annotations

import base64
import html
import importlib.util
import json
import re
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dynamics.geometry import FAMILIES
from studies.view.run import RunFolder
from studies.view.scene import CAMERA_DIRECTION_W, Layer, Scene, scene_bounds

HERE = Path(__file__).resolve().parent
PAGE_TEMPLATE = HERE / "page.html"
PLAYER_SCRIPT = HERE / "player.js"
MESHCAT_SCRIPT = Path("viewer", "dist", "main.min.js")
"""Where MeshCat's viewer bundle (three.js, its orbit controls, dat.gui) lies inside the meshcat package."""
MESHCAT_LICENCES = Path("viewer", "dist", "main.min.js.THIRD_PARTY_LICENSES.json")
"""The licence texts of what the bundle holds (three.js MIT, dat.gui Apache-2.0, ...), beside it; the page
carries them."""

INT16_MAX = 32767
CAMERA_MARGIN = 1.05
"""Camera distance as a multiple of the least at which the scene's bounding box fits the view (the player
fits it to the camera's field of view and the view's shape)."""

_SCRIPT_END = re.compile(r"</(script)", re.IGNORECASE)
_WHERE_TIME = re.compile(r"t = (-?[0-9.]+(?:[eE][-+]?[0-9]+)?) s")


def quantise(values: np.ndarray) -> dict[str, Any]:
    """``values`` as 16-bit integers times one scale: ``{"shape", "scale", "data"}`` (little-endian base64)."""
    values = np.asarray(values, dtype=float)
    largest = float(np.max(np.abs(values))) if values.size else 0.0
    scale = largest / INT16_MAX if largest > 0.0 else 1.0
    integers = np.round(values / scale).astype("<i2")
    return {"shape": list(values.shape), "scale": scale, "data": base64.b64encode(integers.tobytes()).decode()}


def dequantise(array: Mapping[str, Any]) -> np.ndarray:
    """The inverse of :func:`quantise` (what the page decodes)."""
    integers = np.frombuffer(base64.b64decode(array["data"]), dtype="<i2")
    return integers.astype(float).reshape([int(n) for n in array["shape"]]) * float(array["scale"])


def meshcat_file(relative: Path = MESHCAT_SCRIPT) -> Path:
    """The path of ``relative`` inside the meshcat package (not imported); ``FileNotFoundError`` saying how to
    install it."""
    spec = importlib.util.find_spec("meshcat")
    locations = list(spec.submodule_search_locations or []) if spec else []
    for location in locations:
        path = Path(location) / relative
        if path.is_file():
            return path
    raise FileNotFoundError(f"meshcat's {relative} not found (searched {locations or 'no meshcat package'}); "
                            "install the 'meshcat' package (pip install 'meshcat>=0.3.2,<0.4')")


def _layer(layer: Layer) -> dict[str, object]:
    shapes = layer.shapes
    return {
        "name": layer.name, "opacity": layer.opacity, "lineColour": layer.line_colour,
        "points": quantise(layer.points_m), "poses": quantise(layer.poses),
        "lines": [list(line) for line in shapes.lines],
        "capsules": [[c.pose, *c.start_m, *c.end_m, c.radius_m, c.colour, c.body] for c in shapes.capsules],
        "boxes": [[b.pose, *b.centre_m, *b.rotation_xyzw, *b.half_m, b.colour, b.body] for b in shapes.boxes],
    }


@dataclass(frozen=True)
class LimitLine:
    """One limit of ``report.json``: worst value, bound and margin in ``unit``; ``t``: the time (s) its
    ``where`` names, or None."""

    name: str
    worst: float
    bound: float
    margin: float
    unit: str
    ok: bool
    where: str
    t: float | None

    @property
    def tightness(self) -> tuple[bool, float]:
        """Sort key: failed limits first, then by margin relative to the bound."""
        return self.ok, self.margin / max(abs(self.bound), 1e-12)


def limit_lines(report: Mapping[str, object]) -> list[LimitLine]:
    """The limits of ``report`` (entries with numeric worst, bound and margin), tightest first."""
    limits = report.get("limits")
    lines = []
    for name, entry in (limits.items() if isinstance(limits, dict) else []):
        fields = [entry.get(key) for key in ("worst", "bound", "margin")] if isinstance(entry, dict) else []
        numbers = [float(x) for x in fields if isinstance(x, int | float) and not isinstance(x, bool)]
        if len(numbers) != 3:
            continue
        where = str(entry.get("where", ""))
        match = _WHERE_TIME.search(where)
        worst, bound, margin = numbers
        lines.append(LimitLine(str(name), worst, bound, margin, str(entry.get("unit", "")), entry.get("ok") is True,
                               where, float(match.group(1)) if match else None))
    return sorted(lines, key=lambda line: line.tightness)


def _camera(scene: Scene) -> dict[str, object]:
    """The box holding the whole scene (all samples: lowest and highest corner in W, m), which the player keeps
    in view looking at its centre from the unit direction ``direction`` (W), :data:`CAMERA_MARGIN` away."""
    low, high = scene_bounds(scene)
    direction = CAMERA_DIRECTION_W / np.linalg.norm(CAMERA_DIRECTION_W)
    return {"low": low.tolist(), "high": high.tolist(), "direction": direction.tolist(), "margin": CAMERA_MARGIN}


def _collisions(run: RunFolder, scene: Scene, lines: list[LimitLine]) -> list[dict[str, object]]:
    """Per collision family with pairs or a line in the report: its pairs (first, second), their distances
    (K, pairs) m in the scene, and the report's worst (its bound the clearance), or None."""
    worst = {line.name: line for line in lines}
    families: list[dict[str, object]] = []
    for family in FAMILIES:
        values, _ = scene.distances[family]
        pairs = run.setup.collision.families[family]
        if pairs or family in worst:
            families.append({"family": family, "pairs": [[pair.first, pair.second] for pair in pairs],
                             "distances": quantise(values),
                             "worst": asdict(worst[family]) if family in worst else None})
    return families


def payload(run: RunFolder, scene: Scene) -> dict[str, object]:
    """The JSON the page's player reads (see :file:`player.js`)."""
    wires = scene.wires
    fidelity = run.report.get("fidelity")
    limits = limit_lines(run.report)
    return {
        "title": run.name, "status": run.status,
        "message": str(run.report.get("message", "")),
        "t": [round(float(t), 6) for t in scene.t_s],
        "layers": [_layer(scene.robot), _layer(scene.ghost), _layer(scene.rig)],
        "ghostOffset": scene.ghost_offset_m.tolist(),
        "wires": {"names": list(wires.names), "bodies": list(wires.bodies), "radii": wires.radius_m.tolist(),
                  "ends": quantise(np.concatenate([wires.top_m, wires.bottom_m], axis=1)),
                  "tension": quantise(wires.tension_N), "planned": quantise(wires.planned_N),
                  "nominal": wires.nominal_N.tolist(),
                  "span": wires.span_N},
        "jointError": quantise(scene.joint_error_rad),
        "camera": _camera(scene),
        "limits": [asdict(line) for line in limits],
        "collisions": _collisions(run, scene, limits),
        "fidelity": {str(k): float(v) for k, v in fidelity.items() if isinstance(v, int | float)}
        if isinstance(fidelity, dict) else {},
    }


def _script_text(script: str) -> str:
    """JavaScript ``script`` made safe inside a ``<script>`` element: no ``</script`` or ``<!--`` in it can end
    it early (both only occur inside strings, regular expressions or comments, where the escapes mean the same)."""
    return _SCRIPT_END.sub(r"<\\/\1", script).replace("<!--", "<\\!--")


def _json_text(data: object) -> str:
    """``data`` as compact JSON with every ``<`` escaped, safe inside a ``<script>`` element."""
    return json.dumps(data, separators=(",", ":"), allow_nan=False).replace("<", "\\u003c")


def render_page(data: Mapping[str, object]) -> str:
    """The HTML page for the player data ``data``."""
    page = PAGE_TEMPLATE.read_text()
    parts = {
        "{{TITLE}}": html.escape(f"spacebed replay: {data['title']}"),
        "{{LICENCES}}": _json_text(json.loads(meshcat_file(MESHCAT_LICENCES).read_text())),
        "{{MESHCAT}}": _script_text(meshcat_file().read_text()),
        "{{PLAYER}}": _script_text(PLAYER_SCRIPT.read_text()),
        "{{DATA}}": _json_text(data),
    }
    for marker, text in parts.items():
        if page.count(marker) != 1:
            raise RuntimeError(f"{PAGE_TEMPLATE}: marker {marker} must appear exactly once")
        head, tail = page.split(marker)
        page = head + text + tail
    return page
