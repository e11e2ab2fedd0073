"""pocketsphinx on real synthesized speech: the grammar's commands come out as the right intents, other
speech and noise are rejected, stop acts from a partial, and the endpointer closes utterances.

Clips come from flite (recognized well) and espeak-ng (recognized worse: DESIGN.md section 6), through the
real decoders; nothing is mocked. Kept small: the whole module runs in well under a minute.
"""

from __future__ import annotations

import numpy as np
import pytest

from console.errors import UserError
from console.voice import grammar as grammar_module
from console.voice import amount_twins, intents, recognizers
from console.voice.audio import read_wav
from console.voice.listening import decode_samples
from console.voice.recognizers.pocketsphinx_backend import sound_disagreement, word_error_rate
from tests.fixtures.audio import add_noise, finals_of_file, pink_noise, read_clip
from tests.helpers import require_tool
from tests.voice_decoding import decode, grammar, recognizer  # noqa: F401 - fixtures

CLEAR = [  # (sentence, intent name, slots) on the clearest voice: exact matches expected
    ("move the elbow up ten degrees", "jog", {"joint": "elbow", "direction": "up", "degrees": 10}),
    ("open the gripper", "gripper", {"action": "open"}),
    ("go to pose three", "goto_pose", {"pose": "3"}),
    ("slow down", "speed", {"change": "slower"}),
    ("wave", "action", {"name": "wave"}),
]

OUT_OF_GRAMMAR = [
    "what is the weather like today", "please call my mother", "the quick brown fox jumps over the lazy dog",
    "remind me tomorrow morning", "how much does it cost", "turn on the kitchen lights",
]


def intents_of(events):
    """What the arm would be told: stop intents from partials count, as they act at once."""
    return [(e.name, e.slots) for e in events if e.type == "intent"]


@pytest.mark.parametrize("sentence,name,slots", CLEAR)
def test_clear_commands_become_exactly_their_intents(clips, recognizer, grammar, sentence, name, slots):
    events = decode(recognizer, grammar, clips.clip(sentence, "flite:slt"))
    assert intents_of(events) == [(name, slots)], [e.to_json() for e in events if e.type != "partial"]
    final = next(e for e in events if e.type == "final")
    assert 0.5 < final.confidence <= 1.0


def test_most_commands_of_a_sample_are_understood_across_voices_and_speeds(clips, recognizer, grammar):
    sample = grammar.sentences_for_corpus(12, seed=3)
    conditions = [("flite:slt", 1.0, None), ("flite:rms", 1.15, None), ("flite:awb", 0.9, None),
                  ("flite:kal16", 1.0, 20.0)]
    right = wrong = total = 0
    for i, (sentence, expected) in enumerate(sample):
        voice, speed, snr = conditions[i % len(conditions)]
        got = intents_of(decode(recognizer, grammar, clips.clip(sentence, voice, speed, snr, seed=i)))
        total += 1
        right += got == [(expected.name, expected.slots)]
        wrong += bool(got) and got != [(expected.name, expected.slots)]
    assert right / total >= 0.8, f"{right}/{total} right"
    assert wrong <= 1, f"{wrong} wrong intents"


def test_espeak_voices_are_decoded_too(clips, recognizer, grammar):
    """espeak is far from natural speech and recognized much worse than flite (docs/voice.md has the
    figures per voice); this only checks that the path works for a second synthesizer."""
    require_tool("espeak-ng")
    hits = sum(intents_of(decode(recognizer, grammar, clips.clip(s, "espeak:en-us"))) == [(n, sl)]
               for s, n, sl in CLEAR)
    assert hits >= 2


def test_out_of_grammar_speech_is_rejected_not_forced_onto_a_command(clips, recognizer, grammar):
    accepted = []
    for i, sentence in enumerate(OUT_OF_GRAMMAR):
        voice = ("flite:slt", "flite:rms", "flite:awb")[i % 3]
        events = decode(recognizer, grammar, clips.clip(sentence, voice))
        accepted += [(sentence, e.name) for e in events if e.type == "intent" and not e.from_partial]
        assert any(e.type == "rejected" for e in events) or not any(e.type == "final" for e in events)
    assert len(accepted) <= 1, accepted


