"""pocketsphinx: the embedded default recognizer (US English model inside the wheel, no download).

Three decoders listen to the same utterance (each is cheap: a grammar search decodes at about 0.04 of real
time and the three together use about 60 MB):

- the **grammar** decoder (JSGF from the command grammar, ``bestpath=False`` because the default lattice
  rescoring returned strings that are not in the grammar) gives the command and the partial hypotheses;
- the **n-gram** decoder, an LM built from the same command sentences (``pocketsphinx.lm.ArpaBoLM`` with
  ``add_start=True``), is the second opinion: it can say word sequences the grammar cannot, so when the
  speaker said something else it usually disagrees, while a grammar decoder alone forces any sound onto the
  nearest command. It runs without the flat-lexicon second pass (``fwdflat=False``): that pass re-searched
  the whole utterance at its end, 40-120 ms of the end-of-speech latency, and gave the second opinion no
  measurable edge (docs/voice.md, "Latency");
- the **phone loop** decoder (free phone recognition) scores the audio with no word constraints at all; how
  much worse the grammar's best path scores per frame is a measure of how badly the audio fits any command.

A final is accepted when the two word decoders agree on the intent (their words are close, or differ only in
spelling the same sounds: ``heard_alike``; and where the n-gram's words are a command, it is the same one:
``command_disagreement``) and the grammar's score per frame is within ``max_phone_gap`` of the phone loop's
(tuned on the benchmark corpus, see docs/voice.md); a command with an amount also needs the n-gram to have
heard the same amount (``amount_disagreement``). Anything
else comes back as a final with ``rejected`` set. Every utterance starts from the same cepstral mean
(``CMN_PRIOR``) and a fresh noise estimate (``forget_noise_estimate``), so no verdict depends on what was
decoded before. Stop words are different: they act from partials, before the utterance ends, reported as
a partial once ``StopGuard`` (stop_guard.py) lets them: when both word decoders have carried the stop for
``STOP_HOLD_S`` (a plain "stop" ``PLAIN_STOP_HOLD_S``), one alone for ``STOP_HOLD_ALONE_S``, one whose
whole hypothesis is a stop command once the speaker has paused for ``STOP_AFTER_PAUSE_S``, or the
utterance ends with it; a safety word must not depend on one fragile path, but a stop word one decoder only
passes through ("start recording" as "stop it") is no stop. Until then a grammar partial with the stop word
is held back (the interpreter acts on any stop word it is shown). From the n-gram decoder only when its whole
hypothesis is a stop command (it wandered through "stop" inside other sentences: 6 of 9 false stops).
"""

from __future__ import annotations

import io
import math
import os
import tempfile
import warnings
from typing import Any

import numpy as np

from console.voice.amount_twins import AMOUNT_SLOTS
from console.voice.recognizers import ModelUnavailable, SpeechResult
from console.voice.recognizers.stop_guard import StopGuard, stop_command_test
from console.voice.recognizers.endpointing import (VAD_WINDOW_S, SpeechEnd, SpeechFrame, SpeechStart,
                                                     UtteranceDetector)

GRAMMAR, NGRAM, PHONES = "grammar", "ngram", "phones"

STOP_HOLD_S = 0.03
"""A stop acts from a partial once both word decoders have carried it this long (``StopGuard``): two 30 ms
frames. On the stop benchmark this removed every false stop left after "halt" went, for about 30 ms."""

PLAIN_STOP_HOLD_S = 0.09
"""... but a plain "stop" (not an emergency stop) must be carried by both for three frames: it begins like
"start", and both decoders carried "stop" for 60 ms in the vowel of "start recording" (flite rms and espeak
en-gb-scotland with a profile, flite awb without). On the stop benchmark (7 voices, 66 command and 12 stop
clips each, with and without a profile) this removed the last clean false stops from partials and lost no
stop that was said, clean or at 20 dB, for 14 ms more latency (p95). The emergency words keep
``STOP_HOLD_S``: held as long, "abort abort" was missed at 20 dB on four voices. Figures: docs/voice.md,
"Stop hold per word"."""

