"""Writers of word-timing files in every format the transcript reader takes (TextGrid long and short,
CSV, Gentle JSON), for the tests."""

from __future__ import annotations

import json
from pathlib import Path


def _q(s: str) -> str:
    return '"' + s.replace('"', '""') + '"'


def tiers_with_silence(words: list[tuple[str, float, float]], xmax: float) -> list[tuple[float, float, str]]:
    """Intervals tiling [0, xmax] as Praat requires: the words, with empty intervals in the gaps."""
    out, t = [], 0.0
    for w, a, b in words:
        if a > t:
            out.append((t, a, ""))
        out.append((a, b, w))
        t = b
    if xmax > t:
        out.append((t, xmax, ""))
    return out


def write_long_textgrid(path: Path, tiers: list[tuple[str, str, list]], xmax: float, encoding: str = "utf-8") -> None:
    """tiers: (class, name, items); items are (xmin, xmax, text) for intervals, (time, mark) for points."""
    lines = [
        'File type = "ooTextFile"',
        'Object class = "TextGrid"',
        "",
        "xmin = 0 ",
        f"xmax = {xmax!r} ",
        "tiers? <exists> ",
        f"size = {len(tiers)} ",
        "item []: ",
    ]
    for k, (cls, name, items) in enumerate(tiers, 1):
        lines += [
            f"    item [{k}]:",
            f"        class = {_q(cls)} ",
            f"        name = {_q(name)} ",
            "        xmin = 0 ",
            f"        xmax = {xmax!r} ",
        ]
        if cls == "IntervalTier":
            lines.append(f"        intervals: size = {len(items)} ")
            for i, (a, b, text) in enumerate(items, 1):
                lines += [
                    f"        intervals [{i}]:",
                    f"            xmin = {a!r} ",
                    f"            xmax = {b!r} ",
                    f"            text = {_q(text)} ",
                ]
        else:
            lines.append(f"        points: size = {len(items)} ")
            for i, (t, mark) in enumerate(items, 1):
                lines += [f"        points [{i}]:", f"            number = {t!r} ", f"            mark = {_q(mark)} "]
    path.write_bytes(("\n".join(lines) + "\n").encode(encoding))


def write_short_textgrid(path: Path, tiers: list[tuple[str, str, list]], xmax: float, encoding: str = "utf-8") -> None:
    lines = ['File type = "ooTextFile"', 'Object class = "TextGrid"', "", "0", repr(xmax), "<exists>", str(len(tiers))]
    for cls, name, items in tiers:
        lines += [_q(cls), _q(name), "0", repr(xmax), str(len(items))]
        for item in items:
            lines += [repr(v) if isinstance(v, float) else _q(v) for v in item]
    path.write_bytes(("\n".join(lines) + "\n").encode(encoding))


def write_csv(path: Path, words: list[tuple[str, float, float]], header: str = "Word,Start,End") -> None:
    def field(w: str) -> str:
        return '"' + w.replace('"', '""') + '"' if any(c in w for c in ',"\n') else w

    path.write_text(header + "\n" + "".join(f"{field(w)},{a!r},{b!r}\n" for w, a, b in words), encoding="utf-8")


def write_gentle(path: Path, words: list[tuple[str, float, float]]) -> None:
    doc = {
        "transcript": " ".join(w for w, _, _ in words),
        "words": [
            {"alignedWord": w.lower(), "case": "success", "word": w, "start": a, "end": b, "phones": []}
            for w, a, b in words
        ],
    }
    path.write_text(json.dumps(doc, indent=2), encoding="utf-8")