def test_noise_and_silence_produce_no_intent(clips, recognizer, grammar):
    for path in (clips.noise_only(2.5, -30, seed=1), clips.noise_only(2.5, -20, seed=2), clips.silence(2.0)):
        events = decode(recognizer, grammar, path)
        assert not [e for e in events if e.type == "intent"], [e.to_json() for e in events]


def test_stop_is_acted_on_from_a_partial_before_the_final(clips, recognizer, grammar):
    path = clips.clip("stop", "flite:slt")
    events = decode(recognizer, grammar, path)
    stop = next(e for e in events if e.type == "intent")
    final = next(e for e in events if e.type == "final")
    assert stop.name == "stop" and stop.from_partial
    assert stop.audio_time < final.audio_time
    samples = read_clip(path)
    loud = np.nonzero(np.abs(samples) > 300)[0]
    word_end = loud[-1] / 16000
    assert stop.audio_time - word_end < 0.4  # measured in docs/voice.md; the benchmark checks the 250 ms goal


def test_emergency_stop_from_a_partial(clips, recognizer, grammar):
    events = decode(recognizer, grammar, clips.clip("emergency stop", "flite:rms"))
    first = next(e for e in events if e.type == "intent")
    assert first.name == "emergency_stop" and first.from_partial


def test_partials_grow_while_speaking_and_the_final_comes_at_the_end_of_speech(clips, recognizer, grammar):
    path = clips.clip("move the elbow up ten degrees", "flite:slt")
    recognizer.reset()
    results = []
    samples = read_wav(path)
    for start in range(0, samples.size, 480):
        results.extend(recognizer.accept(samples[start:start + 480]))
    partials = [r for r in results if r.kind == "partial"]
    finals = [r for r in results if r.kind == "final"]
    assert len(partials) >= 3
    assert [p.audio_time for p in partials] == sorted(p.audio_time for p in partials)
    assert len(finals) == 1, "the trailing silence of the clip must close the utterance without a flush"
    final = finals[0]
    assert final.speech_end is not None and final.speech_end < final.audio_time
    assert final.audio_time - final.speech_end < 0.5
    assert partials[-1].audio_time <= final.audio_time


def test_the_detector_counts_the_speakers_silence_frame_by_frame_before_the_utterance_ends(clips):
    """``SpeechFrame.quiet`` (what lets a stop act at the first pause) is 0 while the word is spoken and grows
    by one 30 ms frame at a time in the silence after it, well before the endpointer closes the utterance."""
    from console.voice.recognizers.endpointing import SpeechEnd, SpeechFrame, UtteranceDetector

    samples = read_wav(clips.clip("stop", "flite:slt"))
    events = list(UtteranceDetector().accept(samples))
    frames = [e for e in events if isinstance(e, SpeechFrame)]
    end = next(e for e in events if isinstance(e, SpeechEnd))
    quiet = [round(f.quiet, 3) for f in frames]
    assert 0.0 in quiet
    tail = quiet[len(quiet) - 1 - quiet[::-1].index(0.0):]  # from the last frame of speech on
    assert tail == [round(0.03 * i, 3) for i in range(len(tail))], quiet
    assert tail[-1] >= 0.12  # a pause of STOP_AFTER_PAUSE_S is seen before the utterance ends
    assert frames[-1].audio_time == end.audio_time


def test_two_commands_in_one_stream_are_two_utterances(clips, recognizer, grammar):
    a = read_wav(clips.clip("open the gripper", "flite:slt"))
    b = read_wav(clips.clip("close the gripper", "flite:slt"))
    recognizer.reset()
    events = decode_samples(recognizer, np.concatenate([a, b]), grammar=grammar)
    assert intents_of(events) == [("gripper", {"action": "open"}), ("gripper", {"action": "close"})]


def test_a_missing_dictionary_word_is_a_clear_error():
    class Tiny:
        def to_jsgf(self):
            return "#JSGF V1.0;\ngrammar t;\npublic <c> = frobnicatex now;\n"

        def vocabulary(self):
            return {"frobnicatex", "now"}

        def examples(self, n=None, seed=0):
            return [("frobnicatex now", None)]

    with pytest.raises(UserError, match="frobnicatex"):
        recognizers.create("pocketsphinx", Tiny())


