"""The benchmark suite (``nsmc suite``): every controller preset on every arm under every
condition (:mod:`nsmc.studies.suite.conditions`), over Monte Carlo seeds
(:mod:`nsmc.studies.suite.run`), ranked and reported (:mod:`nsmc.studies.suite.report`,
:mod:`nsmc.studies.suite.html_page`, :mod:`nsmc.studies.suite.figures`)."""