STOP_HOLD_ALONE_S = 0.6
"""... or once one word decoder alone has carried it this long (the n-gram missed "please e stop"). The longest
false stop of one decoder measured was 0.54 s (grammar: "start recording" as "stop it")."""

STOP_AFTER_PAUSE_S = 0.12
"""... or once a word decoder's whole hypothesis is a stop command and the speaker has been silent this long
(four 30 ms frames of the voice-activity detector): a stop only one decoder heard waited for the end of the
utterance, 0.27-0.32 s after the word (most stops of the espeak accents without a profile). On the stop
benchmark's decodings (7 voices x 66 command and 12 stop clips, with and without a profile, clean and 20 dB)
it added no false stop and brought stop latency p95 from 270 to 180 ms clean; 90 ms of silence gave 159 ms,
but a person pauses inside a command more often than these voices do. Figures: docs/voice.md, "Stop at the
first pause"."""

DEFAULT_MAX_PHONE_GAP = 0.15
"""Accept a final only if log(phone-loop score) - log(grammar score) is at most this.

In-grammar speech scores about as well under the grammar as under free phones (gap <= 0.1); other speech
fits the grammar worse (gap 0.1-0.6). Alone it cut false accepts on out-of-grammar speech from 72 % to 39 %;
with the disagreement limit below it mostly guards against noise. 0.2 until every utterance started from the
same cepstral mean (``CMN_PRIOR``); since then 0.2 let 3 % of out-of-grammar sentences through and 0.15 2 %,
at the same accuracy (5 voices x 30 commands, clean and 20 dB). Curve: docs/voice.md.
"""


DEFAULT_MAX_DISAGREEMENT = 0.34
"""Accept a final only if the n-gram decoder's words differ from the grammar's by at most this word error
rate (or mean the same intent). On the benchmark corpus: exact agreement 85.2 % clean accuracy / 0.4 % false
accepts; 0.34 -> 88.3 % / 0.8 %; 0.5 -> 89.5 % / 4.8 %; no limit 92 % / 39 %."""

MAX_SOUND_DISAGREEMENT = 0.25
"""... or their words differ but their sounds do not: the n-gram's words are no command of the grammar and
their phones (the dictionary's first pronunciation of each word) differ from the grammar's by at most this
phone error rate (``heard_alike``). "undo" / "and you", "do it" / "to it", "stop that" / "top that": both
decoders heard the same sounds and only spelled them differently, which the word rate took for two different
utterances. Chosen on the enrollment benchmark's stored finals of the five tuning voices (0.25: clean 90.5 ->
91.5 % without a profile, 98.0 -> 98.5 % with one; 20 dB 72.5 -> 74.0 %, 80.5 -> 82.5 %; no wrong intent
added; 0.3 added one), then checked on the two accents no threshold was chosen on: with a profile clean
88.8 -> 92.5 %, 20 dB 68.8 -> 73.8 %, no wrong motion and no false accept added (0.3 added one of each).
Out-of-grammar speech and noise: 0 of 140 and 0 of 63 accepted, as before. docs/voice.md, "Second opinion:
words that differ, sounds that do not"."""

CMN_PRIOR = "57.30,-1.67,3.20,10.17,-2.66,-0.33,0.17,-4.37,-2.17,-3.34,2.18,0.64,0.31"
"""Cepstral mean every utterance starts from, so no utterance depends on the ones before it.

pocketsphinx normalises features by a *live* cepstral mean that it updates from what it has heard and
carries from one utterance to the next, and only after about 500 frames (5 s) inside one: a command is in
practice decoded with the mean left by the previous utterances. That made verdicts depend on history: an
out-of-grammar sentence rejected alone was accepted as ``status`` after ten commands (acceptance F3), and a
fresh recognizer refused commands it accepted later. ``reset()`` cannot undo it, so every decoder's mean is
set to this prior at the start of every utterance. The value is the mean the decoders converged to on
12 commands x 5 synthetic voices (flite slt/rms/awb/kal16, espeak-ng) x clean, 20 and 10 dB SNR (commands
50-62 of the corpus, not the tuning subset); the model's own initial value (40,3,-1,0,...) fits none of them,
and the clean-only mean (C0 49.7 against 58.7 at 20 dB) cost 10 points at 20 dB on the tuning subset. A
whole-utterance (batch) mean would adapt to each speaker and room but means decoding every utterance twice
(0.9 s for three decoders here), too slow for the latency goal."""

