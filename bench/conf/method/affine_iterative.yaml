# Christy and Horaud (1996) affine iterations: repeated weak / paraperspective
# factorization of perspective-corrected points until max |delta eps| < tol.
_target_: methods.affine_iterative.AffineIterative
base: para          # para (Eq. 19) or weak (Eq. 18)
tol: 1.0e-4         # on max |delta eps| (dimensionless); see the class docstring
max_iterations: 30
