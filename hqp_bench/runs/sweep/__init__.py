"""Campaigns: parameter sweeps and Monte-Carlo runs of one scenario (``hqp-bench sweep``).

- :mod:`.spec` -- the campaign (command line or sweep file), its distributions, and the
  expansion into variants, every one validated as a scenario before anything runs;
- :mod:`.worker` -- runs one variant and turns its metrics into a result row (the one code
  path of both engines; light to import, so a worker limits its BLAS threads first);
- :mod:`.engines` -- the ``processes`` (local pool) and ``ray`` engines;
- :mod:`.results` -- the journal that makes a campaign resumable, ``results.csv`` and
  ``results.json``;
- :mod:`.summary` -- ``summary.md`` and its figure;
- :mod:`.main` -- the command;
- :mod:`.speedup` -- ``--workers 1`` against ``--workers 2``, side by side (prints, asserts nothing).

Full reference: ``docs/campaigns.md``. This module imports nothing heavy on purpose.
"""
