"""Every public name of invpend has a numpydoc docstring, with units where it is a physical quantity (issue 17).

What "public" means here (the docs site's API reference uses the same definition:
``from tests.test_api_docstrings import public_api``):

1. **Modules**: every module and package under ``src/invpend`` that :func:`pkgutil.walk_packages`
   finds, except those with a dotted component starting with ``_`` (``invpend.__main__``,
   ``invpend.envs._kernels``).  Each is imported, the optional extras' modules too (``make test``
   installs every extra).  A module's own docstring is checked like any other.
2. **Names of a module**: the names in its ``__all__`` where it defines one; otherwise every name
   not starting with ``_`` whose object is a class or function defined in that module
   (``obj.__module__ == module.__name__``: re-imports are not counted).  Only classes and
   functions (numba dispatchers and ``functools`` wrappers unwrapped) are checked: module-level
   data (constants, presets, type aliases) carries no docstring of its own in Python.  An object
   reached from several modules is checked once, under the module that defines it (or under the
   first public module exporting it when it is defined in a private one).
3. **Members of a public class**: the attributes defined in the class body itself (``cls.__dict__``)
   whose names do not start with ``_``: functions, classmethods, staticmethods, properties and
   cached properties.  Inherited members are checked in the class that defines them.  The
   parameters of ``__init__`` (a dataclass's or NamedTuple's fields) are documented in the class
   docstring's ``Parameters`` or ``Attributes`` section, the numpydoc convention (a dataclass's
   fields that a dataclass base class of invpend defines are documented there).
4. **Pydantic models** (``invpend.specs``, the environment configs): each field defined in the
   model itself carries ``Field(description=...)`` (what the JSON Schema and the scenario
   reference show), with its unit where the field is a physical quantity; the class docstring
   need not repeat the fields.
5. **Data**: module-level constants and class attributes (public names of public modules and
   classes) that carry a ``#:`` comment, which autodoc shows as their documentation: the comment
   must be valid reStructuredText (``|x|`` is a substitution there; write ````|x|````).  A
   ``collections.namedtuple`` without a docstring of its own is documented this way too (autodoc
   shows the comment as the class's text).

Checks on each docstring: it exists and starts with a summary line; numpydoc's ``docscrape``
parses it without a warning, and the reStructuredText numpydoc makes of it parses with docutils
without a warning (what a Sphinx build with warnings as errors would stop at); every parameter in
the signature is in ``Parameters`` (``self``/``cls`` excepted; for a class also ``Attributes``) and
no documented parameter is missing from the signature; a parameter (or property, or pydantic field)
whose name is in :data:`PHYSICAL` has one of its units in brackets in its description (or ``[-]``,
which says that this one is dimensionless, e.g. the step fraction ``theta`` of a dense output).

Not quantities, so no unit: a parameter whose documented type is ``str``, ``bool``, ``int``,
``callable`` or ``object`` (a name, a flag, a count or a thing, such as ``sign_between(a, b)``'s
state names); a pydantic field annotated ``str``, ``bool``, ``int`` or a ``Literal``.  A tag field
(a ``Literal`` of one value, the discriminator of a union) needs no description: its value says it.
Returns sections are not required (numpydoc does not require them either).
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import importlib
import inspect
import pkgutil
import re
import warnings
from typing import Literal

import pytest

import invpend

# ---- physical quantities and their units --------------------------------------------------------
# Sources: seed 001 (/work/shared/seeds/001_*.txt, Problem 4): "M = 1.42, m = 0.12, b = 0.1,
# l = 0.188, J = I = 0.0014, all in SI units (kg, m, s)", u is the input force, theta the pendulum
# angle, x the cart position; seed 000 eq. 9-13 (the same symbols, phi = theta - pi); invpend.params
# (c, the pivot friction, and the DC motor's R, Kt, Ke, N, r) and invpend.conventions (state order
# [theta, theta_dot, x, x_dot]).  A state vector's description names its components' units, so a
# name whose value is a state accepts any of them.
STATE_UNITS = ("rad", "rad/s", "m", "m/s")
PHYSICAL: dict[str, tuple[str, ...]] = {
    # plant parameters (seed 001, SI)
    "M": ("kg",),
    "m": ("kg",),
    "b": ("N s/m",),
    "l": ("m",),
    "I": ("kg m^2",),
    "g": ("m/s^2",),
    "c": ("N m s/rad",),
    # the DC motor (invpend.params)
    "Kt": ("N m/A",),
    "Ke": ("V s/rad",),
    # states and their parts (invpend.conventions)
    "x": ("m",) + STATE_UNITS,
    "x_dot": ("m/s",),
    "theta": ("rad",),
    "theta_dot": ("rad/s",),
    "phi": ("rad",),
    "x0": STATE_UNITS,
    "z": STATE_UNITS,
    "z0": STATE_UNITS,
    "theta0": ("rad",),
    # times
    "t": ("s",),
    "dt": ("s",),
    "T": ("s",),
    "Ts": ("s",),
    "ts": ("s",),
    "t_end": ("s",),
    "t_final": ("s",),
    "tau": ("s",),
    "duration": ("s",),
    # forces and voltages
    "u": ("N", "V"),
    "force": ("N",),
    "F": ("N",),
    "F_max": ("N",),
    "u_max": ("N", "V"),
    "force_limit": ("N",),
    "V": ("V",),
    "voltage": ("V",),
    # limits, bounds and tolerances of physical signals
    "x_limit": ("m",),
    "theta_limit": ("rad",),
    "x_max": ("m",),
    "theta_max": ("rad",),
    "max_force": ("N",),
    "f_max": ("N",),
    "a_max": ("m/s^2",),
    "theta_switch": ("rad",),
    "rate_switch": ("rad/s",),
    "theta_band": ("rad",),
    "rate_band": ("m/s", "rad/s"),
    "cart_tol": ("m/s", "m"),
    "max_caught_angle": ("rad",),
    "noise_std": STATE_UNITS,
    "noise_theta": ("rad",),
    "noise_x": ("m",),
    "u_hold": ("N", "V"),
    "d_mag": ("N",),
    # more times
    "h_max": ("s",),
    "output_dt": ("s",),
    "sample_time": ("s",),
    "max_sample_time": ("s",),
    "ts_min": ("s",),
    "ts_max": ("s",),
    "t_step": ("s",),
    "step_time": ("s",),
    "event_time": ("s",),
    "switch_time": ("s",),
    "rise_time": ("s",),
    "settling_time": ("s",),
    "peak_time": ("s",),
    "solve_time": ("s",),
    "wall_time": ("s",),
    "t_out": ("s",),
    "d_start": ("s",),
    "d_width": ("s",),
    # frequencies
    "f0": ("Hz",),
    "f1": ("Hz",),
    "freq": ("Hz", "rad/s"),
    "frequency": ("Hz", "rad/s"),
    "omega": ("rad/s",),
    "fps": ("Hz", "1/s"),
}


def units_in(text: str) -> set[str]:
    """The bracketed units of a description: ``"cart mass [kg]"`` -> ``{"kg"}``; a bracket may
    list several, separated by commas (``[rad, rad/s, m, m/s]``)."""
    found = set()
    for group in re.findall(r"\[([^\[\]]+)\]", text):
        found.update(part.strip() for part in group.split(","))
    return found


def unit_problem(name: str, text: str) -> str | None:
    """None when ``name`` is not a physical quantity or ``text`` gives it one of its units."""
    allowed = PHYSICAL.get(name)
    if allowed is None or units_in(text) & {*allowed, "-"}:  # [-]: said to be dimensionless
        return None
    return f"{name!r} is a physical quantity: its description needs a unit in brackets, one of " + ", ".join(
        f"[{u}]" for u in allowed
    )


# ---- what is public -----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Entry:
    """One documented object: its dotted name, what it is, and the object."""

    name: str
    kind: str  # "module", "class", "function", "method", "property"
    obj: object
    owner: type | None = None


def _private(dotted: str) -> bool:
    return any(part.startswith("_") for part in dotted.split("."))


def public_modules() -> list[str]:
    """Dotted names of the public modules and packages of invpend (rule 1)."""
    names = ["invpend"]
    for info in pkgutil.walk_packages(invpend.__path__, "invpend."):
        if not _private(info.name):
            names.append(info.name)
    return sorted(names)


def _unwrap(obj):
    """The Python function behind a numba dispatcher or a functools wrapper."""
    obj = getattr(obj, "py_func", obj)
    return inspect.unwrap(obj) if callable(obj) else obj


def _is_documentable(obj) -> bool:
    return inspect.isclass(obj) or inspect.isfunction(obj)


def _module_names(module) -> list[str]:
    if hasattr(module, "__all__"):
        return list(module.__all__)
    names = []
    for name, value in vars(module).items():
        value = _unwrap(value)
        if not name.startswith("_") and _is_documentable(value) and value.__module__ == module.__name__:
            names.append(name)
    return names


def _members(cls: type) -> list[tuple[str, str, object]]:
    out = []
    for name, value in vars(cls).items():
        if name.startswith("_"):
            continue
        if isinstance(value, property | functools.cached_property):
            out.append((name, "property", value))
        elif isinstance(value, classmethod | staticmethod):
            out.append((name, "method", _unwrap(value.__func__)))
        elif inspect.isfunction(_unwrap(value)):
            out.append((name, "method", _unwrap(value)))
    return out


def public_api() -> list[Entry]:
    """Every public module, class, function, method and property of invpend (rules 1-3)."""
    modules = {name: importlib.import_module(name) for name in public_modules()}
    entries = [Entry(name, "module", module) for name, module in modules.items()]
    seen: dict[int, str] = {}
    for modname, module in modules.items():
        for name in _module_names(module):
            obj = _unwrap(getattr(module, name))
            if not _is_documentable(obj) or id(obj) in seen:
                continue
            home = obj.__module__ if obj.__module__ in modules else modname
            if home != modname and home in modules and name in _module_names(modules[home]):
                continue  # checked where it is defined
            seen[id(obj)] = f"{home}.{obj.__qualname__}"
            qual = f"{home}.{obj.__qualname__}"
            if inspect.isclass(obj):
                entries.append(Entry(qual, "class", obj))
                for member, kind, value in _members(obj):
                    entries.append(Entry(f"{qual}.{member}", kind, value, owner=obj))
            else:
                entries.append(Entry(qual, "function", obj))
    comments = _comment_docs(modules)
    documented_by_comment = {e.name for e in comments}
    # a namedtuple without a docstring of its own is documented by the #: comment on its
    # assignment (autodoc shows that comment as the class's text): rule 5 checks the comment
    entries = [e for e in entries if not (_is_namedtuple(e.obj) and e.name in documented_by_comment)]
    return entries + comments


def _is_namedtuple(obj) -> bool:
    return inspect.isclass(obj) and issubclass(obj, tuple) and hasattr(obj, "_fields")


def _comment_docs(modules: dict) -> list[Entry]:
    """The ``#:`` comments that document public data (rule 5): what autodoc shows for them."""
    from sphinx.pycode import ModuleAnalyzer

    out = []
    for modname, module in modules.items():
        # every invpend module has its source: one the analyzer cannot read is an error, not left out
        docs = ModuleAnalyzer.for_module(modname).find_attr_docs()
        for (owner, name), lines in docs.items():
            if name.startswith("_") or (owner and (owner.startswith("_") or not hasattr(module, owner))):
                continue
            where = f"{modname}.{owner}.{name}" if owner else f"{modname}.{name}"
            out.append(Entry(where, "data", "\n".join(lines)))
    return out


