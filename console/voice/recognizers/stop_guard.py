"""When a stop word in a live hypothesis is a stop the speaker said, not a path the decoder passed through.

A decoder's partial hypothesis is its best guess *so far*: at the start of "open the gripper" or "faster" the
best path through a command grammar is often a short stop sentence ("halt", "stop that"), which a few frames
later gives way to the real words; "start recording" kept the grammar decoder on "stop ..." for half a second.
Acting on the first partial that held a stop word made 1-5 of 24 commands of a new speaker into stops (issue
12). A word the speaker said is heard by both word decoders (the grammar and the n-gram) and stays; a passing
guess is usually one decoder's. So a stop acts once both have carried it for a moment, or one alone for much
longer, or when the utterance ends with it (``StopGuard.observe``; figures: docs/voice.md, "Stop acts from
partials"). A plain stop must be carried together a little longer than an emergency stop
(``plain_stop_hold``): "stop" begins like "start" and "status", and a longer hold on the emergency words cost
stops said in noise.

A stop only one decoder hears (the n-gram rarely hears an accent's "stop") used to wait for the end of the
utterance, which the endpointer decides only after about 0.2 s of silence: 0.27-0.32 s after the word. The
speaker falling silent says the same much sooner: when a decoder's *whole* hypothesis is a stop command
("stop", "please e stop") and the speaker has been quiet for ``pause_hold``, the stop is the last thing said
and acts. A stop word a decoder passes through mid-command is rarely followed by a pause, and when it is, it
is seldom a whole stop sentence ("add a step" paused on "stop the").

The guard keeps no audio, only when each source's current stop-word streak began; one guard per utterance
stream, ``start()`` at every utterance.

PURE: standard library only.
"""

from __future__ import annotations

from collections.abc import Callable, Collection

__all__ = ["STOP_STRENGTH", "StopGuard", "stop_command_test", "stronger"]

STOP_STRENGTH = ("stop", "emergency_stop")  # the stop intents, weakest first, as the interpreter orders them


def stop_command_test(parse: Callable[[str], object] | None) -> Callable[[str], bool]:
    """``text -> bool``: does ``parse`` (a grammar's; a user's stop word is a stop command only in theirs) read
    the whole text as a stop or an emergency stop?"""
    if parse is None:
        return lambda text: False
    return lambda text: getattr(parse(text), "name", None) in STOP_STRENGTH


def stronger(word: str, than: str | None) -> bool:
    """Is the stop ``word`` more than the stop ``than`` already did (None: nothing did)?"""
    return than is None or STOP_STRENGTH.index(word) > STOP_STRENGTH.index(than)


class StopGuard:
    """Per source (a decoder's name): the stop word of its hypothesis and since when it has been there; and
    the rule that turns those streaks into a stop that acts (``observe``)."""

    def __init__(self, stop_word: Callable[[str], str | None], agree_hold: float, alone_hold: float,
                 plain_stop_hold: float | None = None, pause_hold: float | None = None, *,
                 is_stop_command: Callable[[str], bool] = lambda text: False,
                 whole_only: Collection[str] = ()) -> None:
        self.stop_word = stop_word
        self.is_stop_command = is_stop_command  # is this whole hypothesis a stop command (``hear``)?
        self.whole_only = frozenset(whole_only)  # sources whose stop word counts only in a whole stop command
        self.agree_hold = float(agree_hold)
        self.alone_hold = float(alone_hold)
        self.plain_stop_hold = self.agree_hold if plain_stop_hold is None else float(plain_stop_hold)
        self.pause_hold = pause_hold  # None: no stop acts on a pause
        self._since: dict[str, tuple[str, float]] = {}
        self.reported: str | None = None  # the strongest stop reported in this utterance

    def start(self) -> None:
        """A new utterance: no streaks, nothing reported."""
        self._since.clear()
        self.reported = None

    def hear(self, texts: dict[str, str], audio_time: float, final: bool = False, quiet: float = 0.0) -> str | None:
        """Each source's hypothesis now -> the source whose stop acts now (``observe``). A source in
        ``whole_only`` (the n-gram decoder, which wanders through "stop" inside other sentences) carries a stop
        only when its whole hypothesis is a stop command, and only a whole stop command acts on a pause."""
        words = {source: self.stop_word(text) if text else None for source, text in texts.items()}
        complete = {source for source, text in texts.items() if words[source] and self.is_stop_command(text)}
        for source in self.whole_only & (words.keys() - complete):
            words[source] = None
        return self.observe(words, audio_time, final, quiet=quiet, complete=complete)

    def observe(self, words: dict[str, str | None], audio_time: float, final: bool = False, *,
                quiet: float = 0.0, complete: Collection[str] = ()) -> str | None:
        """Record each source's stop word now (None: its hypothesis carries none); return the source whose stop
        acts now, if any, and remember it as reported.

        A stop acts when every source has carried it for ``agree_hold`` (``plain_stop_hold`` for a plain stop;
        two decoders that search differently rarely pass through a stop word together), or one source alone
        for ``alone_hold`` (so a stop one decoder never hears still acts from a partial), or the utterance ends
        with it (``final``), or the source's whole hypothesis is a stop command (it is in ``complete``) and
        the speaker has been ``quiet`` for ``pause_hold``. Only a stop stronger than the one already reported
        counts: an emergency stop after a plain stop escalates.
        """
        held = {source: self._held(source, word, audio_time) for source, word in words.items()}
        live = {source: held[source] for source, word in words.items() if word is not None and stronger(word, self.reported)}
        if not live:
            return None
        acting = next(iter(live)) if final else None
        if acting is None and self.pause_hold is not None and quiet >= self.pause_hold - 1e-9:
            acting = next((source for source in live if source in complete), None)
        if acting is None and len(live) == len(words) and all(
                h >= self._agree_hold(words[source]) - 1e-9 for source, h in live.items()):
            acting = next(iter(live))
        if acting is None:
            acting = next((source for source, h in live.items() if h >= self.alone_hold - 1e-9), None)
        if acting is not None:
            self.reported = words[acting]
        return acting

    def _agree_hold(self, word: str) -> float:
        """How long both sources must carry this stop (the first of ``STOP_STRENGTH`` is the plain stop)."""
        return self.plain_stop_hold if word == STOP_STRENGTH[0] else self.agree_hold

    def _held(self, source: str, word: str | None, audio_time: float) -> float:
        """How long ``source`` has carried ``word`` without a break (0 when it carries none, or just began)."""
        if word is None:
            self._since.pop(source, None)
            return 0.0
        previous = self._since.get(source)
        if previous is None or previous[0] != word:
            self._since[source] = (word, audio_time)
            return 0.0
        return audio_time - previous[1]

    def withholds(self, text: str) -> bool:
        """Must a plain partial with this text wait? Yes while its stop word has not acted: the interpreter
        acts on any stop word it is shown, so an unconfirmed one is not shown yet."""
        word = self.stop_word(text) if text else None
        return word is not None and stronger(word, self.reported)