def test_unknown_backend_and_missing_vosk_model_say_what_to_do(grammar, monkeypatch):
    with pytest.raises(UserError, match="pocketsphinx"):
        recognizers.create("whisper", grammar)
    monkeypatch.delenv("VOSK_MODEL_PATH", raising=False)
    with pytest.raises(recognizers.ModelUnavailable, match="--model"):
        recognizers.create("vosk", grammar)


def test_word_error_rate():
    assert word_error_rate("open the gripper", "open the gripper") == 0
    assert word_error_rate("open the gripper", "open gripper") == pytest.approx(1 / 3)
    assert word_error_rate("pose three", "go three") == 0.5
    assert word_error_rate("stop", "") == 1


@pytest.mark.parametrize("sentence,second,name", [("undo", "and you", "undo"), ("do it", "to it", "confirm")])
def test_a_second_opinion_that_spells_the_same_sounds_otherwise_agrees(clips, recognizer, grammar, sentence,
                                                                       second, name):
    """flite slt's "undo" is "and you" to the n-gram decoder, "do it" is "to it": one word against two, so the
    word error rate calls it disagreement, though both decoders heard the same phones. Refused before
    (MAX_SOUND_DISAGREEMENT), understood now."""
    events = decode(recognizer, grammar, clips.clip(sentence, "flite:slt"))
    final = next(e for e in events if e.type == "final")
    assert intents_of(events) == [(name, {})], [e.to_json() for e in events if e.type != "partial"]
    assert final.confidence > 0.5
    details = {"ngram_text": second}
    assert recognizer._rejection(sentence, details) is None
    assert details["sound_disagreement"] <= recognizer.max_sound_disagreement < details["disagreement"]


def test_alike_sounds_do_not_agree_when_the_second_opinion_is_another_command(recognizer):
    """Two decoders that heard two commands disagree however alike they sound; and sounds far apart stay
    a disagreement whatever the words."""
    assert sound_disagreement("microphone off", "microphone on") <= recognizer.max_sound_disagreement
    assert "second opinion heard 'microphone on'" in recognizer._rejection("microphone off",
                                                                          {"ngram_text": "microphone on"})
    assert sound_disagreement("open the gripper", "the claw you repeat") > recognizer.max_sound_disagreement
    assert recognizer._rejection("open the gripper", {"ngram_text": "the claw you repeat"}) is not None
    assert sound_disagreement("undo", "and you") == pytest.approx(1 / 4)  # AH N D UW -> AH N D Y UW
    assert sound_disagreement("stop", "") == 1


def test_zero_padded_and_noisy_files_decode_alike(clips, recognizer, grammar):
    """Exact digital zeros around speech hurt pocketsphinx (DESIGN.md 6): the detector adds a floor."""
    clean = read_clip(clips.clip("close the gripper", "flite:slt"))
    padded = np.concatenate([np.zeros(16000, np.int16), clean, np.zeros(16000, np.int16)])
    floor = (pink_noise(padded.size, 5) * 30).astype(np.int16) + padded
    for signal in (padded, floor, add_noise(padded, 25.0, seed=4)):
        recognizer.reset()
        events = decode_samples(recognizer, signal, grammar=grammar)
        assert [e.text for e in events if e.type == "final"] == ["close the gripper"]
        assert intents_of(events) in ([], [("gripper", {"action": "close"})])  # rejected at worst, never wrong


def test_every_stop_word_of_the_grammar_is_in_the_dictionary(grammar):
    # a stop word pocketsphinx cannot say could never stop the arm by voice
    for text in ("stop", "emergency stop", "e stop", "abort"):
        assert intents.stop_word(text) is not None
        assert text.split()[-1] in grammar.vocabulary()
    for words in grammar.stop_words.values():
        assert {w for phrase in words for w in phrase.split()} <= grammar.vocabulary()


