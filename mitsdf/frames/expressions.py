"""Per-frame values of ``-D name=EXPR``: plain values pass through, expressions of the frame's
time ``t`` and index ``frame`` are checked against an allowlist and evaluated by simpleeval
(never Python's ``eval``).

A value is *plain* when it is a number, a comma-separated list of numbers, or a word or path
(``soft``, ``Au``, ``textures/sky.exr``) that neither reads ``t`` or ``frame`` nor calls
anything: it reaches the XML unchanged, as ``-D`` always did. Anything else is an expression, and every name,
function, operator and constant in it must be allowed, or it is refused before any frame is
rendered, the offending part named. A comma-separated list of expressions
(``"0, 0.5*sin(t), 0"``) gives one value per component, for points, vectors and colours.
"""

import ast
import math
import operator
import re

NAMES = {"pi": math.pi, "e": math.e, "tau": math.tau}
VARIABLES = ("t", "frame")
FUNCTIONS = {f.__name__: f for f in (math.sin, math.cos, math.tan, math.asin, math.acos,
                                     math.atan, math.atan2, math.sinh, math.cosh, math.tanh,
                                     math.exp, math.log, math.log10, math.sqrt, math.floor,
                                     math.ceil, math.fmod, math.hypot, math.radians,
                                     math.degrees)}
FUNCTIONS.update(min=min, max=max, abs=abs, round=round, pow=math.pow,
                 clamp=lambda x, lo, hi: min(max(x, lo), hi))
OPERATORS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
             ast.Div: operator.truediv, ast.FloorDiv: operator.floordiv, ast.Mod: operator.mod,
             ast.Pow: operator.pow, ast.USub: operator.neg, ast.UAdd: operator.pos,
             ast.Lt: operator.lt, ast.LtE: operator.le, ast.Gt: operator.gt,
             ast.GtE: operator.ge, ast.Eq: operator.eq, ast.NotEq: operator.ne}
# Python's own spelling of what an expression may not contain, for the refusal message.
_KIND = {ast.Attribute: "attribute access", ast.Subscript: "indexing", ast.Lambda: "lambda",
         ast.ListComp: "comprehension", ast.GeneratorExp: "comprehension",
         ast.Dict: "dict", ast.List: "list", ast.Set: "set", ast.Starred: "starred argument",
         ast.NamedExpr: "assignment", ast.JoinedStr: "f-string"}
_NUMBER = r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?"
_NUMBERS = re.compile(rf"^\s*{_NUMBER}(\s*,\s*{_NUMBER})*\s*$")
_WORD_OR_PATH = re.compile(r"^[\w.\-~/\\:]+$")   # no operator but - . / : and no space


class ExpressionError(ValueError):
    """A -D value that is neither plain nor an allowed expression (the message names it)."""


def parse(name, text):
    """One ``-D`` value: a :class:`Define` (plain or expression), refused if not allowed.

    name: the XML's ``$name``; text: what follows ``=``.
    """
    if _NUMBERS.match(text):
        return Define(name, text, None)
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError:
        tree = None
    if tree is None:
        if _WORD_OR_PATH.match(text) or not text.strip():
            return Define(name, text, None)
        raise ExpressionError(f"-D {name}={text!r}: not a plain value nor an expression")
    refused = _refused(tree, text)
    if refused is None:
        return Define(name, text, _components(tree))
    if _WORD_OR_PATH.match(text) and not _uses_variables(tree):   # a word or a file name
        return Define(name, text, None)
    raise ExpressionError(f"-D {name}={text!r}: {refused} is not allowed (expressions may use "
                          f"{', '.join(VARIABLES)}, numbers, + - * / // % **, comparisons and "
                          f"{', '.join(sorted(FUNCTIONS) + sorted(NAMES))})")


def _components(tree):
    """A top-level tuple ``a, b, c`` is a vector of expressions; anything else is one."""
    body = tree.body
    parts = body.elts if isinstance(body, ast.Tuple) else [body]
    return [ast.Expression(body=p) for p in parts]


