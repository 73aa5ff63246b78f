"""``python/psg/_psg_io.pyi`` against the built native module: the same public names,
and for every function, method and constructor the same parameters (name, kind,
default). A binding changed without its stub fails here.

Stubtest-like but self-contained (no mypy): the stub is read with ``ast``, the module
with ``inspect`` (PyO3's ``__text_signature__``).
"""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import pytest

from psg import _psg_io as native

STUB = Path(native.__file__).with_name("_psg_io.pyi")
TREE = ast.parse(STUB.read_text())
# Names that exist only for type checkers (a TypedDict describing a returned dict).
TYPING_ONLY = {
    node.name
    for node in TREE.body
    if isinstance(node, ast.ClassDef) and any(isinstance(b, ast.Name) and b.id == "TypedDict" for b in node.bases)
}


def _public(names) -> set[str]:
    return {n for n in names if not n.startswith("_")}


def _stub_defs(body) -> dict[str, ast.AST]:
    out: dict[str, ast.AST] = {}
    for node in body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            out[node.name] = node
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            out[node.target.id] = node
        elif isinstance(node, ast.ImportFrom):  # an explicit re-export: `from m import X as X`
            out.update({a.name: node for a in node.names if a.asname == a.name})
    return out


STUB_TOP = _stub_defs(TREE.body)


def _stub_params(fn: ast.FunctionDef, drop_first: bool) -> list[tuple[str, str, object]]:
    """(name, kind, default) of each parameter; default is a literal, ``inspect.Parameter.empty``
    when there is none, or ``...`` when the stub writes one that is not a literal."""
    a = fn.args

    def default(node):
        if node is None:
            return inspect.Parameter.empty
        try:
            return ast.literal_eval(node)
        except ValueError:
            return ...

    positional = a.posonlyargs + a.args
    pos_defaults = [None] * (len(positional) - len(a.defaults)) + list(a.defaults)
    params = [(p.arg, "positional", default(d)) for p, d in zip(positional, pos_defaults)]
    if a.vararg:
        params.append((a.vararg.arg, "var_positional", inspect.Parameter.empty))
    params += [(p.arg, "keyword_only", default(d)) for p, d in zip(a.kwonlyargs, a.kw_defaults)]
    if a.kwarg:
        params.append((a.kwarg.arg, "var_keyword", inspect.Parameter.empty))
    return params[1:] if drop_first else params


def _runtime_params(obj, drop_self: bool = False) -> list[tuple[str, str, object]]:
    kinds = {
        inspect.Parameter.POSITIONAL_ONLY: "positional",
        inspect.Parameter.POSITIONAL_OR_KEYWORD: "positional",
        inspect.Parameter.VAR_POSITIONAL: "var_positional",
        inspect.Parameter.KEYWORD_ONLY: "keyword_only",
        inspect.Parameter.VAR_KEYWORD: "var_keyword",
    }
    sig = inspect.signature(obj)
    params = [(p.name, kinds[p.kind], p.default) for p in sig.parameters.values()]
    return params[1:] if drop_self else params


def _same(stub: list, runtime: list) -> bool:
    if [(n, k) for n, k, _ in stub] != [(n, k) for n, k, _ in runtime]:
        return False
    for (_, _, s), (_, _, r) in zip(stub, runtime):
        if (s is inspect.Parameter.empty) != (r is inspect.Parameter.empty):
            return False
        # The stub may spell a non-literal default as `...`; a literal must equal the runtime's.
        if s is not ... and s is not inspect.Parameter.empty and s != r:
            return False
    return True


def _signatures():
    """(qualified name, stub params, runtime params) for every callable in the stub."""
    for name, node in STUB_TOP.items():
        if isinstance(node, ast.FunctionDef):
            yield name, _stub_params(node, drop_first=False), _runtime_params(getattr(native, name))
        elif isinstance(node, ast.ClassDef) and name not in TYPING_ONLY:
            cls = getattr(native, name)
            for member in node.body:
                if not isinstance(member, ast.FunctionDef):
                    continue
                constructor = member.name in ("__new__", "__init__")
                if member.name.startswith("__") and not constructor:
                    continue
                if any(isinstance(d, ast.Name) and d.id == "property" for d in member.decorator_list):
                    continue
                if constructor:
                    yield f"{name}()", _stub_params(member, drop_first=True), _runtime_params(cls)
                    continue
                static = any(isinstance(d, ast.Name) and d.id == "staticmethod" for d in member.decorator_list)
                method = getattr(cls, member.name)
                yield (
                    f"{name}.{member.name}",
                    _stub_params(member, drop_first=not static),
                    _runtime_params(method, not static),
                )


