"""The repertoire as a graph: the hand-overs a supervisor made, with how often each one led
where it should.

Nodes are controllers; an edge `a -> b` counts the hand-overs from `a` to `b` and how many
of them held: `b` did not fail (it reached its post-conditions or handed the figure on by
a bid or a command), or it was the last one active in a run that ended balanced.
`HandoverGraph.add_run(events, ended_balanced)` takes a run's `Record.events`;
`draw_png` writes the picture (Pillow, which rerun-sdk brings), `log_graph` logs it to a
Rerun recording (graph nodes and edges, and the counts as a table).
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import re

import numpy as np

TRANSITION = re.compile(r"^(?P<src>[\w-]+) -> (?P<dst>[\w-]+) \((?P<reason>\w+)\)$")


@dataclasses.dataclass
class Edge:
    count: int = 0
    succeeded: int = 0

    @property
    def success_rate(self) -> float:
        return self.succeeded / self.count if self.count else 0.0


def transitions(events) -> list[tuple[float, str, str, str]]:
    """(time, from, to, reason) of every hand-over among `events` (`Event`s or their dicts)."""
    out = []
    for event in events:
        kind = event["kind"] if isinstance(event, dict) else event.kind
        text = event["text"] if isinstance(event, dict) else event.text
        time = event["time"] if isinstance(event, dict) else event.time
        match = TRANSITION.match(text) if kind == "transition" else None
        if match:
            out.append((float(time), match["src"], match["dst"], match["reason"]))
    return out


class HandoverGraph:
    def __init__(self):
        self.edges: dict[tuple[str, str], Edge] = {}
        self.runs = 0

    def add_run(self, events, ended_balanced: bool) -> None:
        hops = transitions(events)
        self.runs += 1
        for k, (_, src, dst, _) in enumerate(hops):
            edge = self.edges.setdefault((src, dst), Edge())
            edge.count += 1
            later = hops[k + 1] if k + 1 < len(hops) else None
            edge.succeeded += (later[3] != "failure") if later is not None else ended_balanced

    @property
    def nodes(self) -> list[str]:
        return sorted({n for edge in self.edges for n in edge})

    def to_dict(self) -> dict:
        return {"runs": self.runs, "edges": [
            {"from": a, "to": b, "count": e.count, "succeeded": e.succeeded}
            for (a, b), e in sorted(self.edges.items(), key=lambda kv: -kv[1].count)]}

    @classmethod
    def from_dict(cls, payload: dict) -> "HandoverGraph":
        graph = cls()
        graph.runs = payload["runs"]
        for e in payload["edges"]:
            graph.edges[(e["from"], e["to"])] = Edge(e["count"], e["succeeded"])
        return graph


# Where each controller sits in the picture: standing on top, on the ground below, the
# voluntary ones to the side (others go on a circle).
LAYOUT = {
    "walk": (0.08, 0.08), "balance": (0.45, 0.08), "protective-step": (0.85, 0.08),
    "stand-to-sit": (0.06, 0.36), "crouch-to-stand": (0.30, 0.36), "default": (0.60, 0.36),
    "double-stance-to-crouch": (0.90, 0.30),
    "sit-to-crouch": (0.10, 0.64), "kneel-to-crouch": (0.38, 0.64), "fall": (0.85, 0.60),
    "plunge-and-roll": (0.08, 0.92), "prone-to-kneel": (0.45, 0.92),
    "supine-to-kneel": (0.82, 0.92), "lie-flat": (0.94, 0.80), "roll-over": (0.70, 0.92),
}


def positions(names) -> dict[str, tuple[float, float]]:
    spare = [n for n in names if n not in LAYOUT]
    out = {n: LAYOUT[n] for n in names if n in LAYOUT}
    for k, n in enumerate(spare):
        angle = 2 * math.pi * k / max(len(spare), 1)
        out[n] = (0.5 + 0.45 * math.cos(angle), 0.5 + 0.45 * math.sin(angle))
    return out


def draw_png(graph: HandoverGraph, path, title: str = "", size=(1400, 1000)) -> pathlib.Path:
    """The graph as a PNG: nodes as boxes, edges as arrows whose width grows with the count,
    coloured from red (no hand-over succeeded) to green (all did), labelled count and
    success %."""
    from PIL import Image, ImageDraw, ImageFont

    width, height = size
    margin = 90
    image = Image.new("RGB", size, (250, 250, 247))
    draw = ImageDraw.Draw(image)
    font = ImageFont.load_default(size=20)
    small = ImageFont.load_default(size=16)
    place = {n: (margin + x * (width - 2 * margin), margin + y * (height - 2 * margin))
             for n, (x, y) in positions(graph.nodes).items()}
    boxes = {n: _box(draw, place[n], n, font) for n in graph.nodes}
    most = max((e.count for e in graph.edges.values()), default=1)
    for (a, b), edge in sorted(graph.edges.items(), key=lambda kv: kv[1].count):
        colour = _rate_colour(edge.success_rate)
        start, end = _clip(place[a], place[b], boxes[a]), _clip(place[b], place[a], boxes[b])
        bend = 0.12 if (b, a) in graph.edges else 0.0  # two-way: bend them apart
        points = _curve(start, end, bend)
        draw.line(points, fill=colour, width=int(2 + 8 * math.sqrt(edge.count / most)))
        _arrow_head(draw, points[-2], points[-1], colour)
        mid = points[len(points) // 2]
        label = f"{edge.count} ({100 * edge.success_rate:.0f}%)"
        draw.text((mid[0] + 4, mid[1] - 18), label, fill=(30, 30, 30), font=small)
    for n in graph.nodes:
        x0, y0, x1, y1 = boxes[n]
        draw.rounded_rectangle(boxes[n], radius=10, fill=(255, 255, 255),
                               outline=(60, 60, 70), width=3)
        draw.text(((x0 + x1) / 2, (y0 + y1) / 2), n, fill=(20, 20, 30), font=font, anchor="mm")
    caption = title or (f"hand-overs in {graph.runs} runs: count (share after which the "
                        f"receiving controller did not fail)")
    draw.text((margin, 20), caption, fill=(20, 20, 30), font=font)
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    image.save(path)
    return path


def _box(draw, centre, text, font):
    left, top, right, bottom = draw.textbbox((0, 0), text, font=font)
    w, h = right - left + 24, bottom - top + 18
    return (centre[0] - w / 2, centre[1] - h / 2, centre[0] + w / 2, centre[1] + h / 2)


def _clip(p, q, box):
    """The point where the segment from the box's centre `p` toward `q` leaves the box."""
    (x0, y0, x1, y1), (px, py), (qx, qy) = box, p, q
    dx, dy = qx - px, qy - py
    scales = [s for s in ((x1 - px) / dx if dx > 0 else (x0 - px) / dx if dx < 0 else math.inf,
                          (y1 - py) / dy if dy > 0 else (y0 - py) / dy if dy < 0 else math.inf)]
    s = min(min(scales), 1.0)
    return (px + s * dx, py + s * dy)


