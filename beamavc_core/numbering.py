"""The one place where 0-based indices meet the paper's 1-based element and mode numbers."""
from __future__ import annotations


def to_paper(index: int) -> int:
    """0-based index → the paper's number (1 = next to the clamp / lowest mode)."""
    return int(index) + 1


def from_paper(number: int) -> int:
    """The paper's 1-based number → 0-based index."""
    return int(number) - 1


def mode_label(index: int) -> str:
    return f"mode {to_paper(index)}"


def element_label(index: int) -> str:
    return f"element {to_paper(index)}"


def mode_list(indices) -> str:
    """'modes 2, 4' / 'mode 3' / 'no mode' for a collection of 0-based mode indices."""
    nums = [str(to_paper(i)) for i in indices]
    if not nums:
        return "no mode"
    return ("mode " if len(nums) == 1 else "modes ") + ", ".join(nums)
