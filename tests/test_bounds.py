"""Every size a user gives is bounded with a message before anything is allocated."""

from __future__ import annotations

import pytest

from coop_qp.bounds import MAX_TOML_DEPTH, array_too_large, check_count, read_toml
from coop_qp.exceptions import OptionError


def test_counts_out_of_range_name_the_option_and_the_range():
    """A count below, above, fractional or not a number is refused, naming the option."""
    assert check_count("--grid", 5, 2, 10) == 5
    assert check_count("--grid", 5.0, 2, 10) == 5
    cases = [
        (1e9, "--grid: must be from 2 to 10, got 1000000000. Fewer."),
        (0, "--grid: must be from 2 to 10, got 0. Fewer."),
        (2.5, "--grid: must be a whole number from 2 to 10, got 2.5."),
        (float("nan"), "--grid: must be a whole number from 2 to 10, got nan."),
        ("3", "--grid: must be a whole number from 2 to 10, got '3'."),
        (True, "--grid: must be a whole number from 2 to 10, got True."),
    ]
    for value, message in cases:
        with pytest.raises(OptionError) as info:
            check_count("--grid", value, 2, 10, "Fewer.")
        assert str(info.value) == message


def test_a_file_claiming_a_huge_array_is_refused_by_its_claim():
    """10^12 floats claimed by a header is refused before any allocation."""
    assert array_too_large((1000, 7)) is None
    problem = array_too_large((10**12,))
    assert problem is not None and problem.startswith("claims an array of shape (1000000000000,)")


def test_toml_with_what_no_task_holds_is_refused_with_the_field():
    """400-digit integers and 5000-deep arrays are refused (they crashed NumPy and the
    parser's recursion); ordinary TOML passes."""
    assert read_toml("a = 1\n[b]\nc = [1, [2, 3]]\n") == {"a": 1, "b": {"c": [1, [2, 3]]}}
    with pytest.raises(ValueError, match=r"^field 'object\.mass' is an integer of 400 digits"):
        read_toml("[object]\nmass = " + "9" * 400 + "\n")
    with pytest.raises(ValueError, match="nests arrays or tables too deeply"):
        read_toml("x = " + "[" * 5000 + "]" * 5000 + "\n")
    deep = "x = " + "[" * (MAX_TOML_DEPTH + 1) + "]" * (MAX_TOML_DEPTH + 1) + "\n"
    with pytest.raises(ValueError, match="field 'x(\\.0)+' nests arrays or tables too deeply"):
        read_toml(deep)
