"""The experiment framework: the pipeline (:mod:`nsmc.experiments.pipeline`), the parallel
runner (:mod:`nsmc.experiments.parallel`), sweeps, ``nsmc run`` and tables. It knows no
study and no preset; the studies (:mod:`nsmc.studies`) are built on it."""
