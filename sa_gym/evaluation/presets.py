"""Study sizes: one preset type for every study.

Every study of the package has one frozen settings dataclass deriving from
:class:`StudyConfig` -- :class:`~sa_gym.evaluation.paper_tables.EvalConfig` (Gao et al. 2016
Tables 1-3, Fig. 2), :class:`~sa_gym.evaluation.segmentation.SegmentationConfig` (VGP-NBC
segmentation, Fig. 5/7), :class:`~sa_gym.evaluation.assistance.AssistEvalConfig` (task-aware
assistance), :class:`~sa_gym.evaluation.guidance.GuidanceConfig` (Fig. 8 with scripted novices)
and the ``sa-gym reproduce`` stages' own. Each names its fields' values per size in
``PRESETS``; the sizes are the same everywhere (:data:`SIZES`):

``"full"``
    the documented protocol (the dataclass defaults);
``"quick"``
    every study small enough that ``sa-gym reproduce --quick`` runs in under 10 minutes on
    2 cores (``--quick`` on the command line);
``"tiny"``
    seconds per study, for tests.

``Config.preset(size, **changes)`` is the settings of a size with some fields changed;
``Config.coerce(config)`` turns what a study function accepts (``None``, a size name, an
instance) into an instance. :meth:`StudyConfig.to_dict` gives the settings that the results
depend on, as JSON (``sa-gym reproduce`` records them in each stage's marker).
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar, Literal, TypeVar

from sa_gym._io import to_json

__all__ = ["SIZES", "Size", "StudyConfig", "check_size"]

#: the study sizes, largest first
SIZES: tuple[str, ...] = ("full", "quick", "tiny")
Size = Literal["full", "quick", "tiny"]

_C = TypeVar("_C", bound="StudyConfig")


def check_size(size: Any, name: str = "size") -> str:
    """``size`` when it is one of :data:`SIZES`, else a ``ValueError`` naming ``name``."""
    if not isinstance(size, str) or size not in SIZES:
        raise ValueError(f"{name}={size!r} is not a study size; use one of {list(SIZES)} "
                         "(full: the documented protocol, quick: minutes, tiny: tests).")
    return size


class StudyConfig:
    """Base of the studies' frozen settings dataclasses.

    A subclass is a ``@dataclass(frozen=True)`` whose defaults are the ``"full"`` protocol and
    which sets ``PRESETS`` (size -> the fields that differ from the defaults) and, when some
    fields do not change any result (progress bars, worker counts), ``UNRECORDED``.
    """

    #: size -> field values that differ from the dataclass defaults
    PRESETS: ClassVar[Mapping[str, Mapping[str, Any]]] = {"full": {}, "quick": {}, "tiny": {}}
    #: fields that change no result (left out of :meth:`to_dict`)
    UNRECORDED: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))  # type: ignore[arg-type]

    @classmethod
    def _check_fields(cls, changes: Mapping[str, Any], what: str = "changes") -> None:
        unknown = sorted(set(changes) - set(cls.field_names()))
        if unknown:
            hint = (" The size is a preset, not a flag: pass config='quick' (or .preset('quick'))."
                    if "quick" in unknown or "size" in unknown else "")
            raise TypeError(f"{cls.__name__} has no setting(s) {unknown} (in {what}); its settings are "
                            f"{list(cls.field_names())}.{hint}")

    @classmethod
    def preset(cls: type[_C], size: str = "full", **changes: Any) -> _C:
        """The settings of ``size`` (:data:`SIZES`) with ``changes`` applied (a ``TypeError``
        names an unknown setting)."""
        size = check_size(size)
        cls._check_fields(changes)
        return cls(**{**copy.deepcopy(dict(cls.PRESETS.get(size, {}))), **changes})

    @classmethod
    def coerce(cls: type[_C], config: Any = None, name: str = "config", **changes: Any) -> _C:
        """An instance from ``None`` (the ``"full"`` size), a size name or an instance, with
        ``changes`` applied; anything else is a ``TypeError`` naming ``name``."""
        if config is None:
            config = "full"
        if isinstance(config, str):
            check_size(config, name)
            return cls.preset(config, **changes)
        if not isinstance(config, cls):
            raise TypeError(f"{name} must be a {cls.__name__}, a size name ({list(SIZES)}) or None, got "
                            f"{type(config).__name__}.")
        cls._check_fields(changes)
        return dataclasses.replace(config, **changes) if changes else config  # type: ignore[type-var]

    def replace(self: _C, **changes: Any) -> _C:
        """A copy with ``changes`` applied (a ``TypeError`` names an unknown setting)."""
        type(self)._check_fields(changes)
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]

    def to_dict(self) -> dict[str, Any]:
        """The settings the results depend on (every field but ``UNRECORDED``), as JSON."""
        return to_json({f: getattr(self, f) for f in self.field_names() if f not in self.UNRECORDED})
