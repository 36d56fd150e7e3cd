"""The project's plumbing, shared by ``weatherfit``, ``training``, ``evaluation`` and ``reports``.

Nothing here knows about weather: atomic writes (:mod:`~weatherfit.plumbing.atomic`), folder
locks (:mod:`~weatherfit.plumbing.locks`), which files a command may replace
(:mod:`~weatherfit.plumbing.ownership`), the checks of output paths and command-line values
(:mod:`~weatherfit.plumbing.output_paths`, :mod:`~weatherfit.plumbing.cli_args`), capped JSON
reads (:mod:`~weatherfit.plumbing.bounded_json`), CPU claims
(:mod:`~weatherfit.plumbing.cpu_claims`), where files live (:mod:`~weatherfit.plumbing.paths`)
and what every artifact records about its origin (:mod:`~weatherfit.plumbing.provenance`).
"""