# ---- the checks ---------------------------------------------------------------------------------
def _is_pydantic(cls) -> bool:
    try:
        import pydantic
    except ImportError:  # pragma: no cover - a core dependency
        return False
    return inspect.isclass(cls) and issubclass(cls, pydantic.BaseModel)


def _signature_params(entry: Entry) -> list[str] | None:
    """The parameter names the docstring must document, or None when there is no own signature."""
    obj = entry.obj
    if entry.kind == "class":
        if _is_pydantic(obj):
            return None  # rule 4: the fields are documented by their descriptions
        own_init = any(
            ("__init__" in vars(k) or "__new__" in vars(k)) and k.__module__.startswith("invpend")
            for k in obj.__mro__
            if k is not object
        )
        if not own_init:
            return None
        try:
            sig = inspect.signature(obj)
        except (TypeError, ValueError):
            return None
    elif entry.kind in ("function", "method"):
        sig = inspect.signature(obj)
    else:
        return None
    inherited = set()
    if entry.kind == "class" and dataclasses.is_dataclass(obj):  # fields a documented base class defines
        for base in obj.__mro__[1:]:
            if dataclasses.is_dataclass(base) and base.__module__.startswith("invpend"):
                inherited |= {f.name for f in dataclasses.fields(base)}
    names = []
    for i, p in enumerate(sig.parameters.values()):
        if (i == 0 and p.name in ("self", "cls") and entry.kind != "class") or p.name in inherited:
            continue
        names.append({p.VAR_POSITIONAL: "*", p.VAR_KEYWORD: "**"}.get(p.kind, "") + p.name)
    return names


