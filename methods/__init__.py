"""Part of the affine-factorization benchmark harness."""

__affine_bench__ = True
