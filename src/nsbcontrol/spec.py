"""Building blocks of mission-file specs: strict models, SI field types, one-key entries from a registry.

Every part that can appear in a mission file (a task, an obstacle shape, a robot model) declares
its spec with these types, in its own module; :mod:`nsbcontrol.mission.schema` assembles them.
Validation problems become one line naming the field: :func:`describe_error` formats a pydantic
error, and :class:`FieldIssue` carries a cross-field problem with the path of the field at fault.
"""

from __future__ import annotations

import difflib
import types
import typing
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, NamedTuple

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    SerializationInfo,
    TypeAdapter,
    ValidationError,
    model_serializer,
    model_validator,
)

from ._validate import POSITION_LIMIT
from .errors import RegistryError
from .registry import Registry

if TYPE_CHECKING:
    from .trajectories import TrajectorySpec

# strict: a YAML true or "0.5" is not a number (lax validation reads them as 1.0 and 0.5); every
# number within ±POSITION_LIMIT (1e9, in SI units), as the library's functions take positions: a
# length or gain of 1e300 squares to infinity and would turn distances into NaN, not an answer
Finite = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=-POSITION_LIMIT, le=POSITION_LIMIT)]
Positive = Annotated[float, Field(strict=True, gt=0, le=POSITION_LIMIT, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(strict=True, ge=0, le=POSITION_LIMIT, allow_inf_nan=False)]
#: A coordinate, m.
Coordinate = Finite
XY = tuple[Coordinate, Coordinate]
Gain = Positive | Annotated[list[Positive], Field(min_length=1)]
Loc = tuple[int | str, ...]


class FieldIssue(ValueError):
    """A problem found by a validator, with the path of the field at fault (relative to the model
    that raised it), so the error message can name it and its line."""

    def __init__(self, loc: Loc, message: str) -> None:
        super().__init__(message)
        self.loc = loc


class Strict(BaseModel):
    """A spec: unknown keys rejected, immutable, defaults validated."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


def exactly_one(model: BaseModel, fields: tuple[str, ...]) -> None:
    given = [f for f in fields if getattr(model, f) is not None]
    if len(given) != 1:
        raise ValueError(f"give exactly one of {', '.join(fields)} (got {len(given)}: "
                         f"{', '.join(given) or 'none'})")


class Clearance(NamedTuple):
    """What an avoidance task keeps clear: the safety distance ``distance`` (m) from the mission's
    obstacles, and from the other robots too when ``robots``."""

    distance: float
    robots: bool


class TaskSpecBase(Strict):
    """What every task spec has: a label, and checks that need the team size."""

    #: At most one task of this kind in a stack.
    unique: ClassVar[bool] = False
    #: The task places the team's barycenter: a ``barycenter`` event changes its target
    #: (``target``, ``waypoints``, ``trajectory``) and the figures draw that target.
    places_barycenter: ClassVar[bool] = False
    #: The task is built from the formation's offsets or the barycenter's shift of the
    #: :class:`~nsbcontrol.tasks.base.TaskContext`, which guidance moves every few control
    #: periods: it is built again then (a task that reads neither is kept).
    reads_references: ClassVar[bool] = True

    name: str | None = Field(None, description="Label; defaults to the task's kind.")

    def check_team(self, n: int) -> None:
        """Raise :class:`FieldIssue` (path relative to this spec) if the spec does not fit n robots."""

    def outlines(self) -> list[list[tuple[float, float]]]:
        """Closed outlines ([[x, y], …], m) of the regions the task keeps the robots in, which the
        figures draw (keep_in, arena); none by default."""
        return []

    def formation(self) -> Any:
        """The shape (a :class:`~nsbcontrol.tasks.rigid_formation.ShapeSpec`) whose slots this task
        places the robots in, which ``formation`` events change and failures re-spread; None for
        a task without slots."""
        return None

    def assignment(self) -> str:
        """How the robots take the slots of :meth:`formation`: ``fixed`` (robot i the slot i, as
        ``formation`` events permute them) or ``optimal`` (the assignment of least total straight
        distance, made at the start of every phase)."""
        return "fixed"

    def clearance(self) -> Clearance | None:
        """The clearance this task keeps, which the safety monitor, the safe law and the figures
        measure against; None for a task that avoids nothing."""
        return None

    def box(self) -> tuple[tuple[float, float], tuple[float, float]] | None:
        """The box [[x_min, y_min], [x_max, y_max]] (m) the task keeps the team inside (the live
        runner rejects poses far outside it); None for a task without one."""
        return None

    def path(self) -> TrajectorySpec | None:
        """The moving reference this task tracks (the barycenter's trajectory or waypoints), which
        a formation may face along; None for a fixed target or a task without one."""
        return None

    def check_mission(self, mission: Any, loc: Loc) -> None:
        """Raise :class:`FieldIssue` (path from the mission's root; ``loc`` is this task's) if the
        spec does not fit the rest of ``mission`` — its robots, sensing, other tasks or events."""


# -- one-key entries ------------------------------------------------------------------------------
_ADAPTERS: dict[int, TypeAdapter[Any]] = {}


def adapter(tp: Any) -> TypeAdapter[Any]:
    """A cached TypeAdapter for a spec type (a model or any type pydantic validates)."""
    key = id(tp)
    if key not in _ADAPTERS:
        _ADAPTERS[key] = TypeAdapter(tp)
    return _ADAPTERS[key]


def validate_spec(tp: Any, value: Any, prefix: Loc = ()) -> Any:
    """Validate ``value`` as ``tp``; the first problem is raised as a :class:`FieldIssue` under ``prefix``."""
    if isinstance(tp, type) and issubclass(tp, BaseModel) and isinstance(value, tp):
        return value
    try:
        return adapter(tp).validate_python(value)
    except ValidationError as exc:
        loc, msg = describe_error(exc.errors()[0], tp)
        raise FieldIssue((*prefix, *loc), msg) from None


class OneOf(BaseModel):
    """An entry written as one key, a registered kind, whose value is that kind's spec.

    ``kind`` is the key and ``spec`` the validated value; it is written back as ``{kind: spec}``.
    Subclasses set :attr:`registry`.
    """

    model_config = ConfigDict(frozen=True)
    registry: ClassVar[Registry[Any]]

    kind: str
    spec: Any

    @model_validator(mode="before")
    @classmethod
    def _dispatch(cls, data: Any) -> Any:
        names = cls.registry.names()
        if not isinstance(data, dict) or len(data) != 1:
            given = list(data) if isinstance(data, dict) else []
            raise ValueError(f"give exactly one of {', '.join(names)} (got {len(given)}: "
                             f"{', '.join(map(str, given)) or 'none'})")
        key, value = next(iter(data.items()))
        try:
            entry = cls.registry.get(str(key))
        except RegistryError as exc:
            raise FieldIssue((str(key),), str(exc)) from None
        return {"kind": entry.name, "spec": validate_spec(entry.spec, value, (entry.name,))}

    @classmethod
    def __get_pydantic_json_schema__(cls, core_schema: Any, handler: Any) -> dict[str, Any]:
        """As written in a file: one of the registered kinds, each a mapping of its one key to its
        spec (what editors complete and check; the registry at the time the schema is made)."""
        options = []
        for entry in cls.registry:
            value = handler(adapter(entry.spec).core_schema)
            options.append({"type": "object", "properties": {entry.name: value}, "required": [entry.name],
                            "additionalProperties": False, "title": entry.name,
                            **({"description": entry.description} if entry.description else {})})
        return {"oneOf": options, "description": " ".join((cls.__doc__ or "").split())}

    @model_serializer(mode="wrap")
    def _as_one_key(self, handler: Any, info: SerializationInfo) -> dict[str, Any]:
        tp = self.registry.get(self.kind).spec
        value = adapter(tp).dump_python(self.spec, mode="json" if info.mode_is_json() else "python",
                                        exclude_none=info.exclude_none)
        return {self.kind: value}

    @property
    def name(self) -> str:
        """The entry's label: its spec's ``name`` if it has one, else its kind."""
        return getattr(self.spec, "name", None) or self.kind

    def build(self, *args: Any) -> Any:
        """The object this entry describes (the registered builder applied to the spec)."""
        return self.registry.get(self.kind).build(self.spec, *args)


# -- one-line error messages -----------------------------------------------------------------------
def _unwrap(tp: Any) -> Any:
    """Strip Optional / Annotated down to the model or container type."""
    while True:
        origin = typing.get_origin(tp)
        if origin is typing.Annotated:
            tp = typing.get_args(tp)[0]
        elif origin in (typing.Union, types.UnionType):
            args = [a for a in typing.get_args(tp) if a is not type(None)]
            models = [a for a in args if isinstance(a, type) and issubclass(a, BaseModel)]
            tp = models[0] if models else args[0]
        else:
            return tp


def _model_at(root: Any, loc: Loc) -> type[BaseModel] | None:
    """The model under ``root`` that holds the last key of ``loc``."""
    current: Any = root
    for part in loc[:-1]:
        current = _unwrap(current)
        if isinstance(part, int):
            args = [a for a in typing.get_args(current) if a is not type(None)]
            current = args[0] if args else None
        elif isinstance(current, type) and issubclass(current, BaseModel) and part in current.model_fields:
            current = current.model_fields[part].annotation
        else:
            return None
    current = _unwrap(current)
    return current if isinstance(current, type) and issubclass(current, BaseModel) else None


def _describe(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def dotted(loc: Loc) -> str:
    """A field path as messages write it: ``tasks[1].barycenter.gain``; a key that is not
    printable text (a newline, say) as its repr, so a message stays one line."""
    out = ""
    for p in loc:
        name = p if not isinstance(p, str) or p.isprintable() else repr(p)
        out += f"[{name}]" if isinstance(p, int) else (f".{name}" if out else str(name))
    return out


def describe_error(err: Any, root: Any) -> tuple[Loc, str]:
    """A pydantic error of a value validated as ``root`` → (field path, one-line message)."""
    loc: Loc = tuple(p for p in err["loc"] if not (isinstance(p, str) and ("[" in p or "-" in p)))
    if err["type"] == "extra_forbidden" and err["loc"]:
        # the unknown key itself may hold a "-" or "[" (the filter above drops pydantic's tags)
        loc = (*tuple(p for p in err["loc"][:-1] if not (isinstance(p, str) and ("[" in p or "-" in p))),
               err["loc"][-1])
        model = _model_at(root, loc)
        valid = sorted(model.model_fields) if model else []
        hint = difflib.get_close_matches(str(loc[-1]), valid, n=1)
        msg = f"unknown key {str(loc[-1])!r}"
        msg += f"; did you mean {hint[0]!r}?" if hint else ""
        msg += f" (valid keys: {', '.join(valid)})" if valid else ""
        return loc, msg
    msg = err["msg"].removeprefix("Value error, ")
    issue = (err.get("ctx") or {}).get("error")
    if isinstance(issue, FieldIssue):
        return (*loc, *issue.loc), str(issue)
    if err["type"] == "missing":
        return loc, "missing required field"
    bound = (err.get("ctx") or {}).get("le", (err.get("ctx") or {}).get("ge"))
    if err["type"] in ("less_than_equal", "greater_than_equal") and bound is not None \
            and abs(bound) == POSITION_LIMIT:
        msg = (f"expected a number within ±{POSITION_LIMIT:g} (every number of a mission is, in SI "
               "units: beyond it, squares overflow)")
    if "input" in err and err["type"] not in ("value_error",):
        msg += f" (got {_describe(err['input'])})"
    return loc, msg