# AMOUNT_SLOTS (console/voice/amount_twins.py): a command carrying one is accepted only when the n-gram decoder
# heard the same amount, not just a similar sentence: misheard numbers ("fifteen" as "fifty two") were most of
# the wrong intents, and the word-error-rate agreement let them through (one word in five differs). On the
# full benchmark dump: clean wrong intents 2.7 % -> 1.5 %, accuracy 88.3 % -> 85.7 %. Pose names are not
# included: the same rule on them cost 1.7 points at 20 dB SNR and removed no wrong intent on that corpus.
# What both decoders mishear alike (the -teen/-ty twins) is read back by the interpreter instead.

AMOUNT_UNITS = ("degree", "milli", "centi", "percent", "inch")
"""Word beginnings of the units an amount is spoken in ("two centimeters" is not "two millimeters")."""

N_EXAMPLES = 4000
"""Command sentences the n-gram LM is estimated from (sampled from the grammar; all of them when fewer)."""


_PRONUNCIATIONS: dict[str, list[str]] | None = None


def pronunciations() -> dict[str, list[str]]:
    """The CMU dictionary shipped in the wheel, word -> lines (alternates included); read once."""
    global _PRONUNCIATIONS
    if _PRONUNCIATIONS is None:
        from pocketsphinx import get_model_path

        table: dict[str, list[str]] = {}
        with open(get_model_path("en-us/cmudict-en-us.dict"), encoding="utf-8") as dictionary:
            for line in dictionary:
                head = line.split(" ", 1)[0]
                table.setdefault(head.split("(")[0], []).append(line.rstrip("\n"))
        _PRONUNCIATIONS = table
    return _PRONUNCIATIONS


def write_dictionary(words: set[str], path: str) -> list[str]:
    """Write a dictionary of just ``words`` (loading 134k words per decoder took a second each); return
    the words that have no pronunciation."""
    table = pronunciations()
    missing = sorted(w for w in words if w not in table)
    with open(path, "w", encoding="utf-8") as out:
        for word in sorted(words):
            for line in table.get(word, []):
                out.write(line + "\n")
    return missing


def _decoder(model_path: str | None, **options: Any):
    from pocketsphinx import Decoder

    config: dict[str, Any] = {"lm": None, "loglevel": "FATAL", **options}
    if model_path:
        config["hmm"] = model_path
    try:
        return Decoder(**config)
    except (RuntimeError, ValueError) as err:
        raise ModelUnavailable(f"pocketsphinx could not load its model ({err}); reinstall it with "
                               "`pip install --force-reinstall pocketsphinx`") from None


def forget_noise_estimate(decoder: Any) -> None:
    """Reset the feature extractor's noise estimate, so an utterance's cepstra do not depend on earlier ones.

    With ``remove_noise`` (the model's default) the front end keeps a running estimate of the noise spectrum
    and carries it from one utterance to the next: the same clip decoded after another one got cepstra up to
    9.4 apart in c0 and different scores (DESIGN.md section 6). ``set_cmn`` does not touch it and
    ``reinit_feat`` rebuilds the front end but also the cepstral mean. ``start_stream`` resets exactly the
    noise statistics and the pre-emphasis history, in about 45 us a decoder (a fresh decoder would cost
    about 0.05 s each, three per utterance). pocketsphinx 5.1 calls it "deprecated and unnecessary": it is
    necessary here, so the warning is silenced, and a binding without it falls back to ``reinit_feat``.
    """
    start_stream = getattr(decoder, "start_stream", None)
    if start_stream is None:
        decoder.reinit_feat()
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        start_stream()


