"""The words a grammar is written in, and how typed or heard text is brought to them.

Templates, recognizer output and the user's typing must meet on one form, or
a sentence that is in the grammar would fail to match because of a capital,
a hyphen or "20mm": lower case, single spaces, letters of any script (a vosk
model may not be English) and apostrophes inside words. The same rules turn
run-time names such as saved poses ("tray_2") into something a person can say.

PURE: standard library and ``numbers`` only.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping

from console.voice import numbers

NUMBER_LIMIT = 999  # recognizer grammars spell out every number in a range; keep them small
_WORD = re.compile(r"[^\W\d_][\w']*")  # a letter (any script: a vosk model may not be English), then letters


def is_word(text: str) -> bool:
    """A lower-case word the grammar can hold: letters of any script, apostrophes inside."""
    return bool(_WORD.fullmatch(text)) and text == text.lower() and "_" not in text


def normalize_text(text: str, replacements: Mapping[str, str]) -> str:
    """Lower case, punctuation and hyphens out, "20mm" split, then the [normalize] word replacements.

    A minus sign is never lost on the way: "y-50", "y - 50" and "y minus 50" all keep "-50". The hyphen rule
    for words ("tray-2" -> "tray 2") used to take the sign of "y-179" (Whisper's way of writing it, and a
    natural way to type it on the command line), and the arm would have gone to y = +179."""
    text = text.lower().replace("_", " ").replace("%", " percent ")
    text = re.sub(r"(?<=[0-9])(?=[^\W\d_])|(?<=[^\W\d_])(?=[0-9])", " ", text)  # "20mm"
    text = re.sub(r"(?<![\w'])([^\W\d_])-(?=[0-9])", r"\1 -", text)  # "y-50": a coordinate's sign, never dropped
    text = re.sub(r"(?<!\S)-\s+(?=[0-9])", "-", text)  # "x - 50" too
    text = re.sub(r"(?<!\w)-(?=[0-9])", " -", text)   # keep "-50" a negative number ...
    text = re.sub(r"-(?![0-9])|(?<=\w)-", " ", text)  # ... every other hyphen separates words ("tray-2")
    text = re.sub(r"[^\w\s'-]|_|(?<!\w)'|'(?!\w)", " ", text)
    words = re.sub(r"(?<![\w'])minus (?=[0-9])", "-", " ".join(text.split()))  # typed "minus 50", as "minus fifty"
    for old, new in replacements.items():
        words = re.sub(rf"(?<![\w']){re.escape(old)}(?![\w'])", new, words)
    return " ".join(words.split())


def name_values(names: Iterable[str], replacements: Mapping[str, str] | None = None) -> dict[str, str]:
    """Names (of saved poses, say) -> {spoken form: name} for those that can be spoken as words.

    "tray_2" is spoken "tray two", "Pick-Spot" "pick spot"; names that are
    only digits are left out (``pose_number`` says them), and so are names
    with characters no one can say.
    """
    spoken: dict[str, str] = {}
    for name in names:
        words = normalize_text(name.replace("-", " "), replacements or {}).split()  # in a name, never a sign
        words = [numbers.int_to_words(int(w)) if w.isdigit() and int(w) <= NUMBER_LIMIT else w for w in words]
        phrase = " ".join(words)
        if words and not name.strip().isdigit() and all(is_word(w) for w in phrase.split()):
            spoken.setdefault(phrase, name)
    return spoken
