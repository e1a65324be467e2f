"""One colour per meaning (issue 27, item 4): written once in rollo/record/style.py, no two
meanings on one hue, every colour a style draws is a meaning's (or a part's, in its hue)."""

from __future__ import annotations

import colorsys
import itertools

import rerun as rr

from rollo.record.style import MEANINGS, PARTS, RGB, Source, entity_styles

#: Hues closer than this read as one colour; greys closer than this in level too.
MIN_HUE_DEG = 15.0
MIN_GREY_LEVELS = 40


def _hue_deg(color: RGB) -> float | None:
    """The hue (°), None for a grey (saturation under 0.2)."""
    h, _, s = colorsys.rgb_to_hls(*(c / 255 for c in color))
    return None if s < 0.2 or max(color) - min(color) < 40 else 360.0 * h


def _apart_deg(a: float, b: float) -> float:
    d = abs(a - b) % 360.0
    return min(d, 360.0 - d)


def test_no_two_meanings_share_a_hue() -> None:
    too_close = []
    for a, b in itertools.combinations(MEANINGS, 2):
        hue_a, hue_b = _hue_deg(a.color), _hue_deg(b.color)
        if hue_a is not None and hue_b is not None:
            if _apart_deg(hue_a, hue_b) < MIN_HUE_DEG:
                too_close.append(f"{a.label} {hue_a:.0f}° and {b.label} {hue_b:.0f}°")
        elif hue_a is None and hue_b is None and abs(a.color[0] - b.color[0]) < MIN_GREY_LEVELS:
            too_close.append(f"greys {a.label} and {b.label}")
    assert not too_close
    assert len({m.label for m in MEANINGS}) == len(MEANINGS)


def test_a_part_takes_its_meaning_s_hue() -> None:
    for part, meaning in PARTS.items():
        hue, own = _hue_deg(part.color), _hue_deg(meaning.color)
        assert hue is not None and own is not None and _apart_deg(hue, own) < 3.0, part.label


def _colors(style: object) -> list[RGB]:
    batch = getattr(style, "colors", None)
    if batch is None:
        return []
    packed = batch.as_arrow_array().to_numpy(zero_copy_only=False).tolist()
    return [((int(v) >> 24) & 255, (int(v) >> 16) & 255, (int(v) >> 8) & 255) for v in packed]


def test_every_colour_a_style_draws_is_a_meaning_s() -> None:
    known: dict[RGB, Source] = {m.color: m for m in (*MEANINGS, *PARTS)}
    drawn = {entity: _colors(style) for entity, styles in entity_styles().items() for style in styles}
    assert sum(len(c) for c in drawn.values()) > 50
    strays = [f"{entity}: {color}" for entity, colors in drawn.items() for color in colors if color not in known]
    assert not strays
    # the meanings the issue found sharing a colour: each its own now
    by_entity = {entity: colors[0] for entity, colors in drawn.items() if colors}
    from rollo.record import paths

    assert len({by_entity[paths.EMERGENCY], by_entity[paths.OUTAGE_BEGAN], by_entity[paths.MEASUREMENT_REJECTED]}) == 3
    assert by_entity[paths.SMOOTHED_POSE] != by_entity[paths.OUTAGE_ENDED]
    assert by_entity[paths.TWIST_LINEAR] not in (by_entity[paths.WHEEL_SPEEDS], by_entity[paths.ESTIMATE_POSE])
    assert isinstance(entity_styles()[paths.INNOVATION_XY][0], rr.SeriesLines)  # drawn per pixel column
