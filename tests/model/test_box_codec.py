"""BoxCodec: the coordinate text format, canonical order, leniency and round trips."""

from hypothesis import given, settings
from hypothesis import strategies as st

from gcmp.model.box_codec import BoxCodec


def test_encode_box_on_grid_in_canonical_order():
    text = BoxCodec.encode([[50, 10, 100, 20], [0, 0, 10, 10]], width=100, height=20, mode="box")
    assert text == "0,0,100,500;500,500,999,999"


def test_encode_orders_corners_and_dedupes():
    assert BoxCodec.encode([[10, 10, 0, 0], [0, 0, 10, 10]], 10, 10) == "0,0,999,999"


def test_encode_none_and_points():
    assert BoxCodec.encode([], 10, 10) == "none"
    assert BoxCodec.encode([[5, 5], [0, 10]], 10, 10, mode="point") == "0,999;500,500"


def test_prompt_names_mode_and_collapses_whitespace():
    assert BoxCodec.prompt("the  red\nblock", "box") == "box: the red block"
    assert BoxCodec.prompt("x", "point") == "point: x"


def test_decode_round_trip_within_one_grid_cell():
    boxes = [[12.3, 40.0, 77.7, 59.9]]
    out = BoxCodec.decode(BoxCodec.encode(boxes, 80, 60), 80, 60)
    assert len(out) == 1
    for a, b, size in zip(out[0], boxes[0], (80, 60, 80, 60)):
        assert abs(a - b) <= size / 999


def test_parse_is_lenient():
    # digits split by a tokenizer, junk around, numbers over the grid, fragments too short
    assert [t.grid for t in BoxCodec.parse(" 1 2 , 3 4,5 6,7 8 ; junk 9; 1,2")] == [(12, 34, 56, 78)]
    assert [t.grid for t in BoxCodec.parse("5000,0,10,10")] == [(10, 0, 999, 10)]
    assert BoxCodec.parse("none") == [] and BoxCodec.parse("") == []
    assert [t.grid for t in BoxCodec.parse("3,4;3,4;1,2", mode="point")] == [(3, 4), (1, 2)]


def test_parse_spans_point_at_targets():
    text = "1,2,3,4;10,20,30,40"
    spans = [text[t.start : t.end] for t in BoxCodec.parse(text)]
    assert spans == ["1,2,3,4", "10,20,30,40"]


@settings(max_examples=300, deadline=None)
@given(st.text(), st.sampled_from(["box", "point"]))
def test_decode_never_raises(text, mode):
    out = BoxCodec.decode(text, 640, 480, mode)
    n = 4 if mode == "box" else 2
    assert all(len(t) == n and all(0 <= v <= 640 for v in t) for t in out)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(*[st.integers(0, 999)] * 4), max_size=5))
def test_grid_round_trip(grids):
    boxes = [BoxCodec.grid_to_pixels(g, 999, 999) for g in grids]
    text = BoxCodec.encode(boxes, 999, 999)
    assert [t.grid for t in BoxCodec.parse(text)] == BoxCodec.to_grid(boxes, 999, 999)