def _normalize(text: str) -> str:
    """Hypothesis text without filler markers and alternate-pronunciation suffixes ("the(2)")."""
    words = []
    for word in text.split():
        if word.startswith(("<", "[")):
            continue
        words.append(word.split("(")[0])
    return " ".join(words)


def command_sentences(grammar: Any, n: int = N_EXAMPLES) -> list[str]:
    """The n-gram's training text: a fixed sample of the grammar's sentences (fillers included)."""
    return sorted({sentence for sentence, _ in grammar.examples(n, seed=0)})


def build_ngram_arpa(sentences: list[str]) -> str:
    """A trigram ARPA LM of the command sentences; ``add_start`` gives it the <s> </s> context it needs."""
    from pocketsphinx.lm import ArpaBoLM

    lm = ArpaBoLM(text="\n".join(sentences) + "\n", add_start=True)
    lm.compute()
    out = io.StringIO()
    lm.write(out)
    return out.getvalue()


class PocketsphinxRecognizer:
    """Grammar decoding with an n-gram and a phone-loop second opinion; see the module docstring."""

    backend = "pocketsphinx"

    def __init__(self, grammar: Any, model_path: str | None = None, *,
                 max_phone_gap: float | None = DEFAULT_MAX_PHONE_GAP,
                 max_disagreement: float | None = DEFAULT_MAX_DISAGREEMENT,
                 vad_mode: int = 2, vad_window: float = VAD_WINDOW_S, partial_every: int = 1,
                 decoder_options: dict[str, Any] | None = None, cmn_prior: str | None = CMN_PRIOR,
                 fresh_features: bool = True, profile: str | None = None,
                 profiles_root: str | None = None, stop_hold: float = STOP_HOLD_S,
                 stop_hold_alone: float = STOP_HOLD_ALONE_S, plain_stop_hold: float | None = PLAIN_STOP_HOLD_S,
                 stop_after_pause: float | None = STOP_AFTER_PAUSE_S,
                 max_sound_disagreement: float | None = MAX_SOUND_DISAGREEMENT) -> None:
        self.grammar = grammar
        self.cmn_prior = cmn_prior
        self.fresh_features = fresh_features
        self.decoder_options = dict(decoder_options or {})
        self.profile: str | None = None  # the voice profile in use
        self.profile_problem: str | None = None  # why the profile asked for is not in use (one line)
        self.max_phone_gap = max_phone_gap
        self.max_disagreement = max_disagreement
        self.max_sound_disagreement = max_sound_disagreement
        self.require_agreement = max_disagreement is not None
        self.partial_every = max(1, partial_every)
        self.detector = UtteranceDetector(vad_mode=vad_mode, window=vad_window)
        self.decoders: dict[str, Any] = {}
        sentences = command_sentences(grammar) if self.require_agreement else []
        words = {w.lower() for w in grammar.vocabulary()} | {w for s in sentences for w in s.split()}
        with tempfile.TemporaryDirectory(prefix="armconsole-ps-") as tmp:
            dictionary = os.path.join(tmp, "commands.dict")
            missing = write_dictionary(words, dictionary)
            if missing and not model_path:
                raise ModelUnavailable(
                    "the pocketsphinx dictionary has no pronunciation for: " + ", ".join(missing)
                    + "; use other words in your grammar file (or a vosk model, whose vocabulary differs)")
            self._build_with_profile(grammar, sentences, model_path, dictionary, tmp, profile, profiles_root)

        self._stop_word = _stop_word_detector(grammar)
        self._parse = _intent_parser(grammar)
        self._stop_guard = StopGuard(self._stop_word, stop_hold, stop_hold_alone, plain_stop_hold, stop_after_pause,
                                     is_stop_command=stop_command_test(self._parse), whole_only={NGRAM})
        self._frames = 0
        self._last_partial = ""
        self._vad = (vad_mode, vad_window)

    def _build_with_profile(self, grammar: Any, sentences: list[str], model_path: str | None, dictionary: str,
                            tmp: str, profile: str | None, profiles_root: str | None) -> None:
        """The decoders with the voice profile's adaptation, or, when it cannot be used, with the base model
        and ``profile_problem`` saying which file is wrong and how: a bad profile must stop nothing."""
        base = dict(self.decoder_options)
        if profile:
            adaptation = self._profile_options(profile, model_path, profiles_root)
            if adaptation is not None:
                self.decoder_options = {**base, **adaptation}
                try:
                    self._build_decoders(grammar, sentences, model_path, dictionary, tmp)
                    self.profile = profile
                    return
                except ModelUnavailable as err:
                    files = " and ".join(adaptation.values())
                    self.profile_problem = f"{files}: pocketsphinx cannot load it ({err}); using the base model"
                    self.decoders = {}
                    self.decoder_options = base
        self._build_decoders(grammar, sentences, model_path, dictionary, tmp)

    def _profile_options(self, profile: str, model_path: str | None,
                         profiles_root: str | None) -> dict[str, str] | None:
        from pathlib import Path

        from console.voice import profiles
        from console.voice.recognizers.sphinx_adaptation import model_identity

        try:
            if model_path:
                raise profiles.ProfileError(f"voice profile {profile!r} adapts the built-in model, not {model_path}")
            resolved = profiles.resolve(profile, model_identity(), Path(profiles_root) if profiles_root else None)
        except profiles.ProfileError as err:
            self.profile_problem = f"{err}; using the base model"
            return None
        return resolved.decoder_options()

    def _build_decoders(self, grammar: Any, sentences: list[str], model_path: str | None,
                        dictionary: str, tmp: str) -> None:
        from pocketsphinx import NGramModel, get_model_path

        grammar_decoder = _decoder(model_path, bestpath=False, dict=dictionary, **self.decoder_options)
        try:
            grammar_decoder.add_jsgf_string(GRAMMAR, grammar.to_jsgf())
        except (RuntimeError, ValueError) as err:
            raise ModelUnavailable(f"the command grammar does not compile to JSGF: {err}") from None
        grammar_decoder.activate_search(GRAMMAR)
        self.decoders[GRAMMAR] = grammar_decoder

        if self.require_agreement:
            ngram_decoder = _decoder(model_path, fwdflat=False, dict=dictionary, **self.decoder_options)
            arpa = os.path.join(tmp, "commands.arpa")
            with open(arpa, "w", encoding="utf-8") as out:
                out.write(build_ngram_arpa(sentences))
            ngram_decoder.add_lm(NGRAM, NGramModel(ngram_decoder.config, ngram_decoder.logmath, arpa))
            ngram_decoder.activate_search(NGRAM)
            self.decoders[NGRAM] = ngram_decoder

        if self.max_phone_gap is not None:
            phone_decoder = _decoder(model_path, dict=dictionary, **self.decoder_options)
            phone_lm = None if model_path else get_model_path("en-us/en-us-phone.lm.bin")
            phone_decoder.add_allphone_file(PHONES, phone_lm)
            phone_decoder.activate_search(PHONES)
            self.decoders[PHONES] = phone_decoder

    # -- the Recognizer protocol -------------------------------------------------------------------------

    @property
    def in_speech(self) -> bool:
        """An utterance is open (the endpointer heard its start and not yet its end): audio_gaps needs it."""
        return self.detector.in_speech

    def accept(self, samples: np.ndarray) -> list[SpeechResult]:
        results: list[SpeechResult] = []
        for event in self.detector.accept(samples):
            results.extend(self._handle(event))
        return results

    def flush(self) -> list[SpeechResult]:
        results: list[SpeechResult] = []
        for event in self.detector.flush():
            results.extend(self._handle(event))
        return results

    def reset(self) -> None:
        if self.detector.in_speech:
            for decoder in self.decoders.values():
                decoder.end_utt()
        self.detector = UtteranceDetector(vad_mode=self._vad[0], window=self._vad[1])
        self._last_partial = ""

    # -- one utterance -------------------------------------------------------------------------------------

    def _handle(self, event) -> list[SpeechResult]:
        if isinstance(event, SpeechStart):
            for decoder in self.decoders.values():
                if self.fresh_features:
                    forget_noise_estimate(decoder)  # see forget_noise_estimate
                if self.cmn_prior is not None:
                    decoder.set_cmn(self.cmn_prior)  # no memory of earlier utterances: see CMN_PRIOR
                decoder.start_utt()
            self._frames = 0
            self._last_partial = ""
            self._stop_guard.start()
            return []
        if isinstance(event, SpeechFrame):
            data = event.samples.tobytes()
            for decoder in self.decoders.values():
                decoder.process_raw(data)
            self._frames += 1
            if self._frames % self.partial_every == 0:
                return self._partials(event.audio_time, event.quiet)
            return []
        if isinstance(event, SpeechEnd):
            return self._final(event)
        return []

    def _hyp_text(self, name: str) -> str:
        decoder = self.decoders.get(name)
        hyp = decoder.hyp() if decoder is not None else None
        return _normalize(hyp.hypstr) if hyp is not None else ""

    def _partials(self, audio_time: float, quiet: float = 0.0) -> list[SpeechResult]:
        results = []
        stop = self._stop_from_any(audio_time, quiet=quiet)
        text = self._hyp_text(GRAMMAR)
        if text and text != self._last_partial and not self._stop_guard.withholds(text):
            self._last_partial = text
            results.append(SpeechResult("partial", text, 0.5, audio_time))
            if stop is not None and stop.text == text and stop.details["decoder"] == GRAMMAR:
                stop = None  # the grammar partial just emitted already carries it
        if stop is not None:
            results.append(stop)
        return results

    def _stop_from_any(self, audio_time: float, final: bool = False, quiet: float = 0.0) -> SpeechResult | None:
        """A stop that ``StopGuard`` lets act now, from either word decoder, reported as a partial (once per
        utterance, again only for a stronger one). From the n-gram only when its whole hypothesis is a stop
        command: it wanders through "stop" inside other sentences. ``quiet``: how long the speaker has been
        silent (``STOP_AFTER_PAUSE_S``)."""
        texts = {name: self._hyp_text(name) for name in (GRAMMAR, NGRAM) if name in self.decoders}
        source = self._stop_guard.hear(texts, audio_time, final, quiet)
        if source is None:
            return None
        return SpeechResult("partial", texts[source], 0.5, audio_time, details={"decoder": source})

    def _final(self, event: SpeechEnd) -> list[SpeechResult]:
        for decoder in self.decoders.values():
            decoder.end_utt()
        results: list[SpeechResult] = []
        stop = self._stop_from_any(event.audio_time, final=True)
        if stop is not None:
            results.append(stop)
        text = self._hyp_text(GRAMMAR)
        details = self._scores()
        details["ngram_text"] = self._hyp_text(NGRAM) if NGRAM in self.decoders else None
        reason = self._rejection(text, details)
        confidence = self._confidence(details, reason)
        results.append(SpeechResult("final", text, confidence, event.audio_time, rejected=reason,
                                    speech_end=event.time, details=details))
        return results

    def _scores(self) -> dict[str, Any]:
        frames = max(1, self.decoders[GRAMMAR].n_frames())
        details: dict[str, Any] = {"frames": frames}
        grammar_hyp = self.decoders[GRAMMAR].hyp()
        details["grammar_score"] = grammar_hyp.score if grammar_hyp is not None else None
        if PHONES in self.decoders:
            phone_hyp = self.decoders[PHONES].hyp()
            details["phone_score"] = phone_hyp.score if phone_hyp is not None else None
            if grammar_hyp is not None and phone_hyp is not None and min(grammar_hyp.score,
                                                                         phone_hyp.score) > 0:
                # The binding hands scores through logmath.exp; their logs are comparable between searches.
                details["phone_gap"] = math.log(phone_hyp.score) - math.log(grammar_hyp.score)
        return details

    def _rejection(self, text: str, details: dict[str, Any]) -> str | None:
        if not text:
            return "nothing in the command grammar matched"
        if self.max_disagreement is not None:
            other = details.get("ngram_text") or ""
            disagreement = word_error_rate(text, other)
            details["disagreement"] = disagreement
            if disagreement > self.max_disagreement and not _same_command(text, other, self._parse):
                sound = details["sound_disagreement"] = sound_disagreement(text, other)
                if not heard_alike(other, sound, self._parse, self.max_sound_disagreement):
                    return f"unsure: the second opinion heard {other!r}" if other else "unsure: no second opinion"
            other_command = command_disagreement(text, other, self._parse)
            if other_command is not None:
                return other_command
            amount = amount_disagreement(text, other, self._parse)
            if amount is not None:
                return amount
        gap = details.get("phone_gap")
        if self.max_phone_gap is not None and gap is not None and gap > self.max_phone_gap:
            return f"the sound fits no command well (phone-loop gap {gap:.2f} > {self.max_phone_gap:.2f})"
        return None

    def _confidence(self, details: dict[str, Any], reason: str | None) -> float:
        """0..1: half from the two decoders' agreement, half from the phone-loop gap (0.5 at the threshold)."""
        agreement = 1.0 - min(1.0, details.get("disagreement", 0.0), details.get("sound_disagreement", 1.0))
        gap = details.get("phone_gap")
        limit = DEFAULT_MAX_PHONE_GAP if self.max_phone_gap is None or self.max_phone_gap > 10 else self.max_phone_gap
        fit = 0.5 if gap is None else 1.0 / (1.0 + math.exp((gap - limit) / 0.05))
        return round(0.5 * agreement + 0.5 * fit, 3)