async def test_the_async_pipeline_decodes_a_file_in_a_worker_thread(clips, recognizer, grammar):
    from console.voice.audio import WavSource
    from console.voice.listening import listen

    recognizer.reset()
    path = clips.clip("open the gripper", "flite:slt")
    events = [e async for e in listen(WavSource(path), recognizer, grammar)]
    assert [(e.name, e.slots) for e in events if e.type == "intent"] == [("gripper", {"action": "open"})]
    recognizer.reset()
    strict = [e async for e in listen(WavSource(path), recognizer, grammar, min_confidence=1.01)]
    rejected = [e for e in strict if e.type == "rejected"]
    assert rejected and "min_confidence" in rejected[0].reason
    assert not [e for e in strict if e.type == "intent"]


USER_STOP_GRAMMAR = '[stop_words]\nstop = ["cease"]\n\n[[intents.stop]]\nsentences = ["cease [now]"]\n'


async def test_listen_acts_on_a_stop_word_from_the_users_grammar_in_a_partial(clips, tmp_path):
    """Issue 10: ``listen`` checked partials against the built-in stop words only, so a stop word added by the
    user's grammar file stopped nothing until the final. Real audio, the real recognizer and ``listen()``: the
    stop comes from a partial, before the final, and the final does not repeat it."""
    from console.voice.audio import WavSource
    from console.voice.listening import listen

    mine = tmp_path / "mine.toml"
    mine.write_text(USER_STOP_GRAMMAR, encoding="utf-8")
    users = grammar_module.load_grammar(grammar_module.user_grammar_files([mine]))
    recognizer = recognizers.create("pocketsphinx", users)
    events = [e async for e in listen(WavSource(clips.clip("cease", "flite:slt")), recognizer, users)]
    stops = [e for e in events if e.type == "intent"]
    final = next(e for e in events if e.type == "final")
    assert [(e.name, e.from_partial) for e in stops] == [("stop", True)], [e.to_json() for e in events]
    assert events.index(stops[0]) < events.index(final) and stops[0].audio_time < final.audio_time


def _verdicts(events):
    """Everything a clip's decoding decided: finals with their scores' outcome, intents and rejections."""
    return [(e.type, e.text, getattr(e, "name", None), getattr(e, "slots", None), getattr(e, "reason", None))
            for e in events if e.type in ("final", "intent", "rejected")]


def test_a_verdict_does_not_depend_on_the_utterances_decoded_before_it(clips, grammar):
    """Acceptance F3: "the weather is lovely in spring" was rejected alone but accepted as `status` after ten
    commands, because the decoders' live cepstral mean carried over. Now every utterance starts from the same
    mean, so the same clip gets the same words and verdict, fresh or after a run of commands."""
    junk = clips.clean("the weather is lovely in spring", "espeak:en-us")
    commands = [clips.clean(text, voice) for text in ("open the gripper", "turn the base left thirty degrees",
                                                      "go to pose one", "move up two centimeters", "status")
                for voice in ("espeak:en-us", "flite:rms")]
    fresh = recognizers.create("pocketsphinx", grammar)
    alone = _verdicts(decode(fresh, grammar, junk))
    assert alone and not [v for v in alone if v[0] == "intent"]
    used = recognizers.create("pocketsphinx", grammar)
    first_pass = [_verdicts(decode(used, grammar, path)) for path in commands]
    assert _verdicts(decode(used, grammar, junk)) == alone
    # ... and the commands too: decoded again after the junk and each other, they get the same verdicts
    assert [_verdicts(decode(used, grammar, path)) for path in commands] == first_pass


def test_without_the_cmn_prior_history_changes_the_decoding(clips, grammar):
    """The test above must be able to fail: with the per-utterance reset off, the decoder's cepstral mean after
    a run of commands differs from a fresh one (what made the verdicts drift)."""
    drifting = recognizers.create("pocketsphinx", grammar, cmn_prior=None)
    start = drifting.decoders["grammar"].get_cmn()
    for text in ("open the gripper", "turn the base left thirty degrees", "go to pose one"):
        decode(drifting, grammar, clips.clean(text, "espeak:en-us"))
    assert drifting.decoders["grammar"].get_cmn() != start