def _doc_of(entry: Entry) -> str | None:
    obj = entry.obj
    if entry.kind == "data":
        return obj
    if entry.kind == "property":
        fget = obj.fget if isinstance(obj, property) else obj.func
        return fget.__doc__
    if entry.kind == "class":
        doc = obj.__dict__.get("__doc__")  # not inherited
        if (dataclasses.is_dataclass(obj) or _is_namedtuple(obj)) and doc and doc.startswith(f"{obj.__name__}("):
            return None  # the signature that @dataclass or namedtuple writes where the class has no docstring
        return doc
    return obj.__doc__


class _Rst:
    """Docutils with Sphinx's roles and directives stubbed, to parse what numpydoc renders."""

    _ready = False

    @classmethod
    def setup(cls):
        if cls._ready:
            return
        from docutils import nodes
        from docutils.parsers.rst import Directive, directives, roles

        class Ignored(Directive):
            has_content = True
            optional_arguments = 10
            final_argument_whitespace = True
            option_spec = None

            def run(self):
                return []

        Ignored.option_spec = type("AnyOptions", (dict,), {"__missing__": lambda self, k: directives.unchanged})()
        for name in ("seealso", "only", "versionadded", "versionchanged", "deprecated", "plot", "autosummary"):
            directives.register_directive(name, Ignored)
        for name in ("func", "class", "meth", "mod", "attr", "obj", "data", "exc", "const", "ref", "doc", "term"):
            for full in (name, f"py:{name}"):
                roles.register_generic_role(full, nodes.literal)
        cls._ready = True

    @classmethod
    def problems(cls, rst: str) -> list[str]:
        import io

        from docutils.core import publish_doctree
        from docutils.frontend import get_default_settings
        from docutils.parsers.rst import Parser
        from docutils.readers.standalone import Reader

        cls.setup()
        if not hasattr(cls, "_settings"):  # built once: docutils' option parsing is most of its time
            cls._settings = get_default_settings(Parser, Reader)
            cls._settings.report_level = 2
            cls._settings.halt_level = 5
        stream = io.StringIO()
        cls._settings.warning_stream = stream
        publish_doctree(rst, source_path="<docstring>", settings=cls._settings)  # parse and transforms
        return [line for line in stream.getvalue().splitlines() if line.strip()]


