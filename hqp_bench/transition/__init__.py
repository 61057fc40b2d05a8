"""Continuous task transitions (Kim et al., Section III, eqs. 11-18). Pure numpy + the HQP.

Four concerns:

* **Activation profiles** β(t) (:mod:`.profiles`): cubic smoothstep (the authors' choice) and a
  tanh sigmoid (the paper names both), monotone, C¹, exactly 0 before and 1 after the transition.
* **Transition plans** (:mod:`.plans`): for any change of stack (insert, remove, replace, swap,
  any reordering, or several at once), which task keeps its full bounds (``keep``), which blends in from the
  old stack's solution (``arrive``, β: 0 → 1, eq. 11 insertion / the task moving up in eq. 17)
  and which blends out towards the new stack's solution (``depart``, β: 1 → 0, eq. 11 removal /
  the task moving down in eq. 17), and in which order the blended cascade holds them.
* **Cascade specs** (:mod:`.specs`): a cascade is a tuple of ``Entry`` (task, β, the cascade
  whose solution the blended rows are offset by; each β by name, :mod:`.betas`: the tick's
  value, or a reference to a tick program's slot), **and their solver** (:mod:`.solver`):
  ``CascadeSolver`` solves a spec by the reference core, solving the offset cascades first,
  every cascade at most once per tick, and every prefix shared by several cascades once; the
  compiled core solves a tick's specs as a tick program (:mod:`.program`, the controller's;
  :mod:`.program_solver` for other callers).

The blended rows of a task with bounds ``[l, u]`` on ``J q̈`` (after ``J̇q̇``) are (eq. 11/17)::

    β l + (1-β) J q̈_ref  <=  J q̈  <=  β u + (1-β) J q̈_ref

with ``q̈_ref`` the solution of the offset cascade: at β = 1 the task is itself, at β = 0 it is
pinned to the value it has in ``q̈_ref`` (an infinite bound stays infinite).

Imports nothing on purpose: the modules are imported where they are needed.
"""
