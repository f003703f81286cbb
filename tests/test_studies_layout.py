"""The studies import one another without a cycle (issue 19): shared timing and progress
helpers and the workloads live in modules of their own, each study in its own file."""

import ast
import os

import mitsdf_studies

HERE = os.path.dirname(mitsdf_studies.__file__)


def imports(path):
    """The mitsdf_studies modules a file imports, at any depth (lazy imports included)."""
    out = set()
    for node in ast.walk(ast.parse(open(path).read())):
        if isinstance(node, ast.ImportFrom) and node.module:
            if node.module == "mitsdf_studies":
                out |= {a.name for a in node.names}
            elif node.module.startswith("mitsdf_studies."):
                out.add(node.module.split(".")[1])
        elif isinstance(node, ast.Import):
            out |= {a.name.split(".")[1] for a in node.names
                    if a.name.startswith("mitsdf_studies.")}
    return out


def cycle(graph):
    """An import cycle of ``graph`` (module -> imported modules) as a list, or None."""
    state = {}

    def visit(m, path):
        if state.get(m) == "done":
            return None
        if state.get(m) == "open":
            return path[path.index(m):] + [m]
        state[m] = "open"
        for n in sorted(graph.get(m, ())):
            found = visit(n, path + [m])
            if found:
                return found
        state[m] = "done"
        return None

    for m in sorted(graph):
        found = visit(m, [])
        if found:
            return found
    return None


def test01_no_import_cycle():
    graph = {f[:-3]: imports(os.path.join(HERE, f)) for f in os.listdir(HERE) if f.endswith(".py")}
    assert {"timing", "workloads"} <= set(graph)
    assert cycle(graph) is None, " -> ".join(cycle(graph))


def test02_the_checker_sees_a_cycle(tmp_path):
    """The check above can fail: a lazy import of a study that imports the first back is
    read, and the cycle is found."""
    a = tmp_path / "a.py"
    a.write_text("def f():\n    from mitsdf_studies import b\n")
    assert imports(str(a)) == {"b"}
    assert cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert cycle({"a": {"b"}, "b": set()}) is None
