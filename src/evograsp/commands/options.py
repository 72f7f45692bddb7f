"""Command-line options generated from a frozen settings dataclass, so that a setting is written once.

A settings dataclass (:class:`~evograsp.evolution.config.EvolveConfig`, say) holds each setting's name,
type, default and help (``field(default=…, metadata={"help": …})``); a command that takes it names the
fields it exposes and gets one typer option per field and, when it runs, the built object — never the
loose values, which would have to be copied into the object by hand::

    @config_options(EvolveConfig, ("steps", "top_k"), prefix="evolution-")
    def bench(out: Path = typer.Option(...), cfg: EvolveConfig = None) -> None:
        ...  # cfg == EvolveConfig(steps=…, top_k=…), the other fields their defaults

Field ``top_k`` becomes the option ``--top-k`` (``--evolution-top-k`` with that prefix; the command's
parameter ``evolution_top_k``), its default the field's, its type the field's annotation, its help
``metadata["help"]`` and, where the metadata has one, its lower bound ``metadata["min"]``. A bool field is
a flag of its own name only (``--table``, no ``--no-table``); ``negated`` gives a bool field a flag that
sets the opposite (``{"guided": "--no-guidance"}``: given, the field is False). ``options`` adds or
overrides typer.Option arguments per field (``{"top_k": {"min": 1}}``) where one command's option differs.

The generated parameters take the place of the command's config parameter (``cfg``) in its signature
(``__signature__``, which typer reads), and the object is built — and so checked, an
:class:`~evograsp.errors.InputError` for a bad value — before the command's body runs. No torch here:
``evograsp --help`` builds every command's options.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import types
import typing
from collections.abc import Callable, Mapping, Sequence

import typer

#: every parameter of a generated signature: typer calls a command with keywords only
_KIND = inspect.Parameter.POSITIONAL_OR_KEYWORD


def _option_parameters(
    cls: type,
    names: Sequence[str],
    prefix: str,
    options: Mapping[str, dict],
    negated: Mapping[str, str],
) -> list[tuple[str, inspect.Parameter, bool]]:
    """(field name, the command's parameter, negated?) of each of ``names``."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = typing.get_type_hints(cls)
    unknown = [n for n in (*names, *options, *negated) if n not in fields]
    if unknown:
        raise TypeError(f"{cls.__name__} has no field(s) {unknown}")
    out = []
    for name in names:
        f = fields[name]
        if f.default is dataclasses.MISSING or "help" not in f.metadata:
            raise TypeError(f"{cls.__name__}.{name}: an option needs a plain default and metadata['help']")
        kwargs = {"help": f.metadata["help"]}
        if "min" in f.metadata:
            kwargs["min"] = f.metadata["min"]
        kwargs.update(options.get(name, {}))
        if name in negated:  # a flag meaning the field's opposite: given, the field is not its default
            if hints[name] is not bool or f.default is not True:
                raise TypeError(f"{cls.__name__}.{name}: only a bool field that defaults to True can be negated")
            flag, annotation, default = negated[name], bool, False
            kwargs["help"] = f"turn off: {kwargs['help']}"
        else:
            flag, annotation, default = f"--{prefix}{name.replace('_', '-')}", hints[name], f.default
        option = typer.Option(default, flag, **kwargs)
        param = inspect.Parameter(flag.lstrip("-").replace("-", "_"), _KIND, default=option, annotation=annotation)
        out.append((name, param, name in negated))
    return out


def _type_hints(func: Callable, skip: str) -> dict:
    """``func``'s annotations, resolved (``from __future__ import annotations`` leaves strings), but for
    ``skip``'s: the config parameter's annotation is not needed, and may name a class local to a test."""
    own = {k: v for k, v in func.__annotations__.items() if k not in (skip, "return")}
    return typing.get_type_hints(types.SimpleNamespace(__annotations__=own), globalns=func.__globals__)


def config_options(
    cls: type,
    names: Sequence[str],
    *,
    prefix: str = "",
    param: str = "cfg",
    options: Mapping[str, dict] | None = None,
    negated: Mapping[str, str] | None = None,
) -> Callable[[Callable], Callable]:
    """A decorator: the command's parameter ``param`` is replaced by one option per field of ``cls`` in
    ``names`` (see the module's doc), and the command is called with ``param=cls(**those values)``."""
    generated = _option_parameters(cls, names, prefix, options or {}, negated or {})

    def decorate(func: Callable) -> Callable:
        sig = inspect.signature(func)
        hints = _type_hints(func, skip=param)
        if param not in sig.parameters:
            raise TypeError(f"{func.__name__} has no parameter {param!r} to receive the {cls.__name__}")
        params = []
        for p in sig.parameters.values():
            if p.name == param:  # the generated options take the config's place
                params += [q for _, q, _ in generated]
            else:
                params.append(p.replace(annotation=hints.get(p.name, p.annotation), kind=_KIND))

        @functools.wraps(func)
        def command(**kwargs):
            values = {name: (not kwargs.pop(q.name)) if neg else kwargs.pop(q.name) for name, q, neg in generated}
            return func(**kwargs, **{param: cls(**values)})

        command.__signature__ = sig.replace(parameters=params)
        command.__annotations__ = {p.name: p.annotation for p in params}  # resolved: typer reads them too
        return command

    return decorate
