"""Adapters between dmirl and other libraries.

* :mod:`dmirl.integrations.gym` -- Gymnasium: a toy-text environment's model
  as a :class:`dmirl.TabularMDP`, episodes of any environment collected with
  their discounted feature sums ``psi``, and a wrapper that replaces an
  environment's reward by a learned one (extra ``dmirl[gym]``).
* :mod:`dmirl.integrations.imitation` -- readers for ``imitation``'s
  trajectories and saved datasets (``imitation`` itself is not needed).

Nothing here is imported by the core; each module imports its library itself.
"""
