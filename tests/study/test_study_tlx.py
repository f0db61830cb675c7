"""NASA-TLX: raw score, rating validation, the console and the pygame questionnaire (headless,
with scripted key events)."""

from __future__ import annotations

import pytest

from sa_gym.study.tlx import (
    TLX_SCALES,
    ask_tlx_console,
    ask_tlx_pygame,
    raw_tlx,
    validate_tlx,
)

ALL = {k: 50 for k in TLX_SCALES}


def test_raw_tlx_is_the_mean_of_the_six_ratings():
    assert raw_tlx(ALL) == 50.0
    assert raw_tlx({**ALL, "mental": 80, "effort": 20}) == 50.0
    assert raw_tlx({**ALL, "frustration": 100}) == pytest.approx(350 / 6)


@pytest.mark.parametrize("ratings, match", [
    ({k: 50 for k in list(TLX_SCALES)[:5]}, r"missing \['frustration'\]"),
    ({**ALL, "fun": 5}, r"unknown \['fun'\]"),
    ({**ALL, "mental": 52}, r"mental=52 must be a multiple of 5 in \[0, 100\]"),
    ({**ALL, "effort": 105}, r"effort=105"),
    ({**ALL, "effort": True}, r"effort=True"),
])
def test_bad_ratings_are_refused(ratings, match):
    with pytest.raises(ValueError, match=match):
        validate_tlx(ratings)


def test_console_questionnaire_asks_again_on_bad_input(capsys):
    answers = iter(["abc", "12", "10", "20", "30", "40", "50", "60"])
    assert ask_tlx_console(lambda prompt: next(answers)) == dict(zip(TLX_SCALES, [10, 20, 30, 40, 50, 60]))
    assert capsys.readouterr().out.count("please type a multiple of 5") == 2


def test_pygame_questionnaire_with_key_events(monkeypatch):
    pygame = pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")

    def key(k):
        return pygame.event.Event(pygame.KEYDOWN, key=k)

    # scale i: pressed right i times (50 + 5 i), then down to the next; Enter early is ignored
    frames = [[key(pygame.K_RETURN)]]
    for i in range(len(TLX_SCALES)):
        frames.append([key(pygame.K_RIGHT)] * i + [key(pygame.K_LEFT)] + [key(pygame.K_DOWN)])
    frames.append([key(pygame.K_RETURN)])
    real_get = pygame.event.get
    monkeypatch.setattr(pygame.event, "get", lambda: (real_get(), frames.pop(0))[1] if frames else real_get())
    out = ask_tlx_pygame(max_seconds=5.0)
    assert out == {k: 45 + 5 * i for i, k in enumerate(TLX_SCALES)}
    monkeypatch.setattr(pygame.event, "get", lambda: [pygame.event.Event(pygame.QUIT)])
    assert ask_tlx_pygame(max_seconds=5.0) is None  # closed without submitting