def word_error_rate(reference: str, hypothesis: str) -> float:
    """Word edits (substitutions, insertions, deletions) from ``reference`` to ``hypothesis`` per reference word."""
    ref, hyp = reference.split(), hypothesis.split()
    row = list(range(len(hyp) + 1))
    for i, word in enumerate(ref, 1):
        diagonal, row[0] = row[0], i
        for j, other in enumerate(hyp, 1):
            diagonal, row[j] = row[j], min(row[j] + 1, row[j - 1] + 1, diagonal + (word != other))
    return row[len(hyp)] / max(1, len(ref))


def sound_disagreement(reference: str, hypothesis: str) -> float:
    """Phone edits from ``reference`` to ``hypothesis`` per reference phone (first pronunciations; a word the
    dictionary lacks counts as one phone of its own)."""
    table = pronunciations()

    def phones(text: str) -> str:
        return " ".join(table[word][0].split(" ", 1)[1] if word in table else word.upper() for word in text.split())

    return word_error_rate(phones(reference), phones(hypothesis))


def heard_alike(other: str, sound: float, parse, max_sound: float | None) -> bool:
    """Do two readings that differ in words say the same sounds: is the second opinion ``other``, ``sound``
    (``sound_disagreement``) from the grammar's reading, within ``max_sound``? Never when it is a command of
    the grammar itself: two decoders that heard two commands disagree, however alike they sound ("microphone
    on" / "microphone off")."""
    if max_sound is None or sound > max_sound or not other or parse is None:
        return False
    return getattr(parse(other), "name", None) is None