@functools.cache
def _sphinx_template():
    from numpydoc.docscrape_sphinx import SphinxDocString

    return SphinxDocString("").template  # numpydoc's own, loaded once (jinja compiles it on every load)


def check_docstring(doc: str | None, params: list[str] | None = None, kind: str = "function") -> list[str]:
    """Every problem of one docstring (an empty list when it is good).

    Parameters
    ----------
    doc : str or None
        The docstring as Python stores it (``obj.__doc__``).
    params : list of str or None
        The parameter names of the signature (``*args``/``**kwargs`` with their stars), or None when
        the object has no signature to check against.
    kind : str
        What the object is, for the messages.
    """
    from numpydoc.docscrape import NumpyDocString
    from numpydoc.docscrape_sphinx import SphinxDocString

    if not doc or not doc.strip():
        return [f"no docstring ({kind})"]
    text = inspect.cleandoc(doc)
    problems = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            parsed = NumpyDocString(text)
            rendered = str(SphinxDocString(text, config={"template": _sphinx_template()}))
        except Exception as exc:  # numpydoc raises ValueError on duplicate or malformed sections
            return problems + [f"numpydoc cannot parse it: {exc}"]
    summary = " ".join(parsed["Summary"]).strip()
    if not summary or summary.endswith(":"):
        problems.append(f"no summary line: {text.splitlines()[0].strip()!r}")
    problems += [f"numpydoc: {w.message}" for w in caught]
    problems += [f"reST: {line}" for line in _Rst.problems(rendered)]
    documented, quantities = {}, {}
    sections = ["Parameters", "Other Parameters"] + (["Attributes"] if kind == "class" else [])
    for p in [p for section in sections for p in parsed[section]]:
        for name in p.name.split(","):
            documented[name.strip()] = (p.type + " " + " ".join(p.desc)).strip()
            if not re.match(r"(str|bool|int|callable|object)\b", p.type.strip()):  # a name or a flag is no quantity
                quantities[name.strip()] = documented[name.strip()]
    if params is not None:
        bare = {n.lstrip("*"): n for n in params}
        for name in params:
            if name not in documented and name.lstrip("*") not in documented:
                problems.append(f"parameter {name!r} is not documented in Parameters")
        for name in documented:
            if name.lstrip("*") not in bare:
                problems.append(f"Parameters documents {name!r}, which is not in the signature")
    for name, desc in quantities.items():
        problem = unit_problem(name.lstrip("*"), desc)
        if problem:
            problems.append(problem)
    return problems