def _refused(tree, text):
    """The first part of ``tree`` outside the allowlist, described, or None."""
    for node in ast.walk(tree.body):
        if isinstance(node, ast.Name):
            if node.id not in VARIABLES and node.id not in NAMES:
                what = "function" if node.id in _called(tree) else "name"
                if what == "function" and node.id in FUNCTIONS:
                    continue
                return f"{what} {node.id!r}"
        elif isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name):
                return f"call {ast.get_source_segment(text.strip(), node)!r}"
            if node.keywords:
                return f"keyword argument in {ast.get_source_segment(text.strip(), node)!r}"
        elif isinstance(node, ast.Constant):
            if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
                return f"constant {node.value!r}"
        elif isinstance(node, (ast.BinOp, ast.UnaryOp)):
            if type(node.op) not in OPERATORS:
                return f"operator {type(node.op).__name__}"
        elif isinstance(node, ast.Compare):
            bad = [op for op in node.ops if type(op) not in OPERATORS]
            if bad:
                return f"comparison {type(bad[0]).__name__}"
        elif isinstance(node, ast.IfExp):
            continue                      # "a if t < 1 else b": its parts are checked
        elif isinstance(node, ast.Tuple) and node is tree.body:
            continue                      # the components of a vector
        elif isinstance(node, (ast.Load, ast.operator, ast.unaryop, ast.cmpop)):
            continue
        else:
            kind = _KIND.get(type(node), type(node).__name__)
            return f"{kind} {ast.get_source_segment(text.strip(), node)!r}"
    return None


def _uses_variables(tree):
    """Whether ``tree`` reads ``t`` or ``frame`` or calls something: then it was meant as a
    formula (``t.__class__``), not as a word such as ``sky.exr``."""
    return any(isinstance(n, ast.Call) or isinstance(n, ast.Name) and n.id in VARIABLES
               for n in ast.walk(tree))


def _called(tree):
    return {n.func.id for n in ast.walk(tree) if isinstance(n, ast.Call)
            and isinstance(n.func, ast.Name)}


class Define:
    """A ``-D name=value``: ``value`` the text, ``parts`` None for a plain value, else the
    checked expression trees of its components."""

    def __init__(self, name, text, parts):
        self.name, self.text, self.parts = name, text, parts

    @property
    def is_expression(self):
        return self.parts is not None

    def evaluate(self, t, frame):
        """The numbers of this frame (one per component); the text itself if plain.

        t: the frame's time (0 for a still); frame: its index in the sequence.
        """
        if self.parts is None:
            return self.text
        from simpleeval import SimpleEval   # a core dependency, but only expressions need it
        evaluator = SimpleEval(operators=OPERATORS, functions=FUNCTIONS,
                               names=dict(NAMES, t=float(t), frame=int(frame)))
        values = []
        for part in self.parts:
            try:
                value = evaluator.eval(ast.unparse(part))
            except Exception as e:
                raise ExpressionError(f"-D {self.name}={self.text!r} at frame {frame} "
                                      f"(t={t:g}): {type(e).__name__}: {e}") from None
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise ExpressionError(f"-D {self.name}={self.text!r} at frame {frame} "
                                      f"(t={t:g}) gives {value!r}, not a finite number")
            values.append(value)
        return values


def format_value(define, values, integer):
    """The XML text of one frame's value.

    define: the :class:`Define`; values: what :meth:`Define.evaluate` gave; integer: True where
    the XML reads ``$name`` in an ``<integer>``: a whole number is then written without a
    decimal point (``6``, not ``6.0``, which Mitsuba would refuse), another is refused.
    """
    if isinstance(values, str):
        return values
    texts = []
    for v in values:
        if integer:
            if float(v) != int(v):
                raise ExpressionError(f"-D {define.name}={define.text!r} gives {v!r}, but the "
                                      "XML wants an integer")
            texts.append(str(int(v)))
        else:
            texts.append(repr(float(v)))
    return ", ".join(texts)
