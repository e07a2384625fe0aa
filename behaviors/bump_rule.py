"""When a contact on the moving arm is a bump: the rule the controller sends ``bump`` by.

Transport and retreat pause on a *bump* (docs/chart.md, "Bumps on a moving arm"): a contact
the moving arm's own residual cannot explain. Two ways to be one:

- the compensated contact force crosses ``bump.force_n`` (8 N) upwards: far above any
  residual of the arm's motion;
- a new contact onset from the detector (not a revision of a guess) whose contact force is
  at least the force the motion explains now (``explained_n``, the detector's
  :attr:`~perception.detector.GestureDetector.explained_n`). An onset whose force is still
  within it waits, and is a bump on the first cycle its force rises above it while the
  contact lasts; a contact that ends first was the motion's. On a still arm ``explained_n``
  is 0 and every new onset is a bump on its own cycle.

Plain floats in, a yes or no out: :class:`BumpRule` holds the two bits of memory (force
above the level on the last cycle; an onset not yet taken for a bump).
"""

from __future__ import annotations


class BumpRule:
    """The bump decision, one cycle at a time (see the module docstring).

    ``force_n``: the level [N] whose upward crossing is a bump by itself.
    """

    def __init__(self, force_n: float) -> None:
        self.force_n = float(force_n)
        self.reset()

    def reset(self) -> None:
        self._above = False
        self._pending = False

    def onset(self, force_norm_n: float, explained_n: float) -> bool:
        """A new contact onset this cycle; True: it is a bump now (else it may become one in
        :meth:`step`)."""
        if force_norm_n >= explained_n:
            self._pending = False
            return True
        self._pending = True
        return False

    def step(self, force_norm_n: float, in_contact: bool, explained_n: float) -> bool:
        """After this cycle's onsets: True when this cycle is a bump (an onset's force has
        risen above what the motion explains, or the force crossed ``force_n``)."""
        above = force_norm_n >= self.force_n
        crossed = above and not self._above
        self._above = above
        if self._pending:
            if not in_contact or crossed:
                self._pending = False  # ended within the motion's residual, or bumps below
            elif force_norm_n >= explained_n:
                self._pending = False
                return True
        return crossed
