"""The NASA Task Load Index questionnaire (Hart & Staveland 1988), unweighted ("raw TLX").

Six subscales rated 0..100 in steps of 5 (:data:`TLX_SCALES`); the raw TLX score is their mean
(:func:`raw_tlx`; the paired-comparison weighting of the original is left out, as most HRI
studies do). :func:`ask_tlx_pygame` asks a person in a pygame window (six sliders; mouse, or
Up/Down to choose a scale, Left/Right to move it by 5, Enter to submit); :func:`ask_tlx_console`
asks on a terminal. Simulated participants are not asked (the study report says so).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["TLX_SCALES", "ask_tlx_console", "ask_tlx_pygame", "raw_tlx", "validate_tlx"]

#: the six subscales: key -> (label, question, low anchor, high anchor)
TLX_SCALES: dict[str, tuple[str, str, str, str]] = {
    "mental": ("Mental demand", "How mentally demanding was the task?", "very low", "very high"),
    "physical": ("Physical demand", "How physically demanding was the task?", "very low", "very high"),
    "temporal": ("Temporal demand", "How hurried or rushed was the pace of the task?", "very low", "very high"),
    "performance": ("Performance", "How successful were you in accomplishing what you were asked to do?",
                    "perfect", "failure"),
    "effort": ("Effort", "How hard did you have to work to accomplish your level of performance?",
               "very low", "very high"),
    "frustration": ("Frustration", "How insecure, discouraged, irritated, stressed and annoyed were you?",
                    "very low", "very high"),
}


def validate_tlx(ratings: Mapping[str, Any]) -> dict[str, int]:
    """The ratings as ``{scale: int}``; every scale of :data:`TLX_SCALES` present, each a
    multiple of 5 in [0, 100]."""
    if not isinstance(ratings, Mapping):
        raise TypeError(f"TLX ratings must be a mapping {{scale: 0..100}}, got {type(ratings).__name__}")
    missing = [k for k in TLX_SCALES if k not in ratings]
    extra = sorted(set(ratings) - set(TLX_SCALES))
    if missing or extra:
        raise ValueError(f"TLX ratings need exactly the scales {list(TLX_SCALES)}; missing {missing}, unknown {extra}")
    out = {}
    for k in TLX_SCALES:
        v = ratings[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 <= v <= 100) or v % 5 != 0:
            raise ValueError(f"TLX rating {k}={v!r} must be a multiple of 5 in [0, 100]")
        out[k] = int(v)
    return out


def raw_tlx(ratings: Mapping[str, Any]) -> float:
    """The raw (unweighted) TLX score: the mean of the six ratings, in [0, 100]."""
    r = validate_tlx(ratings)
    return float(sum(r.values()) / len(r))


def ask_tlx_console(ask: Callable[[str], str] = input) -> dict[str, int]:
    """Ask the six ratings on a terminal (``ask`` is ``input``; tests pass their own)."""
    out = {}
    for k, (label, question, lo, hi) in TLX_SCALES.items():
        while True:
            text = ask(f"{label}: {question} (0 = {lo} .. 100 = {hi}, steps of 5): ").strip()
            try:
                v = int(text)
                validate_tlx({**{s: 0 for s in TLX_SCALES}, k: v})
            except ValueError:
                print(f"  please type a multiple of 5 between 0 and 100, got {text!r}")
                continue
            out[k] = v
            break
    return out


def ask_tlx_pygame(title: str = "NASA-TLX", size: tuple[int, int] = (900, 620),
                   max_seconds: float | None = None) -> dict[str, int] | None:
    """Ask the six ratings in a pygame window (module docstring). Returns the ratings, or
    ``None`` when the window is closed (or Esc pressed, or ``max_seconds`` pass) without
    submitting. Needs pygame (the ``teleop`` extra)."""
    try:
        import pygame
    except ImportError as exc:  # pragma: no cover - depends on the extra
        raise ImportError("the NASA-TLX window needs pygame: pip install 'sa_gym[teleop]'") from exc
    pygame.init()
    screen = pygame.display.set_mode(size)
    pygame.display.set_caption(title)
    font = pygame.font.Font(None, 26)
    small = pygame.font.Font(None, 20)
    keys = list(TLX_SCALES)
    values = {k: 50 for k in keys}
    touched: set[str] = set()
    current = 0
    x0, x1 = 120, size[0] - 120
    rows = [90 + i * 85 for i in range(len(keys))]
    clock = pygame.time.Clock()
    t = 0.0
    dragging: str | None = None

    def set_from_x(k: str, x: int) -> None:
        f = min(max((x - x0) / (x1 - x0), 0.0), 1.0)
        values[k] = int(round(f * 20)) * 5
        touched.add(k)

    try:
        while True:
            for ev in pygame.event.get():
                if ev.type == pygame.QUIT or (ev.type == pygame.KEYDOWN and ev.key == pygame.K_ESCAPE):
                    return None
                if ev.type == pygame.KEYDOWN:
                    if ev.key == pygame.K_UP:
                        current = (current - 1) % len(keys)
                    elif ev.key == pygame.K_DOWN:
                        current = (current + 1) % len(keys)
                    elif ev.key in (pygame.K_LEFT, pygame.K_RIGHT):
                        k = keys[current]
                        values[k] = min(100, max(0, values[k] + (5 if ev.key == pygame.K_RIGHT else -5)))
                        touched.add(k)
                    elif ev.key in (pygame.K_RETURN, pygame.K_KP_ENTER) and len(touched) == len(keys):
                        return validate_tlx(values)
                elif ev.type == pygame.MOUSEBUTTONDOWN and ev.button == 1:
                    for i, y in enumerate(rows):
                        if abs(ev.pos[1] - (y + 30)) < 18 and x0 - 10 <= ev.pos[0] <= x1 + 10:
                            current, dragging = i, keys[i]
                            set_from_x(keys[i], ev.pos[0])
                elif ev.type == pygame.MOUSEBUTTONUP and ev.button == 1:
                    dragging = None
                elif ev.type == pygame.MOUSEMOTION and dragging is not None:
                    set_from_x(dragging, ev.pos[0])
            screen.fill((250, 250, 250))
            screen.blit(font.render("Rate the condition you just finished (all six, then Enter)", True, (0, 0, 0)),
                        (x0, 30))
            for i, (k, y) in enumerate(zip(keys, rows)):
                label, question, lo, hi = TLX_SCALES[k]
                colour = (0, 60, 160) if i == current else (0, 0, 0)
                screen.blit(font.render(f"{label}: {question}", True, colour), (x0 - 80, y))
                pygame.draw.line(screen, (80, 80, 80), (x0, y + 30), (x1, y + 30), 2)
                for j in range(21):
                    x = x0 + j * (x1 - x0) / 20
                    pygame.draw.line(screen, (80, 80, 80), (x, y + 24 if j % 2 else y + 20), (x, y + 36), 1)
                xv = x0 + values[k] / 100 * (x1 - x0)
                pygame.draw.circle(screen, (200, 40, 40) if k in touched else (170, 170, 170), (int(xv), y + 30), 9)
                screen.blit(small.render(lo, True, (90, 90, 90)), (x0 - 70, y + 24))
                screen.blit(small.render(hi, True, (90, 90, 90)), (x1 + 14, y + 24))
                screen.blit(small.render(str(values[k]) if k in touched else "-", True, colour), (x1 + 14, y + 6))
            pygame.display.flip()
            t += clock.tick(30) / 1000.0
            if max_seconds is not None and t >= max_seconds:
                return None
    finally:
        pygame.display.quit()
