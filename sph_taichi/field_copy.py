"""Taichi fields copied out to numpy and back in one kernel per group of like fields (checkpoint.py).

Field.to_numpy and from_numpy compile one kernel per field and direction. A group holds the fields of one
shape, element shape (scalar, vector, matrix) and type; its array is (fields, *shape, *element).
(No ``from __future__ import annotations`` here: Taichi reads the kernels' annotations as objects.)
"""
import numpy as np


def leaves(fields: dict[str, object]) -> list[tuple[str, object]]:
    """(array name, field) for each field, a struct field's members apart (``field/<path>/<member>``)."""
    from taichi.lang.struct import StructField

    out = []
    for path, f in fields.items():
        if isinstance(f, StructField):
            for k in f.keys:
                member = f.get_member_field(k)
                if isinstance(member, StructField):
                    raise TypeError(f"field {path}.{k}: a struct within a struct is not copied")
                out.append((f"field/{path}/{k}", member))
        else:
            out.append((f"field/{path}", f))
    return out


def element_shape(field) -> tuple[int, ...]:
    """The shape of one entry as to_numpy gives it: () a scalar, (n,) a vector, (n, m) a matrix."""
    from taichi.lang.matrix import MatrixField

    if not isinstance(field, MatrixField):
        return ()
    return (field.n,) if field.m == 1 else (field.n, field.m)  # an n x 1 matrix as a vector, as to_numpy has it


def group_key(field) -> tuple:
    """What fields copied by one CopyGroup share: (shape, element shape, type, whether n x 1 matrices)."""
    from taichi.lang.matrix import MatrixField

    column = isinstance(field, MatrixField) and field.m == 1 and field.ndim == 2
    return tuple(field.shape), element_shape(field), field.dtype, column


def _ix(c: int, column: bool):
    """The index of entry c of a vector, or of an n x 1 matrix."""
    return (c, 0) if column else c


class CopyGroup:
    """Fields of one shape, element shape and type, copied out of Taichi and back by one kernel each way (a
    kernel per field would be compiled per field: about 80 of them in the dam break, 3.6 s from an empty kernel
    cache). The array is (fields, *shape, *element)."""

    def __init__(self, names: list[str], fields: list, shape: tuple, element: tuple, dtype, column: bool = False):
        """``column``: the fields are n x 1 matrices (element (n,), each entry indexed [c, 0])."""
        import taichi as ti
        from taichi.lang.util import to_numpy_type

        self.names, self.shape, self.element = names, shape, element
        self.np_dtype = to_numpy_type(dtype)
        fs, nk, scalar = tuple(fields), len(fields), len(element) == 0
        vector, n = len(element) == 1, (element + (1, 1))[0]
        m = element[1] if len(element) == 2 else 1

        if shape == ():
            @ti.kernel
            def out_k(arr: ti.types.ndarray()):
                for k in ti.static(range(nk)):
                    if ti.static(scalar):
                        arr[k] = fs[k][None]
                    elif ti.static(vector):
                        for c in ti.static(range(n)):
                            arr[k, c] = fs[k][None][ti.static(_ix(c, column))]
                    else:
                        for r, c in ti.static(ti.ndrange(n, m)):
                            arr[k, r, c] = fs[k][None][r, c]

            @ti.kernel
            def in_k(arr: ti.types.ndarray()):
                for k in ti.static(range(nk)):
                    if ti.static(scalar):
                        fs[k][None] = arr[k]
                    elif ti.static(vector):
                        for c in ti.static(range(n)):
                            fs[k][None][ti.static(_ix(c, column))] = arr[k, c]
                    else:
                        for r, c in ti.static(ti.ndrange(n, m)):
                            fs[k][None][r, c] = arr[k, r, c]
        else:
            @ti.kernel
            def out_k(arr: ti.types.ndarray()):
                for idx in ti.grouped(fs[0]):
                    for k in ti.static(range(nk)):
                        if ti.static(scalar):
                            arr[k, idx] = fs[k][idx]
                        elif ti.static(vector):
                            for c in ti.static(range(n)):
                                arr[k, idx, c] = fs[k][idx][ti.static(_ix(c, column))]
                        else:
                            for r, c in ti.static(ti.ndrange(n, m)):
                                arr[k, idx, r, c] = fs[k][idx][r, c]

            @ti.kernel
            def in_k(arr: ti.types.ndarray()):
                for idx in ti.grouped(fs[0]):
                    for k in ti.static(range(nk)):
                        if ti.static(scalar):
                            fs[k][idx] = arr[k, idx]
                        elif ti.static(vector):
                            for c in ti.static(range(n)):
                                fs[k][idx][ti.static(_ix(c, column))] = arr[k, idx, c]
                        else:
                            for r, c in ti.static(ti.ndrange(n, m)):
                                fs[k][idx][r, c] = arr[k, idx, r, c]

        self._out, self._in = out_k, in_k

    def entry_shape(self) -> tuple:
        return self.shape + self.element

    def copy_out(self) -> dict[str, np.ndarray]:
        arr = np.empty((len(self.names),) + self.entry_shape(), self.np_dtype)
        self._out(arr)
        return dict(zip(self.names, arr))  # views of one fresh buffer: later steps do not reach them

    def copy_in(self, arrays: dict[str, np.ndarray]) -> None:
        self._in(np.ascontiguousarray(np.stack([arrays[k] for k in self.names]), self.np_dtype))