def test_the_stub_names_exactly_the_public_names_of_the_module() -> None:
    runtime = _public(dir(native))
    stub = _public(STUB_TOP) - TYPING_ONLY
    assert runtime - stub == set(), "in the module but not in _psg_io.pyi"
    assert stub - runtime == set(), "in _psg_io.pyi but not in the module"


def test_stub_classes_have_the_public_members_of_the_native_classes() -> None:
    problems = []
    for name, node in STUB_TOP.items():
        if (
            not isinstance(node, ast.ClassDef)
            or name in TYPING_ONLY
            or issubclass(getattr(native, name), BaseException)
        ):
            continue
        runtime = _public(vars(getattr(native, name)))
        stub = _public(_stub_defs(node.body))
        if runtime != stub:
            problems.append(
                f"{name}: missing in stub {sorted(runtime - stub)}, not at runtime {sorted(stub - runtime)}"
            )
    assert problems == []


def _native_classes() -> list[ast.ClassDef]:
    return [
        node
        for name, node in STUB_TOP.items()
        if isinstance(node, ast.ClassDef)
        and name not in TYPING_ONLY
        and not issubclass(getattr(native, name), BaseException)
    ]


@pytest.mark.parametrize("node", _native_classes(), ids=lambda n: n.name)
def test_native_classes_are_final_and_built_by_new(node: ast.ClassDef) -> None:
    """PyO3 classes cannot be subclassed and are constructed by ``__new__``: the stub says so."""
    with pytest.raises(TypeError):
        type("Sub", (getattr(native, node.name),), {})
    assert any(isinstance(d, ast.Name) and d.id == "final" for d in node.decorator_list), "mark it @final"
    methods = {m.name for m in node.body if isinstance(m, ast.FunctionDef)}
    assert "__init__" not in methods, "write the constructor as __new__(cls, ...)"


@pytest.mark.parametrize(
    ("name", "stub", "runtime"), list(_signatures()), ids=lambda v: v if isinstance(v, str) else ""
)
def test_signatures_match(name: str, stub: list, runtime: list) -> None:
    assert _same(stub, runtime), f"stub {stub}\nruntime {runtime}"


# --- the TypedDicts of returned dicts against real returns ---------------------------------
def _typed_dict_keys(name: str) -> tuple[set[str], set[str]]:
    """(required, optional) keys of the stub's TypedDict ``name``."""
    node = STUB_TOP[name]
    total = not any(
        k.arg == "total" and isinstance(k.value, ast.Constant) and k.value.value is False for k in node.keywords
    )
    required, optional = set(), set()
    for item in node.body:
        if isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name):
            ann = item.annotation
            not_required = (
                isinstance(ann, ast.Subscript) and isinstance(ann.value, ast.Name) and ann.value.id == "NotRequired"
            )
            (optional if not_required or not total else required).add(item.target.id)
    return required, optional


def _assert_matches(name: str, value: dict) -> None:
    required, optional = _typed_dict_keys(name)
    assert required <= set(value), f"{name}: missing at runtime {sorted(required - set(value))}"
    assert set(value) <= required | optional, f"{name}: not in the stub {sorted(set(value) - required - optional)}"


def test_sampler_stats_match_their_typed_dicts_with_and_without_a_device() -> None:
    import numpy as np

    with native.virtual_sampler(np.full((5, 3), 0.3), loadcell=False, mocap=False) as sampler:
        while sampler.running:
            sampler.read(timeout=1.0)
        stats = sampler.stats()
    _assert_matches("SamplerStats", stats)
    assert {"acks", "reconnects"} <= set(stats), "the device counters are there with a device"
    _assert_matches("FaultCounts", stats["faults"])
    for source in stats["sources"].values():
        _assert_matches("SourceStats", source)
    for event in stats["events"]:
        _assert_matches("SamplerEvent", event)

    deviceless = native.Sampler.synthetic(rate_hz=100.0, channels=2)
    with deviceless:
        deviceless.read(timeout=2.0)
        stats = deviceless.stats()
    _assert_matches("SamplerStats", stats)
    assert "acks" not in stats and stats["faults"] == {}


def test_feed_decoder_and_peripheral_stats_match_their_typed_dicts() -> None:
    feed = native.ExternalFeed("probe", ["a"])
    _assert_matches("SourceStats", feed.stats())
    decoder = native.StreamDecoder()
    decoder.feed(b"\x01\x02\x00")
    _assert_matches("DecoderStats", decoder.stats)
    with native.PeripheralSim() as sim:
        _assert_matches("PeripheralStats", sim.stats())


def test_psg_error_is_one_class_for_python_and_rust() -> None:
    import psg

    assert native.PsgError is psg.PsgError
    for name in ("ProtocolError", "DeviceDisconnected", "DeviceTimeout", "ConfigError", "SafetyError"):
        assert issubclass(getattr(native, name), psg.PsgError), name