def test_an_amount_the_second_opinion_heard_differently_is_rejected_naming_both_readings():
    from console.voice import intents
    from console.voice.recognizers.pocketsphinx_backend import amount_disagreement

    reason = amount_disagreement("raise the shoulder fifty two degrees", "raise the shoulder fifteen degrees",
                                 intents.parse)
    assert reason is not None and "'fifty two' or 'fifteen'" in reason
    assert "'centimeters' or 'millimeters'" in amount_disagreement(
        "move up two centimeters", "move up two millimeters", intents.parse)
    assert "'left' or 'right'" in amount_disagreement(
        "turn the base left thirty degrees", "turn the base right thirty degrees", intents.parse)
    # the same command in other words, or other words around the same amount: no objection
    assert amount_disagreement("raise the shoulder fifteen degrees", "bring the shoulder up fifteen degrees",
                               intents.parse) is None
    assert amount_disagreement("turn the base right forty five degrees", "to the base right forty five degrees",
                               intents.parse) is None
    # commands without an amount are left to the word-error-rate agreement
    assert amount_disagreement("open the gripper", "open a gripper", intents.parse) is None


def test_a_second_opinion_that_is_another_command_refuses_the_final_however_close_the_words(recognizer):
    """flite slt at 20 dB with a profile: the grammar heard "play the sequence thirteen", the n-gram "... routine".
    One word in four differs, within the word error rate's limit, and the arm would have played the wrong
    sequence. Close words of another command, or of the same command, are judged as before."""
    from console.voice import intents
    from console.voice.recognizers.pocketsphinx_backend import command_disagreement

    reason = command_disagreement("play the sequence thirteen", "play the sequence routine", intents.parse)
    assert reason is not None and "'thirteen' or 'routine'" in reason
    assert command_disagreement("open the gripper", "open a gripper", intents.parse) is None  # the same intent
    assert command_disagreement("turn the base right forty five degrees", "to the base right forty five degrees",
                                intents.parse) is None  # the n-gram's words are no command
    assert command_disagreement("go home", "", intents.parse) is None  # left to the agreement check
    details = {"ngram_text": "play the sequence routine", "phone_gap": 0.0}
    assert recognizer._rejection("play the sequence thirteen", details) == reason  # the recognizer applies it
    assert recognizer._rejection("play the sequence routine", dict(details)) is None


AMOUNT_CLIPS = [  # espeak-ng en-us at 140 words/min: the acceptance check's voice (F1)
    ("raise the shoulder fifteen degrees", ("jog", {"joint": "shoulder", "direction": "up", "degrees": 15})),
    ("lower the elbow twenty degrees", ("jog", {"joint": "elbow", "direction": "down", "degrees": 20})),
    ("move left three centimeters", ("move", {"direction": "left", "mm": 30})),
    ("turn the base right forty five degrees", ("jog", {"joint": "base", "direction": "right", "degrees": 45})),
]


@pytest.mark.parametrize("sentence,expected", AMOUNT_CLIPS)
def test_the_arm_is_never_told_an_amount_that_was_not_said(clips, recognizer, grammar, sentence, expected):
    """Acceptance F1: "fifteen" came out as "fifty two" with confidence 0.92 and the shoulder moved 52 degrees.
    Rejection is allowed (the user repeats); another motion is not. An intent that carries a read-back
    question offering what was said ("did you say fifty two, not fifteen?") moves nothing until the operator
    says yes: espeak's "-teen" is heard as "-ty (two)" by both decoders, so asking is the only safe answer.
    Stop words from partials are the safe error and are not motions."""
    events = decode(recognizer, grammar, clips.clean(sentence, "espeak:en-us", 140 / 165))
    said = [w for w in sentence.split() if w in amount_twins.TEENS + amount_twins.TENS]
    motions = [(e.name, e.slots) for e in events if e.type == "intent" and e.name not in ("stop", "emergency_stop")
               and not (e.check and said and f"not {said[0]}" in e.check)]
    assert all(m == expected for m in motions), (motions, [e.to_json() for e in events if e.type != "partial"])


