"""Vectors in one-line messages: whole up to VECTOR_SHOWN entries, abbreviated beyond (a 1000-state x_N
printed whole made the unreachability message of the RCL ladder example 20 kB long)."""
from phverify.core.findings import VECTOR_SHOWN, vector_text


def test_a_short_vector_is_printed_whole():
    assert vector_text([0.5, 0.0, -1]) == "[0.5, 0.0, -1]"
    values = list(range(VECTOR_SHOWN))
    assert vector_text(values) == str(values)


def test_a_long_vector_shows_its_head_its_last_entry_and_its_length():
    text = vector_text([0.25] + [0.0] * 998 + [7])
    assert text.startswith("[0.25, 0.0") and text.endswith(", ..., 7] (1000 entries)")
    assert len(text) < 80