def command_disagreement(text: str, other: str, parse) -> str | None:
    """Why ``text`` must not be acted on although its wording is close to the second opinion ``other``: the
    second opinion is a command too, and another one. The word error rate lets one word in three differ, and
    that one word can be the whole command: flite slt at 20 dB, with a profile, "play the sequence routine" came
    out as "... thirteen" from the grammar and "... routine" from the n-gram, and the arm would have played the
    wrong sequence. Two decoders that each heard a different command have not agreed. The reason names both
    readings so the user knows what to repeat. None: no objection."""
    if parse is None or not other or text == other:
        return None
    if getattr(parse(other), "name", None) is None or _same_command(text, other, parse):
        return None
    return _both_readings(text, other)


def amount_disagreement(text: str, other: str, parse) -> str | None:
    """Why ``text`` must not move the arm although its wording is close to the second opinion ``other``:
    it carries an amount (``AMOUNT_SLOTS``) and the second opinion is a different command, or, where it is no
    command at all, differs from it in the number or unit words. The reason names both readings ("did you
    say 'fifty two' or 'fifteen'?") so the user knows what to repeat. None: no objection."""
    if parse is None or text == other:
        return None
    slots = getattr(parse(text), "slots", None)
    if not slots or not AMOUNT_SLOTS & set(slots) or _same_command(text, other, parse):
        return None
    if not other:
        return "unsure of the amount: no second opinion"
    if getattr(parse(other), "name", None) is None and not _amount_words(" ".join(_differing_words(text, other))):
        return None  # "turn" heard as "to": the words around the amount differ, the amount does not
    return _both_readings(text, other)


