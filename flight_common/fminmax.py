"""numpy's ``maximum`` and ``minimum`` of two floats, for the batch engines' compiled kernels
(``sitl_plant.batch_jit``, ``gvac.law.batch_jit``): NaN if either is NaN, else the larger
(smaller) one, the first on a tie, as numpy's loops; Python's ``max``/``min`` differ on NaN."""


def nan_max(a: float, b: float) -> float:
    if a != a or b != b:
        return a + b
    return a if a >= b else b


def nan_min(a: float, b: float) -> float:
    if a != a or b != b:
        return a + b
    return a if a <= b else b
