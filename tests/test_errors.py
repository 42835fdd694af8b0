"""mgbt.errors.one_line: the one form every error message takes on the way out."""

from __future__ import annotations

from mgbt.errors import one_line


def test_one_line_collapses_whitespace_escapes_control_characters_and_cuts_at_the_limit() -> None:
    assert one_line("a\n  b\tc\r\n") == "a b c"
    assert one_line(ValueError("bad\nvalue")) == "bad value"
    assert one_line("esc\x1b[31m red\x00") == "esc\\x1b[31m red\\x00"
    assert one_line("x" * 10, 8) == "xxxxx..." and len(one_line("y" * 500, 400)) == 400
    assert one_line("short", 8) == "short" and one_line("") == ""