def _field_kind(annotation) -> str:
    """``"tag"`` (a Literal of one value), ``"label"`` (str, bool, int or a Literal: no unit) or
    ``"quantity"`` (anything else: a number or an array of numbers) for a pydantic field's annotation."""
    import typing

    while typing.get_origin(annotation) is typing.Annotated:
        annotation = typing.get_args(annotation)[0]
    args = [a for a in typing.get_args(annotation) if a is not type(None)]
    if typing.get_origin(annotation) is typing.Literal:
        return "tag" if len(args) == 1 else "label"
    if annotation in (str, bool, int):
        return "label"
    if args and all(_field_kind(a) == "label" for a in args):  # Optional[str], str | int, ...
        return "label"
    return "quantity"


def check_entry(entry: Entry) -> list[str]:
    """The problems of one public object, including its pydantic fields' descriptions (rule 4)."""
    doc = _doc_of(entry)
    if entry.kind == "data":  # a comment, rendered as reST: only its markup is checked
        return [f"reST: {line}" for line in _Rst.problems(doc)]
    problems = check_docstring(doc, _signature_params(entry), entry.kind)
    if entry.kind == "property":
        short = entry.name.rsplit(".", 1)[1]
        problem = unit_problem(short, doc or "")
        if problem:
            problems.append(problem)
    if entry.kind == "class" and _is_pydantic(entry.obj):
        own = set(vars(entry.obj).get("__annotations__", {}))
        for field, info in entry.obj.model_fields.items():
            if field not in own:
                continue
            kind = _field_kind(info.annotation)
            if not (info.description or "").strip():
                if kind != "tag":
                    problems.append(f"field {field!r} has no Field(description=...)")
                continue
            problem = unit_problem(field, info.description) if kind == "quantity" else None
            if problem:
                problems.append(f"field {problem}")
    return problems


# ---- the tests ----------------------------------------------------------------------------------
API = public_api()


def test_the_walk_finds_the_api():
    """The walk reaches the modules and names the docs show (so an empty walk cannot pass)."""
    names = {e.name for e in API}
    for expected in (
        "invpend.params.Params",
        "invpend.params.Params.total_mass",
        "invpend.models.nonlinear",
        "invpend.design.lqr",
        "invpend.sim.loop.simulate",
        "invpend.specs.scenario_spec.ScenarioSpec",
        "invpend.envs",
        "invpend.studio",
    ):
        assert expected in names, expected
    assert not any(_private(e.name.removeprefix("invpend.")) and e.kind == "module" for e in API)
    assert len(API) > 300


@pytest.mark.parametrize("entry", API, ids=lambda e: e.name)
def test_public_name_has_a_docstring_with_units(entry):
    problems = check_entry(entry)
    assert not problems, f"{entry.name} ({entry.kind}):\n  " + "\n  ".join(problems)


