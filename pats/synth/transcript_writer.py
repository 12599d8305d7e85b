"""Word-timing files in the four formats the corpus uses: Praat TextGrid (long and short), Gentle JSON, CSV."""

from __future__ import annotations

import json

Words = list[tuple[str, float, float]]
Phones = list[list[tuple[str, float]]]

EXTENSIONS = {"textgrid_long": "TextGrid", "textgrid_short": "TextGrid", "gentle": "json", "csv": "csv"}


def _num(x: float) -> str:
    """A time as Praat and aligners print it: shortest form, no trailing zeros."""
    s = f"{x:.6f}".rstrip("0").rstrip(".")
    return "0" if s in ("", "-0") else s


def _tier_intervals(words: Words, duration: float) -> list[tuple[float, float, str]]:
    """Words plus empty intervals for the silences, covering [0, duration] without gaps."""
    out, t = [], 0.0
    for w, a, b in words:
        if a > t + 1e-9:
            out.append((t, a, ""))
        out.append((a, b, w))
        t = b
    if duration > t + 1e-9:
        out.append((t, duration, ""))
    return out


def _phone_intervals(words: Words, phones: Phones, duration: float) -> list[tuple[float, float, str]]:
    items = []
    for (_w, a, b), ph in zip(words, phones):
        t = a
        for k, (p, d) in enumerate(ph):
            e = b if k == len(ph) - 1 else round(t + d, 6)
            items.append((p.split("_")[0], t, e))
            t = e
    return _tier_intervals(items, duration)


def textgrid_long(words: Words, phones: Phones, duration: float) -> str:
    """Praat TextGrid, long (verbose) text format, tiers "words" and "phones"."""
    tiers = [("words", _tier_intervals(words, duration)), ("phones", _phone_intervals(words, phones, duration))]
    lines = [
        'File type = "ooTextFile"',
        'Object class = "TextGrid"',
        "",
        "xmin = 0 ",
        f"xmax = {_num(duration)} ",
        "tiers? <exists> ",
        f"size = {len(tiers)} ",
        "item []: ",
    ]
    for ti, (name, items) in enumerate(tiers, 1):
        lines += [
            f"    item [{ti}]:",
            '        class = "IntervalTier" ',
            f'        name = "{name}" ',
            "        xmin = 0 ",
            f"        xmax = {_num(duration)} ",
            f"        intervals: size = {len(items)} ",
        ]
        for k, (a, b, text) in enumerate(items, 1):
            lines += [
                f"        intervals [{k}]:",
                f"            xmin = {_num(a)} ",
                f"            xmax = {_num(b)} ",
                f'            text = "{text}" ',
            ]
    return "\n".join(lines) + "\n"


def textgrid_short(words: Words, phones: Phones, duration: float) -> str:
    """Praat TextGrid, short text format (as Montreal Forced Aligner writes it)."""
    tiers = [("words", _tier_intervals(words, duration)), ("phones", _phone_intervals(words, phones, duration))]
    lines = [
        'File type = "ooTextFile"',
        'Object class = "TextGrid"',
        "",
        "0",
        _num(duration),
        "<exists>",
        str(len(tiers)),
    ]
    for name, items in tiers:
        lines += ['"IntervalTier"', f'"{name}"', "0", _num(duration), str(len(items))]
        for a, b, text in items:
            lines += [_num(a), _num(b), f'"{text}"']
    return "\n".join(lines) + "\n"


def gentle_json(words: Words, phones: Phones, phrase_of_word: list[int]) -> str:
    """Gentle forced-aligner output: transcript (one sentence per phrase) and aligned words with phones."""
    tokens, pieces, offsets = [], [], []
    pos = 0
    for k, (w, _, _) in enumerate(words):
        first = k == 0 or phrase_of_word[k] != phrase_of_word[k - 1]
        last = k == len(words) - 1 or phrase_of_word[k + 1] != phrase_of_word[k]
        token = w.capitalize() if first else w
        offsets.append((pos, pos + len(token)))
        tokens.append(token)
        sep = ".\n" if last else " "
        pieces.append(token + sep)
        pos += len(token) + len(sep)
    transcript = "".join(pieces)
    items = []
    for (w, a, b), token, (o0, o1), ph in zip(words, tokens, offsets, phones):
        items.append(
            {
                "alignedWord": w.lower(),
                "case": "success",
                "end": round(b, 2),
                "endOffset": o1,
                "phones": [{"duration": round(d, 2), "phone": p} for p, d in ph],
                "start": round(a, 2),
                "startOffset": o0,
                "word": token,
            }
        )
    return json.dumps({"transcript": transcript, "words": items}, indent=2, sort_keys=True) + "\n"


def words_csv(words: Words) -> str:
    """CSV with columns Word,Start,End (seconds)."""
    return "Word,Start,End\n" + "".join(f"{w},{_num(a)},{_num(b)}\n" for w, a, b in words)


def render(fmt: str, words: Words, phones: Phones, duration: float, phrase_of_word: list[int]) -> str:
    """The transcript text of one video in format `fmt` (a `styles.TRANSCRIPT_FORMATS` name)."""
    if fmt == "textgrid_long":
        return textgrid_long(words, phones, duration)
    if fmt == "textgrid_short":
        return textgrid_short(words, phones, duration)
    if fmt == "gentle":
        return gentle_json(words, phones, phrase_of_word)
    if fmt == "csv":
        return words_csv(words)
    raise ValueError(f"unknown transcript format {fmt!r}")
