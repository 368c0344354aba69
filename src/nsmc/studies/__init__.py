"""The studies: the paper (:mod:`nsmc.studies.paper`), any arm
(:mod:`nsmc.studies.any_arm`) and the benchmark suite (:mod:`nsmc.studies.suite`), each
built on the scenario (:mod:`nsmc.scenario`) and the experiment framework
(:mod:`nsmc.experiments`)."""
