"""The Python package without private reach (issue 17, item 6).

Read from the source (ast): the modules of ``lbspline_rs`` import each other without a cycle (imports
inside functions count), with ``fieldstore <- operators <- evolver <- fields`` for the four that an
evolving field passes through, and no module touches a private attribute (``x._core``, ``x._options``,
``x._data``, ``x._control_density()``, ...) of an object other than ``self``/``cls``. Then the public
members that replaced the private reach: ``Evolver.density``, ``step(defer_density=True)`` with
``control_density()``, ``Evolver.surface_operators()`` and ``Fields.replace_all``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import lbspline_rs as lb
import numpy as np
import pytest
from lbspline_rs.fields import Fields, ReactionDiffusion

PACKAGE = Path(lb.__file__).resolve().parent
MODULES = {p.stem: p for p in sorted(PACKAGE.glob("*.py"))}
#: Every submodule, the compiled ``_core`` included (``from . import _core`` is not the package).
SUBMODULES = {p.name.split(".")[0] for p in PACKAGE.iterdir() if p.name.endswith((".py", ".pyi", ".so", ".pyd"))}


def imports(path: Path) -> set[str]:
    """Modules of the package that ``path`` imports anywhere in it (``__init__`` for the package)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level == 1:
                parts = node.module.split(".") if node.module else []
            elif node.level == 0 and node.module and node.module.split(".")[0] == "lbspline_rs":
                parts = node.module.split(".")[1:]
            else:
                continue
            if parts:
                out.add(parts[0])
            else:  # from . import a, b / from lbspline_rs import a, b
                out.update(a.name if a.name in SUBMODULES else "__init__" for a in node.names)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")
                if parts[0] == "lbspline_rs":
                    out.add(parts[1] if len(parts) > 1 else "__init__")
    return {m for m in out if m in MODULES}