def _curve(a, b, bend: float, steps: int = 24) -> list[tuple[float, float]]:
    (ax, ay), (bx, by) = a, b
    cx, cy = (ax + bx) / 2 - bend * (by - ay), (ay + by) / 2 + bend * (bx - ax)
    t = np.linspace(0, 1, steps)
    xs = (1 - t) ** 2 * ax + 2 * (1 - t) * t * cx + t ** 2 * bx
    ys = (1 - t) ** 2 * ay + 2 * (1 - t) * t * cy + t ** 2 * by
    return list(zip(xs.tolist(), ys.tolist()))


def _arrow_head(draw, p, q, colour, length=18, spread=0.45):
    angle = math.atan2(q[1] - p[1], q[0] - p[0])
    left = (q[0] - length * math.cos(angle - spread), q[1] - length * math.sin(angle - spread))
    right = (q[0] - length * math.cos(angle + spread), q[1] - length * math.sin(angle + spread))
    draw.polygon([q, left, right], fill=colour)


def _rate_colour(rate: float) -> tuple[int, int, int]:
    return (int(220 * (1 - rate) + 40 * rate), int(60 * (1 - rate) + 170 * rate), 60)


def log_graph(rec, graph: HandoverGraph, entity: str = "repertoire") -> None:
    """The graph into a Rerun recording: `entity/graph` (nodes and directed edges) and
    `entity/hand-overs` (a table of every edge's count and success share)."""
    import rerun as rr

    names = graph.nodes
    place = positions(names)
    rec.log(f"{entity}/graph", rr.GraphNodes(
        node_ids=names, labels=names,
        positions=[(800 * place[n][0], 600 * place[n][1]) for n in names]), static=True)
    rec.log(f"{entity}/graph", rr.GraphEdges(edges=list(graph.edges), graph_type="directed"),
            static=True)
    rows = ["| from | to | hand-overs | succeeded |", "| --- | --- | --- | --- |"]
    rows += [f"| {e['from']} | {e['to']} | {e['count']} | {e['succeeded']} |"
             for e in graph.to_dict()["edges"]]
    rec.log(f"{entity}/hand-overs", rr.TextDocument("\n".join(rows),
                                                    media_type="text/markdown"), static=True)
