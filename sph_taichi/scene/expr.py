"""Region expressions such as 'y > 1 - 0.15*sin(2*pi*x)', evaluated on numpy arrays.

Only arithmetic, comparisons, and/or/not, the coordinates x, y, z, pi, and a few numpy
functions are allowed; anything else is rejected before evaluation.
"""
import ast

import numpy as np

FUNCTIONS = {"sin": np.sin, "cos": np.cos, "tan": np.tan, "exp": np.exp, "log": np.log, "sqrt": np.sqrt,
             "abs": np.abs, "minimum": np.minimum, "maximum": np.maximum}
NAMES = {"x", "y", "z", "pi"}
ALLOWED = (ast.Expression, ast.BoolOp, ast.BinOp, ast.UnaryOp, ast.Compare, ast.Call, ast.Name, ast.Load,
           ast.Constant, ast.And, ast.Or, ast.Not, ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow, ast.Mod,
           ast.USub, ast.UAdd, ast.Lt, ast.LtE, ast.Gt, ast.GtE, ast.Eq, ast.NotEq)


class ExpressionError(ValueError):
    pass


def check(text: str) -> ast.Expression:
    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(f"not a valid expression: {exc.msg}") from None
    for node in ast.walk(tree):
        if not isinstance(node, ALLOWED):
            raise ExpressionError(f"{type(node).__name__} is not allowed")
        if isinstance(node, ast.Name) and node.id not in NAMES and node.id not in FUNCTIONS:
            raise ExpressionError(f"unknown name {node.id!r} (use x, y, z, pi, {', '.join(FUNCTIONS)})")
        if isinstance(node, ast.Call) and not (isinstance(node.func, ast.Name) and node.func.id in FUNCTIONS):
            raise ExpressionError("only the listed functions may be called")
        if isinstance(node, ast.Constant) and not isinstance(node.value, (int, float)):
            raise ExpressionError(f"constant {node.value!r} is not a number")
    return tree


class _Rewrite(ast.NodeTransformer):
    """and/or/not on arrays become &, |, ~."""

    def visit_BoolOp(self, node):
        self.generic_visit(node)
        op = ast.BitAnd() if isinstance(node.op, ast.And) else ast.BitOr()
        out = node.values[0]
        for v in node.values[1:]:
            out = ast.BinOp(left=out, op=op, right=v)
        return out

    def visit_UnaryOp(self, node):
        self.generic_visit(node)
        if isinstance(node.op, ast.Not):
            return ast.UnaryOp(op=ast.Invert(), operand=node.operand)
        return node

    def visit_Compare(self, node):
        self.generic_visit(node)
        if len(node.ops) == 1:
            return node
        parts = []
        left = node.left
        for op, right in zip(node.ops, node.comparators):
            parts.append(ast.Compare(left=left, ops=[op], comparators=[right]))
            left = right
        out = parts[0]
        for p in parts[1:]:
            out = ast.BinOp(left=out, op=ast.BitAnd(), right=p)
        return out


def evaluate(text: str, points: np.ndarray) -> np.ndarray:
    """Boolean mask of the points (n x dim) where the expression holds."""
    tree = ast.fix_missing_locations(_Rewrite().visit(check(text)))
    env = {"pi": np.pi, **FUNCTIONS}
    for a, name in enumerate("xyz"):
        env[name] = points[:, a] if a < points.shape[1] else np.zeros(len(points))
    with np.errstate(all="ignore"):
        out = eval(compile(tree, "<where>", "eval"), {"__builtins__": {}}, env)  # noqa: S307 - checked above
    out = np.asarray(out)
    if out.dtype != bool:
        raise ExpressionError("the expression must be a condition (a comparison), not a number")
    return np.broadcast_to(out, (len(points),)).copy()


def evaluate_value(text: str, names: dict) -> np.ndarray:
    """A numeric expression of the given named arrays (for velocity profiles)."""
    tree = check_value(text, set(names))
    env = {"pi": np.pi, **FUNCTIONS, **names}
    with np.errstate(all="ignore"):
        out = eval(compile(tree, "<profile>", "eval"), {"__builtins__": {}}, env)  # noqa: S307 - checked
    return np.asarray(out, float) * np.ones_like(next(iter(names.values())), dtype=float)


def check_value(text: str, names: set) -> ast.Expression:
    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(f"not a valid expression: {exc.msg}") from None
    for node in ast.walk(tree):
        if not isinstance(node, ALLOWED) or isinstance(node, (ast.Compare, ast.BoolOp)):
            raise ExpressionError(f"{type(node).__name__} is not allowed in a value")
        if isinstance(node, ast.Name) and node.id not in names | {"pi"} and node.id not in FUNCTIONS:
            raise ExpressionError(f"unknown name {node.id!r} (use {', '.join(sorted(names))}, pi, functions)")
        if isinstance(node, ast.Call) and not (isinstance(node.func, ast.Name) and node.func.id in FUNCTIONS):
            raise ExpressionError("only the listed functions may be called")
    return tree