def private_reach(path: Path) -> list[str]:
    """``obj._name`` (not dunder) where ``obj`` is not ``self`` or ``cls``: ``"file:line: code"``."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if (
            isinstance(node, ast.Attribute)
            and node.attr.startswith("_")
            and not node.attr.startswith("__")
            and not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"))
        ):
            found.append(f"{path.name}:{node.lineno}: {ast.unparse(node)}")
    return found


def cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph`` (module -> imported modules), or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        path.append(m)
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                return path[path.index(d) :] + [d]
            if d not in state and (found := visit(d)):
                return found
        path.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (found := visit(m)):
            return found
    return None


def test_the_package_imports_without_a_cycle():
    graph = {m: imports(p) - {m} for m, p in MODULES.items()}
    assert cycle(graph) is None, f"import cycle: {' -> '.join(cycle(graph) or [])}"


def test_fields_operators_and_evolver_import_in_one_direction():
    order = ["fieldstore", "operators", "evolver", "fields"]  # each may import only those before it
    for i, m in enumerate(order):
        above = set(order[i + 1 :])
        assert not imports(MODULES[m]) & above, (m, sorted(imports(MODULES[m]) & above))


def test_the_cycle_check_finds_a_cycle():
    assert cycle({"evolver": {"fields"}, "fields": {"operators"}, "operators": {"evolver"}}) == [
        "evolver",
        "fields",
        "operators",
        "evolver",
    ]
    assert cycle({"a": {"b"}, "b": set()}) is None


def test_no_module_reaches_into_another_objects_private_state():
    found = [hit for p in MODULES.values() for hit in private_reach(p)]
    assert found == [], "\n".join(found)


def test_the_private_reach_check_sees_the_old_reach(tmp_path):
    src = (
        "def f(self, ev):\n    ev._core.defer_density = True\n    self._fields._data['u'] = 1\n    self._core.step()\n"
    )
    path = tmp_path / "sample.py"
    path.write_text(src, encoding="utf-8")
    assert private_reach(path) == ["sample.py:2: ev._core", "sample.py:3: self._fields._data"]


# ------------------------------------------------------------------------------ the public members
def _shrinking(n=500, **kw):
    return lb.Evolver(lb.shapes.sphere(n).points, dt=2e-3, **kw)


def test_density_is_the_bounds_or_none():
    assert _shrinking().density == lb.evolver.AUTO_DENSITY
    assert _shrinking(density=(0.5, 3.0)).density == (0.5, 3.0)
    assert _shrinking(density=None).density is None


def test_deferred_density_control_equals_the_control_inside_a_step():
    """``step(defer_density=True)`` then ``control_density()`` is one ordinary step, bit for bit,
    through density events (removals on the shrinking sphere), fields mapped alike."""
    a, b = _shrinking(), _shrinking()
    for ev in (a, b):
        ev.fields["z"] = ev.points[:, 2]
    for _ in range(70):
        a.step()
        b.step(defer_density=True)
        b.control_density()
    assert a.stats["repatches"] >= 1  # the density events happened
    assert a.n_points == b.n_points and a.stats == b.stats
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.fields["z"], b.fields["z"])


def test_a_deferred_step_leaves_density_control_to_later():
    a, b = _shrinking(), _shrinking()
    while a.stats["repatches"] == 0:
        a.step()
        b.step(defer_density=True)
    assert b.stats["repatches"] == 0 and b.n_points == 500  # nothing resampled yet
    b.control_density()
    assert b.stats["repatches"] == a.stats["repatches"] and b.n_points == a.n_points
    b.step()  # the flag does not stick
    a.step()
    np.testing.assert_array_equal(a.points, b.points)


def test_evolver_surface_operators_is_what_surface_operators_gives():
    ev = _shrinking(300)
    ev.step(3)
    for kw in ({}, {"evaluate": "patch"}, {"sigma": None}, {"sigma": 0.2, "area_cells": 2}):
        mine, public = ev.surface_operators(**kw), lb.surface_operators(ev, **kw)
        assert isinstance(mine, lb.SurfaceOperators) and mine.n_points == ev.n_points
        for name in ("laplacian", "gradient", "divergence"):
            x, y = getattr(mine, name), getattr(public, name)
            assert (x != y).nnz == 0, (kw, name)
        np.testing.assert_array_equal(mine.area, public.area)
    # sigma=None is the Evolver's 0.3 (the static cloud's None means unweighted).
    np.testing.assert_array_equal(ev.surface_operators(sigma=None).area, ev.surface_operators(sigma=0.3).area)
    with pytest.raises(ValueError, match="evaluate"):
        ev.surface_operators(evaluate="cell")
    with pytest.raises(ValueError, match="area_cells"):
        ev.surface_operators(area_cells=0)
    with pytest.raises(ValueError, match="sigma"):
        ev.surface_operators(sigma=-1.0)


def test_fields_replace_all_checks_everything_before_changing_anything():
    n = [3]
    f = Fields(lambda: n[0])
    f["u"], f["w"] = [1.0, 2.0, 3.0], 0.5
    n[0] = 2  # the cloud was resampled
    with pytest.raises(ValueError, match="exactly the fields"):
        f.replace_all({"u": [1.0, 2.0]})
    with pytest.raises(ValueError, match=r"fields\['w'\]: expected shape \(2,\)"):
        f.replace_all({"u": [1.0, 2.0], "w": [1.0, 2.0, 3.0]})
    with pytest.raises(ValueError, match="finite"):
        f.replace_all({"u": [1.0, np.nan], "w": [1.0, 2.0]})
    np.testing.assert_array_equal(f["u"], [1.0, 2.0, 3.0])  # unchanged
    src = np.array([4.0, 5.0])
    f.replace_all({"w": src, "u": [6.0, 7.0]})
    src[0] = -1.0
    assert list(f) == ["u", "w"]  # order kept
    np.testing.assert_array_equal(f["u"], [6.0, 7.0])
    np.testing.assert_array_equal(f["w"], [4.0, 5.0])  # a copy


def test_reaction_diffusion_takes_an_evolver_or_a_cloud():
    ev = _shrinking(300)
    rd = ReactionDiffusion(ev, {"u": 1.0}, initial={"u": ev.points[:, 0]})
    assert rd.evolver is ev and rd.fields is ev.fields
    rd.step()
    assert ev.step_count == 1
    still = ReactionDiffusion(lb.shapes.sphere(300).points, {"u": 1.0}, dt=1e-2, initial={"u": 1.0})
    assert still.evolver is None and isinstance(still.fields, Fields)
