"""Reading a student's written prediction: a direction ("rises", "falls", "same") or a set of
names, forgiving of wording."""

from __future__ import annotations

UP = ("rise", "rises", "up", "higher", "more", "increase", "increases", "grows", "larger")
DOWN = ("fall", "falls", "down", "lower", "less", "decrease", "decreases", "shrinks", "smaller")


def direction_of(change: float, tolerance: float = 0.0) -> str:
    """'rises', 'falls' or 'same' for a measured change."""
    if change > tolerance:
        return "rises"
    if change < -tolerance:
        return "falls"
    return "same"


def read_direction(answer: object) -> str | None:
    """'rises', 'falls', 'same', or None when the answer names no direction."""
    text = str(answer).strip().lower()
    words = set(text.replace(",", " ").replace(".", " ").split())
    if words & set(UP):
        return "rises"
    if words & set(DOWN):
        return "falls"
    if words & {"same", "unchanged", "equal", "nothing"}:
        return "same"
    return None


def same_direction(answer: object, measured: str) -> bool:
    return read_direction(answer) == measured


def names(answer: object) -> set[str]:
    """A set of configuration names from a list, a set or one comma-separated text."""
    if isinstance(answer, str):
        parts = answer.replace(";", ",").split(",")
    else:
        parts = list(answer)
    return {
        str(p).strip().lower().replace("_", "-").replace(" ", "-") for p in parts if str(p).strip()
    }


def yes_or_no(answer: object) -> bool | None:
    """True for yes, False for no (a bool, or a word: yes, y, true / no, n, false); None when
    the answer is neither."""
    if isinstance(answer, bool):
        return answer
    if not isinstance(answer, str):
        return None
    text = answer.strip().lower().rstrip(".!")
    if text in ("yes", "y", "true"):
        return True
    if text in ("no", "n", "false"):
        return False
    return None
