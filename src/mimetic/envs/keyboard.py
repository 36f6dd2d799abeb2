"""A person at the keyboard as the expert: for demonstrations, and as DAgger's labeller.

DAgger (Ross, Gordon & Bagnell 2011) only needs an expert that can say what it would do in
the states the learner visits; that expert can be a person watching the learner drive. The
:class:`KeyboardExpert` reads the keys held down in a pygame window (the environment's own
``render_mode="human"`` window) and turns them into an action:

* continuous actions: ``idle + sum(bindings[key] for every held key)``, clipped to
  ``[low, high]`` (CarRacing: left/right steer, up is gas, down brakes);
* discrete actions: the binding of the most recently pressed key still held, else ``idle``.

The window must have focus. Escape or closing the window raises :class:`KeyboardInterrupt`,
which stops a run the same way Ctrl-C does. Needs pygame (CarRacing's ``box2d`` extra
brings pygame-ce).
"""

from __future__ import annotations

import importlib.util
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

CARRACING_BINDINGS: dict[str, tuple[float, ...]] = {
    "left": (-1.0, 0.0, 0.0), "right": (1.0, 0.0, 0.0),
    "up": (0.0, 1.0, 0.0), "down": (0.0, 0.0, 0.8)}
"""CarRacing-v3's keys, as in gymnasium's own ``car_racing.py`` demo: ``[steer, gas, brake]``."""


def _pygame() -> Any:
    if importlib.util.find_spec("pygame") is None:
        raise ModuleNotFoundError(
            "the keyboard expert needs pygame: pip install 'mimetic[box2d]' (brings pygame-ce)")
    import pygame

    return pygame


def _key_code(name: str) -> int:
    pygame = _pygame()
    try:
        with warnings.catch_warnings():  # "pygame.init() has not been called"
            warnings.simplefilter("ignore")
            return int(pygame.key.key_code(name))
    except ValueError as error:
        raise ValueError(f"bindings: unknown key name {name!r} (pygame's names, e.g. "
                         "'left', 'a', 'space')") from error


class KeyboardExpert:
    """The keys held in the pygame window -> an action (see the module docstring).

    Args:
        bindings: key name (pygame's names: ``"left"``, ``"a"``, ``"space"``, ...) -> the
            action increment (continuous) or the action (discrete, an ``int``).
        idle: the action with no key held.
        low, high: bounds of continuous actions (default: no clipping).
    """

    def __init__(self, bindings: Mapping[str, Sequence[float] | int],
                 idle: Sequence[float] | int, low: Sequence[float] | None = None,
                 high: Sequence[float] | None = None) -> None:
        if not bindings:
            raise ValueError("bindings: expected at least one key")
        self.discrete = isinstance(idle, (int, np.integer))
        if self.discrete:
            bad = [k for k, v in bindings.items() if not isinstance(v, (int, np.integer))]
            if bad:
                raise ValueError(f"bindings[{bad[0]!r}]: expected an int action, as idle is "
                                 f"discrete ({idle})")
        else:
            size = len(idle)  # type: ignore[arg-type]
            for key, value in bindings.items():
                if isinstance(value, (int, np.integer)) or len(value) != size:
                    raise ValueError(f"bindings[{key!r}]: expected {size} numbers like idle, "
                                     f"got {value!r}")
        self.codes: dict[int, Any] = {_key_code(name): value for name, value in bindings.items()}
        self.idle: Any = idle if self.discrete else np.asarray(idle, dtype=np.float32)
        self.low = None if low is None else np.asarray(low, dtype=np.float32)
        self.high = None if high is None else np.asarray(high, dtype=np.float32)
        self.held: list[int] = []  # in the order pressed
        self.names = {_key_code(name): name for name in bindings}
        self.presses: list[str] = []
        """Names of bound keys pressed since the caller last cleared it (toggle keys)."""

    def hold(self, *names: str) -> None:
        """Set the held keys by name, as if pressed in this order (for scripts and tests)."""
        codes = [_key_code(name) for name in names]
        unbound = [name for name, code in zip(names, codes, strict=True)
                   if code not in self.codes]
        if unbound:
            raise ValueError(f"names: {unbound[0]!r} is not bound")
        self.held = codes

    def poll(self) -> None:
        """Consume the window's key events (called by :meth:`label`)."""
        pygame = _pygame()
        if not pygame.display.get_init() or pygame.display.get_surface() is None:
            raise RuntimeError("the keyboard expert reads a pygame window: make the "
                               "environment with render_mode='human' and reset it first")
        for event in pygame.event.get((pygame.KEYDOWN, pygame.KEYUP, pygame.QUIT)):
            if event.type == pygame.QUIT or (event.type == pygame.KEYDOWN
                                             and event.key == pygame.K_ESCAPE):
                raise KeyboardInterrupt("the person at the keyboard quit (Escape or window "
                                        "closed)")
            if event.key not in self.codes:
                continue
            if event.type == pygame.KEYDOWN:
                self.presses.append(self.names[event.key])
            if event.type == pygame.KEYDOWN and event.key not in self.held:
                self.held.append(event.key)
            elif event.type == pygame.KEYUP and event.key in self.held:
                self.held.remove(event.key)

    def action(self) -> Any:
        """The action for the keys held now (without polling)."""
        if self.discrete:
            return int(self.codes[self.held[-1]]) if self.held else int(self.idle)
        action = np.array(self.idle, dtype=np.float32)
        for code in self.held:
            action += np.asarray(self.codes[code], dtype=np.float32)
        if self.low is not None or self.high is not None:
            action = np.clip(action, self.low, self.high)
        return action

    def label(self, observation: Any, env: Any = None) -> Any:
        del observation, env
        self.poll()
        return self.action()

    def __call__(self, observation: Any) -> Any:
        return self.label(observation)


def carracing_keyboard_expert() -> KeyboardExpert:
    """Arrow keys drive CarRacing-v3 (left/right steer, up gas, down brake)."""
    return KeyboardExpert(CARRACING_BINDINGS, idle=(0.0, 0.0, 0.0), low=(-1.0, 0.0, 0.0),
                          high=(1.0, 1.0, 1.0))