def test_fifteen_heard_as_fifty_two_is_read_back_before_it_moves(clips, recognizer, grammar):
    """The F1 clip itself: whatever the recognizer makes of it, a jog by another amount asks first."""
    events = decode(recognizer, grammar, clips.clean("raise the shoulder fifteen degrees", "espeak:en-us", 140 / 165))
    jogs = [e for e in events if e.type == "intent" and e.name == "jog"]
    assert jogs, [e.to_json() for e in events if e.type != "partial"]
    for jog in jogs:
        assert jog.slots["degrees"] == 15 or "not fifteen" in (jog.check or ""), jog.to_json()
        assert jog.check, "a spoken amount with a twin is always read back"


def _finals_with_scores(recognizer, path):
    """Each final's words and the decoders' raw scores: equal only when the features were equal."""
    return [(r.text, r.rejected, r.details.get("frames"), r.details.get("grammar_score"),
             r.details.get("phone_score"), r.details.get("ngram_text")) for r in finals_of_file(recognizer, path)]


def test_an_utterance_decodes_the_same_after_a_different_one(clips, grammar):
    """The front end's noise estimate (``remove_noise``) is reset per utterance like the cepstral mean: the same
    clip, decoded fresh, after another clip, and again, gets the same hypotheses and the same scores."""
    clip = clips.clean("open the gripper", "espeak:en-us")
    other = clips.clean("turn the base left thirty degrees", "espeak:en-us")
    fresh = _finals_with_scores(recognizers.create("pocketsphinx", grammar), clip)
    used = recognizers.create("pocketsphinx", grammar)
    _finals_with_scores(used, other)
    assert fresh and _finals_with_scores(used, clip) == fresh
    assert _finals_with_scores(used, clip) == fresh


def test_without_the_noise_reset_history_changes_the_scores(clips, grammar):
    """The test above must be able to fail: with the reset off, the clip after another one scores differently."""
    clip = clips.clean("open the gripper", "espeak:en-us")
    other = clips.clean("turn the base left thirty degrees", "espeak:en-us")
    fresh = _finals_with_scores(recognizers.create("pocketsphinx", grammar, fresh_features=False), clip)
    used = recognizers.create("pocketsphinx", grammar, fresh_features=False)
    _finals_with_scores(used, other)
    assert _finals_with_scores(used, clip) != fresh


def test_the_reinit_feat_fallback_also_forgets_the_noise_estimate(clips, grammar):
    """Where the binding has no ``start_stream`` the front end is rebuilt instead: the same outcome."""
    clip = clips.clean("open the gripper", "espeak:en-us")
    other = clips.clean("turn the base left thirty degrees", "espeak:en-us")
    fresh = _finals_with_scores(recognizers.create("pocketsphinx", grammar), clip)
    used = recognizers.create("pocketsphinx", grammar, fresh_features=False)
    _finals_with_scores(used, other)

    class NoStartStream:  # the real decoder, seen through a binding that lacks start_stream
        def __init__(self, decoder):
            self._decoder = decoder

        def __getattr__(self, name):
            if name == "start_stream":
                raise AttributeError(name)
            return getattr(self._decoder, name)

    used.decoders = {name: NoStartStream(d) for name, d in used.decoders.items()}
    used.fresh_features = True
    assert _finals_with_scores(used, clip) == fresh


def test_the_agreement_checks_read_the_users_own_commands(tmp_path):
    """A command from the user's grammar file, with an amount the second opinion heard otherwise, is refused
    like a built-in one. The agreement and amount checks parse with the recognizer's grammar: with the
    built-in one (as before) the user's sentence was no command at all, so the amount was never checked."""
    path = tmp_path / "mine.toml"
    path.write_text('[[intents.jog]]\nslots = { joint = "base", direction = "left" }\n'
                    'sentences = ["spin [it] {degrees} degrees"]\n', encoding="utf-8")
    mine = recognizers.create("pocketsphinx", grammar_module.load_grammar([path]))
    heard, second = "spin it thirty degrees", "spin it forty degrees"
    assert word_error_rate(heard, second) <= mine.max_disagreement  # close enough to pass as agreement
    reason = mine._rejection(heard, {"ngram_text": second})
    assert reason is not None and "'thirty' or 'forty'" in reason
    assert mine._rejection(heard, {"ngram_text": heard}) is None
