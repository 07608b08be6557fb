"""An adversarial falsification suite for the certified contraction bound (pipeline.certify).

Random declared systems (:mod:`.strategies`) are certified and then attacked by an oracle that
never reads the symbolic Jacobian the certificate encloses (:mod:`.oracle`): a lower bound on
``sup ‖S J S⁻¹‖₂`` from central differences of ``f`` and local optimisation, verified at 60
digits by an independent evaluator of the declared expressions (:mod:`.evaluator`), secant
ratios of ``f`` itself (a certified constant is a Lipschitz constant of a continuous ``f``),
and containment of high-precision values of ``f`` and ``J`` in the interval enclosures.
:mod:`.check` runs one case and judges it, :mod:`.run` many (``python -m
tests.falsification.run``); :mod:`.regressions` holds the known hard cases as fixed ones.
"""
