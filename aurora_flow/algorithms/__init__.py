"""Pure numerics of aurora-flow: numpy/scipy (and cvxpy for QPs) only.

No I/O, no logging configuration, no plugin or stage knowledge. Every function states
its equation (paper equation or textbook reference), the shapes of its inputs and
outputs, and its cost, so a numerical analyst can read and test each one alone
(pyMOR's ``algorithms`` package is the model).
"""