def _both_readings(text: str, other: str) -> str:
    """The refusal that names where the two readings part, so the user knows what to say again."""
    ours, theirs = _differing_words(text, other)
    return f"unsure: did you say {ours!r} or {theirs!r}? (heard {text!r} and {other!r})"


def _amount_words(text: str) -> bool:
    """Whether ``text`` has a word that is part of an amount: a number (not the glue "a"/"and") or a unit."""
    from console.voice.numbers import NUMBER_WORDS

    return any((word in NUMBER_WORDS and word not in ("a", "and")) or word.startswith(AMOUNT_UNITS)
               for word in text.split())


def _differing_words(a: str, b: str) -> tuple[str, str]:
    """The stretch of words where two readings part, e.g. ("fifty two", "fifteen")."""
    import difflib

    wa, wb = a.split(), b.split()
    blocks = [op for op in difflib.SequenceMatcher(a=wa, b=wb, autojunk=False).get_opcodes() if op[0] != "equal"]
    if not blocks:
        return a, b
    first, last = blocks[0], blocks[-1]
    return " ".join(wa[first[1]:last[2]]) or "nothing", " ".join(wb[first[3]:last[4]]) or "nothing"


def _same_command(a: str, b: str, parse) -> bool:
    """Agreement between two hypotheses: the same words, or two wordings of the same intent."""
    if a == b:
        return True
    if not a or not b or parse is None:
        return False
    ia, ib = parse(a), parse(b)
    return (getattr(ia, "name", None) is not None and getattr(ia, "name", None) == getattr(ib, "name", None)
            and getattr(ia, "slots", None) == getattr(ib, "slots", None))


def _intent_parser(grammar: Any):
    """``text -> Intent | Rejection`` with this recognizer's grammar, the user's files included: the agreement
    and amount checks compare what the two decoders heard as *commands of this grammar* (with the built-in
    one, a user's own command never agreed with itself, and the first final paid for loading it)."""
    try:
        from console.voice import intents
    except ImportError:  # the grammar layer is not there yet: agreement on exact words only
        return None
    own = grammar if hasattr(grammar, "match") else None  # a plain phrase list: the built-in grammar parses
    return lambda text: intents.parse(text, own)


def _stop_word_detector(grammar: Any):
    """The grammar's stop words (the user's files included), as the interpreter hears them."""
    try:
        from console.voice import intents
    except ImportError:
        return lambda text: ("emergency_stop" if "emergency stop" in text
                             else "stop" if "stop" in text.split() else None)
    return lambda text: intents.stop_word(text, grammar)