# ---- the checker can fail -----------------------------------------------------------------------
def _sample(M, dt, gain=1.0):
    """Sample a thing.

    Parameters
    ----------
    M : float
        Cart mass [kg].
    dt : float
        Time step [s].
    gain : float
        A dimensionless gain.
    """


def test_checker_accepts_a_good_docstring():
    assert check_docstring(_sample.__doc__, ["M", "dt", "gain"]) == []
    assert (
        check_docstring(
            "State vectors.\n\nParameters\n----------\nz : ndarray, shape (4,)\n    State [rad, rad/s, m, m/s].\n",
            ["z"],
        )
        == []
    )


@pytest.mark.parametrize(
    "doc, params, expected",
    [
        (None, [], "no docstring"),
        ("", [], "no docstring"),
        ("Parameters\n----------\nM : float\n    Cart mass [kg].\n", ["M"], "no summary line"),
        # a physical parameter without its unit
        ("Sample.\n\nParameters\n----------\nM : float\n    Cart mass.\n", ["M"], "'M' is a physical quantity"),
        ("Sample.\n\nParameters\n----------\ndt : float\n    Step [m].\n", ["dt"], "'dt' is a physical quantity"),
        # a parameter in the signature that is not documented
        ("Sample.\n\nParameters\n----------\nM : float\n    Cart mass [kg].\n", ["M", "dt"], "'dt' is not documented"),
        ("Sample.", ["gain"], "'gain' is not documented"),
        # a documented parameter that is not in the signature
        ("Sample.\n\nParameters\n----------\nM : float\n    Cart mass [kg].\n", [], "not in the signature"),
        # numpydoc: an unknown section, a duplicated section
        ("Sample.\n\nParamters\n---------\nM : float\n    Cart mass [kg].\n", [], "numpydoc"),
        ("Sample.\n\nReturns\n-------\nx : float\n    a.\n\nReturns\n-------\ny : float\n    b.\n", [], "numpydoc"),
        # reST Sphinx would stop at: an unclosed inline literal, a reference to no target
        ("Sample with ``an open literal.", [], "reST"),
        ("Sample of the_ thing.", [], "reST"),
    ],
)
def test_checker_fails_on_bad_docstrings(doc, params, expected):
    problems = check_docstring(doc, params)
    assert any(expected in p for p in problems), problems


def test_checker_fails_on_a_synthetic_function_and_model():
    """The whole path, from an object to its problems: signature, units, pydantic fields."""

    def bad(M, dt, u):
        """Do a thing.

        Parameters
        ----------
        M : float
            Cart mass.
        dt : float
            Step [s].
        """

    problems = check_entry(Entry("bad", "function", bad))
    assert any("'M' is a physical quantity" in p for p in problems), problems
    assert any("'u' is not documented" in p for p in problems), problems

    from pydantic import BaseModel, Field

    class Model(BaseModel):
        """A model."""

        dt: float = Field(0.01, description="the step")
        name: str = "x"
        type: Literal["model"] = "model"
        count: int = Field(3, description="how many")

    problems = check_entry(Entry("Model", "class", Model))
    assert any("field 'dt' is a physical quantity" in p for p in problems), problems
    assert any("field 'name' has no Field(description=...)" in p for p in problems), problems
    assert len(problems) == 2, problems  # the tag and the count are fine

    class Plain:
        def __init__(self, t):
            pass

    problems = check_entry(Entry("Plain", "class", Plain))
    assert problems == ["no docstring (class)"]

    @dataclasses.dataclass
    class Record:
        t: float

    assert check_entry(Entry("Record", "class", Record)) == ["no docstring (class)"]
    assert check_entry(Entry("LIMIT", "data", "stop when |x| exceeds this")) != []
    Bundle = collections.namedtuple("Bundle", "t u")
    assert check_entry(Entry("Bundle", "class", Bundle)) == ["no docstring (class)"]
    assert check_entry(Entry("LIMIT", "data", "stop when ``|x|`` exceeds this")) == []


def test_units_in_reads_brackets():
    assert units_in("cart mass [kg]") == {"kg"}
    assert units_in("state [rad, rad/s, m, m/s], order from conventions") == {"rad", "rad/s", "m", "m/s"}
    assert units_in("no unit") == set()
